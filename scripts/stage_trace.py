"""Where a trained PSL policy's episodes stall, stage by stage.

    python scripts/stage_trace.py runs/NutAssembly/psl-state/seed1/checkpoint.pt --episodes 20

One policy acts in every stage, so it can have a skill in one context and lack it in another:
a grasp learned on the first object may fail on the second only once the first has been
placed. For a checkpoint this rolls out the mean policy on held-out seeds and, per stage,
counts the episodes in which its condition held, overall and among the episodes in which every
earlier stage's held, and how far the TCP was from the stage's region (its grasp site where it
has one) at the stage's last step.

Ends with one JSON line: env, trained episodes, episodes, success rate, and per stage its
region, condition, `met`, `met_after_earlier` with `earlier_all_met` (how many episodes that
share is over), `met_after_a_miss` (over the rest) and `end_distance` (m, mean).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from psl_ms.agents import FrameStack
from psl_ms.env import PSLEnv
from psl_ms.eval import load_policy


def region_distance(env: PSLEnv, region: str) -> float:
    return float(torch.linalg.norm(env.grasp_point(region)[0] - env.task.agent.tcp_pose.p[0]))


def share(hits: np.ndarray) -> float | None:
    return float(hits.mean()) if hits.size else None


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=3 * 10**9,
                        help="apart from training's evals (from 10**9) and "
                        "psl_ms.eval's (from 2 * 10**9)")
    parser.add_argument("overrides", nargs="*", help="key=value over the run's own config")
    args = parser.parse_intermixed_args(argv)  # overrides before or after the options

    state, env, agent, frame_stack = load_policy(args.checkpoint, args.overrides)
    if not isinstance(env, PSLEnv):
        raise SystemExit("an E2E checkpoint has no stages")
    if env.termination != "conditions":
        raise SystemExit("this run checks no stage condition (termination=timeout); add "
                         "termination=conditions to see which of its stages' conditions held")
    stack = FrameStack(frame_stack)

    stages = len(env.plan)
    met = np.zeros((args.episodes, stages), dtype=bool)
    end = np.full((args.episodes, stages), np.nan)
    success = np.zeros(args.episodes, dtype=bool)
    for k in range(args.episodes):
        obs, _ = env.reset(seed=args.first_seed + k)
        stacked, done = stack.reset(obs), False
        while not done:
            s = int(env.stage[0])
            end[k, s] = region_distance(env, env.plan[s][0])
            action = agent.act(stacked.to(agent.device), state["step"], eval_mode=True)
            obs, _, terminated, truncated, info = env.step(action)
            stacked = stack.step(obs)
            met[k, s] |= bool(info["condition_met"][0])
            done = bool((terminated | truncated).all())
        success[k] = bool(info["success_once"][0])
    env.close()

    rows = []
    for s, (region, condition) in enumerate(env.plan):
        earlier = met[:, :s].all(axis=1)
        rows.append({"region": region, "condition": condition,
                     "met": float(met[:, s].mean()),
                     "met_after_earlier": share(met[earlier, s]),
                     "earlier_all_met": int(earlier.sum()),
                     "met_after_a_miss": share(met[~earlier, s]),
                     "end_distance": round(float(np.nanmean(end[:, s])), 3)})
    result = {"env": env.env_id, "trained_episodes": state["episode"],
              "episodes": args.episodes, "success_rate": float(success.mean()), "stages": rows}
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
