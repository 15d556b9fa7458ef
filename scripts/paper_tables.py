"""The paper's Tables 1, 2 and 4, its Meta-World table, its single-stage tasks and its timeout
ablation, psl-ms's numbers beside the paper's, regenerated from the committed results
(`results/`, layout in results/README.md).

    python scripts/paper_tables.py                       # results/TABLES.md + results/plots/*.png
    python scripts/paper_tables.py collect RUN_DIR       # a training run's eval.csv + metadata
    python scripts/paper_tables.py collect saycan.jsonl --seed 0     # an eval_saycan.py line

A last section checks the issue's goals from the same runs: each PSL run's last evals within
its episode budget against the paper's PSL, and E2E against PSL at equal env steps.

Default mode ends with one JSON line: psl-ms cells filled, not run and not implemented, and
the goals' counts. The paper's numbers are transcribed from
/work/shared/paper/plan-seq-learn.tex (Tables 1, 2, 4, the Meta-World table, §4.2's
termination-condition ablation) as the paper prints them; its single-stage results are curves,
so only their caption's asymptote is. A psl-ms cell is the final eval success (mean ± std over
seeds, at the last episode every seed reached), the episode it was
reached at, the observations (`state` is privileged simulator state, `local` the part of it near
the hand; the paper's runs are from pixels) and, where the seed-mean curve reached 0.8, the
first episode it did and the hours.

`collect` copies eval.csv, metadata.json and config.yaml (never checkpoints, replay or videos)
into results/<task>/<method>-<obs>[-variant]/seed<k>/, the folder derived from the run's
metadata.json, or, for a run from before metadata.json, from its config.yaml,
.hydra/overrides.yaml and last eval row (unknown fields null).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import shutil
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
THRESHOLD = 0.8
NOT_RUN = "not run"
NOT_IMPLEMENTED = "—"
PIXEL_FIRST = {"psl": ("wrist", "both", "global", "local", "stage", "state_offsets", "state"),
               "e2e": ("global", "both", "wrist", "local", "state_offsets", "state")}
STATE_OBS = {"state": "**state**", "state_offsets": "**state + TCP offsets**",
             "local": "**local state**", "stage": "**stage state**"}
"""The privileged observations, as a cell names them (`state_offsets`: with each label's
offset from the TCP; `local`: the state near the hand; `stage`: the robot, the stage's region
and what the stage carries)."""
LEARNERS = ("psl", "e2e")
DRQV2_HIDDEN = 1024
"""DrQ-v2's actor/critic width, the paper's; runs with another are shown with theirs."""

# ----------------------------------------------------------------------------- the paper
# Paper column → psl-ms task folder (the registry id without -v1).
TASK_OF = {
    "RS-Bread": "PickPlaceBread", "RS-Can": "PickPlaceCan", "RS-Milk": "PickPlaceMilk",
    "RS-Cereal": "PickPlaceCereal", "RS-NutRound": "NutAssemblyRound",
    "RS-NutSquare": "NutAssemblySquare", "RS-CerealMilk": "PickPlaceCerealMilk",
    "RS-CanBread": "PickPlaceCanBread", "RS-NutAssembly": "NutAssembly",
    "K-MS-3": "KitchenMS3", "K-MS-5": "KitchenMS5", "K-MS-7": "KitchenMS7",
    "K-MS-10": "KitchenMS10",
    "MW-BinPick": "MWBinPicking", "MW-Assembly": "MWAssembly", "MW-Hammer": "MWHammer",
    "RS-Lift": "Lift", "RS-Door": "Door", "K-Microwave": "KitchenMicrowave",
    "K-Slide": "KitchenSlide", "K-Light": "KitchenLight", "K-Burner": "KitchenBurner",
    "K-Kettle": "KitchenKettle", "MW-Disassemble": "MWDisassemble", "OS-Lift": "ObstructedLift",
    "OS-Push": "ObstructedPush", "OS-Assembly": "ObstructedAssembly",
}

# Names `env=` accepts for the built Robosuite tasks (tasks/*: `paper_name`, `aliases`), so that
# collect needs no simulator import; anything else falls back to psl_ms.tasks.resolve.
ALIASES = {
    **{a: f"PickPlace{s}" for s in ("Can", "Milk", "Cereal", "Bread", "CanBread", "CerealMilk")
       for a in (s, f"RS-{s}", f"RS-PickPlace{s}", f"PickPlace{s}")},
    **{a: "NutAssemblyRound" for a in ("NutRound", "RS-NutRound", "RS-NutAssemblyRound",
                                       "NutAssemblyRound")},
    **{a: "NutAssemblySquare" for a in ("NutSquare", "RS-NutSquare", "RS-NutAssemblySquare",
                                        "NutAssemblySquare")},
    **{a: t for t in ("NutAssembly", "Lift", "Door") for a in (t, f"RS-{t}")},
}

TABLE1_COLS = ("RS-Bread", "RS-Can", "RS-Milk", "RS-Cereal", "RS-NutRound", "RS-NutSquare")
TABLE1 = {  # tex: table:two stage results (mean ± std)
    "E2E": (".52 ± .49", "0.32 ± .44", ".02 ± .04", "0.0 ± 0.0", ".06 ± .13", "0.02 ± .045"),
    "RAPS": ("0.0 ± 0.0",) * 6,
    "TAMP": ("0.9 ± .01", "1.0 ± 0.0", ".85 ± .06", "1.0 ± 0.0", "0.4 ± 0.3", ".35 ± .2"),
    "SayCan": (".93 ± .09", "1.0 ± 0.0", "0.9 ± .05", ".63 ± .09", ".56 ± .25", ".27 ± .21"),
    "PSL": ("1.0 ± 0.0",) * 4 + (".98 ± .04", ".97 ± .02"),
}
TABLE2_COLS = ("RS-CerealMilk", "RS-CanBread", "RS-NutAssembly", "K-MS-3", "K-MS-5", "K-MS-7",
               "K-MS-10")
TABLE2_STAGES = (4, 4, 4, 3, 5, 7, 10)
_Z = "0.0 / 0.0"
TABLE2 = {  # tex: table:multi stage results (baselines printed "mean / std", PSL "mean ± std")
    "E2E": (_Z,) * 7,
    "RAPS": (_Z, _Z, _Z, ".89 / 0.1", _Z, _Z, _Z),
    "TAMP": (".71 / .05", ".72 / .25", "0.2 / 0.3", "1.0 / 0.0", _Z, _Z, _Z),
    "SayCan": (".73 / .05", ".63 / .21", ".23 / .21", "1.0 / 0.0", _Z, _Z, _Z),
    "PSL": (".85 ± .21", "0.9 ± 0.2", ".96 ± .08") + ("1.0 ± 0.0",) * 4,
}
TABLE_MW_COLS = ("MW-BinPick", "MW-Assembly", "MW-Hammer")
TABLE_MW = {  # tex: table:metaworld two stage results (mean ± std)
    "E2E": ("1.0 ± 0.0", "0.4 ± 0.5", "0.0 ± 1.0"),
    "RAPS": ("0.0 ± 0.0", "0.3 ± .25", "1.0 ± 0.0"),
    "TAMP": ("1.0 ± 0.0", "1.0 ± 0.0", "0.0 ± 0.0"),
    "SayCan": ("1.0 ± 0.0", "0.5 ± .08", "1.0 ± 0.0"),
    "PSL": ("1.0 ± 0.0",) * 3,
}
SINGLE_COLS = ("RS-Lift", "RS-Door", "K-Microwave", "K-Slide", "K-Light", "K-Burner",
               "K-Kettle", "MW-Disassemble", "OS-Lift", "OS-Push", "OS-Assembly")
SINGLE = {  # tex: fig:single stage results, curves only; its caption gives PSL's asymptote
    "E2E": ("curve only",) * len(SINGLE_COLS),
    "PSL": ("1.0 (asymptote)",) * len(SINGLE_COLS),
}
SIGMAS = (0.0, 0.01, 0.025, 0.1, 0.5)
TABLE4 = {  # tex: table:pose_sigma_abl, on RS-Can
    "SayCan": ("1.0 ± 0.0", ".93 ± .05", ".27 ± .12", "0.0 ± 0.0", "0.0 ± 0.0"),
    "PSL": ("1.0 ± 0.0", "1.0 ± 0.0", "1.0 ± 0.0", ".75 ± .07", "0.0 ± 0.0"),
}
TIMEOUT = {"PSL": ("1.00", "0.69")}  # tex §4.2: RS-Can after 10K episodes, no std given
METHOD_OF_ROW = {"E2E": "e2e", "PSL": "psl", "SayCan": "saycan"}
"""Rows psl-ms implements; RAPS and TAMP are shown with the paper's figures only."""
SINGLE_TASKS = {TASK_OF[c] for c in SINGLE_COLS}
PAPER_PSL = {TASK_OF[c]: v for c, v in zip(TABLE1_COLS, TABLE1["PSL"], strict=True)}
PAPER_PSL.update({TASK_OF[c]: v for c, v in zip(TABLE2_COLS, TABLE2["PSL"], strict=True)})


def paper_mean(text: str) -> float:
    return float(re.split(r"[±/]", text)[0])


# ----------------------------------------------------------------------------- results
GROUP = re.compile(rf"^(psl|e2e)-({'|'.join(PIXEL_FIRST['psl'])})((?:-[A-Za-z0-9.]+)*)$")
SAYCAN_GROUP = re.compile(r"^saycan-(vision|sim)-(plan|teleport)((?:-[A-Za-z0-9.]+)*)$")


def sigma_token(sigma: float) -> str:
    return f"sigma{sigma:g}"


RECIPE_TOKENS = {r"hidden(\d+)": "hidden {}", r"qln": "critic LayerNorm",
                 r"std(\d+)": "noise to 0.1 over {} steps",
                 r"reward(dense|sparse)": "{} reward",
                 r"rscale(\d*\.?\d+)": "reward × {}",
                 r"metres": "offsets in m", r"anyorder": "elements in any order"}
"""Folder tokens that name a training recipe other than DrQ-v2's on the task's normalized dense
reward (their label in a cell): such a run shares its task's plain cell, a line of its own,
rather than leaving the tables. `metres`: an `obs=local` run from before its lengths were given
in 5 cm units (`psl_ms.env.OFFSET_UNIT`). `anyorder`: a kitchen chain's run from before its
elements counted only in the chain's order (`KitchenEnv.ordered`)."""


def parse_variant(suffix: str) -> tuple[float, bool, tuple[str, ...], tuple[str, ...]]:
    """`-sigma0.025-timeout-hidden256` → (σ, timeout, recipe labels, other tokens)."""
    sigma, timeout, recipe, other = 0.0, False, [], []
    for token in filter(None, suffix.split("-")):
        if token == "timeout":
            timeout = True
        elif re.fullmatch(r"sigma\d*\.?\d+(e-?\d+)?", token):
            sigma = float(token[5:])
        elif label := next((fmt.format(*m.groups()) for pattern, fmt in RECIPE_TOKENS.items()
                            if (m := re.fullmatch(pattern, token))), None):
            recipe.append(label)
        else:
            other.append(token)
    return sigma, timeout, tuple(recipe), tuple(other)


@dataclass
class Run:
    """One seed folder."""
    task: str
    group: str
    seed: int
    path: Path
    meta: dict[str, Any] = field(default_factory=dict)
    episodes: np.ndarray = field(default_factory=lambda: np.zeros(0))
    steps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    success: np.ndarray = field(default_factory=lambda: np.zeros(0))
    hours: np.ndarray | None = None  # eval.csv's own wall-clock column, where it has one
    stages: np.ndarray | None = None  # (evals, plan stages): `stage<k>_met`, NaN where blank
    saycan: dict[str, Any] | None = None

    def first_reached(self, last_episode: float = float("inf")) -> int | None:
        """Index of the run's first eval at or above THRESHOLD by `last_episode`."""
        hit = np.nonzero((self.success >= THRESHOLD - 1e-9) & (self.episodes <= last_episode))[0]
        return int(hit[0]) if len(hit) else None

    def hours_at(self, i: int) -> tuple[float | None, bool]:
        """Hours of training at eval row i, and whether it is an estimate: eval.csv's
        `wall_time_h` where it has one, else metadata's hours scaled by env steps."""
        if self.hours is not None:
            return float(self.hours[i]), False
        total, steps = self.meta.get("wall_time_h"), self.meta.get("env_steps")
        if total is None or not steps:
            return None, True
        return float(total) * float(self.steps[i]) / float(steps), True


@dataclass
class Group:
    """The seeds of one task/method-obs-variant folder."""
    task: str
    name: str
    method: str   # psl | e2e | saycan
    obs: str      # state | local | wrist | global | both; saycan: "<estimates>-<mode>"
    sigma: float
    timeout: bool
    other: tuple[str, ...]
    recipe: tuple[str, ...] = ()  # where the agent is not DrQ-v2's (`RECIPE_TOKENS`)
    runs: list[Run] = field(default_factory=list)

    @property
    def plain(self) -> bool:
        """No σ, no timeout, nothing else: what Tables 1 and 2 show."""
        return self.sigma == 0 and not self.timeout and not self.other

    @property
    def given_plan(self) -> bool:
        """A plan of its own in the config (`-plan<n>`): part of the task's, so the task's
        success is out of its reach; only its stage curves say anything."""
        return any(re.fullmatch(r"plan\d+", t) for t in self.other)

    @property
    def privileged(self) -> bool:
        if self.method == "saycan":
            return self.obs.startswith("sim")
        return self.obs in STATE_OBS

    @property
    def privilege_mark(self) -> str:
        """What a row of runs says after the folder's name: which privileged state it saw."""
        if not self.privileged:
            return ""
        return f" ({STATE_OBS.get(self.obs, STATE_OBS['state']).strip('*')})"

    def label(self) -> str:
        if self.method == "saycan":
            estimates, mode = self.obs.split("-")
            text = f"{'**state**' if estimates == 'sim' else 'vision'} poses, {mode}"
        else:
            text = STATE_OBS.get(self.obs, self.obs)
            seqs = {(r.meta.get("seq") or {}).get("estimates") for r in self.runs} - {None}
            if self.method == "psl" and seqs == {"sim"}:
                text += ", sim poses"
            text += "".join(f", {r}" for r in self.recipe)
        n = len(self.runs)
        return text + (f", {n} seeds" if n > 1 else "")


STAGE_COLUMN = re.compile(r"stage(\d+)_met")


def read_eval(path: Path) -> dict[str, np.ndarray]:
    with path.open() as f:
        rows = [r for r in csv.DictReader(f) if r.get("episode") not in (None, "")]
    cols = {k: np.array([float(r[k]) for r in rows]) for k in ("episode", "step", "success_rate")}
    if rows and "wall_time_h" in rows[0]:
        cols["wall_time_h"] = np.array([float(r["wall_time_h"]) for r in rows])
    stages = sorted((int(m.group(1)), k) for k in (rows[0] if rows else {})
                    if (m := STAGE_COLUMN.fullmatch(k)))
    if stages:  # blank where the run checked no condition (termination=timeout)
        cols["stages"] = np.array([[float(r[k]) if r[k] not in (None, "") else np.nan
                                    for _, k in stages] for r in rows])
    order = np.argsort(cols["episode"], kind="stable")
    return {k: v[order] for k, v in cols.items()}


def load(root: Path) -> tuple[dict[tuple[str, str], Group], list[str]]:
    """Every results/<task>/<group>/seed<k>/ with an eval.csv or saycan.json."""
    groups: dict[tuple[str, str], Group] = {}
    skipped = []
    for seed_dir in sorted(root.glob("*/*/seed*")):
        task, name = seed_dir.parts[-3], seed_dir.parts[-2]
        m = re.fullmatch(r"seed(\d+)", seed_dir.name)
        learner, saycan = GROUP.fullmatch(name), SAYCAN_GROUP.fullmatch(name)
        if not m or not seed_dir.is_dir() or not (learner or saycan):
            skipped.append(str(seed_dir.relative_to(root)))
            continue
        match = learner or saycan
        method = match.group(1) if learner else "saycan"
        obs = match.group(2) if learner else f"{match.group(1)}-{match.group(2)}"
        sigma, timeout, recipe, other = parse_variant(match.group(3))
        group = groups.setdefault((task, name), Group(task, name, method, obs, sigma, timeout,
                                                      other, recipe))
        run = Run(task, name, int(m.group(1)), seed_dir)
        if (seed_dir / "metadata.json").exists():
            run.meta = json.loads((seed_dir / "metadata.json").read_text())
        if saycan:
            if not (seed_dir / "saycan.json").exists():
                skipped.append(str(seed_dir.relative_to(root)))
                continue
            run.saycan = json.loads((seed_dir / "saycan.json").read_text())
        else:
            if not (seed_dir / "eval.csv").exists():
                skipped.append(str(seed_dir.relative_to(root)))
                continue
            cols = read_eval(seed_dir / "eval.csv")
            if not len(cols["episode"]):
                skipped.append(str(seed_dir.relative_to(root)))
                continue
            run.episodes, run.steps, run.success = cols["episode"], cols["step"], cols[
                "success_rate"]
            run.hours = cols.get("wall_time_h")
            run.stages = cols.get("stages")
        group.runs.append(run)
    return {k: g for k, g in groups.items() if g.runs}, skipped


# ----------------------------------------------------------------------------- summaries
@dataclass
class Summary:
    mean: float
    std: float | None          # None: one seed
    episode: int | None        # the episode the final success is at (learners)
    steps: float | None = None  # env steps then (seed mean): E2E's episodes are longer
    first: int | None = None   # first episode the seed-mean curve reached THRESHOLD
    first_hours: float | None = None
    first_estimated: bool = True
    eval_episodes: int | None = None  # SayCan: episodes evaluated per seed


def at(run: Run, episode: float) -> int:
    """Index of the run's last eval row at or before `episode`."""
    return max(int(np.searchsorted(run.episodes, episode, side="right")) - 1, 0)


def curve(group: Group) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Seed-mean success over the eval episodes every seed logged, up to the last episode
    every seed reached: episodes, mean, min, max."""
    last = min(r.episodes[-1] for r in group.runs)
    common = set(group.runs[0].episodes[group.runs[0].episodes <= last].tolist())
    for r in group.runs[1:]:
        common &= set(r.episodes.tolist())
    if common:
        x = np.array(sorted(common))
        ys = np.stack([r.success[[at(r, e) for e in x]] for r in group.runs])
    else:  # seeds evaluated on different cadences: onto the first seed's grid
        x = group.runs[0].episodes[group.runs[0].episodes <= last]
        ys = np.stack([np.interp(x, r.episodes, r.success) for r in group.runs])
    return x, ys.mean(0), ys.min(0), ys.max(0)


def beyond_the_mean(group: Group, last: float) -> list[Run]:
    """The seeds of a group that ran past `last`, where its seed-mean curve ends: the plot
    draws each one's own curve thin and the cell gives its last eval, so a leg run ahead of
    the others is not hidden."""
    return [r for r in group.runs if len(group.runs) > 1 and r.episodes[-1] > last]


StageCurve = tuple[np.ndarray, np.ndarray, list[Run]]
"""(evals at, (evals, stages) seed-mean share met, the seeds): `stage_curve`'s answer."""


def stage_curve(group: Group) -> StageCurve | None:
    """Seed-mean share of eval episodes in which each plan stage's condition held, over the
    seeds whose eval.csv has the stage columns (older runs have none): the evals every such
    seed logged up to the last episode all reached, (evals, stages), and those seeds."""
    runs = [r for r in group.runs if r.stages is not None]
    if not runs or len({r.stages.shape[1] for r in runs}) > 1:
        return None
    last = min(r.episodes[-1] for r in runs)
    common = set.intersection(*(set(r.episodes[r.episodes <= last].tolist()) for r in runs))
    if not common:
        return None
    x = np.array(sorted(common))
    return x, np.stack([r.stages[[at(r, e) for e in x]] for r in runs]).mean(0), runs


def stage_names(group: Group, count: int) -> list[str]:
    """`region condition` for each of `count` stages, from the first seed whose metadata has
    the plan; `stage k` without one."""
    plan = next((r.meta["plan"] for r in group.runs if r.meta.get("plan")), None) or []
    return [" ".join(plan[k]) if k < len(plan) else f"stage {k + 1}" for k in range(count)]


def summarize(group: Group) -> Summary:
    if group.method == "saycan":
        rates = np.array([float(r.saycan["success_rate"]) for r in group.runs])
        episodes = {int(r.saycan.get("episodes", 0)) for r in group.runs}
        return Summary(float(rates.mean()), float(rates.std()) if len(rates) > 1 else None,
                       None, eval_episodes=min(episodes) if episodes else None)
    x, mean, _, _ = curve(group)
    finals = np.array([r.success[at(r, x[-1])] for r in group.runs])
    steps = float(np.mean([r.steps[at(r, x[-1])] for r in group.runs]))
    out = Summary(float(finals.mean()), float(finals.std()) if len(finals) > 1 else None,
                  int(x[-1]), steps)
    reached = np.nonzero(mean >= THRESHOLD - 1e-9)[0]
    if len(reached):
        out.first = int(x[reached[0]])
        hours = [r.hours_at(at(r, out.first)) for r in group.runs]
        if all(h is not None for h, _ in hours):
            out.first_hours = float(np.mean([h for h, _ in hours]))
            out.first_estimated = any(est for _, est in hours)
    return out


def fmt(x: float) -> str:
    return f"{x:.2f}"


def cell_text(group: Group) -> str:
    s = summarize(group)
    value = fmt(s.mean) + (f" ± {fmt(s.std)}" if s.std is not None else "")
    if group.method == "saycan":
        text = f"{value} ({s.eval_episodes} ep; {group.label()})"
    else:
        text = f"{value} @ {s.episode:,} ep, {s.steps / 1e3:.1f}K steps ({group.label()})"
        if s.first is not None:
            hours = ("" if s.first_hours is None else
                     f", {'≈' if s.first_estimated else ''}{s.first_hours:.2f} h")
            text += f"; ≥{THRESHOLD} first @ {s.first:,} ep{hours}"
        text += "".join(f"; seed {r.seed} on to {int(r.episodes[-1]):,} ep: {fmt(r.success[-1])}"
                        for r in beyond_the_mean(group, s.episode))
    return text


# ----------------------------------------------------------------------------- tables
class Tables:
    def __init__(self, groups: dict[tuple[str, str], Group]):
        self.groups = groups
        self.counts = {"filled": 0, "not_run": 0, "not_implemented": 0}
        self.used: set[tuple[str, str]] = set()
        self.privileged = False  # in the table being written

    def find(self, task: str, method: str, sigma: float = 0.0, timeout: bool = False
             ) -> list[Group]:
        found = [g for (t, _), g in self.groups.items()
                 if t == task and g.method == method and g.sigma == sigma
                 and g.timeout == timeout and not g.other]
        if method == "saycan":
            rank = {"vision-plan": 0, "vision-teleport": 1, "sim-plan": 2, "sim-teleport": 3}
            return sorted(found, key=lambda g: rank.get(g.obs, 9))
        return sorted(found, key=lambda g: (PIXEL_FIRST[method].index(g.obs), g.recipe))

    def cell(self, row: str, task: str, **variant) -> str:
        method = METHOD_OF_ROW.get(row)
        if method is None:
            self.counts["not_implemented"] += 1
            return NOT_IMPLEMENTED
        found = self.find(task, method, **variant)
        if not found:
            self.counts["not_run"] += 1
            return NOT_RUN
        self.counts["filled"] += 1
        for g in found:
            self.used.add((g.task, g.name))
            self.privileged |= g.privileged
        return "<br>".join(cell_text(g) for g in found)

    def table(self, title: str, source: str, cols: list[str], paper: dict[str, tuple[str, ...]],
              psl_ms, extra_rows: tuple[tuple[str, tuple], ...] = (), notes: tuple[str, ...] = ()
              ) -> list[str]:
        self.privileged = False
        lines = ["| | " + " | ".join(f"`{c}`" for c in cols) + " |",
                 "|---|" + "---|" * len(cols)]
        for name, values in extra_rows:
            lines.append(f"| {name} | " + " | ".join(str(v) for v in values) + " |")
        for row, values in paper.items():
            lines.append(f"| **{row}** (paper) | " + " | ".join(values) + " |")
            lines.append(f"| **{row}** (psl-ms) | "
                         + " | ".join(psl_ms(row, i) for i in range(len(cols))) + " |")
        out = [f"## {title}", "", f"Paper: {source}.", "", *lines, ""]
        if self.privileged:
            out += ["**psl-ms cells marked `state` are from privileged simulator state "
                    "(observations, or SayCan's pose estimates; `state + TCP offsets`: with "
                    "each object's offset from the hand; `local state`: the part of it near "
                    "the hand, relative to it; `stage state`: the robot, the stage's region "
                    "and what the stage carries); the paper's are from pixels.**",
                    ""]
        out += [f"- {n}" for n in notes]
        return out + ([""] if notes else [])


def write_tables(groups: dict[tuple[str, str], Group], skipped: list[str], root: Path
                 ) -> tuple[str, dict[str, int]]:
    t = Tables(groups)
    head = [
        "# psl-ms against the paper",
        "",
        "Generated by `python scripts/paper_tables.py` from the runs under `results/` (layout: "
        "results/README.md); edit the runs, not this file. Each method has two rows: the "
        "paper's numbers as it prints them and psl-ms's.",
        "",
        f"A psl-ms cell: final eval success (mean ± std over seeds where there are several, "
        f"std over seeds with ddof=0) @ the last episode every seed reached, and the env "
        f"steps then (seed mean: an E2E episode is longer than a PSL one) (observations; "
        f"seeds); where the seed-mean curve reached {THRESHOLD}, the first episode it did and "
        f"the training hours then (`≈`: the run's total hours scaled by env steps). SayCan: "
        f"success over its evaluated episodes. `{NOT_RUN}`: no committed run; "
        f"`{NOT_IMPLEMENTED}`: the method is not implemented in psl-ms. `sim poses`: the Seq "
        "module used the simulator's poses rather than vision estimates.",
        "",
    ]
    body: list[str] = []
    body += t.table(
        "Table 1: Robosuite two-stage", "Table 1 (two-stage results), success rate mean ± std, "
        "7 seeds × 10 evaluations, 10K episodes, from pixels", list(TABLE1_COLS), TABLE1,
        lambda row, i: t.cell(row, TASK_OF[TABLE1_COLS[i]]))

    body += t.table(
        "Table 2: multi-stage (long-horizon)", "Table 2 (multistage results), mean task success "
        "at convergence; the paper prints the baselines as `mean / std` and PSL as `mean ± std`",
        list(TABLE2_COLS), TABLE2, lambda row, i: t.cell(row, TASK_OF[TABLE2_COLS[i]]),
        extra_rows=(("Stages", TABLE2_STAGES),))
    body += t.table(
        "Meta-World two-stage", "the appendix's Meta-World two-stage table, success rate "
        "mean ± std", list(TABLE_MW_COLS), TABLE_MW,
        lambda row, i: t.cell(row, TASK_OF[TABLE_MW_COLS[i]]))
    body += t.table(
        "Single-stage tasks", "the single-stage results figure (success against trials, "
        "curves only); its caption: PSL reaches \"an asymptotic success rate of 100% on all "
        "11 tasks\"", list(SINGLE_COLS), SINGLE,
        lambda row, i: t.cell(row, TASK_OF[SINGLE_COLS[i]]))
    body += t.table(
        "Table 4: noisy pose ablation on RS-Can", "Table 4 (noisy pose ablation), N(0, σ) added "
        "to each pose estimate", [f"σ={s:g}" for s in SIGMAS], TABLE4,
        lambda row, i: t.cell(row, TASK_OF["RS-Can"], sigma=SIGMAS[i]),
        notes=("psl-ms σ=0 is the plain run (`psl-<obs>`, `saycan-<estimates>-<mode>`, the "
               "same cells as Table 1's RS-Can); σ>0 runs are `...-sigma<σ>` "
               "(`sequencer.perception.pose_noise_sigma`).",))
    body += t.table(
        "Stage termination conditions vs a 25-step timeout on RS-Can",
        "§4.2 Analysis text (no table, no std): after 10K episodes, 1.00 with stage termination "
        "conditions vs 0.69 with a 25-step timeout", ["stage conditions", "25-step timeout"],
        TIMEOUT, lambda row, i: t.cell(row, TASK_OF["RS-Can"], timeout=bool(i)),
        notes=("psl-ms: `psl-<obs>` (termination=conditions) vs `psl-<obs>-timeout` "
               "(termination=timeout, stage_horizon=25).",))
    goal_lines, goal_counts = goals(groups)
    body += goal_lines
    body += stage_table(groups)
    body += runs_table(groups, t.used)
    if skipped:
        body += ["## Skipped folders", "", *[f"- `{s}` (no eval.csv/saycan.json, or a name "
                                             "outside the layout)" for s in skipped], ""]
    text = "\n".join(head + body).rstrip() + "\n"
    (root / "TABLES.md").write_text(text)
    return text, {**t.counts, **goal_counts}


BUDGET = {**{TASK_OF[c]: 5000 for c in TABLE1_COLS},
          **{TASK_OF[c]: 10000 for c in TABLE2_COLS}}
"""Episodes within which psl-ms's PSL (state, this CPU) should reach the paper's PSL column:
half the paper's 10K on the two-stage tasks, all of it on the multi-stage ones."""
LAST_EVALS = 3
"""A run's standing is the mean of its last evals within the budget: one eval of 20 episodes
moves by 0.05 a success, a seed's last three by less."""


def standing(run: Run, budget: int) -> tuple[float, int] | None:
    """Mean success over the run's last LAST_EVALS evals at or before `budget` episodes, and
    the episode of the last of them."""
    rows = np.nonzero(run.episodes <= budget)[0][-LAST_EVALS:]
    return (float(run.success[rows].mean()), int(run.episodes[rows[-1]])) if len(rows) else None


def success_by_steps(run: Run, steps: float) -> float | None:
    """The run's eval success at its last eval with at most `steps` env steps."""
    rows = np.nonzero(run.steps <= steps)[0]
    return float(run.success[rows[-1]]) if len(rows) else None


PAPER_PAIRING = {"global": ("wrist",), "state": ("stage", "local")}
"""The paper's E2E against PSL (§4, its setup): E2E sees one fixed global view and PSL the wrist
camera's local one. In privileged state the global view's part is the task's whole state, the
local view's the state framed by the plan's stage (`stage`) or by the hand (`local`)."""


def e2e_pairs(groups: dict[tuple[str, str], Group], paired: bool
              ) -> Iterator[tuple[str, Group, Group]]:
    """(task, E2E, PSL) for each plain E2E group and the PSL group of its recipe that sees the
    same observations or, `paired`, those `PAPER_PAIRING` gives it."""
    for (task, name), e2e in sorted(groups.items()):
        if e2e.method != "e2e" or not e2e.plain:
            continue
        rest = name.removeprefix(f"e2e-{e2e.obs}")
        for obs in PAPER_PAIRING.get(e2e.obs, ()) if paired else (e2e.obs,):
            psl = groups.get((task, f"psl-{obs}{rest}"))
            if psl is not None:
                yield task, e2e, psl


def e2e_against_psl(e2e: Group, psl: Group) -> tuple[float, float, float] | None:
    """(env steps, E2E's seed-mean success, PSL's) at the last eval each logged within the env
    steps both reached; None where either has no eval within them."""
    steps = min(min(r.steps[-1] for r in e2e.runs), min(r.steps[-1] for r in psl.runs))
    e, p = ([success_by_steps(r, steps) for r in g.runs] for g in (e2e, psl))
    if None in e or None in p:
        return None
    return steps, float(np.mean(e)), float(np.mean(p))


def goals(groups: dict[tuple[str, str], Group]) -> tuple[list[str], dict[str, int]]:
    """The issue's two comparisons, recomputed: PSL against the paper's PSL within BUDGET, and
    E2E against PSL at equal env steps (steps both reached, the same recipe), with the same
    observations and with the paper's pairing of them (`PAPER_PAIRING`)."""
    lines = ["## PSL against the paper's PSL; E2E against PSL at equal env steps", "",
             f"PSL: each run's mean over its last {LAST_EVALS} evals within the budget "
             "(episodes), against the paper's PSL mean. `met`: at or above it, read to the two "
             "decimals the paper prints (0.95, 1.00, 0.95 is 0.97, which meets a .97). Runs whose "
             "config has no `train.eval_scenes` (started before it) or sets it `fixed` (their "
             "later legs) replayed one set of eval scenes at every eval, so their last evals "
             "are those scenes read again; `fresh` runs draw each eval's own.", "",
             "| task | paper PSL | budget | run | last evals | episodes | first ≥"
             f"{THRESHOLD} | verdict |", "|---|---|---|---|---|---|---|---|"]
    counts = {"psl_met": 0, "psl_below": 0, "psl_not_run": 0, "e2e_below": 0,
              "e2e_not_below": 0, "e2e_below_paired": 0, "e2e_not_below_paired": 0}
    for task, budget in BUDGET.items():
        paper = paper_mean(PAPER_PSL[task])
        runs = [(g, r) for (t, _), g in sorted(groups.items()) if t == task
                and g.method == "psl" and g.plain for r in g.runs]
        if not runs:
            counts["psl_not_run"] += 1
            lines.append(f"| {task} | {paper:.2f} | {budget:,} | — | | | | {NOT_RUN} |")
            continue
        for g, r in runs:
            mean, episode = standing(r, budget) or (0.0, 0)
            i, first = r.first_reached(budget), "not reached"
            if i is not None:
                h, est = r.hours_at(i)
                first = f"{int(r.episodes[i]):,} ep" + (
                    "" if h is None else f", {'≈' if est else ''}{h:.2f} h")
            met = round(mean, 2) >= paper - 1e-9  # the paper's figures are to two decimals
            counts["psl_met" if met else "psl_below"] += 1
            verdict = "**met**" if met else "below" + (
                f" (ran {episode:,} of {budget:,})" if r.episodes[-1] < budget else "")
            lines.append(f"| {task} | {paper:.2f} | {budget:,} | {g.name} seed {r.seed} | "
                         f"{fmt(mean)} | {episode:,} | {first} | {verdict} |")
    headers = {
        False: ["E2E and PSL with the same observations and agent, each at its last eval within "
                "the env steps both reached (seed means).", "",
                "| task | observations, agent | env steps | E2E | PSL | verdict |",
                "|---|---|---|---|---|---|"],
        True: ["The paper's pairing: E2E on its global observation, PSL on a local one (the "
               "wrist camera; in privileged state, the state framed by the stage or by the "
               "hand), the same recipe, read as above.", "",
               "| task | E2E sees | PSL sees | env steps | E2E | PSL | verdict |",
               "|---|---|---|---|---|---|---|"]}
    for paired, header in headers.items():
        lines += ["", *header]
        for task, e2e, psl in e2e_pairs(groups, paired):
            read = e2e_against_psl(e2e, psl)
            if read is None:
                continue
            steps, e_mean, p_mean = read
            below = e_mean < p_mean
            counts[("e2e_below" if below else "e2e_not_below") + ("_paired" * paired)] += 1
            sees = f"{e2e.label()} | {psl.label()}" if paired else psl.label()
            lines.append(f"| {task} | {sees} | {steps / 1e3:.1f}K | {fmt(e_mean)} | "
                         f"{fmt(p_mean)} | {'**E2E below**' if below else 'E2E not below'} |")
    return lines + [""], counts


CHAIN_TASKS = tuple(TASK_OF[c] for c in (*TABLE1_COLS, *TABLE2_COLS, *TABLE_MW_COLS))
"""The tasks of more than one stage, in the tables' order."""


def stage_table(groups: dict[tuple[str, str], Group]) -> list[str]:
    """How far each plain PSL run's chain gets: per stage, the share of eval episodes in which
    its condition held, at the run's last eval. The success column alone reads 0.00 whether a
    four-stage chain stalls at its first stage or its last."""
    lines = ["## Where the chains stall: stage by stage", "",
             "Each plain PSL run with per-stage eval columns (`stage<k>_met`): the share of eval "
             "episodes in which each stage's condition held, seed mean at the last eval every "
             "such seed reached. A stage that times out hands over to the next, so a later "
             "stage can hold after an earlier one failed; the success column is the task's own "
             "check.", "",
             "| task | run | seeds | episodes | stage conditions met | success |",
             "|---|---|---|---|---|---|"]
    for task in CHAIN_TASKS:
        for (t, _), g in sorted(groups.items()):
            if t != task or g.method != "psl" or not g.plain:
                continue
            found = stage_curve(g)
            if found is None:
                continue
            x, met, runs = found
            names = stage_names(g, met.shape[1])
            chain = " → ".join(f"{n} {fmt(v)}" for n, v in zip(names, met[-1], strict=True))
            success = float(np.mean([r.success[at(r, x[-1])] for r in runs]))
            lines.append(f"| {task} | {g.name}{g.privilege_mark} | {len(runs)} | "
                         f"{int(x[-1]):,} | {chain} | {fmt(success)} |")
    if len(lines) == 6:
        lines.append("| (none yet) | | | | | |")
    return lines + [""]


def runs_table(groups: dict[tuple[str, str], Group], used: set[tuple[str, str]]) -> list[str]:
    """Every committed run, one row a seed: progress, first ≥ THRESHOLD, provenance."""
    lines = ["## Every run", "",
             f"One row a seed. `first ≥{THRESHOLD}`: that seed's first eval at or above "
             f"{THRESHOLD} (episode, env steps, training hours; `≈`: scaled by env steps from "
             "metadata's total). `in tables: no`: a task or variant the tables above do not have "
             "a cell for (it is plotted).", "",
             f"| task | run | seed | last eval | first ≥{THRESHOLD} | episodes | env steps | "
             "wall h | commit | in tables |", "|---|---|---|---|---|---|---|---|---|---|"]
    for (task, name), g in sorted(groups.items()):
        for r in sorted(g.runs, key=lambda r: r.seed):
            meta = r.meta
            commit = meta.get("commit")
            commit = f"`{commit[:10]}{'+' if commit.endswith('+') else ''}`" if commit else "?"
            if r.saycan is not None:
                last = f"{fmt(float(r.saycan['success_rate']))} over {r.saycan.get('episodes')} ep"
                first, eps, steps, hours = "—", str(r.saycan.get("episodes", "?")), "—", (
                    f"{r.saycan['seconds'] / 3600:.2f}" if "seconds" in r.saycan else "?")
            else:
                last = f"{fmt(r.success[-1])} @ {int(r.episodes[-1]):,} ep"
                i = r.first_reached()
                if i is not None:
                    h, est = r.hours_at(i)
                    first = (f"{int(r.episodes[i]):,} ep / {int(r.steps[i]):,} steps"
                             + ("" if h is None else f" / {'≈' if est else ''}{h:.2f} h"))
                else:
                    first = "not reached"
                eps = f"{meta['episodes']:,}" if meta.get("episodes") is not None else "?"
                steps = f"{meta['env_steps']:,}" if meta.get("env_steps") is not None else "?"
                hours = f"{meta['wall_time_h']:.2f}" if meta.get("wall_time_h") is not None else "?"
            if meta.get("derived"):
                commit += " (metadata derived)"
            lines.append(f"| {task} | {name}{g.privilege_mark} | {r.seed} | "
                         f"{last} | {first} | {eps} | {steps} | {hours} | {commit} | "
                         f"{'yes' if (task, name) in used else 'no'} |")
    if len(lines) == 6:
        lines.append("| (none yet) | | | | | | | | | |")
    return lines + [""]


# ----------------------------------------------------------------------------- plots
def chain_group(groups: list[Group]) -> tuple[Group, StageCurve] | None:
    """The plain PSL group whose stage curves a plot shows beside the success curves, with
    its stage curve: of those with three stages or more, the one with the most seeds, then
    the longest."""
    chains = [(g, c) for g in groups if g.method == "psl" and g.plain
              and (c := stage_curve(g)) is not None and c[1].shape[1] >= 3]
    return max(chains, key=lambda gc: (len(gc[1][2]), gc[1][0][-1]), default=None)


def plot_stages(ax, group: Group, stages: StageCurve) -> None:
    x, met, runs = stages
    seeds = len(runs)
    for k, name in enumerate(stage_names(group, met.shape[1])):
        ax.plot(x, met[:, k], marker="." if len(x) < 30 else None,
                label=f"{k + 1}: {name if len(name) <= 32 else name[:31] + '…'}")
    ax.set_xlabel("training episodes")
    ax.set_ylabel("eval episodes with the stage's condition met")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"{group.name}, stage by stage ({seeds} seed{'s' * (seeds > 1)})", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.16), ncol=2, frameon=False)


def plot(task: str, groups: list[Group], out: Path) -> None:
    chain = chain_group(groups)
    if chain is None:
        fig, ax = plt.subplots(figsize=(6, 4))
    else:
        fig, (ax, stages_ax) = plt.subplots(1, 2, figsize=(12, 4))
        plot_stages(stages_ax, *chain)
    right = 0.0
    learners = [g for g in groups if g.method in LEARNERS and not g.given_plan]
    for g in sorted(learners, key=lambda g: g.name):
        x, mean, lo, hi = curve(g)
        label = f"{g.name} ({len(g.runs)} seed{'s' * (len(g.runs) > 1)})"
        if g.privileged:
            label += ", privileged state"
        line, = ax.plot(x, mean, marker="." if len(x) < 30 else None, label=label)
        if len(g.runs) > 1:
            ax.fill_between(x, lo, hi, alpha=0.2)
        for r in beyond_the_mean(g, float(x[-1])):  # a seed ahead of the others: its own
            ax.plot(r.episodes, r.success, color=line.get_color(), lw=0.8, alpha=0.6)
            right = max(right, float(r.episodes[-1]))
        right = max(right, float(x[-1]))
    right = right or 1000.0
    for g in sorted((g for g in groups if g.method == "saycan"), key=lambda g: g.name):
        s = summarize(g)
        ax.hlines(s.mean, 0, right, linestyles="--", colors="gray" if g.privileged else "C7",
                  label=f"{g.name} ({s.eval_episodes} ep × {len(g.runs)} seed"
                        f"{'s' * (len(g.runs) > 1)})")
    if task in PAPER_PSL:
        ax.hlines(paper_mean(PAPER_PSL[task]), 0, right, linestyles=":", colors="k",
                  label="paper PSL at 10K ep (pixels)")
    elif task in SINGLE_TASKS:
        ax.hlines(1.0, 0, right, linestyles=":", colors="k",
                  label="paper PSL's asymptote (pixels)")
    ax.set_xlabel("training episodes")
    ax.set_ylabel("eval success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlim(0, right * 1.02)
    ax.set_title(task)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.16), ncol=2, frameon=False)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)


def report(root: Path) -> dict[str, Any]:
    groups, skipped = load(root)
    root.mkdir(parents=True, exist_ok=True)
    _, counts = write_tables(groups, skipped, root)
    by_task: dict[str, list[Group]] = {}
    for (task, _), g in groups.items():
        by_task.setdefault(task, []).append(g)
    plots = []
    for task, gs in sorted(by_task.items()):
        path = root / "plots" / f"{task}.png"
        plot(task, gs, path)
        plots.append(str(path))
    return {"tables": str(root / "TABLES.md"), "plots": plots,
            "runs": sum(len(g.runs) for g in groups.values()),
            "cells_filled": counts["filled"], "cells_not_run": counts["not_run"],
            "cells_not_implemented": counts["not_implemented"], "skipped": len(skipped),
            **{k: v for k, v in counts.items() if k.startswith(("psl_", "e2e_"))}}


# ----------------------------------------------------------------------------- collect
def task_of(env: str) -> str:
    """A task folder name (registry id without -v1) from any name `env=` accepts."""
    env = env.removesuffix("-v1")
    if env in ALIASES:
        return ALIASES[env]
    try:  # a task this table does not know: the registry knows (imports the simulator)
        from psl_ms.tasks import resolve

        return resolve(env).removesuffix("-v1")
    except Exception:  # noqa: BLE001 - unknown here and there: keep the name as given
        return env


def variant_of(config: dict[str, Any] | None) -> str:
    """The folder suffix a run's config.yaml implies: -sigma<σ> (pose noise), -timeout
    (termination=timeout), -h<n> (stage_horizon other than the paper's 25), -hidden<n> (an
    actor/critic width other than DrQ-v2's), -qln (LayerNorm in the critic's heads), -std<n>
    (another exploration schedule), -reward<mode> (a reward_mode other than normalized_dense),
    -plan<n> (a plan of n stages given in the config, which no table's cell holds)."""
    if not config:
        return ""
    tokens = []
    sigma = float(((config.get("sequencer") or {}).get("perception") or {})
                  .get("pose_noise_sigma") or 0.0)
    if sigma > 0:
        tokens.append(sigma_token(sigma))
    if config.get("termination") == "timeout":
        tokens.append("timeout")
    if config.get("method", "psl") == "psl" and config.get("stage_horizon", 25) != 25:
        tokens.append(f"h{config['stage_horizon']}")
    agent = config.get("agent") or {}
    if agent.get("hidden_dim", DRQV2_HIDDEN) != DRQV2_HIDDEN:
        tokens.append(f"hidden{agent['hidden_dim']}")
    if agent.get("critic_layernorm"):
        tokens.append("qln")
    schedule = agent.get("stddev_schedule")
    # The state recipe's schedule for state vectors (what `agent=drqv2_state` sets; its
    # config.yaml keeps drqv2's name and encoder), DrQ-v2's for pixels
    recipe = "drqv2_state" if config.get("obs") in STATE_OBS else "drqv2"
    if schedule is not None and schedule != default_schedule(recipe):
        steps = re.fullmatch(r"linear\([^,]+,[^,]+,\s*(\d+)\)", str(schedule).replace(" ", ""))
        tokens.append(f"std{steps[1]}" if steps else "stdsched")
    if config.get("reward_mode", "normalized_dense") != "normalized_dense":
        tokens.append(f"reward{config['reward_mode']}")
    if float(config.get("reward_scale", 1.0)) != 1.0:
        tokens.append(f"rscale{float(config['reward_scale']):g}")
    if isinstance(config.get("plan"), list):  # a plan given in the config: not the task's
        tokens.append(f"plan{len(config['plan'])}")
    return "".join(f"-{t}" for t in tokens)


def default_schedule(agent: str) -> str:
    """The exploration schedule `psl_ms/conf/agent/<agent>.yaml` sets: a run that overrides it
    is a variant of its recipe."""
    import yaml

    conf = yaml.safe_load((ROOT / "psl_ms" / "conf" / "agent" / f"{agent}.yaml").read_text())
    return str(conf["stddev_schedule"])


def seq_of(config: dict[str, Any] | None) -> dict[str, Any] | None:
    """The Seq-module settings that decide what a PSL number means."""
    if not config:
        return None
    seq = config.get("sequencer") or {}
    return {"estimates": seq.get("estimates"), "motion_mode": (seq.get("motion") or {}).get("mode"),
            "conditions": config.get("conditions"), "termination": config.get("termination"),
            "stage_horizon": config.get("stage_horizon"),
            "pose_noise_sigma": (seq.get("perception") or {}).get("pose_noise_sigma")}


def this_machine(config: dict[str, Any] | None) -> dict[str, Any]:
    cpu = None
    try:
        cpu = next((line.split(":", 1)[1].strip() for line in
                    Path("/proc/cpuinfo").read_text().splitlines()
                    if line.startswith("model name")), None)
    except OSError:
        pass
    threads = ((config or {}).get("train") or {}).get("torch_threads") or None
    return {"cpu": cpu, "cores": os.cpu_count(), "torch_threads": threads, "gpu": None}


def derive_metadata(run: Path, config: dict[str, Any] | None, commit: str | None
                    ) -> dict[str, Any]:
    """metadata.json for a run from before train.py wrote one: from config.yaml,
    .hydra/overrides.yaml and the last eval row; what none of them says is null."""
    import yaml

    config = config or {}
    cols = read_eval(run / "eval.csv")
    overrides_file = run / ".hydra" / "overrides.yaml"
    overrides = yaml.safe_load(overrides_file.read_text()) if overrides_file.exists() else None
    env = config.get("env")
    last = int(cols["episode"][-1]) if len(cols["episode"]) else None
    hours, hours_source = None, None
    start = run / ".hydra" / "config.yaml"
    if last is not None and start.exists() and not config.get("resume"):
        # One leg (resume=false): from the leg's start to the last eval row's write.
        span = (run / "eval.csv").stat().st_mtime - start.stat().st_mtime
        if span >= 0:
            hours = round(span / 3600, 3)
            hours_source = "file times: eval.csv written − .hydra/config.yaml written (one leg)"
    return {
        "env_id": f"{task_of(env)}-v1" if env else None,
        "method": config.get("method"), "obs": config.get("obs"), "seed": config.get("seed"),
        "plan": None,
        "plan_source": "none (E2E)" if config.get("method") == "e2e" else (
            "the task's reference plan" if config.get("plan") == "reference" else None),
        "episodes": last,
        "env_steps": int(cols["step"][-1]) if last is not None else None,
        "wall_time_h": hours, "wall_time_source": hours_source,
        "command": (" ".join(["python -m psl_ms.train", *overrides])
                    if overrides is not None else None),
        "commit": commit, "machine": None,
        "derived": ("built by scripts/paper_tables.py collect: the run has no metadata.json; "
                    "from config.yaml, .hydra/overrides.yaml and the last eval row (episodes, "
                    "env_steps are that row's); null = unknown"),
    }


def collect_run(run: Path, root: Path, commit: str | None = None, variant: str | None = None,
                machine_here: bool = False, tag: str | None = None,
                replace: bool = False) -> Path:
    """Copy a run's eval.csv, config.yaml and metadata into its results folder. A run that
    reached fewer episodes than the one already committed there is refused unless `replace`:
    a run restarted from scratch (its run root lost with the machine it ran on) would
    otherwise cut a longer committed curve back without a word."""
    import yaml

    config = (yaml.safe_load((run / "config.yaml").read_text())
              if (run / "config.yaml").exists() else None)
    if not (run / "eval.csv").exists():
        raise SystemExit(f"{run}: no eval.csv (nothing evaluated yet)")
    if (run / "metadata.json").exists():
        meta = json.loads((run / "metadata.json").read_text())
        derived = False
    else:
        meta = derive_metadata(run, config, commit)
        derived = True
    if commit and not meta.get("commit"):
        meta["commit"] = commit
    if machine_here and not meta.get("machine"):
        meta["machine"] = this_machine(config)
    if config and "seq" not in meta:
        meta["seq"] = seq_of(config)
    method = meta.get("method") or (config or {}).get("method")
    obs = meta.get("obs") or (config or {}).get("obs")
    seed = meta.get("seed", (config or {}).get("seed"))
    env = meta.get("env_id") or (config or {}).get("env")
    if None in (method, obs, seed, env):
        raise SystemExit(f"{run}: cannot tell method/obs/seed/env from metadata.json or "
                         "config.yaml")
    suffix = variant_of(config) if variant is None else (f"-{variant}" if variant else "")
    suffix += f"-{tag}" if tag else ""
    dest = root / task_of(env) / f"{method}-{obs}{suffix}" / f"seed{seed}"
    evals = read_eval(run / "eval.csv")["episode"]
    reached = int(evals[-1]) if len(evals) else 0
    if (dest / "eval.csv").exists() and not replace:
        held = read_eval(dest / "eval.csv")["episode"]
        if len(held) and reached < held[-1]:
            raise SystemExit(f"{dest} holds a run to {int(held[-1])} episodes and {run} reached "
                             f"{reached}: pass --replace to put the shorter run in its place, "
                             "or --tag to keep both")
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(run / "eval.csv", dest / "eval.csv")
    if config is not None:
        shutil.copyfile(run / "config.yaml", dest / "config.yaml")
    (dest / "metadata.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(json.dumps({"collected": str(run), "into": str(dest), "metadata_derived": derived,
                      "eval_rows": len(evals)}))
    return dest


def collect_saycan(path: Path, root: Path, seed: int, variant: str | None = None,
                   tag: str | None = None) -> Path:
    """The JSON line scripts/eval_saycan.py ends with (the last JSON line of the file); its
    pose noise names the variant unless `variant` is given, and `tag` follows it."""
    record = None
    for line in path.read_text().splitlines():
        line = line.strip()
        if line.startswith("{"):
            try:
                parsed = json.loads(line)
            except json.JSONDecodeError:
                continue
            if "success_rate" in parsed and "estimates" in parsed:
                record = parsed
    if record is None:
        raise SystemExit(f"{path}: no eval_saycan.py JSON line")
    if variant is None and record.get("pose_noise_sigma"):
        variant = sigma_token(record["pose_noise_sigma"])
    suffix = (f"-{variant}" if variant else "") + (f"-{tag}" if tag else "")
    dest = root / task_of(record["env"]) / f"saycan-{record['estimates']}-{record['mode']}{suffix}"
    dest = dest / f"seed{seed}"
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "saycan.json").write_text(json.dumps(record) + "\n")
    print(json.dumps({"collected": str(path), "into": str(dest)}))
    return dest


def main(argv: list[str] | None = None) -> dict[str, Any] | None:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["collect"]:
        parser = argparse.ArgumentParser(prog="paper_tables.py collect",
                                         description="copy a run's small results into results/")
        parser.add_argument("run", type=Path, help="a training run folder, or a file holding "
                                                   "eval_saycan.py's JSON line")
        parser.add_argument("--results", type=Path, default=RESULTS)
        parser.add_argument("--commit", help="the run's commit, where its metadata has none")
        parser.add_argument("--variant", help="folder suffix instead of the one config.yaml "
                                              "implies, e.g. sigma0.1 (\"\" for none)")
        parser.add_argument("--tag", help="a token after the suffix config.yaml implies, e.g. "
                                          "the one naming what a superseded run ran on")
        parser.add_argument("--seed", type=int, default=0, help="SayCan: the --seed it ran with")
        parser.add_argument("--this-machine", action="store_true",
                            help="the run ran here: record this machine where metadata has none")
        parser.add_argument("--replace", action="store_true",
                            help="replace a committed run even where it reached more episodes")
        args = parser.parse_args(argv[1:])
        if args.run.is_file():
            collect_saycan(args.run, args.results, args.seed, args.variant, args.tag)
        else:
            collect_run(args.run, args.results, args.commit, args.variant, args.this_machine,
                        args.tag, args.replace)
        return None
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=RESULTS, help="results root")
    args = parser.parse_args(argv)
    summary = report(args.results)
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
