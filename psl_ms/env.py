"""PSLEnv: one Gymnasium-style env over any PSL task that runs Plan-Seq-Learn's episode.

reset → Sequencer to stage 1 → the policy acts (≤ `stage_horizon` steps, or until the stage's
condition holds) → Sequencer to stage 2 → … ; the reward is the task's; one policy for all
stages. Batched like ManiSkill (`num_envs` on the GPU sim, each env with its own stage index);
`reset(env_idx=...)` resets only the envs that finished. `method="e2e"` is the paper's E2E
baseline: no plan, no sequencing, a global view, the task's own horizon.

Observations for the policy (`obs`): `wrist` (the 84×84 hand camera, the paper's choice),
`global` (one global view, resized), `both` (channels stacked), or `state` (the task's state
vector; privileged, for fast CPU runs and tests).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import torch
import torch.nn.functional as F

from psl_ms.sequencing.conditions import (
    RobotState,
    Stage,
    StageConditions,
    TruthSnapshot,
    task_stage_params,
)
from psl_ms.sequencing.perception import Perceiver, capture_cameras
from psl_ms.sequencing.sequencer import Sequencer
from psl_ms.tasks import resolve

OBS_MODES = ("wrist", "global", "both", "state")
GLOBAL_CAMERAS = ("global_left", "global_right")


def runs_alike(a: Sequence[tuple[str, str]], b: Sequence[tuple[str, str]]) -> bool:
    """Whether PSLEnv runs plans `a` and `b` step for step the same: the same regions in the
    same order and the same conditions, except the last stage's condition, which ends nothing
    (that stage runs until the task succeeds or it times out) and which the Sequencer reads
    only as place or not. Two plans that differ only there are one plan to the pipeline."""
    a, b = [tuple(s) for s in a], [tuple(s) for s in b]
    if len(a) != len(b) or not a:
        return a == b
    (region_a, last_a), (region_b, last_b) = a[-1], b[-1]
    return (a[:-1] == b[:-1] and region_a == region_b
            and (last_a == "place") == (last_b == "place"))


class PSLEnv:
    """Plan-Seq-Learn episodes over a ManiSkill task (see the module docstring)."""

    def __init__(self, env: str, plan: Sequence[tuple[str, str]] | None = None,
                 num_envs: int = 1, obs: str = "wrist", method: str = "psl",
                 stage_horizon: int = 25, termination: str = "conditions",
                 conditions: str = "sim", image_size: int = 84, global_size: int | None = None,
                 sequencer: Mapping[str, Any] | None = None,
                 condition_cfg: Mapping[str, Any] | None = None,
                 reward_mode: str = "normalized_dense", sim_backend: str = "auto",
                 render_backend: str | None = None, e2e_horizon: int | None = None,
                 record_dir: str | None = None):
        if obs not in OBS_MODES:
            raise ValueError(f"obs must be one of {OBS_MODES}, got {obs!r}")
        if method not in ("psl", "e2e"):
            raise ValueError(f"method must be psl or e2e, got {method!r}")
        if termination not in ("conditions", "timeout"):
            raise ValueError(f"termination must be conditions or timeout, got {termination!r}")
        self.env_id = resolve(env)
        self.obs_mode, self.method, self.termination = obs, method, termination
        self.stage_horizon, self.image_size = stage_horizon, image_size
        sequencer = dict(sequencer or {"motion": {"mode": "teleport"}})
        motion_mode = (sequencer.get("motion") or {}).get("mode", "plan")
        vision = method == "psl" and (conditions == "vision" or motion_mode == "plan"
                                      or sequencer.get("estimates", "sim") == "vision")
        self.needs_globals = vision or obs in ("global", "both")
        pixels = obs != "state" or self.needs_globals or record_dir is not None
        if sim_backend == "auto":
            sim_backend = "physx_cuda" if torch.cuda.is_available() else "physx_cpu"
        if render_backend is None:
            render_backend = "gpu" if torch.cuda.is_available() else "cpu"
        cams = {"hand_camera": dict(width=image_size, height=image_size)}
        if global_size is not None:  # None: the task's own (its global_camera_size)
            cams |= {c: dict(width=global_size, height=global_size) for c in GLOBAL_CAMERAS}
        self.task_env = gym.make(
            self.env_id, num_envs=num_envs, obs_mode="state" if obs == "state" else "none",
            reward_mode=reward_mode, sim_backend=sim_backend,
            render_backend=render_backend if pixels else "none", sensor_configs=cams,
            max_episode_steps=None, render_mode="rgb_array" if record_dir else None)
        if record_dir is not None:
            from mani_skill.utils.wrappers import RecordEpisode

            self.task_env = RecordEpisode(self.task_env, record_dir, save_trajectory=False,
                                          max_steps_per_video=10_000)
        self.task = self.task_env.unwrapped
        self.num_envs, self.device = num_envs, self.task.device
        self.action_space = self.task.single_action_space
        self.plan = [] if method == "e2e" else list(plan or self.task.reference_plan)
        if method == "psl" and not self.plan:
            raise ValueError("a PSL episode needs a plan with at least one stage")
        self.horizon = (len(self.plan) * stage_horizon if method == "psl"
                        else e2e_horizon or gym.spec(self.env_id).max_episode_steps or 200)
        self.sequencer = Sequencer(self.task, sequencer) if method == "psl" else None
        self.conditions = StageConditions({"source": conditions, **dict(condition_cfg or {})})
        # Per-task condition thresholds (e.g. a bin compartment's extent).
        self.stage_params = task_stage_params(sequencer.get("stage_params"), self.env_id)
        self.perceiver = None
        if vision:
            self.perceiver = (self.sequencer.perceiver if self.sequencer is not None
                              and self.sequencer.perceiver is not None
                              else Perceiver(sequencer.get("perception"), self.device))
        self.vision_conditions = conditions == "vision"
        n = num_envs
        self.stage = torch.zeros(n, dtype=torch.long, device=self.device)
        self.stage_steps = torch.zeros(n, dtype=torch.long, device=self.device)
        self.elapsed = torch.zeros(n, dtype=torch.long, device=self.device)
        self._stage_start: list[Any] = [None] * n  # vision: each env's view at its stage start
        self._truth_start: TruthSnapshot | None = None  # sim: every env's, batched
        self._labels = sorted({region for region, _ in self.plan})
        self.frame_shape = self._frame_shape()

    # ------------------------------------------------------------ gym-like API
    def reset(self, seed: int | list[int] | None = None,
              env_idx: torch.Tensor | None = None) -> tuple[torch.Tensor, dict]:
        options = {} if env_idx is None else {"env_idx": env_idx}
        self.task_env.reset(seed=seed, options=options)
        idx = (torch.arange(self.num_envs, device=self.device) if env_idx is None
               else torch.as_tensor(env_idx, device=self.device))
        self.stage[idx] = 0
        self.stage_steps[idx] = 0
        self.elapsed[idx] = 0
        info: dict[str, Any] = {"mp_time": 0.0}
        if self.method == "psl":
            info |= self._sequence(idx)
        return self.observe(), info

    def step(self, action) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        action = torch.as_tensor(action, dtype=torch.float32, device=self.device)
        task_obs, reward, _, _, task_info = self.task_env.step(action.view(self.num_envs, -1))
        self.stage_steps += 1
        self.elapsed += 1
        success = task_info["success"].to(self.device).bool()
        info: dict[str, Any] = {"success": success, "mp_time": 0.0,
                                "stage": self.stage.clone()}
        if self.method == "e2e":
            truncated = (self.elapsed >= self.horizon) & ~success
            return self.observe(task_obs), reward, success, truncated, info

        met = self._conditions_met() if self.termination == "conditions" else \
            torch.zeros_like(success)
        timeout = self.stage_steps >= self.stage_horizon
        # After the last stage's condition there is nowhere to sequence to: the policy keeps
        # acting (e.g. lifting what it grasped) until the task succeeds or the stage times out.
        last = self.stage == len(self.plan) - 1
        advance = ((met & ~last) | timeout) & ~success
        self.stage += advance  # arithmetic, not masked writes: a step's bookkeeping stays cheap
        self.stage_steps *= ~advance
        finished = self.stage >= len(self.plan)
        truncated = finished & ~success
        moving = advance & ~finished
        info |= {"condition_met": met, "stage_timeout": timeout & ~met}
        if moving.any():  # the arm moved: the step's observation is stale
            info |= self._sequence(moving.nonzero().squeeze(1))
            task_obs = None
        return self.observe(task_obs), reward, success, truncated, info

    def close(self) -> None:
        self.task_env.close()

    # ------------------------------------------------------------ observation
    def _frame_shape(self) -> tuple[int, ...]:
        if self.obs_mode == "state":
            return tuple(self.task.single_observation_space.shape)
        channels = 6 if self.obs_mode == "both" else 3
        return (channels, self.image_size, self.image_size)

    def observe(self, task_obs: torch.Tensor | None = None) -> torch.Tensor:
        """The policy's observation of every env: (B, *frame_shape). `task_obs` is the task's
        own state observation of this instant, when the caller has it."""
        if self.obs_mode == "state":
            if task_obs is None:  # after sequencing; evaluate() only if the obs needs its info
                task_obs = self.task.get_obs(None if getattr(self.task, "obs_reads_info", True)
                                             else {})
            return task_obs.to(self.device)
        names = {"wrist": ["hand_camera"], "global": ["global_left"],
                 "both": ["hand_camera", "global_left"]}[self.obs_mode]
        views = capture_cameras(self.task, names, textures=("rgb",))["sensor_data"]
        frames = [self._resize(views[n]["rgb"]) for n in names]
        return torch.cat(frames, dim=1)

    def _resize(self, rgb: torch.Tensor) -> torch.Tensor:
        img = rgb.to(self.device).permute(0, 3, 1, 2)
        if img.shape[-1] != self.image_size:
            img = F.interpolate(img.float(), size=(self.image_size, self.image_size),
                                mode="area").round().clamp(0, 255).to(torch.uint8)
        return img.contiguous()

    # -------------------------------------------------------------- sequencing
    def _held(self, stage_index: int) -> str | None:
        """The object the plan grasped most recently before a stage (what a place carries)."""
        for region, condition in reversed(self.plan[:stage_index]):
            if condition == "grasp":
                return region
        return None

    def _sequence(self, idx: torch.Tensor) -> dict[str, Any]:
        """Move envs `idx` to the start of their current stage; remember the stage-start state."""
        info: dict[str, Any] = {"mp_time": 0.0, "sequence_failed": 0}
        for s in torch.unique(self.stage[idx]).tolist():
            group = idx[self.stage[idx] == s]
            region, condition = self.plan[s]
            outcome = self.sequencer.move_to(region, condition, group, held=self._held(s))
            info["mp_time"] += outcome.seconds
            info["sequence_failed"] += int((~outcome.reached).sum())
        if self.vision_conditions:
            for i in idx.tolist():
                self._stage_start[i] = self._snapshot(i)
        else:  # simulator truth of every env in one read; the sequenced envs' rows restart
            now = TruthSnapshot.capture(self.task, self._labels, env_idx=None, contacts=False)
            if self._truth_start is None:
                self._truth_start = now
            else:
                self._truth_start.update(idx, now)
        return info

    def _snapshot(self, i: int):
        """The cameras' view of env i's current stage labels (vision conditions)."""
        s = int(self.stage[i])
        held = self._held(s)
        labels = sorted({self.plan[s][0], *([held] if held else [])})
        views = capture_cameras(self.task, list(self.perceiver.cfg.cameras))
        ids = {label: self.task.segmentation_ids(label) for label in labels}
        return self.perceiver.observe(views, ids, self.task.robot_segmentation_ids(),
                                      env_idx=i, scene_cloud=False)

    def _stage_of(self, s: int) -> tuple[str, Stage]:
        region, condition = self.plan[s]
        return condition, Stage(region, held=self._held(s) if condition == "place" else None,
                                params=self.stage_params.get(condition, {}))

    def _conditions_met(self) -> torch.Tensor:
        met = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        if not self.vision_conditions:
            # Batched over envs, grouped by stage: on the GPU sim, no per-env host round trip.
            now = TruthSnapshot.capture(self.task, self._labels, env_idx=None, lazy=True)
            stages = ([int(self.stage[0])] if self.num_envs == 1
                      else torch.unique(self.stage).tolist())
            for s in stages:
                if s >= len(self.plan):
                    continue
                condition, stage = self._stage_of(s)
                if len(stages) == 1:  # every env at this stage: no row selection
                    met = self.conditions.met_batch(condition, now, self._truth_start, stage)
                    return met.to(self.device)
                rows = (self.stage == s).nonzero().squeeze(1)
                met[rows] = self.conditions.met_batch(
                    condition, now.select(rows), self._truth_start.select(rows), stage
                ).to(self.device)
            return met
        for i in range(self.num_envs):
            s = int(self.stage[i])
            if s >= len(self.plan):
                continue
            condition, stage = self._stage_of(s)
            robot = RobotState.from_agent(self.task.agent, i)
            met[i] = self.conditions.met(condition, self._snapshot(i), self._stage_start[i],
                                         stage, robot)
        return met
