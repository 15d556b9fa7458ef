"""Smoke runs of the training CLI on Lift with state observations (CPU, rendering off)."""

import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from psl_ms.train import NonFiniteLoss, Workspace

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "psl_ms" / "conf"
SMALL = ["env=Lift", "obs=state", "agent.batch_size=16", "agent.hidden_dim=32",
         "agent.num_expl_steps=20", "agent.replay_capacity=2000", "agent.device=cpu",
         "train.eval_every=2", "train.eval_episodes=1", "train.checkpoint_every=2",
         "train.log_every=10", "stage_horizon=10"]


def config(tmp_path: Path, *overrides: str):
    with initialize_config_dir(str(CONF), version_base="1.3"):
        return compose("train", overrides=[*SMALL, f"out_dir={tmp_path}", *overrides])


def test_train_eval_checkpoint_and_resume(tmp_path):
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
    curves = tmp_path / "curves.png"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "plot_curves.py"), str(tmp_path),
                    "--out", str(curves)], check=True, capture_output=True)
    assert curves.stat().st_size > 1000

    resumed = Workspace(config(tmp_path, "train.episodes=5", "resume=true"))
    assert resumed.step == steps and resumed.episode == 3
    assert len(resumed.replay) == len(workspace.replay)
    resumed.train()
    assert resumed.episode == 5 and resumed.step > steps
    resumed.env.close()


def test_non_finite_loss_stops_with_a_checkpoint(tmp_path):
    workspace = Workspace(config(tmp_path, "train.episodes=1"))
    with pytest.raises(NonFiniteLoss, match="critic_loss"):
        workspace._check_finite({"critic_loss": float("nan"), "actor_loss": 0.1})
    assert (tmp_path / "checkpoint.pt").exists()
    workspace.env.close()


def test_e2e_baseline_runs_from_the_same_cli(tmp_path):
    workspace = Workspace(config(tmp_path, "method=e2e", "e2e_horizon=8", "train.episodes=2"))
    workspace.train()
    assert workspace.episode == 2 and workspace.step == 16
    workspace.env.close()


def test_success_value_modes():
    """Success ends a PSL episode: absorbing stores its reward forever (r / (1 - γ)) as a
    terminal, bootstrap leaves the value to the critic, terminal cuts it."""
    from types import SimpleNamespace

    import torch
    from omegaconf import OmegaConf

    from psl_ms.train import Workspace

    reward = torch.tensor([0.5, 1.0])
    ended = torch.tensor([False, True])

    def stored(mode):
        fake = SimpleNamespace(cfg=OmegaConf.create({"train": {"success_value": mode},
                                                     "agent": {"discount": 0.9}}))
        return Workspace._at_success(fake, reward, ended)

    r, terminal = stored("absorbing")
    assert torch.allclose(r, torch.tensor([0.5, 10.0])) and terminal.tolist() == [False, True]
    r, terminal = stored("bootstrap")
    assert torch.equal(r, reward) and not terminal.any()
    r, terminal = stored("terminal")
    assert torch.equal(r, reward) and terminal.tolist() == [False, True]
    with pytest.raises(ValueError):
        stored("sometimes")
