"""scripts/paper_tables.py on a synthetic results tree: cells, `not run`, the state label, the
first episode at 0.8, plots, and collect from a run without metadata.json (no env, no torch)."""

import json
from pathlib import Path

import numpy as np
import pytest


@pytest.fixture(scope="module")
def pt(script):
    return script("paper_tables")


def write_run(folder: Path, rows, meta=None):
    folder.mkdir(parents=True)
    lines = ["episode,step,success_rate,return"]
    lines += [f"{e},{s},{r},{r * 10}" for e, s, r in rows]
    (folder / "eval.csv").write_text("\n".join(lines) + "\n")
    if meta is not None:
        (folder / "metadata.json").write_text(json.dumps(meta))


def meta(method, obs, seed, episodes, steps, hours):
    return {"env_id": "PickPlaceCan-v1", "method": method, "obs": obs, "seed": seed,
            "plan": [["can", "grasp"], ["bin 2", "place"]], "plan_source": "reference",
            "episodes": episodes, "env_steps": steps, "wall_time_h": hours,
            "command": "python -m psl_ms.train env=PickPlaceCan obs=state", "commit": "abc123",
            "machine": {"cpu": "test", "cores": 2, "torch_threads": 1, "gpu": None}}


@pytest.fixture
def tree(tmp_path):
    can = tmp_path / "results" / "PickPlaceCan"
    # Two PSL seeds: the mean curve (0.3, 0.6, 0.85, 0.95) first reaches 0.8 at episode 300.
    write_run(can / "psl-state" / "seed1", [(100, 1000, 0.2), (200, 2000, 0.6), (300, 3000, 0.9),
                                            (400, 4000, 1.0)],
              meta("psl", "state", 1, 400, 4000, 2.0))
    write_run(can / "psl-state" / "seed2", [(100, 1000, 0.4), (200, 2000, 0.6), (300, 3000, 0.8),
                                            (400, 4000, 0.9), (500, 5000, 1.0)],
              meta("psl", "state", 2, 500, 5000, 2.5))
    write_run(can / "e2e-state" / "seed1", [(100, 25000, 0.0), (200, 50000, 0.1)],
              meta("e2e", "state", 1, 200, 50000, 1.0))
    write_run(can / "psl-state-timeout" / "seed1", [(100, 1000, 0.1), (200, 2000, 0.3)],
              meta("psl", "state", 1, 200, 2000, 0.5))
    saycan = can / "saycan-vision-plan" / "seed0"
    saycan.mkdir(parents=True)
    (saycan / "saycan.json").write_text(json.dumps({
        "env": "PickPlaceCan-v1", "episodes": 50, "estimates": "vision", "mode": "plan",
        "plan": [["can", "grasp"], ["bin 2", "place"]], "success_rate": 0.42,
        "mean_mp_time": 1.0, "sequence_failures": 3, "seconds": 720.0}) + "\n")
    return tmp_path / "results"


def row(text: str, name: str) -> list[str]:
    """The cells of the first table row whose label is `name`."""
    line = next(line for line in text.splitlines() if line.startswith(f"| {name} |"))
    return [c.strip() for c in line.strip("|").split("|")][1:]


def section(text: str, title: str) -> str:
    return text.split(f"## {title}")[1].split("\n## ")[0]


def test_tables_from_a_synthetic_tree(pt, tree, capsys):
    summary = pt.main(["--results", str(tree)])
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == summary
    text = (tree / "TABLES.md").read_text()

    t1 = section(text, "Table 1")
    cols = list(pt.TABLE1_COLS)
    psl = row(t1, "**PSL** (psl-ms)")
    can = psl[cols.index("RS-Can")]
    # Seeds aligned on the last episode both reached (400): (1.0 + 0.9) / 2 ± 0.05.
    assert can.startswith("0.95 ± 0.05 @ 400 ep, 4.0K steps (**state**, 2 seeds)")
    assert "≥0.8 first @ 300 ep, ≈1.50 h" in can  # hours: mean of 2.0·3000/4000, 2.5·3000/5000
    assert can.endswith("; seed 2 on to 500 ep: 1.00")  # its leg past 400 is not hidden
    assert all(c == "not run" for i, c in enumerate(psl) if i != cols.index("RS-Can"))
    assert row(t1, "**PSL** (paper)") == ["1.0 ± 0.0"] * 4 + [".98 ± .04", ".97 ± .02"]
    e2e = row(t1, "**E2E** (psl-ms)")[cols.index("RS-Can")]
    assert e2e.startswith("0.10 @ 200 ep, 50.0K steps (**state**)") and "≥0.8" not in e2e
    assert row(t1, "**SayCan** (psl-ms)")[cols.index("RS-Can")] == (
        "0.42 (50 ep; vision poses, plan)")
    assert row(t1, "**RAPS** (psl-ms)") == ["—"] * 6
    assert row(t1, "**TAMP** (paper)")[cols.index("RS-NutSquare")] == ".35 ± .2"
    assert "from privileged simulator state" in t1

    t2 = section(text, "Table 2")
    assert all(c.startswith("not run") for c in row(t2, "**PSL** (psl-ms)"))
    assert "from privileged simulator state" not in t2  # nothing from state in this table
    assert row(t2, "**RAPS** (paper)")[3] == ".89 / 0.1"

    single = section(text, "Single-stage tasks")
    assert row(single, "**PSL** (paper)") == ["1.0 (asymptote)"] * len(pt.SINGLE_COLS)
    assert row(single, "**PSL** (psl-ms)") == ["not run"] * len(pt.SINGLE_COLS)

    t4 = section(text, "Table 4")
    assert row(t4, "**PSL** (psl-ms)")[0].startswith("0.95 ± 0.05")  # σ=0 is the plain run
    assert row(t4, "**PSL** (psl-ms)")[1:] == ["not run"] * 4
    assert row(t4, "**SayCan** (paper)")[2] == ".27 ± .12"

    ablation = section(text, "Stage termination")
    conditions, timeout = row(ablation, "**PSL** (psl-ms)")
    assert conditions.startswith("0.95 ± 0.05")
    assert timeout.startswith("0.30 @ 200 ep, 2.0K steps (**state**)")
    assert row(ablation, "**PSL** (paper)") == ["1.00", "0.69"]

    runs = section(text, "Every run")
    seed2 = next(line for line in runs.splitlines() if "| psl-state (state) | 2 |" in line)
    assert "300 ep / 3,000 steps / ≈1.50 h" in seed2

    png = tree / "plots" / "PickPlaceCan.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert summary["plots"] == [str(png)] and summary["runs"] == 5
    # Table 1: RS-Can's E2E, SayCan, PSL; Table 4: σ=0's SayCan, PSL; ablation: both.
    assert summary["cells_filled"] == 7
    # RAPS and TAMP rows of Tables 1 and 2 and the Meta-World table.
    assert summary["cells_not_implemented"] == 2 * 6 + 2 * 7 + 2 * 3
    total = 3 * 6 + 3 * 7 + 3 * 3 + 2 * 11 + 2 * 5 + 1 * 2
    assert summary["cells_filled"] + summary["cells_not_run"] == total


def test_collect_a_run_without_metadata(pt, tmp_path):
    run = tmp_path / "psl-runs" / "NutRound" / "psl-state" / "seed3"
    write_run(run, [(100, 900, 0.0), (200, 1900, 0.25)])
    (run / "checkpoint.pt").write_bytes(b"not for results/")
    (run / ".hydra").mkdir()
    (run / ".hydra" / "overrides.yaml").write_text("- env=NutRound\n- obs=state\n- seed=3\n"
                                                   "- termination=timeout\n")
    config = ("env: NutRound\nseed: 3\nmethod: psl\nobs: state\nplan: reference\n"
              "stage_horizon: 25\ntermination: timeout\nconditions: sim\nresume: false\n"
              "sequencer:\n  estimates: sim\n  motion:\n    mode: teleport\n"
              "  perception:\n    pose_noise_sigma: 0.025\n")
    (run / "config.yaml").write_text(config)
    (run / ".hydra" / "config.yaml").write_text(config)
    results = tmp_path / "results"
    pt.main(["collect", str(run), "--results", str(results), "--commit", "deadbeef"])
    dest = results / "NutAssemblyRound" / "psl-state-sigma0.025-timeout" / "seed3"
    assert sorted(p.name for p in dest.iterdir()) == ["config.yaml", "eval.csv", "metadata.json"]
    got = json.loads((dest / "metadata.json").read_text())
    assert got["env_id"] == "NutAssemblyRound-v1" and got["seed"] == 3
    assert (got["episodes"], got["env_steps"], got["commit"]) == (200, 1900, "deadbeef")
    assert got["plan"] is None and got["machine"] is None and got["derived"]
    assert got["command"] == ("python -m psl_ms.train env=NutRound obs=state seed=3 "
                              "termination=timeout")
    assert got["seq"]["termination"] == "timeout" and got["seq"]["pose_noise_sigma"] == 0.025
    assert (run / "eval.csv").read_text() == (dest / "eval.csv").read_text()

    line = tmp_path / "saycan.out"
    line.write_text("seed 0: {...}\n" + json.dumps({
        "env": "PickPlaceCan-v1", "episodes": 10, "estimates": "sim", "mode": "teleport",
        "plan": [], "success_rate": 0.9}) + "\n")
    pt.main(["collect", str(line), "--results", str(results), "--seed", "4"])
    assert (results / "PickPlaceCan" / "saycan-sim-teleport" / "seed4" / "saycan.json").exists()
    summary = pt.main(["--results", str(results)])
    text = (results / "TABLES.md").read_text()
    assert "0.90 (10 ep; **state** poses, teleport)" in row(section(text, "Table 1"),
                                                             "**SayCan** (psl-ms)")
    assert summary["runs"] == 2 and len(summary["plots"]) == 2

    # A noisy-pose SayCan line names its own variant: Table 4's σ column.
    line.write_text(json.dumps({
        "env": "PickPlaceCan-v1", "episodes": 20, "estimates": "vision", "mode": "plan",
        "plan": [], "pose_noise_sigma": 0.025, "success_rate": 0.35}) + "\n")
    pt.main(["collect", str(line), "--results", str(results), "--seed", "0"])
    assert (results / "PickPlaceCan" / "saycan-vision-plan-sigma0.025" / "seed0").is_dir()
    pt.main(["collect", str(line), "--results", str(tmp_path / "old"), "--tag", "oldseq"])
    assert (tmp_path / "old" / "PickPlaceCan" / "saycan-vision-plan-sigma0.025-oldseq").is_dir()
    pt.main(["--results", str(results)])
    t4 = section((results / "TABLES.md").read_text(), "Table 4")
    assert row(t4, "**SayCan** (psl-ms)")[2] == "0.35 (20 ep; vision poses, plan)"  # σ=0.025


def test_a_narrower_network_is_its_own_line_in_the_plain_cell(pt, tree, tmp_path):
    """A run whose actor/critic width is not DrQ-v2's 1024 lands in a `-hidden<n>` folder and
    shares the plain tables' cell, labelled with its width, rather than leaving them."""
    run = tmp_path / "psl-runs" / "Can" / "seed1"
    write_run(run, [(100, 1000, 0.5), (200, 2000, 0.85)])
    (run / "config.yaml").write_text(
        "env: PickPlaceCan\nseed: 1\nmethod: psl\nobs: state\nstage_horizon: 25\n"
        "termination: conditions\nagent:\n  encoder: mlp\n  hidden_dim: 256\n")
    pt.main(["collect", str(run), "--results", str(tree)])
    assert (tree / "PickPlaceCan" / "psl-state-hidden256" / "seed1" / "eval.csv").exists()
    pt.main(["collect", str(run), "--results", str(tmp_path / "old"), "--tag", "oldreward"])
    assert (tmp_path / "old" / "PickPlaceCan" / "psl-state-hidden256-oldreward" / "seed1").is_dir()

    pt.main(["--results", str(tree)])
    t1 = section((tree / "TABLES.md").read_text(), "Table 1")
    wide, narrow = row(t1, "**PSL** (psl-ms)")[list(pt.TABLE1_COLS).index("RS-Can")].split("<br>")
    assert wide.startswith("0.95 ± 0.05 @ 400 ep") and "hidden" not in wide
    assert narrow.startswith("0.85 @ 200 ep, 2.0K steps (**state**, hidden 256)")
    assert "≥0.8 first @ 200 ep" in narrow
    assert pt.parse_variant("-sigma0.1-hidden256-qln-x") == (
        0.1, False, ("hidden 256", "critic LayerNorm"), ("x",))


def test_an_exploration_schedule_other_than_the_recipes_is_a_variant(pt):
    """State runs decay DrQ-v2's noise over `agent=drqv2_state`'s steps, pixel runs over
    drqv2's: either is the plain folder; another is `-std<steps>`, labelled in the cell."""
    state = {"obs": "state", "agent": {"hidden_dim": 256, "critic_layernorm": True,
                                       "stddev_schedule": "linear(1.0,0.1,20000)"}}
    assert pt.variant_of(state) == "-hidden256-qln"
    state["agent"]["stddev_schedule"] = "linear(1.0, 0.1, 100000)"
    assert pt.variant_of(state) == "-hidden256-qln-std100000"
    pixels = {"obs": "wrist", "agent": {"stddev_schedule": "linear(1.0,0.1,500000)"}}
    assert pt.variant_of(pixels) == ""
    pixels["agent"]["stddev_schedule"] = "linear(1.0,0.1,20000)"
    assert pt.variant_of(pixels) == "-std20000"
    assert pt.parse_variant("-hidden256-qln-std100000")[2] == (
        "hidden 256", "critic LayerNorm", "noise to 0.1 over 100000 steps")


def test_a_reward_mode_other_than_normalized_dense_is_a_variant(pt):
    """The task's normalized reward is the plain folder; `reward_mode=dense` (robosuite's own
    scale, which the official code trained its multi-object tasks on) is `-rewarddense`, a
    line of its own in the plain cell."""
    state = {"obs": "state", "reward_mode": "normalized_dense",
             "agent": {"hidden_dim": 256, "critic_layernorm": True,
                       "stddev_schedule": "linear(1.0,0.1,20000)"}}
    assert pt.variant_of(state) == "-hidden256-qln"
    state["reward_mode"] = "dense"
    assert pt.variant_of(state) == "-hidden256-qln-rewarddense"
    sigma, timeout, recipe, other = pt.parse_variant("-hidden256-qln-rewarddense")
    assert recipe == ("hidden 256", "critic LayerNorm", "dense reward") and not other
    state["reward_mode"], state["reward_scale"] = "normalized_dense", 0.5
    assert pt.variant_of(state) == "-hidden256-qln-rscale0.5"
    assert pt.parse_variant("-hidden256-qln-rscale0.5")[2][-1] == "reward × 0.5"


def test_local_and_offset_state_runs_share_the_cell_marked_privileged(pt, tree):
    """`obs=local` and `obs=state_offsets` runs (`psl-local…`, `psl-state_offsets…`) sit beside
    the state runs, each labelled with what it saw."""
    write_run(tree / "PickPlaceCan" / "psl-local" / "seed1", [(100, 1000, 0.3), (200, 2000, 0.7)],
              meta("psl", "local", 1, 200, 2000, 0.5))
    write_run(tree / "PickPlaceCan" / "psl-state_offsets" / "seed1",
              [(100, 1000, 0.4), (200, 2000, 0.6)], meta("psl", "state_offsets", 1, 200, 2000, 0.5))
    pt.main(["--results", str(tree)])
    t1 = section((tree / "TABLES.md").read_text(), "Table 1")
    cell = row(t1, "**PSL** (psl-ms)")[list(pt.TABLE1_COLS).index("RS-Can")].split("<br>")
    assert cell[0].startswith("0.70 @ 200 ep, 2.0K steps (**local state**)")
    assert cell[1].startswith("0.60 @ 200 ep, 2.0K steps (**state + TCP offsets**)")
    assert cell[2].startswith("0.95 ± 0.05 @ 400 ep")


def test_a_plan_given_in_the_config_keeps_a_run_out_of_the_plain_cells(pt):
    """A run on part of a task's plan (`plan=[[can,grasp],[bin 1,place]]` on CanBread) is not
    the task's PSL: its folder says `-plan<stages>`, which no table's cell takes."""
    given = {"obs": "state", "plan": [["can", "grasp"], ["bin 1", "place"]]}
    assert pt.variant_of(given) == "-plan2"
    assert pt.variant_of({"obs": "state", "plan": "reference"}) == ""
    assert pt.parse_variant("-plan2")[3] == ("plan2",)
    # Nor does the task's success plot draw it: the task's success is out of its reach.
    assert pt.Group("PickPlaceCanBread", "psl-state-plan2", "psl", "state", 0.0, False,
                    ("plan2",)).given_plan
    assert not pt.Group("PickPlaceCanBread", "psl-state", "psl", "state", 0.0, False,
                        ()).given_plan


def test_a_seed_run_ahead_of_the_others_is_drawn_on_its_own(pt):
    """Past the end of its group's seed-mean curve; a group of one seed is its own curve."""
    ahead = pt.Run("NutAssembly", "psl-stage", 1, Path("."), episodes=np.array([100, 200]))
    behind = pt.Run("NutAssembly", "psl-stage", 2, Path("."), episodes=np.array([100]))
    two = pt.Group("NutAssembly", "psl-stage", "psl", "stage", 0.0, False, (),
                   runs=[ahead, behind])
    assert pt.beyond_the_mean(two, 100.0) == [ahead]
    assert pt.beyond_the_mean(pt.Group("NutAssembly", "psl-stage", "psl", "stage", 0.0, False,
                                       (), runs=[ahead]), 100.0) == []


def test_local_runs_from_before_its_5cm_units_say_so(pt, tree):
    """`obs=local` gave its lengths in metres until they took `OFFSET_UNIT`; those runs'
    folders end `-metres` and keep a line of their own in the plain cell."""
    write_run(tree / "PickPlaceCan" / "psl-local-metres" / "seed1",
              [(100, 1000, 0.1), (200, 2000, 0.2)], meta("psl", "local", 1, 200, 2000, 0.5))
    write_run(tree / "PickPlaceCan" / "psl-local" / "seed1", [(100, 1000, 0.3), (200, 2000, 0.7)],
              meta("psl", "local", 1, 200, 2000, 0.5))
    pt.main(["--results", str(tree)])
    t1 = section((tree / "TABLES.md").read_text(), "Table 1")
    cell = row(t1, "**PSL** (psl-ms)")[list(pt.TABLE1_COLS).index("RS-Can")].split("<br>")
    assert cell[0].startswith("0.70 @ 200 ep, 2.0K steps (**local state**)")
    assert cell[1].startswith("0.20 @ 200 ep, 2.0K steps (**local state**, offsets in m)")


def test_goals_compare_psl_with_the_paper_and_e2e_at_equal_steps(pt, tree, capsys):
    """PSL stands by its last three evals within the budget against the paper's PSL mean; E2E
    is read against PSL at the last eval each logged within the env steps both reached."""
    nut = tree / "NutAssemblyRound"
    write_run(nut / "psl-state" / "seed1", [(100, 4000, 0.5), (200, 8000, 1.0), (300, 12000, 1.0),
                                            (400, 16000, 1.0)],
              meta("psl", "state", 1, 400, 16000, 0.4))
    write_run(nut / "e2e-state" / "seed1", [(40, 10000, 0.0), (80, 20000, 0.2)],
              meta("e2e", "state", 1, 80, 20000, 0.3))
    write_run(nut / "psl-stage" / "seed1", [(100, 6000, 0.1), (200, 12000, 0.3)],
              meta("psl", "stage", 1, 200, 12000, 0.2))
    write_run(nut / "psl-local-metres" / "seed1", [(100, 6000, 0.5)],
              meta("psl", "local", 1, 100, 6000, 0.1))
    square = tree / "NutAssemblySquare" / "psl-state" / "seed1"
    write_run(square, [(100, 4000, 0.9), (200, 8000, 0.95), (300, 12000, 1.0), (400, 16000, 0.95)],
              meta("psl", "state", 1, 400, 16000, 0.4))
    summary = pt.main(["--results", str(tree)])
    capsys.readouterr()
    text = section((tree / "TABLES.md").read_text(), "PSL against the paper's PSL")

    def line(*parts):
        return next(ln for ln in text.splitlines() if all(p in ln for p in parts))

    # The paper's NutRound PSL is .98: the last three evals (1.0, 1.0, 1.0) meet it.
    assert line("| NutAssemblyRound |", "psl-state seed 1").endswith(
        "| 1.00 | 400 | 200 ep, ≈0.20 h | **met** |")
    # 0.95, 1.0, 0.95 is 0.97 to the paper's two decimals, and NutSquare's PSL is .97.
    assert line("| NutAssemblySquare |", "psl-state seed 1").endswith("| 0.97 | 400 | 100 ep, "
                                                                     "≈0.10 h | **met** |")
    # Can's seeds are below 1.0 over their last three evals and stopped short of 5,000.
    assert line("| PickPlaceCan |", "seed 2").endswith(
        "| 0.90 | 500 | 300 ep, ≈1.50 h | below (ran 500 of 5,000) |")
    assert line("| NutAssembly |").endswith(f"| {pt.NOT_RUN} |")
    # Both reached 16K steps: E2E's last eval within them is 0.0 (10K), PSL's 1.0 (16K). Can's
    # E2E first evaluated at 25K steps, past everything PSL ran: no comparison.
    assert line("| NutAssemblyRound | **state**").endswith(
        "| 16.0K | 0.00 | 1.00 | **E2E below** |")
    assert not [ln for ln in text.splitlines() if ln.startswith("| PickPlaceCan | **state**")]
    assert (summary["psl_met"], summary["e2e_below"], summary["e2e_not_below"]) == (2, 1, 0)
    # The paper's pairing reads E2E's whole state against PSL's stage-framed one at the 12K
    # steps both reached: E2E's 0.0 (10K) against PSL's 0.3. A local-state run of another
    # variant (`-metres`) has no E2E of its own to be paired with.
    paired = text.split("The paper's pairing")[1]
    assert line("| NutAssemblyRound | **state** | **stage state**").endswith(
        "| 12.0K | 0.00 | 0.30 | **E2E below** |")
    assert "local state" not in paired.split("| task |", 1)[1]
    assert (summary["e2e_below_paired"], summary["e2e_not_below_paired"]) == (1, 0)
    assert summary["psl_not_run"] == len(pt.BUDGET) - 3  # all but Can, NutRound and NutSquare


def test_a_chain_is_read_stage_by_stage(pt, tree):
    """Multi-stage runs' `stage<k>_met` columns give each stage's share at the last eval every
    seed with them reached, named by the plan; seeds from before the columns are left out of
    it, a stage left blank (no condition checked) reads nan, and the plot gains the stages."""
    plan = [["can", "grasp"], ["bin 1", "place"], ["bread slice", "grasp"], ["bin 4", "place"]]
    folder = tree / "PickPlaceCanBread" / "psl-state"
    stages = {1: [(0.2, 0.1, 0.0, 0.0), (0.6, 0.5, 0.1, 0.0), (0.9, 0.8, 0.3, 0.1)],
              2: [(0.0, 0.0, 0.0, 0.0), (0.2, 0.1, 0.0, 0.0)]}
    for seed, rows in stages.items():
        run = folder / f"seed{seed}"
        run.mkdir(parents=True)
        lines = ["episode,step,success_rate,return," + ",".join(f"stage{k}_met"
                                                                 for k in range(1, 5))]
        lines += [f"{100 * (i + 1)},{10000 * (i + 1)},{met[3]},0.0," + ",".join(map(str, met))
                  for i, met in enumerate(rows)]
        (run / "eval.csv").write_text("\n".join(lines) + "\n")
        (run / "metadata.json").write_text(json.dumps(
            {**meta("psl", "state", seed, 100 * len(rows), 10000 * len(rows), 1.0),
             "env_id": "PickPlaceCanBread-v1", "plan": plan}))
    write_run(folder / "seed3", [(100, 10000, 0.0), (200, 20000, 0.0)])  # no stage columns
    timeout = tree / "PickPlaceCan" / "psl-state-timeout" / "seed1" / "eval.csv"
    timeout.write_text("episode,step,success_rate,return,stage1_met,stage2_met\n"
                       "100,1000,0.1,1.0,,\n")

    pt.main(["--results", str(tree)])
    text = section((tree / "TABLES.md").read_text(), "Where the chains stall")
    line = next(ln for ln in text.splitlines() if ln.startswith("| PickPlaceCanBread |"))
    # Seeds 1 and 2 both reached episode 200: (0.6 + 0.2) / 2, (0.5 + 0.1) / 2, ...
    assert line == ("| PickPlaceCanBread | psl-state (state) | 2 | 200 | can grasp 0.40 → "
                    "bin 1 place 0.30 → bread slice grasp 0.05 → bin 4 place 0.00 | 0.00 |")
    # Two-stage runs without the columns have no row; the timeout run is not a plain one.
    assert not [ln for ln in text.splitlines() if ln.startswith("| PickPlaceCan |")]
    run = pt.load(tree)[0][("PickPlaceCan", "psl-state-timeout")].runs[0]
    assert np.isnan(run.stages).all() and run.stages.shape == (1, 2)
    group = pt.load(tree)[0][("PickPlaceCanBread", "psl-state")]
    assert pt.chain_group([group])[0] is group
    assert (tree / "plots" / "PickPlaceCanBread.png").read_bytes()[:4] == b"\x89PNG"


def test_a_run_row_names_the_privileged_state_its_observations_were(pt):
    def group(method, obs):
        return pt.Group("PickPlaceCan", f"{method}-{obs}", method, obs, 0.0, False, ())

    assert group("psl", "state").privilege_mark == " (state)"
    assert group("psl", "local").privilege_mark == " (local state)"
    assert group("psl", "state_offsets").privilege_mark == " (state + TCP offsets)"
    assert group("psl", "stage").privilege_mark == " (stage state)"
    assert group("psl", "wrist").privilege_mark == ""
    assert group("saycan", "sim-plan").privilege_mark == " (state)"
    assert group("saycan", "vision-plan").privilege_mark == ""


def test_collect_keeps_a_longer_committed_run_unless_told_to_replace_it(pt, tree, tmp_path):
    """A run restarted from scratch (its checkpoint lost with its machine) lands in the folder
    of the longer run already committed: collect refuses it, --replace or --tag lets it in, and
    the same run collected after a further leg goes in as before."""
    held = tree / "PickPlaceCan" / "psl-state" / "seed1" / "eval.csv"
    before = held.read_text()
    run = tmp_path / "psl-runs" / "PickPlaceCan" / "seed1"
    write_run(run, [(100, 1000, 0.1), (200, 2000, 0.3)], meta("psl", "state", 1, 200, 2000, 0.2))
    with pytest.raises(SystemExit, match="holds a run to 400 episodes"):
        pt.main(["collect", str(run), "--results", str(tree)])
    assert held.read_text() == before
    pt.main(["collect", str(run), "--results", str(tree), "--tag", "restart"])
    assert (tree / "PickPlaceCan" / "psl-state-restart" / "seed1" / "eval.csv").exists()
    pt.main(["collect", str(run), "--results", str(tree), "--replace"])
    assert held.read_text() == (run / "eval.csv").read_text()
    with (run / "eval.csv").open("a") as f:  # its next leg
        f.write("300,3000,0.5,5.0\n")
    pt.main(["collect", str(run), "--results", str(tree)])
    assert held.read_text().splitlines()[-1].startswith("300,")
