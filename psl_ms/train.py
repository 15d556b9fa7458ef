"""Train Plan-Seq-Learn (or the E2E baseline) on a PSL task.

    python -m psl_ms.train env=NutAssembly
    python -m psl_ms.train env=Lift obs=state train.episodes=200 agent.lr=3e-4 seed=2
    python -m psl_ms.train -m seed=1,2,3            # a sweep, through the joblib launcher

Writes to `out_dir` (runs/<env>/<method>-<obs>/seed<k>): TensorBoard events, `train.csv` and
`eval.csv`, `checkpoint.pt` (atomic; with the replay buffer unless
`train.checkpoint_replay=false`) and eval videos when `train.video=true`. `resume=true`
continues a killed run from its checkpoint. `metadata.json` says what the run is (command,
commit, plan and where it came from, machine) and how far it got (episodes, env steps, hours).

The run is built in the order it runs: the task → its plan (the reference plan, or the
Planning module's from the task's description and labels) → `PSLEnv(task, plan)` → the agent.
"""

from __future__ import annotations

import copy
import csv
import json
import math
import os
import platform
import random
import subprocess
import sys
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from psl_ms.agents import FrameStack, check_agent_config, make_agent, make_replay
from psl_ms.env import STATE_OBS, E2EEnv, PSLEnv
from psl_ms.tasks import resolve
from psl_ms.tasks.names import registered

STATE_AGENT = {"encoder": "mlp", "aug_pad": 0, "frame_stack": 1}
"""What `obs=state` changes in a pixel agent config (see conf/agent/drqv2_state.yaml)."""


def cpu_recipe(method: str) -> list[str]:
    """The overrides that size a run of `method` for a CPU: privileged state, DrQ-v2 256 wide,
    one torch thread. PSL's state is `obs=stage`, on which NutAssembly, the main job, learns
    here where it does not from the task's whole state (BENCHMARKS.md). E2E has no stages to
    frame, so it gets the task's whole state."""
    return [f"obs={'stage' if method == 'psl' else 'state'}", "agent=drqv2_state",
            "train.torch_threads=1"]


class NonFiniteLoss(RuntimeError):
    pass


def agent_config(cfg: DictConfig) -> dict[str, Any]:
    """The agent's settings, type-checked with each key named (before anything is built)."""
    agent = OmegaConf.to_container(cfg.agent, resolve=True)
    if cfg.obs in STATE_OBS:
        agent.update(STATE_AGENT)
    return check_agent_config(agent)


Plan = list[tuple[str, str]]


def make_plan(cfg: DictConfig, env_id: str) -> tuple[Plan, str]:
    """The stage list and where it came from: the task's reference plan, the Planning
    module's from the task's description and labels (read off its class: no env is built),
    or one given as `[[region, condition], ...]` (a part of a plan, say, to see whether its
    stages learn alone; PSLEnv checks its regions against the task's labels)."""
    task = registered()[env_id]
    if isinstance(cfg.plan, Sequence) and not isinstance(cfg.plan, str):
        stages = [tuple(s) for s in cfg.plan]
        if not stages or any(len(s) != 2 for s in stages):
            raise ValueError(f"a given plan is a list of [region, condition], got {cfg.plan}")
        return [(str(r), str(c)) for r, c in stages], "given in the config"
    if cfg.plan == "reference":
        return [tuple(s) for s in task.reference_plan], "the task's reference plan"
    if cfg.plan != "llm":
        raise ValueError(f"plan must be reference, llm or a list of [region, condition], "
                         f"got {cfg.plan!r}")
    from psl_ms.planning import make_planner

    result = make_planner(cfg.planner).plan(task.description, sorted(task.labels), task=env_id)
    source = f"planner {result.backend}" + (f" ({result.model})" if result.model else "")
    return [(s.region, s.condition) for s in result.steps], source + (
        ", cached" if result.cached else "")


def make_env(cfg: DictConfig, plan: Plan | None = None,
             record_dir: str | None = None) -> PSLEnv | E2EEnv:
    """PSL's env over the task with this plan, or E2E's (`method=e2e`: no plan)."""
    common = dict(num_envs=cfg.num_envs, obs=cfg.obs, image_size=cfg.image_size,
                  global_size=cfg.global_size, reward_mode=cfg.reward_mode,
                  sim_backend=cfg.sim_backend, record_dir=record_dir,
                  ignore_terminations=after_success(cfg) == "continue",
                  local_radius=cfg.get("local_radius", 0.2))
    if cfg.method == "e2e":
        return E2EEnv(cfg.env, horizon=cfg.e2e_horizon, **common)
    if cfg.method != "psl":
        raise ValueError(f"method must be psl or e2e, got {cfg.method!r}")
    sequencer = OmegaConf.to_container(cfg.sequencer, resolve=True)
    conditions = sequencer.pop("conditions", {})
    return PSLEnv(cfg.env, plan=plan, stage_horizon=cfg.stage_horizon,
                  termination=cfg.termination, conditions=cfg.conditions,
                  sequencer=sequencer, condition_cfg=conditions, **common)


AFTER_SUCCESS = ("continue", "bootstrap", "absorbing", "terminal")


def after_success(cfg: DictConfig) -> str:
    """What a success does to a training episode (`after_success` in train.yaml; a checkpoint
    from before it has `train.success_value`, which always ended the episode)."""
    mode = cfg.get("after_success") or cfg.train.get("success_value")
    if mode not in AFTER_SUCCESS:
        raise ValueError(f"after_success must be one of {AFTER_SUCCESS}, got {mode!r}")
    return mode


class CheckTask(Callback):
    """Hydra callback: an unknown `env=` ends the run with one line naming the registered
    tasks, before Hydra makes a run folder."""

    def on_run_start(self, config: DictConfig, **kwargs) -> None:
        self._check(config)

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        self._check(config)

    @staticmethod
    def _check(config: DictConfig) -> None:
        try:
            resolve(str(config.env))
        except ValueError as error:
            raise SystemExit(f"psl_ms.train: {error}") from None


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def save_atomic(obj: Any, path: Path) -> None:
    """torch.save to a temporary file, then rename: a kill never leaves half a checkpoint."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


class Pace:
    """Seconds per episode over the last `window` episodes, counted afresh once updates begin
    (they cost several times what acting does), for an ETA that holds."""

    def __init__(self, window: int = 50):
        self.ends: deque[float] = deque(maxlen=window)
        self._updating = False

    def updating(self) -> None:
        """Updates ran this step: from the first, only episodes with updates count."""
        if not self._updating:
            self._updating = True
            self.ends.clear()

    def episode(self) -> None:
        self.ends.append(time.perf_counter())

    def eta(self, episodes_left: int) -> str:
        if len(self.ends) < 2:
            return "?"
        per_episode = (self.ends[-1] - self.ends[0]) / (len(self.ends) - 1)
        seconds = per_episode * episodes_left
        return f"{seconds / 3600:.1f}h" if seconds >= 3600 else f"{seconds / 60:.0f}min"


class CSVLog:
    """Rows appended to a CSV; a file that exists keeps its header (a run resumed by newer code
    writes the columns it always had)."""

    def __init__(self, path: Path):
        self.path = path

    def write(self, row: dict[str, Any]) -> None:
        new = not self.path.exists()
        fields = list(row)
        if not new:
            with self.path.open(newline="") as f:
                fields = next(csv.reader(f), None) or fields
        with self.path.open("a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
            if new:
                writer.writeheader()
            writer.writerow(row)


def eval_first_seed(train: Any, episode: int) -> int:
    """Seed of the first episode of the eval at `episode`: training's evals play seeds from
    10**9 up, apart from the training env's and from `psl_ms.eval`'s (2 * 10**9 up). Under
    `eval_scenes=fresh` the i-th eval (i = episode // eval_every) plays its own block of
    `eval_episodes` seeds, so the evals a run ends with sample new scenes rather than read one
    set again (where one hard scene caps them all); `fixed` replays the first block."""
    if train.eval_scenes not in ("fresh", "fixed"):
        raise ValueError(f"train.eval_scenes must be fresh or fixed, got {train.eval_scenes!r}")
    block = episode // train.eval_every if train.eval_scenes == "fresh" else 0
    return 10**9 + block * train.eval_episodes


@torch.no_grad()
def run_eval_episodes(env: PSLEnv | E2EEnv, agent: Any, frame_stack: int, step: int,
                      episodes: int, first_seed: int) -> dict[str, Any]:
    """Roll out the mean policy for `episodes` seeded episodes on a one-env `env`: the success
    rate, the mean return, and per plan stage the share of episodes in which its condition held
    (where the episodes stall; E2E has no stages; None where the env checks no condition, as
    under `termination=timeout`). Training's evaluation and `psl_ms.eval` both read this."""
    stack = FrameStack(frame_stack)
    stages = len(env.plan) if isinstance(env, PSLEnv) else 0
    successes, returns = [], []
    met = np.zeros((episodes, stages), dtype=bool)
    checked = isinstance(env, PSLEnv) and env.termination == "conditions"
    for k in range(episodes):
        obs, _ = env.reset(seed=first_seed + k)
        stacked, total, done = stack.reset(obs), 0.0, False
        while not done:
            action = agent.act(stacked.to(agent.device), step, eval_mode=True)
            obs, reward, terminated, truncated, info = env.step(action)
            stacked = stack.step(obs)
            total += float(reward.sum())
            done = bool((terminated | truncated).all())
            if "condition_met" in info:  # PSL: mark the stages whose condition held this step
                held = info["condition_met"].to(info["stage"].device)
                met[k, info["stage"][held].tolist()] = True
        successes.append(float(info["success_once"].float().mean()))
        returns.append(total)
    return {"success_rate": float(np.mean(successes)), "return": float(np.mean(returns)),
            "stages_met": met.mean(axis=0).tolist() if checked else [None] * stages}


class Workspace:
    """One training run: env, agent, replay, logs, checkpoints (DrQ-v2's workspace, batched)."""

    def __init__(self, cfg: DictConfig):
        self.cfg = cfg
        self.env_id = resolve(cfg.env)
        agent_cfg = agent_config(cfg)  # bad settings fail here, before anything is built
        eval_first_seed(cfg.train, 0)  # and so does a bad train.eval_scenes
        self.out = Path(cfg.out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        if cfg.train.torch_threads:
            torch.set_num_threads(cfg.train.torch_threads)
        seed_everything(cfg.seed)
        self.ckpt = self.out / "checkpoint.pt"
        state = (torch.load(self.ckpt, map_location="cpu", weights_only=False)
                 if cfg.resume and self.ckpt.exists() else None)
        if cfg.method == "psl":  # a resumed run keeps the plan it was trained with
            self.plan, self.plan_source = ((state["plan"], state.get("plan_source", "checkpoint"))
                                           if state else make_plan(cfg, self.env_id))
            tqdm.write(f"{self.env_id}: plan {self.plan} ({self.plan_source})")
        else:
            self.plan, self.plan_source = [], "none (E2E)"
        self.env = make_env(cfg, self.plan)
        action_shape = self.env.action_space.shape
        self.agent = make_agent(agent_cfg, self.env.frame_shape, action_shape)
        self.replay = make_replay(agent_cfg, self.env.frame_shape, action_shape, cfg.num_envs)
        self.frame_stack = agent_cfg.get("frame_stack", 1)
        self.batch_size = agent_cfg["batch_size"]
        self.step = 0  # env steps, summed over envs (DrQ-v2's frame counter at action repeat 1)
        self.episode = 0
        self.wall_time = 0.0  # seconds of training, summed over legs
        self._started = time.perf_counter()
        self.recent_success: deque[float] = deque(maxlen=20)
        if state is not None:
            self.load(state)
        if cfg.obs not in STATE_OBS and not torch.cuda.is_available():
            tqdm.write(self._cpu_cost())
        # What this run is, read once (git, /proc/cpuinfo): every checkpoint writes it again.
        self._run_info = {
            "env_id": self.env_id, "method": cfg.method, "obs": cfg.obs, "seed": cfg.seed,
            "plan": [list(s) for s in self.plan], "plan_source": self.plan_source,
            "command": " ".join(["python -m psl_ms.train", *sys.argv[1:]]),
            "commit": _commit(), "machine": {
                "cpu": _cpu_model(), "cores": os.cpu_count(),
                "torch_threads": torch.get_num_threads(),
                "gpu": torch.cuda.get_device_name() if torch.cuda.is_available() else None}}
        self.writer = SummaryWriter(str(self.out / "tb"))
        self.train_log = CSVLog(self.out / "train.csv")
        self.eval_log = CSVLog(self.out / "eval.csv")
        OmegaConf.save(cfg, self.out / "config.yaml")

    def _cpu_cost(self, steps: int = 3, updates: int = 2) -> str:
        """What this pixel run costs on this machine, measured now: a few env steps, and a few
        updates of a copy of the agent on a random batch (its RNG restored: the run's numerics
        are untouched), then the CPU-sized alternative."""
        env, agent = self.env, self.agent
        env.reset(seed=0)  # train() reseeds
        zero = torch.zeros((self.cfg.num_envs, *env.action_space.shape))
        env.step(zero)  # the first render and step warm up
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(zero)
        step_s = (time.perf_counter() - t0) / steps
        with torch.random.fork_rng():
            probe = copy.deepcopy(agent)
            frame = self.env.frame_shape
            shape = (self.batch_size, frame[0] * self.frame_stack, *frame[1:])
            obs = torch.randint(0, 256, shape, dtype=torch.uint8)
            batch = (obs, torch.zeros(self.batch_size, *env.action_space.shape),
                     torch.zeros(self.batch_size), torch.ones(self.batch_size), obs)
            probe.update(batch, 0)  # the first update allocates
            t0 = time.perf_counter()
            for _ in range(updates):
                probe.update(batch, 0)
            update_s = (time.perf_counter() - t0) / updates
        per_step = step_s + update_s / agent.update_every_steps
        hours = (self.cfg.train.episodes - self.episode) * env.horizon * per_step / 3600
        return (f"no GPU: measured here, an env step takes {step_s * 1e3:.0f} ms and an update "
                f"{update_s * 1e3:.0f} ms (one every {agent.update_every_steps} steps), so the "
                f"{self.cfg.train.episodes - self.episode} episodes left take up to "
                + (f"{hours / 24:.1f} days" if hours >= 48 else f"{hours:.1f} hours")
                + f". Sized for this CPU: {' '.join(cpu_recipe(self.cfg.method))} "
                "(privileged state; BENCHMARKS.md)")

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
        # tqdm's own ETA averages over the whole run: before updates begin it is several times
        # too short. `Pace` measures the recent episodes, and only those with updates once
        # they have begun.
        bar = tqdm(total=cfg.train.episodes, initial=self.episode, unit="ep", dynamic_ncols=True,
                   desc=f"{self.env.env_id} {cfg.method}",
                   bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]")
        pace = Pace()
        start, start_step = time.perf_counter(), self.step
        metrics: dict[str, float] = {}
        updating = False
        while self.episode < cfg.train.episodes:
            action = self.agent.act(stacked.to(self.agent.device), self.step, eval_mode=False)
            obs, reward, terminated, truncated, info = self.env.step(action)
            stored, terminal = self._at_success(reward * cfg.reward_scale, terminated)
            self.replay.add(action, stored, obs, terminal, truncated | (terminated & ~terminal))
            stacked = stack.step(obs)
            ret += reward.to(ret.device)
            self.step += n
            # Once on, for good: the replay never holds fewer transitions again, and counting
            # them scans the whole buffer.
            updating = updating or (
                self.step >= self.agent.num_expl_steps and len(self.replay) >= self.batch_size
            )
            if updating:
                # One agent step per env transition, so `update_every_steps` keeps DrQ-v2's
                # update-to-data ratio whatever num_envs is.
                for s in range(self.step - n + 1, self.step + 1):
                    metrics = self.agent.update(self.replay, s) or metrics
                self._check_finite(metrics)
                pace.updating()
            if self.step % cfg.train.log_every < n and metrics:
                self._log_train(metrics, info)
            done = (terminated | truncated).to(ret.device)
            if done.any():
                idx = done.nonzero().squeeze(1)
                for i in idx.tolist():
                    self.recent_success.append(float(info["success_once"][i]))
                    self.writer.add_scalar("train/episode_return", float(ret[i]), self.episode)
                    self.episode += 1
                    pace.episode()
                    bar.update(1)
                ret[idx] = 0
                obs, _ = self.env.reset(seed=self.episode + cfg.seed * 100_000,
                                        env_idx=idx if n > 1 else None)
                self.replay.start(obs[idx], env_ids=idx)
                stacked = stack.reset(obs[idx], env_ids=idx) if n > 1 else stack.reset(obs)
                rate = (self.step - start_step) / (time.perf_counter() - start)
                bar.set_postfix(steps=self.step, sps=f"{rate:.1f}",
                                success=f"{np.mean(self.recent_success):.2f}",
                                eta=pace.eta(cfg.train.episodes - self.episode))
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
        """(reward, terminal) to store for a step. Success is the only termination, and only
        where it ends the episode (`after_success` other than `continue`). With a dense reward,
        ending there without a value would make hovering near success worth more than reaching
        it; `bootstrap`: the critic's own estimate, as DrQ-v2 on DeepMind Control (which never
        terminates); `absorbing`: success's reward forever after, r / (1 - γ), as an absorbing
        state; `terminal`: nothing more."""
        mode = after_success(self.cfg)
        if mode == "absorbing":
            forever = reward / (1 - float(self.cfg.agent.discount))
            return torch.where(terminated.to(reward.device), forever, reward), terminated
        if mode == "bootstrap":
            return reward, torch.zeros_like(terminated)
        return reward, terminated  # terminal; continue never terminates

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
        """Success rate over `train.eval_episodes` episodes of the mean policy, and for PSL the
        share of them in which each stage's condition held (`stage<k>_met` in eval.csv)."""
        cfg = self.cfg
        record = str(self.out / "videos" / f"ep{self.episode}") if cfg.train.video else None
        env = self._eval_env(record)
        first_seed = eval_first_seed(cfg.train, self.episode)
        rollout = run_eval_episodes(env, self.agent, self.frame_stack, self.step,
                                    cfg.train.eval_episodes, first_seed)
        if record:
            env.close()
        result = {"episode": self.episode, "step": self.step,
                  "success_rate": rollout["success_rate"], "return": rollout["return"]}
        result |= {f"stage{s + 1}_met": m for s, m in enumerate(rollout["stages_met"])}
        self.writer.add_scalar("eval/success_rate", result["success_rate"], self.episode)
        self.writer.add_scalar("eval/return", result["return"], self.episode)
        self.eval_log.write(result)
        tqdm.write(f"eval @ {self.episode} episodes: success {result['success_rate']:.2f}")
        return result

    def _eval_env(self, record: str | None) -> PSLEnv | E2EEnv:
        cfg = OmegaConf.merge(self.cfg, {"num_envs": 1})
        if record:
            return make_env(cfg, self.plan, record_dir=record)
        if not hasattr(self, "_eval"):
            self._eval = make_env(cfg, self.plan)
        return self._eval

    # ----------------------------------------------------------- checkpoints
    def save(self) -> None:
        wall_time = self.wall_time + time.perf_counter() - self._started
        state = {"agent": self.agent.state_dict(), "step": self.step, "episode": self.episode,
                 "plan": self.plan, "plan_source": self.plan_source, "wall_time": wall_time,
                 "config": OmegaConf.to_container(self.cfg, resolve=True),
                 "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(),
                         "python": random.getstate()}}
        if self.cfg.train.checkpoint_replay:
            state["replay"] = self.replay.state_dict()
        save_atomic(state, self.ckpt)
        self._write_metadata(wall_time)

    def _write_metadata(self, wall_time: float) -> None:
        """metadata.json: what this run is and how far it got, small enough to commit."""
        meta = {**self._run_info, "episodes": self.episode, "env_steps": self.step,
                "wall_time_h": round(wall_time / 3600, 3)}
        tmp = self.out / "metadata.json.tmp"
        tmp.write_text(json.dumps(meta, indent=1) + "\n")
        os.replace(tmp, self.out / "metadata.json")

    def load(self, state: dict[str, Any]) -> None:
        self.agent.load_state_dict(state["agent"])
        self.step, self.episode = state["step"], state["episode"]
        self.wall_time = float(state.get("wall_time", 0.0))
        if "replay" in state:
            self.replay.load_state_dict(state["replay"])
        torch.set_rng_state(state["rng"]["torch"])
        np.random.set_state(state["rng"]["numpy"])
        random.setstate(state["rng"]["python"])
        tqdm.write(f"resumed {self.ckpt} at episode {self.episode}, step {self.step}")


def _cpu_model() -> str:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor() or platform.machine()
    return next((line.split(":", 1)[1].strip() for line in text.splitlines()
                 if line.startswith("model name")), platform.machine())


def _commit() -> str | None:
    """The source's git commit (with `+` if its tree has changes), where it is a checkout."""
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--", "psl_ms",
                                "tasks", "agents"], capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("+" if dirty.strip() else "")


@hydra.main(config_path="conf", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> float:
    workspace = Workspace(cfg)
    result = workspace.train()
    print(result)
    return result["success_rate"]


if __name__ == "__main__":
    main()
