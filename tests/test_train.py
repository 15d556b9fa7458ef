"""Smoke runs of the training CLI on Lift with state observations (CPU, rendering off)."""

import csv
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from psl_ms.env import STATE_OBS
from psl_ms.train import NonFiniteLoss, Workspace, cpu_recipe, eval_first_seed, make_plan

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "psl_ms" / "conf"
SMALL = ["env=Lift", "obs=state", "agent.batch_size=16", "agent.hidden_dim=32",
         "agent.num_expl_steps=20", "agent.replay_capacity=2000", "agent.device=cpu",
         "train.eval_every=2", "train.eval_episodes=1", "train.checkpoint_every=2",
         "train.log_every=10", "stage_horizon=10"]


def config(tmp_path: Path, *overrides: str):
    with initialize_config_dir(str(CONF), version_base="1.3"):
        return compose("train", overrides=[*SMALL, f"out_dir={tmp_path}", *overrides])


def test_train_eval_checkpoint_and_resume(tmp_path, script):
    workspace = Workspace(config(tmp_path, "train.episodes=3"))
    result = workspace.train()
    assert 0.0 <= result["success_rate"] <= 1.0
    assert workspace.episode == 3 and workspace.step >= 3
    assert len(workspace.replay) > 0
    obs, action, reward, discount, next_obs = workspace.replay.sample(4)
    assert obs.shape == (4, *workspace.env.frame_shape) and action.shape == (4, 7)
    assert torch.isfinite(reward).all() and ((discount >= 0) & (discount <= 1)).all()
    for name in ("checkpoint.pt", "eval.csv", "train.csv", "config.yaml"):
        assert (tmp_path / name).exists(), name
    rows = (tmp_path / "train.csv").read_text().splitlines()
    header, values = rows[0].split(","), rows[-1].split(",")
    losses = {k: float(v) for k, v in zip(header, values, strict=True) if "loss" in k}
    assert losses and all(math.isfinite(v) for v in losses.values())
    steps = workspace.step
    workspace.env.close()

    from psl_ms.eval import main as evaluate

    evaluated = evaluate([f"checkpoint={tmp_path / 'checkpoint.pt'}", "episodes=1"])
    assert evaluated["trained_episodes"] == 3 and 0.0 <= evaluated["success_rate"] <= 1.0
    plan = workspace.plan
    assert len(evaluated["stages_met"]) == len(plan) >= 1
    assert all(0.0 <= m <= 1.0 for m in evaluated["stages_met"])
    with (tmp_path / "eval.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0])[-len(plan):] == [f"stage{k + 1}_met" for k in range(len(plan))]
    # Success needs the last stage's condition: a success without it would be a miscount.
    assert all(float(r[f"stage{len(plan)}_met"]) >= float(r["success_rate"]) for r in rows)
    curves = tmp_path / "curves.png"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "plot_curves.py"), str(tmp_path),
                    "--out", str(curves)], check=True, capture_output=True)
    assert curves.stat().st_size > 1000
    probed = script("probe_critic").probe(tmp_path / "checkpoint.pt", batches=2, batch_size=8,
                                          seed=0)
    assert probed["hidden_dim"] == 32 and probed["episode"] == 3
    assert all(math.isfinite(probed[k]) for k in ("q_replay", "q_policy", "reward_per_step"))
    assert probed["value_if_forever"] == pytest.approx(probed["reward_per_step"] / 0.01, abs=0.01)

    resumed = Workspace(config(tmp_path, "train.episodes=5", "resume=true"))
    assert resumed.step == steps and resumed.episode == 3
    assert len(resumed.replay) == len(workspace.replay)
    resumed.train()
    assert resumed.episode == 5 and resumed.step > steps
    resumed.env.close()


@pytest.mark.parametrize("method", ["psl", "e2e"])
def test_the_cpu_recipe_a_pixel_run_names_is_a_state_run_that_builds(tmp_path, method):
    # A pixel run on a CPU names this as its alternative; E2E has no stages for obs=stage.
    workspace = Workspace(config(tmp_path, f"method={method}", "obs=wrist", *cpu_recipe(method)))
    assert workspace.cfg.obs in STATE_OBS and workspace.cfg.train.torch_threads == 1
    obs, _ = workspace.env.reset(seed=0)
    assert obs.shape == (1, *workspace.env.frame_shape) and len(workspace.env.frame_shape) == 1
    workspace.env.close()


def test_each_eval_plays_scenes_of_its_own_unless_fixed(tmp_path, monkeypatch):
    import psl_ms.train as train

    played = []
    run = train.run_eval_episodes

    def recording(env, agent, frame_stack, step, episodes, first_seed):
        played.append(range(first_seed, first_seed + episodes))
        return run(env, agent, frame_stack, step, episodes, first_seed)

    monkeypatch.setattr(train, "run_eval_episodes", recording)
    workspace = Workspace(config(tmp_path, "train.episodes=4", "train.eval_episodes=2"))
    assert workspace.cfg.train.eval_scenes == "fresh"  # the default, as DrQ-v2's eval env draws
    workspace.train()
    workspace.env.close()
    assert len(played) == 2 and not set(played[0]) & set(played[1])
    assert min(played[0]) >= 10**9 and max(played[1]) < 2 * 10**9  # apart from psl_ms.eval's
    # A resumed run's eval at an episode plays what an uninterrupted run's would.
    fresh = config(tmp_path, "train.eval_every=100", "train.eval_episodes=20").train
    assert eval_first_seed(fresh, 5000) == 10**9 + 50 * 20
    fixed = config(tmp_path, "train.eval_scenes=fixed").train
    assert eval_first_seed(fixed, 2) == eval_first_seed(fixed, 4) == 10**9
    with pytest.raises(ValueError, match="eval_scenes"):
        Workspace(config(tmp_path / "bad", "train.eval_scenes=random"))


def test_non_finite_loss_stops_with_a_checkpoint(tmp_path):
    workspace = Workspace(config(tmp_path, "train.episodes=1"))
    with pytest.raises(NonFiniteLoss, match="critic_loss"):
        workspace._check_finite({"critic_loss": float("nan"), "actor_loss": 0.1})
    assert (tmp_path / "checkpoint.pt").exists()
    workspace.env.close()


@pytest.mark.parametrize("obs", ["local", "state_offsets", "stage"])
def test_local_offset_and_stage_observations_train_the_state_agent(tmp_path, obs):
    """`obs=local`, `obs=state_offsets` and `obs=stage` are state vectors: the MLP encoder,
    no augmentation, no frame stack."""
    workspace = Workspace(config(tmp_path, f"obs={obs}", "train.episodes=2"))
    workspace.train()
    task = workspace.env.task
    labels = len(task.vocabulary)
    dof = task.agent.robot.get_qpos().shape[-1]
    width = (7 + 8 * labels if obs == "local" else 2 * dof + 7 + 7 + 8 if obs == "stage"
             else task.single_observation_space.shape[0] + 3 * labels)
    assert workspace.env.frame_shape == (width,)
    assert workspace.replay.sample(2)[0].shape == (2, width)
    assert workspace.frame_stack == 1
    workspace.env.close()


def test_stage_trace_reads_a_checkpoint_stage_by_stage(tmp_path, script):
    Workspace(config(tmp_path, "train.episodes=1")).train()
    # An override may follow the options, as the timeout ablation's message suggests.
    got = script("stage_trace").main([str(tmp_path / "checkpoint.pt"), "--episodes", "2",
                                      "termination=conditions"])
    assert got["episodes"] == 2 and got["trained_episodes"] == 1
    (first,) = got["stages"]  # Lift: one grasp stage
    assert first["region"] == "red cube" and first["earlier_all_met"] == 2
    assert first["met"] == first["met_after_earlier"] and first["met_after_a_miss"] is None
    assert 0 <= first["end_distance"] < 0.5


def test_the_timeout_ablation_writes_no_stage_condition_it_did_not_check(tmp_path):
    """Under `termination=timeout` no condition is checked: eval.csv leaves the stage columns
    empty rather than reading 0, which would say the policy never met them."""
    workspace = Workspace(config(tmp_path, "termination=timeout", "train.episodes=2"))
    workspace.train()
    workspace.env.close()
    with (tmp_path / "eval.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows and all(r["stage1_met"] == "" and r["success_rate"] != "" for r in rows)


def test_e2e_baseline_runs_from_the_same_cli(tmp_path):
    workspace = Workspace(config(tmp_path, "method=e2e", "e2e_horizon=8", "train.episodes=2"))
    workspace.train()
    assert workspace.episode == 2 and workspace.step == 16
    workspace.env.close()


def test_after_success_modes():
    """Where a success ends the episode, absorbing stores its reward forever (r / (1 - γ)) as
    a terminal, bootstrap leaves the value to the critic, terminal cuts it; `continue` never
    terminates, so what it stores is the step as it came."""
    from types import SimpleNamespace

    import torch
    from omegaconf import OmegaConf

    from psl_ms.train import Workspace

    reward = torch.tensor([0.5, 1.0])
    ended = torch.tensor([False, True])

    def stored(mode, terminated=ended):
        fake = SimpleNamespace(cfg=OmegaConf.create({"after_success": mode, "train": {},
                                                     "agent": {"discount": 0.9}}))
        return Workspace._at_success(fake, reward, terminated)

    r, terminal = stored("absorbing")
    assert torch.allclose(r, torch.tensor([0.5, 10.0])) and terminal.tolist() == [False, True]
    r, terminal = stored("bootstrap")
    assert torch.equal(r, reward) and not terminal.any()
    r, terminal = stored("terminal")
    assert torch.equal(r, reward) and terminal.tolist() == [False, True]
    r, terminal = stored("continue", torch.zeros(2, dtype=torch.bool))
    assert torch.equal(r, reward) and not terminal.any()
    with pytest.raises(ValueError):
        stored("sometimes")


def test_an_llm_plan_naming_a_label_outside_the_reference_plan_runs(tmp_path, monkeypatch):
    """The run is built in order, task → plan → env: a plan the Planning module writes with a
    scene label the reference plan does not use ("silver peg" on NutAssemblySquare, where the
    paper's plan places on the gold peg) is sequenced to and judged, stage after stage."""
    import json

    import psl_ms.planning as planning
    from psl_ms.planning.base import Plan, Step

    asked = {}

    class StubPlanner:
        def plan(self, description, labels, task=None):
            asked.update(description=description, labels=list(labels), task=task)
            steps = [Step("gold nut", "grasp"), Step("silver peg", "place")]
            return Plan(steps, raw=str(steps), prompt=description, backend="stub")

    monkeypatch.setattr(planning, "make_planner", lambda cfg: StubPlanner())
    workspace = Workspace(config(tmp_path, "env=NutAssemblySquare", "plan=llm",
                                 "train.episodes=2", "stage_horizon=4"))
    assert asked["description"] == "The gold nut goes on the gold peg."
    assert asked["labels"] == ["gold nut", "gold peg", "silver peg"]
    assert workspace.env.plan == (("gold nut", "grasp"), ("silver peg", "place"))
    stages = set()
    step = workspace.env.step

    def recording(action):
        out = step(action)
        stages.update(out[-1]["stage"].tolist())
        return out

    workspace.env.step = recording
    workspace.train()
    assert stages == {0, 1}  # both stages ran, the second at the silver peg
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert meta["plan"] == [["gold nut", "grasp"], ["silver peg", "place"]]
    assert meta["plan_source"].startswith("planner stub")
    workspace.env.close()


def test_a_plan_given_in_the_config_is_the_one_sequenced(tmp_path):
    """`plan=[[region, condition], ...]`: a part of a task's plan trains alone (does CanBread's
    can learn as PickPlaceCan's does?); its metadata says where it came from, and a region
    the task does not have stops the run before any env is built."""
    import json

    workspace = Workspace(config(tmp_path, "env=PickPlaceCanBread",
                                 "plan=[[can,grasp],[bin 1,place]]", "train.episodes=1",
                                 "stage_horizon=2"))
    assert workspace.env.plan == (("can", "grasp"), ("bin 1", "place"))
    workspace.train()
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert meta["plan"] == [["can", "grasp"], ["bin 1", "place"]]
    assert meta["plan_source"] == "given in the config"
    workspace.env.close()
    with pytest.raises(ValueError, match="region, condition"):
        make_plan(config(tmp_path, "env=PickPlaceCanBread", "plan=[[can]]"),
                  "PickPlaceCanBread-v1")


def test_reward_scale_scales_what_the_learner_stores_not_the_return(tmp_path):
    """`reward_scale=0.5`: the replay holds half of each reward the env paid (a one-item task
    learning at a two-item task's normalized scale); the logged return stays the env's."""
    workspace = Workspace(config(tmp_path, "reward_scale=0.5", "train.episodes=1"))
    paid, stored = [], []
    step, add = workspace.env.step, workspace.replay.add

    def record_step(action):
        out = step(action)
        paid.append(out[1].clone())
        return out

    def record_add(action, reward, *rest, **kw):
        stored.append(reward.clone())
        return add(action, reward, *rest, **kw)

    workspace.env.step, workspace.replay.add = record_step, record_add
    workspace.train()
    workspace.env.close()
    paid_t, stored_t = torch.cat(paid[:len(stored)]), torch.cat(stored)
    assert len(stored) >= 1 and paid_t.abs().sum() > 0
    torch.testing.assert_close(stored_t.cpu(), 0.5 * paid_t.cpu())


def test_an_unknown_task_exits_in_one_line_and_leaves_no_run_folder(tmp_path):
    run = subprocess.run([sys.executable, "-m", "psl_ms.train", "env=NoSuchTask",
                          f"out_dir={tmp_path / 'run'}"], capture_output=True, text=True,
                         cwd=tmp_path, timeout=300)
    assert run.returncode != 0
    assert run.stderr.strip().count("\n") == 0, run.stderr
    assert "unknown env 'NoSuchTask'; PSL tasks: " in run.stderr and "Lift (RS-Lift)" in run.stderr
    assert not (tmp_path / "run").exists() and not (tmp_path / "runs").exists()


@pytest.mark.slow
def test_a_sweep_runs_through_the_submitit_launcher(tmp_path):
    """`-m` through hydra-submitit-launcher's local executor: the SLURM path
    (`hydra/launcher=submitit_slurm`) is the same code, one job per seed."""
    small = [o for o in SMALL if not o.startswith("train.")]
    run = subprocess.run(
        [sys.executable, "-m", "psl_ms.train", "-m", "seed=1,2", "hydra/launcher=submitit_local",
         *small, "train.episodes=1", "train.eval_episodes=1", "train.eval_every=1",
         f"out_dir={tmp_path}/seed${{seed}}", f"hydra.sweep.dir={tmp_path}/sweep",
         "hydra.launcher.timeout_min=10"],
        capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    for seed in (1, 2):
        meta = (tmp_path / f"seed{seed}" / "metadata.json").read_text()
        assert f'"seed": {seed}' in meta
        assert (tmp_path / f"seed{seed}" / "eval.csv").exists()


@pytest.mark.render
def test_the_papers_full_seq_module_trains_from_the_same_cli(tmp_path):
    """Vision estimates, planned motion and vision conditions, through the training CLI."""
    workspace = Workspace(config(tmp_path, "sequencer.estimates=vision",
                                 "sequencer.motion.mode=plan", "conditions=vision",
                                 "train.episodes=1", "stage_horizon=3"))
    result = workspace.train()
    assert workspace.episode == 1 and 0.0 <= result["success_rate"] <= 1.0
    assert workspace.env.sequencer.motion.mode == "plan"
    workspace.env.close()


def test_a_bad_agent_setting_is_named_before_the_env_is_built(tmp_path, monkeypatch):
    import psl_ms.train as train

    monkeypatch.setattr(train, "make_env", lambda *a, **k: pytest.fail("env built first"))
    with pytest.raises(ValueError, match=r"agent.lr must be a float, got 'abc'"):
        Workspace(config(tmp_path, "agent.lr=abc"))


def test_a_csv_log_keeps_the_header_it_was_started_with(tmp_path):
    """A run resumed by code that logs more columns appends rows the old header can read."""
    from psl_ms.train import CSVLog

    log = CSVLog(tmp_path / "eval.csv")
    log.write({"episode": 100, "success_rate": 0.5})
    log.write({"episode": 200, "success_rate": 0.75, "stage1_met": 1.0})
    assert (tmp_path / "eval.csv").read_text().splitlines() == [
        "episode,success_rate", "100,0.5", "200,0.75"]


def test_stage_trace_reads_what_the_critic_thinks_of_letting_go_in_a_place(tmp_path, script):
    """At a place stage's first step the trace sets the critic's Q for the policy's mean action
    beside its Q for the same action with the hand opened, on the checkpoint's own networks."""
    Workspace(config(tmp_path, "env=PickPlaceCan", "train.episodes=1")).train()
    trace = script("stage_trace")
    got = trace.main([str(tmp_path / "checkpoint.pt"), "--episodes", "1"])
    grasp, place = got["stages"]
    assert "q_open_minus_mean" not in grasp and place["condition"] == "place"
    assert math.isfinite(place["q_open_minus_mean"]) and -1 <= place["grip_at_start"] <= 1

    from psl_ms.eval import load_policy

    _, env, agent, _ = load_policy(str(tmp_path / "checkpoint.pt"))
    obs, _ = env.reset(seed=0)
    env.close()
    action = agent.act(obs, 0, eval_mode=True)
    gap, grip = trace.release_value(agent, obs, action)
    opened = action.clone().reshape(1, -1)
    opened[:, 6] = 1.0
    with torch.no_grad():
        q = [torch.min(*agent.critic(agent.encoder(obs), a)) for a in (action.reshape(1, -1),
                                                                      opened)]
    assert gap == pytest.approx(float(q[1] - q[0])) and grip == pytest.approx(float(action[0, 6]))
