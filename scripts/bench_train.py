"""Env-steps/s of the PSL episode wrapper against the raw ManiSkill task (wrapper overhead).

    python scripts/bench_train.py --env Lift --steps 400

Both run random actions with state observations on the CPU sim in the same process; the PSL
side teleports between stages and checks the stage condition from simulator truth every step.
Ends with one JSON line; the goal is an overhead of at most 10 %.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import torch

import psl_ms  # noqa: F401
from psl_ms.env import PSLEnv
from psl_ms.tasks import resolve


def raw_rate(env_id: str, steps: int) -> float:
    env = gym.make(env_id, obs_mode="state", sim_backend="physx_cpu", render_backend="none",
                   control_mode="pd_ee_delta_pose", reward_mode="normalized_dense")
    env.reset(seed=0)
    start = time.perf_counter()
    for i in range(steps):
        env.step(env.action_space.sample())
        if i % 25 == 24:
            env.reset(seed=i)
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def psl_rate(env_id: str, steps: int, termination: str) -> float:
    env = PSLEnv(env_id, obs="state", conditions="sim", termination=termination,
                 sequencer={"motion": {"mode": "teleport"}})
    env.reset(seed=0)
    start = time.perf_counter()
    for i in range(steps):
        _, _, terminated, truncated, _ = env.step(torch.as_tensor(env.action_space.sample()))
        if (terminated | truncated).any():
            env.reset(seed=i)
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Lift")
    parser.add_argument("--steps", type=int, default=400)
    args = parser.parse_args()
    env_id = resolve(args.env)
    torch.set_num_threads(1)
    raw = raw_rate(env_id, args.steps)
    psl = psl_rate(env_id, args.steps, "conditions")
    timeout_only = psl_rate(env_id, args.steps, "timeout")
    print(json.dumps({
        "env": env_id, "steps": args.steps, "raw_sps": round(raw, 1),
        "psl_sps": round(psl, 1), "psl_timeout_only_sps": round(timeout_only, 1),
        "overhead": round(1 - psl / raw, 3),
        "overhead_timeout_only": round(1 - timeout_only / raw, 3),
    }))


if __name__ == "__main__":
    main()
