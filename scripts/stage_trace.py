"""Where a trained PSL policy's episodes stall, stage by stage.

    python scripts/stage_trace.py runs/NutAssembly/psl-state/seed1/checkpoint.pt --episodes 20

One policy acts in every stage, so it can have a skill in one context and lack it in another:
a grasp learned on the first object may fail on the second only once the first has been
placed. For a checkpoint this rolls out the mean policy on held-out seeds and, per stage,
counts the episodes in which its condition held, overall and among the episodes in which every
earlier stage's held, and how far the TCP was from the stage's region (its grasp site where it
has one) at the stage's last step.

A place the policy never makes may still be one opening of the hand away, with the critic
unaware of it: once the exploration noise has shrunk around a closed hand, the replay holds
too few releases for the critic to learn what one is worth. For each place stage this also
reads, at its first step, the critic's Q (the smaller of its two heads) for the policy's mean
action and for the same action with the hand opened, and the mean action's gripper command.

Ends with one JSON line: env, trained episodes, episodes, success rate, and per stage its
region, condition, `met`, `met_after_earlier` with `earlier_all_met` (how many episodes that
share is over), `met_after_a_miss` (over the rest), `end_distance` (m, mean) and, for a place,
`q_open_minus_mean` (mean over episodes; above 0: the critic would rather let go at once) and
`grip_at_start` (the mean action's gripper command, -1 closed to +1 open).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from psl_ms.agents import FrameStack
from psl_ms.env import PSLEnv
from psl_ms.eval import load_policy
from psl_ms.tasks.base import GRIPPER, OPEN


def region_distance(env: PSLEnv, region: str) -> float:
    return float(torch.linalg.norm(env.grasp_point(region)[0] - env.task.agent.tcp_pose.p[0]))


def share(hits: np.ndarray) -> float | None:
    return float(hits.mean()) if hits.size else None


@torch.no_grad()
def release_value(agent, stacked: torch.Tensor, action: torch.Tensor) -> tuple[float, float]:
    """(Q of the hand opened − Q of `action`, `action`'s gripper command) for one env."""
    features = agent.encoder(stacked.to(agent.device))
    mean = action.reshape(1, -1).to(agent.device)
    opened = mean.clone()
    opened[:, GRIPPER] = OPEN
    q_mean, q_open = (torch.min(*agent.critic(features, a)) for a in (mean, opened))
    return float(q_open - q_mean), float(mean[0, GRIPPER])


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
    release = np.full((args.episodes, stages, 2), np.nan)  # (Q gap, grip) at a place's start
    for k in range(args.episodes):
        obs, _ = env.reset(seed=args.first_seed + k)
        stacked, done = stack.reset(obs), False
        while not done:
            s = int(env.stage[0])
            end[k, s] = region_distance(env, env.plan[s][0])
            action = agent.act(stacked.to(agent.device), state["step"], eval_mode=True)
            if env.plan[s][1] == "place" and int(env.stage_steps[0]) == 0:
                release[k, s] = release_value(agent, stacked, action)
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
        if condition == "place":
            reached = release[:, s, 0][~np.isnan(release[:, s, 0])]
            rows[-1] |= {"q_open_minus_mean": round(float(reached.mean()), 3)
                         if reached.size else None,
                         "grip_at_start": round(float(np.nanmean(release[:, s, 1])), 3)
                         if reached.size else None}
    result = {"env": env.env_id, "trained_episodes": state["episode"],
              "episodes": args.episodes, "success_rate": float(success.mean()), "stages": rows}
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
