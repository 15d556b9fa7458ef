"""Run the privileged scripted solution of a task over many seeds; print its success rate.

    python scripts/oracle_eval.py --env NutAssembly --episodes 50

Ends with one JSON line: env, episodes, success_rate, mean_steps, seconds.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym

import psl_ms  # noqa: F401  (registers the tasks)
from psl_ms.tasks import resolve
from psl_ms.tasks.oracle import Oracle


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="NutAssembly")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--video", default=None, help="folder for RecordEpisode videos")
    args = parser.parse_args()

    env_id = resolve(args.env)
    render = "rgb_array" if args.video else None
    env = gym.make(env_id, obs_mode="state", control_mode="pd_ee_pose", render_mode=render,
                   sim_backend="physx_cpu", max_episode_steps=10_000)
    if args.video:
        from mani_skill.utils.wrappers import RecordEpisode

        env = RecordEpisode(env, args.video, save_trajectory=False, max_steps_per_video=2000)
    oracle = Oracle.for_env(env)
    start = time.perf_counter()
    results = []
    for i in range(args.episodes):
        out = oracle.run(seed=args.seed + i)
        results.append(out)
        print(f"seed {args.seed + i}: success={out['success']} steps={out['steps']}", flush=True)
    env.close()
    n = len(results)
    print(json.dumps({
        "env": env_id,
        "episodes": n,
        "success_rate": sum(r["success"] for r in results) / n,
        "mean_steps": sum(r["steps"] for r in results) / n,
        "seconds": round(time.perf_counter() - start, 1),
    }))


if __name__ == "__main__":
    main()
