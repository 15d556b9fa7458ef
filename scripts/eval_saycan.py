"""The SayCan baseline (plan + Sequencing module + scripted primitives) over many seeds.

    python scripts/eval_saycan.py --env NutAssemblyRound --episodes 50
    python scripts/eval_saycan.py --env Lift --estimates sim --mode teleport   # fast variant
    python scripts/eval_saycan.py --env PickPlaceCan --sigma 0.025   # Table 4's noisy poses

By default the Seq module is the paper's: estimates from the two global RGB-D cameras and OMPL
AIT* against their point cloud. Plans are the task's reference plan unless `--plan llm`.
Ends with one JSON line including `success_rate`, `holds`: in how many episodes each of the
task's booleans (`evaluate()`: a chain's elements done, an object grasped) held at the end, and
`fallbacks`: how often the planned mover took each of its fallbacks (`motion/mover.py`).
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path

from omegaconf import OmegaConf

import psl_ms  # noqa: F401
from psl_ms.saycan import SayCan

CONF = Path(__file__).resolve().parents[1] / "psl_ms" / "conf"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="NutAssemblyRound")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--estimates", choices=("vision", "sim"), default="vision")
    parser.add_argument("--mode", choices=("plan", "teleport"), default="plan")
    parser.add_argument("--plan", choices=("reference", "llm"), default="reference")
    parser.add_argument("--sigma", type=float, default=0.0,
                        help="N(0, σ) m added to each position estimate (paper Table 4)")
    args = parser.parse_args()

    sequencer = OmegaConf.to_container(OmegaConf.load(CONF / "sequencer" / "default.yaml"))
    sequencer.pop("conditions", None)
    sequencer["estimates"] = args.estimates
    sequencer["motion"]["mode"] = args.mode
    sequencer["perception"]["pose_noise_sigma"] = args.sigma
    baseline = SayCan(args.env, sequencer)
    task = baseline.task
    plan = task.reference_plan
    if args.plan == "llm":
        from psl_ms.planning import make_planner

        planner = make_planner(OmegaConf.load(CONF / "planner" / "default.yaml"))
        steps = planner.plan(task.description, sorted(task.vocabulary), task=task.spec_id())
        plan = [(s.region, s.condition) for s in steps.steps]
    start = time.perf_counter()
    results = []
    for i in range(args.episodes):
        out = baseline.run(plan, seed=args.seed + i)
        results.append(out)
        print(f"seed {args.seed + i}: {out}", flush=True)
    baseline.close()
    n = len(results)
    print(json.dumps({
        "env": task.spec_id(), "episodes": n, "estimates": args.estimates, "mode": args.mode,
        "plan": plan, "pose_noise_sigma": args.sigma,
        "success_rate": sum(r["success"] for r in results) / n,
        "mean_mp_time": sum(r["mp_time"] for r in results) / n,
        "sequence_failures": sum(r["sequence_failed"] for r in results),
        "holds": dict(sorted(Counter(k for r in results for k in r["holds"]).items())),
        "fallbacks": dict(sorted(Counter(f for r in results for move in r["fallbacks"]
                                         for f in move.split(",")).items())),
        "seconds": round(time.perf_counter() - start, 1),
    }))


if __name__ == "__main__":
    main()
