"""PSLEnv: one Gymnasium-style env over any PSL task that runs Plan-Seq-Learn's episode.

reset → Sequencer to stage 1 → the policy acts (≤ `stage_horizon` steps, or until the stage's
condition holds) → Sequencer to stage 2 → … ; the reward is the task's; one policy for all
stages. Batched like ManiSkill (`num_envs` on the GPU sim, each env with its own stage index);
`reset(env_idx=...)` resets only the envs that finished. `E2EEnv` is the paper's E2E baseline
over the same task and observations: no plan, no sequencing, the task's own horizon.

Observations for the policy (`obs`): `wrist` (the 84×84 hand camera, the paper's choice),
`global` (one global view, resized), `both` (channels stacked), `state` (the task's state
vector; privileged, for fast CPU runs and tests), `state_offsets` (that vector and each label's
offset from the TCP in 5 cm units, as ManiSkill's own tasks give `tcp_to_obj_pos`;
`TaskView.offsets`), `local` (privileged state framed as the wrist camera frames the scene:
only what is near the hand, relative to it, in the same units; `TaskView.local`), or `stage`
(framed as the wrist camera over a stage's region frames it: the robot, that region and what
the stage carries, and no other object; `PSLEnv.stage_state`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import torch
import torch.nn.functional as F

from psl_ms.sequencing.conditions import (
    DEFAULTS,
    SimConditionSource,
    Stage,
    StageConditions,
    VisionConditionSource,
)
from psl_ms.sequencing.perception import Perceiver, capture_cameras
from psl_ms.sequencing.sequencer import Sequencer, looks
from psl_ms.tasks import resolve
from psl_ms.tasks.base import Plan

OBS_MODES = ("wrist", "global", "both", "state", "state_offsets", "local", "stage")
STATE_OBS = ("state", "state_offsets", "local", "stage")
"""The observations that are vectors of privileged state, not pixels."""
TASK_STATE_OBS = ("state", "state_offsets")
"""Those that start from the task's own state vector (ManiSkill's `obs_mode="state"`)."""
GLOBAL_CAMERAS = ("global_left", "global_right")
OFFSET_UNIT = 0.05
"""m: `obs=state_offsets` and `obs=local` give lengths from the TCP in this unit, so the few
centimetres a stage starts off are of order one (`TaskView.offsets`, `TaskView.local`)."""
LOCAL_HAND, LOCAL_PER_LABEL = 7, 8
"""`obs=local`'s widths: the hand (height, quaternion, two fingers); per label (in view, offset,
quaternion)."""
STAGE_REGION, STAGE_CARRIED = 7, 8
"""`obs=stage`'s widths after the robot's joints and TCP: the region (offset, quaternion); what
is carried (whether the stage carries anything, offset, quaternion)."""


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


def held_before(plan: Sequence[tuple[str, str]], stage: int,
                at_start: str | None = None) -> str | None:
    """The object a plan grasped most recently before `stage` (what a place carries), else
    the one the episode started with in the hand (`PSLTaskEnv.held_at_start`)."""
    for region, condition in reversed(plan[:stage]):
        if condition == "grasp":
            return region
    return at_start


class TaskView:
    """A ManiSkill PSL task made for an agent: the task env (batched, rendering only where an
    observation, the cameras or a video needs it) and the policy's observation of it."""

    def __init__(self, env: str, num_envs: int = 1, obs: str = "wrist", image_size: int = 84,
                 global_size: int | None = None, cameras: bool = False,
                 reward_mode: str = "normalized_dense", sim_backend: str = "auto",
                 render_backend: str | None = None, record_dir: str | None = None,
                 ignore_terminations: bool = False, local_radius: float = 0.2):
        if obs not in OBS_MODES:
            raise ValueError(f"obs must be one of {OBS_MODES}, got {obs!r}")
        self.env_id = resolve(env)
        self.obs_mode, self.image_size, self.local_radius = obs, image_size, local_radius
        self.needs_globals = cameras or obs in ("global", "both")
        pixels = obs not in STATE_OBS or self.needs_globals or record_dir is not None
        if sim_backend == "auto":
            sim_backend = "physx_cuda" if torch.cuda.is_available() else "physx_cpu"
        if render_backend is None:
            render_backend = "gpu" if torch.cuda.is_available() else "cpu"
        cams = {"hand_camera": dict(width=image_size, height=image_size)}
        if global_size is not None:  # None: the task's own (its global_camera_size)
            cams |= {c: dict(width=global_size, height=global_size) for c in GLOBAL_CAMERAS}
        self.task_env = gym.make(
            self.env_id, num_envs=num_envs,
            obs_mode="state" if obs in TASK_STATE_OBS else "none",
            reward_mode=reward_mode, sim_backend=sim_backend,
            render_backend=render_backend if pixels else "none", sensor_configs=cams,
            max_episode_steps=None, render_mode="rgb_array" if record_dir else None)
        if record_dir is not None:
            from mani_skill.utils.wrappers import RecordEpisode

            self.task_env = RecordEpisode(self.task_env, record_dir, save_trajectory=False,
                                          max_steps_per_video=10_000)
        self.task = self.task_env.unwrapped
        self.num_envs, self.device = num_envs, self.task.device
        self.ignore_terminations = ignore_terminations
        self.success_once = torch.zeros(num_envs, dtype=torch.bool, device=self.device)
        self.action_space = self.task.single_action_space
        self.frame_shape = self._frame_shape()

    def close(self) -> None:
        self.task_env.close()

    def _step_task(self, action) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One task step: (state observation, reward, success)."""
        action = torch.as_tensor(action, dtype=torch.float32, device=self.device)
        task_obs, reward, _, _, task_info = self.task_env.step(action.view(self.num_envs, -1))
        success = task_info["success"].to(self.device).bool()
        self.success_once |= success
        return task_obs, reward, success

    def _reset_task(self, seed: int | list[int] | None, env_idx: torch.Tensor | None
                    ) -> torch.Tensor:
        """Reset envs `env_idx` (all if None); their indices."""
        options = {} if env_idx is None else {"env_idx": env_idx}
        self.task_env.reset(seed=seed, options=options)
        idx = (torch.arange(self.num_envs, device=self.device) if env_idx is None
               else torch.as_tensor(env_idx, device=self.device))
        self.success_once[idx] = False
        return idx

    def _terminated(self, success: torch.Tensor) -> torch.Tensor:
        """Success ends an episode, unless `ignore_terminations` (as in ManiSkill's vector env
        and the official PSL code's `ignore_done`): then it runs to its horizon, and a success
        held keeps its reward coming."""
        return torch.zeros_like(success) if self.ignore_terminations else success

    def _frame_shape(self) -> tuple[int, ...]:
        if self.obs_mode == "state":
            return tuple(self.task.single_observation_space.shape)
        if self.obs_mode == "state_offsets":
            (width,) = self.task.single_observation_space.shape
            return (width + 3 * len(self.task.vocabulary),)
        if self.obs_mode == "local":
            return (LOCAL_HAND + LOCAL_PER_LABEL * len(self.task.vocabulary),)
        if self.obs_mode == "stage":
            dof = self.task.agent.robot.get_qpos().shape[-1]
            return (2 * dof + 7 + STAGE_REGION + STAGE_CARRIED,)
        channels = 6 if self.obs_mode == "both" else 3
        return (channels, self.image_size, self.image_size)

    def observe(self, task_obs: torch.Tensor | None = None) -> torch.Tensor:
        """The policy's observation of every env: (B, *frame_shape). `task_obs` is the task's
        own state observation of this instant, when the caller has it."""
        if self.obs_mode in TASK_STATE_OBS:
            if task_obs is None:  # after sequencing; evaluate() only if the obs needs its info
                task_obs = self.task.get_obs(None if getattr(self.task, "obs_reads_info", True)
                                             else {})
            task_obs = task_obs.to(self.device)
            return task_obs if self.obs_mode == "state" else self.offsets(task_obs)
        if self.obs_mode == "local":
            return self.local()
        names = {"wrist": ["hand_camera"], "global": ["global_left"],
                 "both": ["hand_camera", "global_left"]}[self.obs_mode]
        views = capture_cameras(self.task, names, textures=("rgb",))["sensor_data"]
        frames = [self._resize(views[n]["rgb"]) for n in names]
        return torch.cat(frames, dim=1)

    def grasp_point(self, label: str) -> torch.Tensor:
        """(B, 3): where a grasp of `label` closes, its grasp site or else its centre."""
        site = self.task.grasp_site(label)
        return self.task.object_pose(label).p if site is None else site

    def offsets(self, task_obs: torch.Tensor) -> torch.Tensor:
        """`obs=state_offsets` (B, state + 3 × labels): the task's state, then each label's
        (sorted) offset from the TCP to its grasp point, in units of `OFFSET_UNIT`. The state
        holds the same positions in the world frame, but a stage whose Seq start is off
        (Table 4's noisy poses) turns on their difference, a few centimetres, which a wrist
        camera shows as tens of pixels. In metres, beside joint angles of order one, an MLP's
        first layer barely sees them: given so, they did not help at all (BENCHMARKS.md)."""
        tcp = self.task.agent.tcp_pose.p
        offsets = [(self.grasp_point(label) - tcp) / OFFSET_UNIT
                   for label in sorted(self.task.vocabulary)]
        return torch.cat([task_obs, *(o.to(self.device) for o in offsets)], dim=-1)

    def local(self) -> torch.Tensor:
        """`obs=local` (B, 7 + 8 × labels): the state a wrist camera shows. The hand's height,
        orientation and finger opening; then, per label (sorted), whether it is within
        `local_radius` of the TCP and, where it is, its offset from the TCP (to its grasp site,
        where it has one) and its orientation; zeros where it is not. Lengths are in units of
        `OFFSET_UNIT`, as `offsets`' are. The task's `state` holds every object's absolute
        pose, so a policy from it sees the whole scene at every stage: a nut already on its peg
        across the table makes grasping the next nut look unlike grasping the first, which a
        wrist camera over the next nut never shows."""
        task = self.task
        tcp = task.agent.tcp_pose
        parts = [tcp.p[:, 2:] / OFFSET_UNIT, tcp.q,
                 task.agent.robot.get_qpos()[:, -2:] / OFFSET_UNIT]
        for label in sorted(task.vocabulary):
            pose = task.object_pose(label)
            offset = self.grasp_point(label) - tcp.p
            near = (torch.linalg.norm(offset, dim=-1, keepdim=True) < self.local_radius).float()
            parts += [near, offset * near / OFFSET_UNIT, pose.q * near]
        return torch.cat(parts, dim=-1).to(self.device)

    def _resize(self, rgb: torch.Tensor) -> torch.Tensor:
        img = rgb.to(self.device).permute(0, 3, 1, 2)
        if img.shape[-1] != self.image_size:
            img = F.interpolate(img.float(), size=(self.image_size, self.image_size),
                                mode="area").round().clamp(0, 255).to(torch.uint8)
        return img.contiguous()


class PSLEnv(TaskView):
    """Plan-Seq-Learn episodes over a ManiSkill task (see the module docstring).

    `plan` is fixed at construction (None: the task's reference plan); every region it names
    must be one of the task's labels. `conditions` is where stage conditions come from: `sim`
    (simulator truth) or `vision` (the global cameras); `sequencer` is the Sequencing module's
    config (`conf/sequencer/default.yaml`), whose `stage_params` override the task's own
    condition thresholds. A success ends the episode (`terminated`) unless
    `ignore_terminations`; then the last stage runs to its timeout, and `info["success_once"]`
    says whether the task succeeded on the way."""

    def __init__(self, env: str, plan: Sequence[tuple[str, str]] | None = None,
                 num_envs: int = 1, obs: str = "wrist", stage_horizon: int = 25,
                 termination: str = "conditions", conditions: str = "sim",
                 image_size: int = 84, global_size: int | None = None,
                 sequencer: Mapping[str, Any] | None = None,
                 condition_cfg: Mapping[str, Any] | None = None,
                 reward_mode: str = "normalized_dense", sim_backend: str = "auto",
                 render_backend: str | None = None, record_dir: str | None = None,
                 ignore_terminations: bool = False, local_radius: float = 0.2):
        if termination not in ("conditions", "timeout"):
            raise ValueError(f"termination must be conditions or timeout, got {termination!r}")
        if conditions not in ("sim", "vision"):
            raise ValueError(f"conditions must be sim or vision, got {conditions!r}")
        sequencer = dict(sequencer or {})
        cameras = conditions == "vision" or looks(sequencer)
        super().__init__(env, num_envs, obs, image_size, global_size, cameras, reward_mode,
                         sim_backend, render_backend, record_dir, ignore_terminations,
                         local_radius)
        self.termination, self.stage_horizon = termination, stage_horizon
        self._plan: Plan = tuple(tuple(step) for step in (plan or self.task.reference_plan))
        if not self._plan:
            raise ValueError("a PSL episode needs a plan with at least one stage")
        unknown = sorted({region for region, _ in self._plan} - set(self.task.vocabulary))
        if unknown:
            raise ValueError(f"the plan names {unknown}, which {self.env_id} does not have; "
                             f"its labels: {sorted(self.task.vocabulary)}")
        self.horizon = len(self._plan) * stage_horizon
        self.sequencer = Sequencer(self.task, sequencer)
        self.stages = self._stages(sequencer.get("stage_params"))
        # Every label a stage acts on: its region, or what a place carries
        self._framed = sorted({region for region, _ in self._plan}
                              | {stage.held for _, stage in self.stages if stage.held})
        checker = StageConditions({"source": conditions, **dict(condition_cfg or {})})
        if conditions == "vision":
            perceiver = self.sequencer.perceiver or Perceiver(sequencer.get("perception"),
                                                              self.device)
            self.conditions = VisionConditionSource(self.task, checker, perceiver)
        else:
            self.conditions = SimConditionSource(self.task, checker, self._framed)
        n = num_envs
        self.stage = torch.zeros(n, dtype=torch.long, device=self.device)
        self.stage_steps = torch.zeros(n, dtype=torch.long, device=self.device)
        # obs=stage: per stage, the index (in `_framed`) of its region and of what it carries
        self._region_of = torch.tensor([self._framed.index(region) for region, _ in self._plan],
                                       device=self.device)
        self._carried_of = torch.tensor(
            [self._framed.index(stage.held) if stage.held else -1 for _, stage in self.stages],
            device=self.device)

    @property
    def plan(self) -> Plan:
        """The (region, condition) stages this env runs; fixed at construction."""
        return self._plan

    def _stages(self, overrides: Mapping[str, Any] | None) -> list[tuple[str, Stage]]:
        """Each plan step as its condition sees it, with the task's thresholds under this
        run's overrides."""
        overrides = dict(overrides or {})
        unknown = set(overrides) - set(DEFAULTS)
        if unknown:
            raise KeyError(f"sequencer.stage_params names no condition: {sorted(unknown)}; "
                           f"conditions: {sorted(DEFAULTS)}")
        stages = []
        for s, (region, condition) in enumerate(self._plan):
            params = {**self.task.stage_params(region, condition),
                      **(overrides.get(condition) or {})}
            held = held_before(self._plan, s, self.task.held_at_start) if condition == "place" \
                else None
            stages.append((condition, Stage(region, held=held, params=params)))
        return stages

    def observe(self, task_obs: torch.Tensor | None = None) -> torch.Tensor:
        if self.obs_mode == "stage":
            return self.stage_state()
        return super().observe(task_obs)

    def stage_state(self) -> torch.Tensor:
        """`obs=stage` (B, 2 × dof + 7 + 7 + 8): privileged state framed by the plan, as a wrist
        camera over the stage's region frames the scene. The robot's joint positions and
        velocities and its TCP pose (as the task's state gives them); the stage's region, its
        grasp point's offset from the TCP in `OFFSET_UNIT` and its orientation; and what the
        stage carries (a place's `held_before`): 1, its offset and its orientation, or zeros.
        No other object is in it. A policy from `state_offsets` sees every object at every
        stage, and one object more than a stage needs was enough to stall CanBread's can grasp,
        which learns as Can's does once the bread's inputs are dropped (BENCHMARKS.md). Stages
        of one kind look alike here (a grasp of the can, a grasp of the bread), so the one
        policy the paper trains for every stage can share what it learns across them."""
        task = self.task
        tcp = task.agent.tcp_pose
        robot = task.agent.robot
        framed = []
        for label in self._framed:  # (L, B, 7): each label's offset and orientation
            offset = (self.grasp_point(label) - tcp.p) / OFFSET_UNIT
            framed.append(torch.cat([offset, task.object_pose(label).q], dim=-1))
        framed = torch.stack(framed).to(self.device)
        stage = self.stage.clamp(max=len(self._plan) - 1)  # past the last: its last frame
        envs = torch.arange(self.num_envs, device=self.device)
        region = framed[self._region_of[stage], envs]
        carried = self._carried_of[stage]
        has = (carried >= 0).float().unsqueeze(-1)
        held = framed[carried.clamp(min=0), envs] * has
        parts = [robot.get_qpos(), robot.get_qvel(), tcp.p, tcp.q]
        return torch.cat([*(x.to(self.device) for x in parts), region, has, held], dim=-1)

    # ------------------------------------------------------------ gym-like API
    def reset(self, seed: int | list[int] | None = None,
              env_idx: torch.Tensor | None = None) -> tuple[torch.Tensor, dict]:
        idx = self._reset_task(seed, env_idx)
        self.stage[idx] = 0
        self.stage_steps[idx] = 0
        info = self._sequence(idx)  # before observing: the first frame is the first stage's
        return self.observe(), info

    def step(self, action) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        task_obs, reward, success = self._step_task(action)
        terminated = self._terminated(success)
        self.stage_steps += 1
        info: dict[str, Any] = {"success": success, "success_once": self.success_once.clone(),
                                "mp_time": 0.0, "stage": self.stage.clone()}
        checked = self.termination == "conditions"
        met = self.conditions.met(self.stage, self.stages) if checked else torch.zeros_like(success)
        timeout = self.stage_steps >= self.stage_horizon
        # After the last stage's condition there is nowhere to sequence to: the policy keeps
        # acting (e.g. lifting what it grasped) until the episode ends or the stage times out.
        last = self.stage == len(self._plan) - 1
        advance = ((met & ~last) | timeout) & ~terminated
        self.stage += advance  # arithmetic, not masked writes: a step's bookkeeping stays cheap
        self.stage_steps *= ~advance
        finished = self.stage >= len(self._plan)
        truncated = finished & ~terminated
        moving = advance & ~finished
        info["stage_timeout"] = timeout & ~met
        if checked:  # under the timeout ablation no condition is checked, so none is reported
            info["condition_met"] = met
        if moving.any():  # the arm moved: the step's observation is stale
            info |= self._sequence(moving.nonzero().squeeze(1))
            task_obs = None
        return self.observe(task_obs), reward, terminated, truncated, info

    # -------------------------------------------------------------- sequencing
    def _sequence(self, idx: torch.Tensor) -> dict[str, Any]:
        """Move envs `idx` to the start of their current stage; their stage conditions
        restart from there."""
        info: dict[str, Any] = {"mp_time": 0.0, "sequence_failed": 0}
        for s in torch.unique(self.stage[idx]).tolist():
            group = idx[self.stage[idx] == s]
            region, condition = self._plan[s]
            outcome = self.sequencer.move_to(region, condition, group,
                                             held=held_before(self._plan, s,
                                                              self.task.held_at_start))
            info["mp_time"] += outcome.seconds
            info["sequence_failed"] += int((~outcome.reached).sum())
        self.conditions.restart(idx, self.stage, self.stages)
        return info


class E2EEnv(TaskView):
    """The paper's E2E baseline: the policy acts on the task for its whole horizon (the
    registry's `max_episode_steps`, or `horizon`), with no plan and no sequencing."""

    def __init__(self, env: str, num_envs: int = 1, obs: str = "global",
                 horizon: int | None = None, image_size: int = 84,
                 global_size: int | None = None, reward_mode: str = "normalized_dense",
                 sim_backend: str = "auto", render_backend: str | None = None,
                 record_dir: str | None = None, ignore_terminations: bool = False,
                 local_radius: float = 0.2):
        if obs == "stage":
            raise ValueError("obs=stage frames a plan's stages, and E2E has none; its "
                             "privileged observations: "
                             + ", ".join(o for o in STATE_OBS if o != "stage"))
        super().__init__(env, num_envs, obs, image_size, global_size, False, reward_mode,
                         sim_backend, render_backend, record_dir, ignore_terminations,
                         local_radius)
        self.horizon = horizon or gym.spec(self.env_id).max_episode_steps or 200
        self.elapsed = torch.zeros(num_envs, dtype=torch.long, device=self.device)

    def reset(self, seed: int | list[int] | None = None,
              env_idx: torch.Tensor | None = None) -> tuple[torch.Tensor, dict]:
        self.elapsed[self._reset_task(seed, env_idx)] = 0
        return self.observe(), {"mp_time": 0.0}

    def step(self, action) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        task_obs, reward, success = self._step_task(action)
        terminated = self._terminated(success)
        self.elapsed += 1
        truncated = (self.elapsed >= self.horizon) & ~terminated
        return self.observe(task_obs), reward, terminated, truncated, {
            "success": success, "success_once": self.success_once.clone(), "mp_time": 0.0}
