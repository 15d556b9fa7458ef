"""Train Plan-Seq-Learn (or the E2E baseline) on a PSL task.

    python -m psl_ms.train env=NutAssembly
    python -m psl_ms.train env=Lift obs=state train.episodes=200 agent.lr=3e-4 seed=2
    python -m psl_ms.train -m seed=1,2,3            # a sweep, through the joblib launcher

Writes to `out_dir` (runs/<env>/<method>-<obs>/seed<k>): TensorBoard events, `train.csv` and
`eval.csv`, `checkpoint.pt` (atomic; with the replay buffer unless
`train.checkpoint_replay=false`) and eval videos when `train.video=true`. `resume=true`
continues a killed run from its checkpoint.
"""

from __future__ import annotations

import csv
import math
import os
import random
import time
from collections import deque
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from psl_ms.agents import FrameStack, make_agent, make_replay
from psl_ms.env import PSLEnv

STATE_AGENT = {"encoder": "mlp", "aug_pad": 0, "frame_stack": 1}
"""What `obs=state` changes in a pixel agent config (see conf/agent/drqv2_state.yaml)."""


class NonFiniteLoss(RuntimeError):
    pass


def agent_config(cfg: DictConfig) -> dict[str, Any]:
    agent = OmegaConf.to_container(cfg.agent, resolve=True)
    if cfg.obs == "state":
        agent.update(STATE_AGENT)
    return agent


def make_plan(cfg: DictConfig, env: PSLEnv) -> list[tuple[str, str]]:
    """The stage list: the task's reference plan, or the Planning module's over its labels."""
    if cfg.plan == "reference":
        return env.task.reference_plan
    if cfg.plan != "llm":
        raise ValueError(f"plan must be reference or llm, got {cfg.plan!r}")
    from psl_ms.planning import make_planner

    result = make_planner(cfg.planner).plan(env.task.description, sorted(env.task.vocabulary),
                                            task=env.env_id)
    return [(s.region, s.condition) for s in result.steps]


def make_env(cfg: DictConfig, plan=None, record_dir: str | None = None) -> PSLEnv:
    sequencer = OmegaConf.to_container(cfg.sequencer, resolve=True)
    conditions = sequencer.pop("conditions", {})
    conditions.pop("source", None)  # the top-level `conditions` switch decides
    return PSLEnv(cfg.env, plan=plan, num_envs=cfg.num_envs, obs=cfg.obs, method=cfg.method,
                  stage_horizon=cfg.stage_horizon, termination=cfg.termination,
                  conditions=cfg.conditions, image_size=cfg.image_size,
                  global_size=cfg.global_size, sequencer=sequencer, condition_cfg=conditions,
                  reward_mode=cfg.reward_mode,
                  sim_backend=cfg.sim_backend, e2e_horizon=cfg.e2e_horizon,
                  record_dir=record_dir)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def save_atomic(obj: Any, path: Path) -> None:
    """torch.save to a temporary file, then rename: a kill never leaves half a checkpoint."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


class CSVLog:
    def __init__(self, path: Path):
        self.path = path

    def write(self, row: dict[str, Any]) -> None:
        new = not self.path.exists()
        with self.path.open("a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(row))
            if new:
                writer.writeheader()
            writer.writerow(row)


class Workspace:
    """One training run: env, agent, replay, logs, checkpoints (DrQ-v2's workspace, batched)."""

    def __init__(self, cfg: DictConfig):
        self.cfg = cfg
        self.out = Path(cfg.out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        if cfg.train.torch_threads:
            torch.set_num_threads(cfg.train.torch_threads)
        seed_everything(cfg.seed)
        self.env = make_env(cfg)
        self.plan = make_plan(cfg, self.env) if cfg.method == "psl" else []
        self.env.plan = self.plan or self.env.plan
        agent_cfg = agent_config(cfg)
        action_shape = self.env.action_space.shape
        self.agent = make_agent(agent_cfg, self.env.frame_shape, action_shape)
        self.replay = make_replay(agent_cfg, self.env.frame_shape, action_shape, cfg.num_envs)
        self.frame_stack = agent_cfg.get("frame_stack", 1)
        self.batch_size = agent_cfg["batch_size"]
        self.step = 0  # env steps, summed over envs (DrQ-v2's frame counter at action repeat 1)
        self.episode = 0
        self.recent_success: deque[float] = deque(maxlen=20)
        self.ckpt = self.out / "checkpoint.pt"
        if cfg.resume and self.ckpt.exists():
            self.load()
        self.writer = SummaryWriter(str(self.out / "tb"))
        self.train_log = CSVLog(self.out / "train.csv")
        self.eval_log = CSVLog(self.out / "eval.csv")
        OmegaConf.save(cfg, self.out / "config.yaml")

    # ----------------------------------------------------------------- train
    def train(self) -> dict[str, float]:
        cfg = self.cfg
        n = cfg.num_envs
        obs, _ = self.env.reset(seed=[cfg.seed * 100_000 + self.episode + i for i in range(n)]
                                if n > 1 else cfg.seed * 100_000 + self.episode)
        stack = FrameStack(self.frame_stack)
        stacked = stack.reset(obs)
        self.replay.start(obs)
        ret = torch.zeros(n, device=self.env.device)
        last_eval = {}
        bar = tqdm(total=cfg.train.episodes, initial=self.episode, unit="ep", dynamic_ncols=True,
                   desc=f"{self.env.env_id} {cfg.method}")
        start, start_step = time.perf_counter(), self.step
        metrics: dict[str, float] = {}
        while self.episode < cfg.train.episodes:
            action = self.agent.act(stacked.to(self.agent.device), self.step, eval_mode=False)
            obs, reward, terminated, truncated, info = self.env.step(action)
            stored, terminal = self._at_success(reward, terminated)
            self.replay.add(action, stored, obs, terminal, truncated | (terminated & ~terminal))
            stacked = stack.step(obs)
            ret += reward.to(ret.device)
            self.step += n
            if self.step >= self.agent.num_expl_steps and len(self.replay) >= self.batch_size:
                # One agent step per env transition, so `update_every_steps` keeps DrQ-v2's
                # update-to-data ratio whatever num_envs is.
                for s in range(self.step - n + 1, self.step + 1):
                    metrics = self.agent.update(self.replay, s) or metrics
                self._check_finite(metrics)
            if self.step % cfg.train.log_every < n and metrics:
                self._log_train(metrics, info)
            done = (terminated | truncated).to(ret.device)
            if done.any():
                idx = done.nonzero().squeeze(1)
                for i in idx.tolist():
                    self.recent_success.append(float(info["success"][i]))
                    self.writer.add_scalar("train/episode_return", float(ret[i]), self.episode)
                    self.episode += 1
                    bar.update(1)
                ret[idx] = 0
                obs, _ = self.env.reset(seed=self.episode + cfg.seed * 100_000,
                                        env_idx=idx if n > 1 else None)
                self.replay.start(obs[idx], env_ids=idx)
                stacked = stack.reset(obs[idx], env_ids=idx) if n > 1 else stack.reset(obs)
                rate = (self.step - start_step) / (time.perf_counter() - start)
                bar.set_postfix(steps=self.step, sps=f"{rate:.1f}",
                                success=f"{np.mean(self.recent_success):.2f}")
                if self.episode % cfg.train.eval_every < len(idx):
                    last_eval = self.evaluate()
                if self.episode % cfg.train.checkpoint_every < len(idx):
                    self.save()
        bar.close()
        self.save()
        if not last_eval or last_eval.get("episode") != self.episode:
            last_eval = self.evaluate()
        return last_eval

    def _check_finite(self, metrics: dict[str, float]) -> None:
        bad = [k for k, v in metrics.items() if not math.isfinite(v)]
        if bad:
            self.save()
            raise NonFiniteLoss(f"non-finite {', '.join(bad)} at step {self.step}; checkpoint "
                                f"saved to {self.ckpt} (try a lower agent.lr)")

    def _at_success(self, reward: torch.Tensor, terminated: torch.Tensor
                    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(reward, terminal) to store for a step; success is the only termination of a PSL
        episode. With a dense reward, ending there without a value would make hovering near
        success worth more than reaching it; `train.success_value` says what it is worth:
        `bootstrap` (default): the critic's own estimate, as DrQ-v2 on DeepMind Control (which
        never terminates); `absorbing`: success's reward forever after, r / (1 - γ), as an
        absorbing state; `terminal`: nothing more."""
        mode = self.cfg.train.get("success_value", "bootstrap")
        if mode == "absorbing":
            forever = reward / (1 - float(self.cfg.agent.get("discount", 0.99)))
            return torch.where(terminated.to(reward.device), forever, reward), terminated
        if mode == "bootstrap":
            return reward, torch.zeros_like(terminated)
        if mode == "terminal":
            return reward, terminated
        raise ValueError(f"train.success_value must be absorbing, bootstrap or terminal: {mode!r}")

    def _log_train(self, metrics: dict[str, float], info: dict) -> None:
        row = {"step": self.step, "episode": self.episode, **metrics,
               "mp_time": float(info.get("mp_time", 0.0))}
        for k, v in row.items():
            if k not in ("step",):
                self.writer.add_scalar(f"train/{k}", v, self.step)
        self.train_log.write(row)

    # ------------------------------------------------------------------ eval
    @torch.no_grad()
    def evaluate(self) -> dict[str, float]:
        """Success rate over `train.eval_episodes` episodes of the mean policy."""
        cfg = self.cfg
        record = str(self.out / "videos" / f"ep{self.episode}") if cfg.train.video else None
        env = self._eval_env(record)
        successes, returns = [], []
        stack = FrameStack(self.frame_stack)
        for k in range(cfg.train.eval_episodes):
            obs, _ = env.reset(seed=10**9 + k)
            stacked = stack.reset(obs)
            total, done = 0.0, False
            while not done:
                action = self.agent.act(stacked.to(self.agent.device), self.step, eval_mode=True)
                obs, reward, terminated, truncated, info = env.step(action)
                stacked = stack.step(obs)
                total += float(reward.sum())
                done = bool((terminated | truncated).all())
            successes.append(float(info["success"].float().mean()))
            returns.append(total)
        if record:
            env.close()
        result = {"episode": self.episode, "step": self.step,
                  "success_rate": float(np.mean(successes)), "return": float(np.mean(returns))}
        self.writer.add_scalar("eval/success_rate", result["success_rate"], self.episode)
        self.writer.add_scalar("eval/return", result["return"], self.episode)
        self.eval_log.write(result)
        tqdm.write(f"eval @ {self.episode} episodes: success {result['success_rate']:.2f}")
        return result

    def _eval_env(self, record: str | None) -> PSLEnv:
        cfg = OmegaConf.merge(self.cfg, {"num_envs": 1})
        if record:
            return make_env(cfg, self.plan, record_dir=record)
        if not hasattr(self, "_eval"):
            self._eval = make_env(cfg, self.plan)
        return self._eval

    # ----------------------------------------------------------- checkpoints
    def save(self) -> None:
        state = {"agent": self.agent.state_dict(), "step": self.step, "episode": self.episode,
                 "plan": self.plan, "config": OmegaConf.to_container(self.cfg, resolve=True),
                 "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(),
                         "python": random.getstate()}}
        if self.cfg.train.checkpoint_replay:
            state["replay"] = self.replay.state_dict()
        save_atomic(state, self.ckpt)

    def load(self) -> None:
        state = torch.load(self.ckpt, map_location="cpu", weights_only=False)
        self.agent.load_state_dict(state["agent"])
        self.step, self.episode = state["step"], state["episode"]
        if "replay" in state:
            self.replay.load_state_dict(state["replay"])
        torch.set_rng_state(state["rng"]["torch"])
        np.random.set_state(state["rng"]["numpy"])
        random.setstate(state["rng"]["python"])
        tqdm.write(f"resumed {self.ckpt} at episode {self.episode}, step {self.step}")


@hydra.main(config_path="conf", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> float:
    workspace = Workspace(cfg)
    result = workspace.train()
    print(result)
    return result["success_rate"]


if __name__ == "__main__":
    main()
