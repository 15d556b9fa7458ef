"""The base every PSL task derives from: a ManiSkill `BaseEnv` with what Plan-Seq-Learn needs.

- a Panda with a wrist camera (`panda_wristcam`) on ManiSkill's table scene;
- two calibrated global RGB-D cameras (`global_left`, `global_right`) that together see the whole
  workspace, since the paper uses two views to avoid occlusion, plus the human render camera;
- a vocabulary from the text labels the paper's plans use to the actors/links they name, so a
  planner can reject hallucinated regions and a segmenter can pick the right ids;
- what anyone needs to know about the task, as class attributes of the task itself: its paper
  name and other names, description and reference plan (the paper's Appendix F), its labels,
  how its objects are approached (grasp and place heights, grasp part), the thresholds that
  say when one of its stages is done (derived from its own geometry) and its scripted oracle;
- privileged truth (object poses, grasp state) for oracle scripts and simulator-truth checks.

A new task is one file: a subclass that sets these and `@register`s itself. Nothing here knows
about PSL itself: these are ordinary ManiSkill tasks.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
import sapien
import torch
from mani_skill.agents.controllers import PDEEPoseControllerConfig
from mani_skill.agents.robots import Panda
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs import Actor, Link
from mani_skill.utils.structs.pose import Pose

Entity = Actor | Link
Plan = tuple[tuple[str, str], ...]

GRIPPER = 6  # the gripper's place in a Panda end-effector action, after xyz and the rotation
OPEN, CLOSED = 1.0, -1.0  # its command (ManiSkill's normalized pd_joint_pos gripper)


def set_hand_turn_per_step(agent: Panda, radians: float) -> None:
    """Make a unit rotation action of the agent's delta end-effector controllers command
    `radians`. ManiSkill scales the (norm-clipped) rotation action by its config's `rot_lower`
    at every step, so the built controller takes the new bound as it is."""
    for controller in agent.controllers.values():
        for part in getattr(controller, "controllers", {"": controller}).values():
            config = part.config
            if isinstance(config, PDEEPoseControllerConfig) and config.use_delta:
                config.rot_lower, config.rot_upper = -radians, radians
                part._initialize_action_space()  # its unnormalised bounds, kept consistent
                part._clip_and_scale_action_space()


class PSLTaskEnv(BaseEnv):
    """A tabletop task with a Panda, a wrist camera and two global RGB-D cameras."""

    SUPPORTED_ROBOTS: ClassVar[list[str]] = ["panda_wristcam", "panda"]
    agent: Panda

    # ------------------------------------------------ what the task is (the paper's Appendix F)
    paper_name: ClassVar[str]
    """The paper's name (`RS-NutAssembly`); with the registry id, its short form and `aliases`,
    what `env=` accepts."""
    aliases: ClassVar[tuple[str, ...]] = ()
    suite: ClassVar[str] = ""
    description: ClassVar[str]
    """The paper's task description, the Planning module's input."""
    reference_plan: ClassVar[Plan]
    """The paper's GPT-4 plan: (region, condition) stages."""
    labels: ClassVar[tuple[str, ...]]
    """Text labels of the scene: what a plan may name (its regions plus other scene objects);
    `_load_objects` must build an entity for each."""
    paper_reply: ClassVar[str | None] = None
    """GPT-4's reply as the paper's Appendix F typesets it (curly, sometimes mismatched quotes):
    the planner's `paper` backend replays it through the parser."""

    # ------------------------------------------------ how its objects are approached
    grasp_offset: ClassVar[float] = 0.03
    """Height (m) of a top-down TCP above the point where a grasp closes, to start from."""
    place_offset: ClassVar[float] = 0.125
    """Height (m) of the TCP above a place target (the official PSL code's 0.125)."""
    approach: ClassVar[dict[str, tuple[float, float, float]]] = {}
    """Labels a stage reaches other than top-down, with the horizontal world direction the TCP
    then points along (a wall cabinet's handle, beyond a top-down reach, from the front): the
    TCP stops `grasp_offset` short of the part, fingers closing horizontally."""
    closes_vertically: ClassVar[tuple[str, ...]] = ()
    """Labels of `approach` whose fingers close downwards, across a horizontal bar (the Door's
    lever), not across a vertical one."""
    grasp_part: ClassVar[str] = "centre"
    """Where a grasp closes: `centre` (over the object) or `handle` (the narrow end of its
    points; see `grasp_site` for the privileged one)."""
    held_at_start: ClassVar[str | None] = None
    """The label of an object the episode starts with in the hand (already grasped at reset):
    what a first-stage place carries when no grasp came before it."""
    oracle: ClassVar[type | None] = None
    """The privileged scripted solution (a `tasks.oracle.Oracle` subclass) proving the task
    solvable."""

    # Where the global cameras look from; both aim at the workspace centre. Left/right are seen
    # from the robot. Subclasses move them when their workspace differs.
    global_camera_eyes: ClassVar[dict[str, tuple[float, float, float]]] = {
        "global_left": (0.45, 0.6, 0.6),
        "global_right": (0.45, -0.6, 0.6),
    }
    global_camera_target: ClassVar[tuple[float, float, float]] = (-0.05, 0.0, 0.05)
    global_camera_size: ClassVar[int] = 128
    global_camera_fov: ClassVar[float] = 1.0
    robot_base: ClassVar[tuple[float, float, float]] = (-0.615, 0.0, 0.0)
    hand_turn_per_step: ClassVar[float | None] = None
    """The turn (rad) a unit rotation action commands in `pd_ee_delta_pose`; None keeps the
    Panda's 0.1. The hand follows some 35–40 % of a command within its step, so at 0.1 a turn of
    0.6 rad takes some 18 of a stage's 25 steps; the paper's robosuite OSC allowed 0.5."""
    episode_buffers: ClassVar[tuple[str, ...]] = ()
    """Per-env tensors a task keeps from step to step of an episode (a latch, a running sum),
    named here so that `get_state_dict` / `set_state_dict` carry them with the simulator's
    state; `_reset_episode_buffer` zeroes them at a reset."""
    obs_reads_info: ClassVar[bool] = False
    """Whether `_get_obs_extra` reads `info` (evaluate's results). None of ours do, so an
    observation re-read between steps skips `evaluate` and its contact queries."""
    gripper_away_distance: ClassVar[float] = math.atanh(0.4) / 10
    """A place counts only once the TCP is this far (m) from the released object's origin:
    robosuite's `r_reach < 0.6` with `r_reach = 1 - tanh(10 d)` (PickPlace `objects_in_bins`,
    NutAssembly `_check_success`), d > 4.24 cm."""

    def __init__(self, *args, robot_uids="panda_wristcam", robot_init_qpos_noise=0.02, **kwargs):
        self.robot_init_qpos_noise = robot_init_qpos_noise
        # The paper's policies act in end-effector space (robosuite's OSC delta pose).
        kwargs.setdefault("control_mode", "pd_ee_delta_pose")
        self._vocabulary: dict[str, list[Entity]] = {}
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    # ---------------------------------------------------------------- metadata
    @classmethod
    def spec_id(cls) -> str:
        """The registry id this class was registered under."""
        return cls._registered_id  # set by `register`

    def condition_params(self) -> dict[str, dict[str, Any]]:
        """Thresholds of this task's stage conditions ({condition: params}, e.g. a bin
        compartment's extent for `place`) over the generic defaults, derived from the task's
        geometry; none by default."""
        return {}

    def stage_params(self, region: str, condition: str) -> dict[str, Any]:
        """Thresholds of the stage acting on `region` with `condition`: the condition's
        `condition_params` unless the task tells its stages apart (a kitchen chain's turns
        of knobs with different goals)."""
        return self.condition_params().get(condition, {})

    @property
    def vocabulary(self) -> dict[str, list[Entity]]:
        """Label → the actors/links it names, for every label in the scene."""
        return self._vocabulary

    def segmentation_ids(self, label: str) -> list[int]:
        """Segmentation ids (ManiSkill `per_scene_id`) of everything a label names."""
        try:
            entities = self._vocabulary[label]
        except KeyError:
            raise KeyError(f"{label!r} is not in this scene; labels: {sorted(self._vocabulary)}"
                           ) from None
        return sorted({int(e.per_scene_id[0]) for e in entities})

    def robot_segmentation_ids(self) -> list[int]:
        return sorted(int(link.per_scene_id[0]) for link in self.agent.robot.links)

    # ------------------------------------------------------------- privileged
    def object_pose(self, label: str) -> Pose:
        """Simulator pose of the first entity a label names (privileged truth)."""
        return self._vocabulary[label][0].pose

    def grasp_site(self, label: str) -> torch.Tensor | None:
        """World position (B, 3) where a top-down grasp of `label` should close, for objects
        held by a part (a nut by its handle); None: over the object's centre."""
        return None

    def is_grasped(self, label: str) -> torch.Tensor:
        return self.agent.is_grasping(self._vocabulary[label][0])

    def gripper_away(self, actor: Actor, grasped: torch.Tensor | None = None) -> torch.Tensor:
        """True where the robot has let go of `actor` and moved its TCP clear of it. `grasped`:
        `agent.is_grasping(actor)` where the caller has it already (its contact queries are the
        costliest part of a success check)."""
        if grasped is None:
            grasped = self.agent.is_grasping(actor)
        far = torch.linalg.norm(self.agent.tcp_pose.p - actor.pose.p, dim=-1)
        return ~grasped & (far > self.gripper_away_distance)

    # ---------------------------------------------------------------- scene
    @property
    def _default_sensor_configs(self):
        size, fov = self.global_camera_size, self.global_camera_fov
        return [
            CameraConfig(uid, sapien_utils.look_at(eye, self.global_camera_target),
                         size, size, fov, 0.01, 10)
            for uid, eye in self.global_camera_eyes.items()
        ]

    @property
    def _default_human_render_camera_configs(self):
        pose = sapien_utils.look_at([0.6, 0.7, 0.6], [-0.1, 0.0, 0.1])
        return CameraConfig("render_camera", pose, 512, 512, 1, 0.01, 100)

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=list(self.robot_base)))
        if self.hand_turn_per_step is not None:
            set_hand_turn_per_step(self.agent, self.hand_turn_per_step)

    def _load_scene(self, options: dict):
        self.table_scene = TableSceneBuilder(self, robot_init_qpos_noise=self.robot_init_qpos_noise)
        self.table_scene.build()
        self._vocabulary = self._load_objects()
        missing = set(self.labels) - set(self._vocabulary)
        assert not missing, f"{type(self).__name__} builds no entity for labels {missing}"

    def _load_objects(self) -> dict[str, list[Entity]]:
        """Build the task's objects; return label → entities."""
        raise NotImplementedError

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)
            self._initialize_objects(env_idx)

    def _initialize_objects(self, env_idx: torch.Tensor):
        raise NotImplementedError

    def _reset_episode_buffer(self, name: str, env_idx: torch.Tensor, *shape: int,
                              dtype: torch.dtype = torch.float32) -> None:
        """Zero the episode buffer `name` (num_envs, *shape) for `env_idx`, made on first use."""
        buffer = getattr(self, name, None)
        if buffer is None or buffer.shape != (self.num_envs, *shape):
            buffer = torch.zeros((self.num_envs, *shape), dtype=dtype, device=self.device)
            setattr(self, name, buffer)
        buffer[env_idx] = 0

    def get_state_dict(self):
        state = super().get_state_dict()
        if self.episode_buffers:  # as floats: ManiSkill's get_state concatenates the dict
            state["task"] = {name: getattr(self, name).clone().float()
                             for name in self.episode_buffers}
        return state

    def set_state_dict(self, state: dict, env_idx: torch.Tensor | None = None):
        state = dict(state)
        task = state.pop("task", {})
        super().set_state_dict(state, env_idx)
        for name, value in task.items():
            buffer = getattr(self, name)
            value = value.to(self.device, buffer.dtype)
            if env_idx is None:
                buffer[:] = value
            else:
                buffer[env_idx] = value[env_idx] if len(value) == self.num_envs else value

    def _get_obs_extra(self, info: dict):
        obs = dict(tcp_pose=self.agent.tcp_pose.raw_pose)
        if "state" in self.obs_mode:  # privileged object poses, for state-based agents only
            for label, entities in sorted(self._vocabulary.items()):
                obs[label.replace(" ", "_") + "_pose"] = entities[0].pose.raw_pose
        return obs

    # -------------------------------------------------------------- helpers
    def _uniform(self, n: int, low, high) -> torch.Tensor:
        low = torch.as_tensor(low, dtype=torch.float32)
        high = torch.as_tensor(high, dtype=torch.float32)
        return low + (high - low) * torch.rand((n, *low.shape))


def register(env_id: str, max_episode_steps: int):
    """`register_env` that also records the id on the class, for `tasks.names.resolve`; the
    class must say what it is (`paper_name`, `description`, `reference_plan`, `labels`)."""
    from mani_skill.utils.registration import register_env

    def wrap(cls):
        missing = [a for a in ("paper_name", "description", "reference_plan", "labels")
                   if not hasattr(cls, a)]
        if missing:
            raise TypeError(f"{cls.__name__} must set {', '.join(missing)}")
        unknown = {region for region, _ in cls.reference_plan} - set(cls.labels)
        if unknown:
            raise TypeError(f"{cls.__name__}'s reference plan names {sorted(unknown)}, "
                            f"which are not among its labels")
        cls._registered_id = env_id
        return register_env(env_id, max_episode_steps=max_episode_steps)(cls)

    return wrap


def yaw_quaternions(yaw: torch.Tensor) -> torch.Tensor:
    """wxyz quaternions of rotations about +z."""
    half = yaw / 2
    zeros = torch.zeros_like(half)
    return torch.stack([torch.cos(half), zeros, zeros, torch.sin(half)], dim=-1)


def quaternion_yaw(q: torch.Tensor) -> torch.Tensor:
    """Yaw (rotation about +z) of wxyz quaternions."""
    w, x, y, z = q.unbind(-1)
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def render_material(rgba) -> sapien.render.RenderMaterial:
    return sapien.render.RenderMaterial(base_color=list(rgba), roughness=0.5, metallic=0.0)


def np_pose(p, yaw: float = 0.0) -> sapien.Pose:
    return sapien.Pose(p=list(p), q=[np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
