"""Fine-tune the local planner's SmolLM2-135M with LoRA on synthetic planning tasks.

Writes the adapter the local backend loads by default (psl_ms/planning/backends/smollm2_plan_lora)
unless --out says elsewhere; then point `planner.local.adapter` at it. The training tasks come
from `psl_ms.planning.synthetic` (everyday objects, no benchmark label or description). Score the
result with `scripts/eval_planner.py --set local.adapter=<out>`. Ends with one JSON line.

    python scripts/train_planner.py
    python scripts/train_planner.py --steps 20 --out /tmp/lora   # a quick look
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from psl_ms.planning.backends.local_llm import BUNDLED_ADAPTER
from psl_ms.planning.finetune import train


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=BUNDLED_ADAPTER)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--rank", type=int, default=8)
    p.add_argument("--seed", type=int, default=1,
                   help="draws the tasks and the initial adapter; the shipped one is seed 1")
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()
    logging.basicConfig(level=logging.WARNING)
    figures = train(args.out, steps=args.steps, batch=args.batch, lr=args.lr, rank=args.rank,
                    seed=args.seed, threads=args.threads)
    print(json.dumps({"out": str(args.out)} | figures))


if __name__ == "__main__":
    main()
