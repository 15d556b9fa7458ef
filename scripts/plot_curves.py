"""Success rate against training episodes (the paper's metric vs number of trials), from the
`eval.csv` files of one or more runs.

    python scripts/plot_curves.py runs/Lift/psl-state/seed1 runs/Lift/e2e-state/seed1 \
        --out curves.png

Runs whose folders differ only by seed are averaged (mean and min-max band). Ends with one
JSON line: the final mean success per curve.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read(run: Path) -> tuple[np.ndarray, np.ndarray]:
    with (run / "eval.csv").open() as f:
        rows = list(csv.DictReader(f))
    return (np.array([float(r["episode"]) for r in rows]),
            np.array([float(r["success_rate"]) for r in rows]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=Path("curves.png"))
    args = parser.parse_args()
    groups: dict[str, list[tuple[np.ndarray, np.ndarray]]] = defaultdict(list)
    for run in args.runs:
        groups[re.sub(r"/?seed\d+/?$", "", str(run))].append(read(run))
    fig, ax = plt.subplots(figsize=(6, 4))
    final = {}
    for name, curves in groups.items():
        n = min(len(x) for x, _ in curves)
        x = curves[0][0][:n]
        ys = np.stack([y[:n] for _, y in curves])
        ax.plot(x, ys.mean(0), label=f"{name} ({len(curves)} seed{'s' * (len(curves) > 1)})")
        ax.fill_between(x, ys.min(0), ys.max(0), alpha=0.2)
        final[name] = float(ys.mean(0)[-1]) if n else float("nan")
    ax.set_xlabel("training episodes")
    ax.set_ylabel("eval success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(json.dumps({"out": str(args.out), "final_success": final}))


if __name__ == "__main__":
    main()
