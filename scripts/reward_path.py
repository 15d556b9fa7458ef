"""Where a task's dense reward falls along a scripted solution: a shaping check for task authors.

    python scripts/reward_path.py --env MWAssembly PickPlaceCan KitchenMS3 --seeds 2

A policy learns a stage from the reward it meets on the way, so a shaped reward should not pay
less for a step that makes progress. This runs the SayCan baseline's scripted primitives (sim
poses, teleported Seq moves: seconds an episode) and reads the task's normalized dense reward
after every control step. Within each primitive (a grasp, a place, a push, a turn, an open)
until the task succeeds, a step whose reward is more than `--tolerance` below the step before
is a drop. A scripted hand makes steady progress, so a drop marks a height, a distance or a
contact the reward pays less for than the one before it. MWAssembly's place, gated to below the
peg's top, paid 0.70 hovering over the peg and 0.46-0.49 in the last 2 cm above its top.
A drop can also be the script's own: a grasp that flickers as the held object settles.

Ends with one JSON line: per env and seed, whether the script succeeded, the number of drops
and the largest few as (primitive, reward before, reward after).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import psl_ms  # noqa: F401
from psl_ms.saycan import SayCan

PRIMITIVES = ("grasp", "place", "push", "turn", "open")
SIM = {"estimates": "sim", "motion": {"mode": "teleport"}}


def reward_trace(baseline: SayCan, seed: int) -> tuple[bool, list[tuple[str, float, bool]]]:
    """One scripted episode: (success, [(primitive, reward after the step, success), ...]),
    a primitive's first row carrying reward None."""
    task, trace, current = baseline.task, [], [""]
    act = baseline.act

    def act_and_read(*args, **kwargs) -> None:
        act(*args, **kwargs)
        info = task.evaluate()
        reward = float(task.compute_normalized_dense_reward(None, None, info)[0])
        trace.append((current[0], reward, bool(info["success"][0])))

    def labelled(name: str, primitive):
        def run(region: str):
            current[0] = f"{name} {region}"
            trace.append((current[0], None, False))
            return primitive(region)
        return run

    baseline.act = act_and_read
    saved = {name: getattr(baseline, name) for name in PRIMITIVES}
    for name, primitive in saved.items():
        setattr(baseline, name, labelled(name, primitive))
    try:
        out = baseline.run(task.reference_plan, seed=seed)
    finally:
        baseline.act = act
        for name, primitive in saved.items():
            setattr(baseline, name, primitive)
    return out["success"], trace


def drops(trace: list[tuple[str, float | None, bool]], tolerance: float) -> list[tuple]:
    """Steps that pay more than `tolerance` less than the step before, within a primitive and
    before the task's success."""
    out, before = [], None
    for primitive, reward, success in trace:
        if success:
            break
        if reward is not None and before is not None and reward < before - tolerance:
            out.append((primitive, round(before, 3), round(reward, 3)))
        before = reward
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", nargs="+", default=["MWAssembly"])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--tolerance", type=float, default=0.02)
    args = parser.parse_args(argv)
    result: dict[str, Any] = {"tolerance": args.tolerance, "envs": {}}
    for env in args.env:
        baseline = SayCan(env, SIM)
        rows = []
        for seed in range(args.seeds):
            success, trace = reward_trace(baseline, seed)
            found = drops(trace, args.tolerance)
            rows.append({"seed": seed, "success": success, "drops": len(found),
                         "largest": sorted(found, key=lambda d: d[2] - d[1])[:3]})
            print(f"{env} seed {seed}: success {success}, {len(found)} drops {found[:3]}",
                  flush=True)
        baseline.close()
        result["envs"][env] = rows
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
