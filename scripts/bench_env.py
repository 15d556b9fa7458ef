"""Raw env steps/s of a PSL task: state obs, and the PSL camera set rendered on the CPU.

    python scripts/bench_env.py --env NutAssembly --steps 300

Beside it, in the same run, ManiSkill's own PickCube-v1 (the peer) with the same settings, so
the ratio says what our scene costs. Ends with one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import torch

import psl_ms  # noqa: F401
from psl_ms.tasks import resolve


def steps_per_second(env_id: str, steps: int, **kwargs) -> float:
    env = gym.make(env_id, sim_backend="physx_cpu", **kwargs)
    env.reset(seed=0)
    action = torch.zeros(env.action_space.shape)
    for _ in range(5):  # warm-up (shader compilation, caches)
        env.step(action)
    start = time.perf_counter()
    for i in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if (terminated | truncated).any():
            env.reset(seed=i)
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="NutAssembly")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--camera-steps", type=int, default=60)
    parser.add_argument("--global-size", type=int, default=128)
    args = parser.parse_args()
    env_id = resolve(args.env)
    torch.set_num_threads(1)

    state = dict(obs_mode="state", control_mode="pd_ee_delta_pose")
    cams = dict(obs_mode="rgb+depth+segmentation", control_mode="pd_ee_delta_pose",
                render_backend="cpu", sensor_configs=dict(
                    global_left=dict(width=args.global_size, height=args.global_size),
                    global_right=dict(width=args.global_size, height=args.global_size),
                    hand_camera=dict(width=84, height=84)))
    peer_cams = dict(obs_mode="rgb+depth+segmentation", control_mode="pd_ee_delta_pose",
                     render_backend="cpu")
    figures = {"env": env_id}
    figures["state_sps"] = round(steps_per_second(env_id, args.steps, **state), 1)
    figures["peer_state_sps"] = round(steps_per_second("PickCube-v1", args.steps, **state), 1)
    figures["psl_cameras_sps"] = round(steps_per_second(env_id, args.camera_steps, **cams), 2)
    figures["peer_camera_sps"] = round(
        steps_per_second("PickCube-v1", args.camera_steps, **peer_cams), 2)
    figures["state_ratio_vs_peer"] = round(figures["state_sps"] / figures["peer_state_sps"], 3)
    figures["cameras"] = f"2 global {args.global_size}px RGB-D+seg + wrist 84px"
    figures["peer_cameras"] = "PickCube-v1 base_camera 128px RGB-D+seg"
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
