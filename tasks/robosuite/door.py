"""Robosuite's Door (with its latch): turn the lever handle, then pull the door open."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import sapien
import torch
from mani_skill.utils.geometry.rotation_conversions import quaternion_to_matrix
from mani_skill.utils.structs import Articulation, Link
from mani_skill.utils.structs.pose import Pose

from ..base import PSLTaskEnv, register, render_material, yaw_quaternions
from ..oracle import CLOSED, OPEN, Oracle, axis_rotation
from .common import ROBOSUITE_DX, staged_reach

DARK_WOOD = (0.36, 0.22, 0.12, 1.0)
FRAME_WHITE = (0.92, 0.92, 0.9, 1.0)
BRASS = (0.85, 0.7, 0.3, 1.0)

# Joint frames: SAPIEN revolute joints turn about their frame's x axis.
_X_TO_Z = [math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0]
_X_TO_MINUS_Y = [math.cos(-math.pi / 4), 0.0, 0.0, math.sin(-math.pi / 4)]
_CYLINDER_ALONG_Y = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]
_CYLINDER_ALONG_Z = [math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0]


@register("Door-v1", max_episode_steps=300)
class DoorEnv(PSLTaskEnv):
    """**Task Description:**
    Robosuite's Door with `use_latch=True` on ManiSkill: a door hangs in a frame on a vertical
    hinge; a lever handle on a latch joint holds it shut until the lever is turned, then the door
    can be pulled open.

    The door object is robosuite's `door_lock.xml` rebuilt as one articulation (fixed frame →
    revolute hinge → revolute latch). Its frame D has u along the door (the hinge post at
    u = -0.255, the latch post at u = +0.255), n the door normal pointing to the handle side and
    z up from the table: posts r 3 cm, 0.6 m tall; the panel 0.44 × 0.04 × 0.58 m; the lever
    (15 × 3 × 4 cm) 10 cm out on the handle side, 0.275 m up, pivoting at u = 0.175 and
    reaching toward the hinge. The latch is physical, as in robosuite: a bolt behind the door
    catches on the latch-side post, so the hinge stops at ≈ 0.02 rad until the lever has turned
    past ≈ 0.8 rad (down or up; measured in this simulator) and the bolt rides clear of the post;
    a weak spring (robosuite's stiffness 1) returns the lever.

    **Randomizations:**
    - robosuite's placement: the door's root in x ∈ [0.07, 0.09], y ∈ [-0.01, 0.01] around its
      table offset (-0.2, -0.35) (shifted into ManiSkill's frame), yaw -π/2 + [-0.25, 0] about
      that root, i.e. D's yaw in [-0.25, 0]; the handle faces the robot's centre line
    - hinge and latch start closed

    **Success Conditions:**
    - the hinge has opened past 0.3 rad (robosuite's `_check_success`)
    """

    paper_name = "RS-Door"
    suite = "robosuite"
    description = "open the door."
    reference_plan = (("door handle", "grasp"),)
    labels = ("door handle", "door")
    paper_reply = "[(“door handle”, “grasp”)]"

    root_xy_range: ClassVar[tuple[tuple[float, float], tuple[float, float]]] = (
        (-0.2 + 0.07 + ROBOSUITE_DX, -0.35 - 0.01), (-0.2 + 0.09 + ROBOSUITE_DX, -0.35 + 0.01))
    yaw_range: ClassVar[tuple[float, float]] = (-0.25, 0.0)

    grasp_offset = 0.1
    grasp_part = "handle"
    approach = {"door handle": (math.sin(-0.125), -math.cos(-0.125), 0.0)}
    closes_vertically = ("door handle",)
    """The Seq reaches the lever from the front, into the door along its normal at the middle
    of the yaw range, 10 cm short of the lever's grasp point, the fingers closing over and
    under it, as the oracle grasps it. Top-down it cannot be held: the hand is 20 cm across
    its closing axis and the lever stands 8 cm off the panel, so a hand closing across the
    lever meets the panel, and one closing along it spans the lever's length."""
    root_to_frame: ClassVar[float] = 0.08  # robosuite's frame body sits 8 cm from its root
    post_u: ClassVar[float] = 0.255
    post_radius: ClassVar[float] = 0.03
    post_half_height: ClassVar[float] = 0.3
    panel_half: ClassVar[tuple[float, float, float]] = (0.22, 0.02, 0.29)
    panel_z: ClassVar[float] = 0.3
    pivot: ClassVar[tuple[float, float, float]] = (0.175, 0.0, -0.025)  # in the panel frame
    lever_half: ClassVar[tuple[float, float, float]] = (0.075, 0.015, 0.02)
    lever_offset: ClassVar[tuple[float, float, float]] = (-0.075, 0.10, 0.0)  # from the pivot
    lever_grasp: ClassVar[tuple[float, float, float]] = (-0.11, 0.10, 0.0)  # on the lever
    hinge_limits: ClassVar[tuple[float, float]] = (0.0, 0.4)
    latch_limits: ClassVar[tuple[float, float]] = (-1.57, 1.57)
    hinge_damping: ClassVar[float] = 0.1
    latch_stiffness: ClassVar[float] = 1.0
    latch_friction: ClassVar[float] = 0.1
    open_threshold: ClassVar[float] = 0.3

    global_camera_eyes = {"global_left": (0.45, 0.55, 0.75), "global_right": (0.5, -0.15, 0.9)}
    global_camera_target = (-0.2, -0.2, 0.2)
    # The handle is long and thin and each camera sees a different end: at 128 px its points lie
    # ~1 cm apart, sparser than the 5 mm voxels, and the outlier test trimmed the ends (up to
    # 4.7 cm of error); at 256 px they are as dense as the voxels (max 1.1 cm over 50 seeds).
    global_camera_size = 256

    def condition_params(self):
        """A held latch lever turns with the wrist; it never rises: the grasp needs no rise."""
        return {"grasp": {"min_rise": None}}

    # ---------------------------------------------------------------- build
    def _load_objects(self):
        builder = self.scene.create_articulation_builder()
        frame = builder.create_link_builder()
        frame.set_name("frame")
        white = render_material(FRAME_WHITE)
        for u in (-self.post_u, self.post_u):
            pose = sapien.Pose([u, 0, self.post_half_height], _CYLINDER_ALONG_Z)
            frame.add_cylinder_collision(pose, self.post_radius, self.post_half_height)
            frame.add_cylinder_visual(pose, self.post_radius, self.post_half_height, white)

        panel = builder.create_link_builder(frame)
        panel.set_name("door")
        panel.set_joint_name("hinge")
        hinge = [-self.post_u, 0.0, 0.0]
        panel.set_joint_properties(
            "revolute", limits=[list(self.hinge_limits)],
            pose_in_parent=sapien.Pose([hinge[0], 0, self.panel_z], _X_TO_Z),
            pose_in_child=sapien.Pose(hinge, _X_TO_Z), damping=self.hinge_damping)
        panel.add_box_collision(half_size=self.panel_half, density=240)  # ≈ robosuite's 2.4 kg
        panel.add_box_visual(half_size=self.panel_half, material=render_material(DARK_WOOD))

        handle = builder.create_link_builder(panel)
        handle.set_name("handle")
        handle.set_joint_name("latch")
        handle.set_joint_properties(
            "revolute", limits=[list(self.latch_limits)],
            pose_in_parent=sapien.Pose(list(self.pivot), _X_TO_MINUS_Y),
            pose_in_child=sapien.Pose([0, 0, 0], _X_TO_MINUS_Y))
        brass = render_material(BRASS)
        for kind, pose, size in (
            # robosuite's handle_base (through the door), lever, latch bolt and bolt tip
            ("cylinder", sapien.Pose([0, 0.03125, 0], _CYLINDER_ALONG_Y), (0.025, 0.09375)),
            ("box", sapien.Pose(list(self.lever_offset)), self.lever_half),
            ("box", sapien.Pose([0.03125, -0.05, 0]), (0.03125, 0.0125, 0.025)),
            ("cylinder", sapien.Pose([0.0625, -0.05, 0], _CYLINDER_ALONG_Y), (0.025, 0.0125)),
        ):
            if kind == "box":
                handle.add_box_collision(pose, size, density=200)
                handle.add_box_visual(pose, size, brass)
            else:
                handle.add_cylinder_collision(pose, *size, density=200)
                handle.add_cylinder_visual(pose, *size, brass)

        builder.initial_pose = sapien.Pose([*self._nominal_frame_xy(), 0])
        self.door: Articulation = builder.build(name="door", fix_root_link=True)
        self.hinge = self.door.joints_map["hinge"]
        self.latch = self.door.joints_map["latch"]
        self.latch.set_drive_properties(stiffness=self.latch_stiffness, damping=0.0)
        self.latch.set_friction(self.latch_friction)
        self.hinge.set_friction(0.0)
        self.frame_link: Link = self.door.links_map["frame"]
        self.panel_link: Link = self.door.links_map["door"]
        self.handle_link: Link = self.door.links_map["handle"]
        return {"door handle": [self.handle_link], "door": [self.panel_link, self.frame_link]}

    def _nominal_frame_xy(self) -> tuple[float, float]:
        (x0, y0), (x1, y1) = self.root_xy_range
        return (x0 + x1) / 2 - self.root_to_frame, (y0 + y1) / 2

    def _initialize_objects(self, env_idx: torch.Tensor):
        b = len(env_idx)
        root = self._uniform(b, *self.root_xy_range)
        yaw = self._uniform(b, self.yaw_range[0], self.yaw_range[1])
        xyz = torch.zeros((b, 3))
        xyz[:, 0] = root[:, 0] - self.root_to_frame * torch.cos(yaw)
        xyz[:, 1] = root[:, 1] - self.root_to_frame * torch.sin(yaw)
        self.door.set_pose(Pose.create_from_pq(xyz, yaw_quaternions(yaw)))
        zeros = torch.zeros((b, self.door.max_dof))
        self.door.set_qpos(zeros)
        self.door.set_qvel(zeros)

    # ------------------------------------------------------------ privileged
    @property
    def hinge_qpos(self) -> torch.Tensor:
        return self.hinge.qpos

    @property
    def handle_qpos(self) -> torch.Tensor:
        return self.latch.qpos

    def handle_grasp_position(self) -> torch.Tensor:
        """World point on the lever where a grasp closes (robosuite's handle site, moved in)."""
        offset = Pose.create_from_pq(torch.tensor([self.lever_grasp], device=self.device))
        return (self.handle_link.pose * offset).p

    def grasp_site(self, label: str) -> torch.Tensor | None:
        return self.handle_grasp_position() if label == "door handle" else None

    def hinge_axis_point(self) -> torch.Tensor:
        """A world point on the hinge axis (the axis is the frame's z)."""
        offset = Pose.create_from_pq(torch.tensor([[-self.post_u, 0.0, 0.0]], device=self.device))
        return (self.frame_link.pose * offset).p

    def _get_obs_extra(self, info: dict):
        obs = super()._get_obs_extra(info)
        if "state" in self.obs_mode:
            obs["door_qpos"] = self.door.get_qpos()
        return obs

    # --------------------------------------------------------------- success
    def evaluate(self):
        return {
            "handle_grasped": self.agent.is_grasping(self.handle_link),
            "handle_qpos": self.handle_qpos,
            "hinge_qpos": self.hinge_qpos,
            "success": self.hinge_qpos > self.open_threshold,
        }

    def compute_dense_reward(self, obs, action, info):
        """robosuite's, 1 when open, else reach 0.25 (1 - tanh 10d) + 0.25 |handle| / (π/2),
        d measured to the lever's grasp point; plus 0.4 in proportion to the door's swing
        towards success's 0.3 rad. robosuite's pays nothing between a free latch and an open
        door: a learner that turned the lever to its stop was paid the same for a door
        swung 0.08 rad as for one left shut, and never pulled it open in 25 steps."""
        dist = torch.linalg.norm(self.agent.tcp_pose.p - self.handle_grasp_position(), dim=-1)
        turned = (0.25 * info["handle_qpos"].abs() / (0.5 * np.pi)).clamp(max=0.25)
        swung = 0.4 * (info["hinge_qpos"] / self.open_threshold).clamp(0, 1)
        reward = staged_reach(dist, 0.25) + turned + swung
        return torch.where(info["success"], torch.ones_like(reward), reward)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info)


class DoorOracle(Oracle):
    """Grasp the lever from the handle side, roll the wrist to turn it past the latch, then pull
    the door round its hinge, the grasp riding on the door."""

    solves = (DoorEnv,)
    standoff: ClassVar[float] = 0.08  # pre-grasp distance out from the lever along the normal
    turn_angle: ClassVar[float] = 1.2  # rad; the latch frees the door past ≈ 0.8
    open_angle: ClassVar[float] = 0.38  # rad; robosuite's success is 0.3, its limit 0.4
    turn_step: ClassVar[float] = 0.04
    pull_step: ClassVar[float] = 0.012

    def solve(self):
        task = self.task
        frame = quaternion_to_matrix(task.frame_link.pose.q)[0].cpu().numpy()
        normal, up = frame[:, 1], frame[:, 2]
        # Point into the door, fingers below and above the lever; with the closing axis down the
        # wrist's last joint has room for the roll that turns the lever.
        approach, closing = -normal, -up
        rot = np.stack([np.cross(closing, approach), closing, approach], axis=1)
        grasp = task.handle_grasp_position()[0].cpu().numpy()
        self.move(grasp + self.standoff * normal, rot, OPEN)
        self.move(grasp, rot, OPEN, settle=8)
        self.grip(grasp, rot, CLOSED)

        # Turn the lever down: positive latch angle is about -normal through the pivot.
        pivot = task.handle_link.pose.p[0].cpu().numpy()
        pos, r = grasp, rot
        for angle in np.arange(1, math.ceil(self.turn_angle / self.turn_step) + 1) * self.turn_step:
            turn = axis_rotation(-normal, min(angle, self.turn_angle))
            pos, r = pivot + turn @ (grasp - pivot), turn @ rot
            self.step(pos, r, CLOSED)
        self.grip(pos, r, CLOSED, steps=6)

        # Pull: the grasp turns with the door about the hinge (the frame's z axis).
        hinge = task.hinge_axis_point()[0].cpu().numpy()
        turned_pos, turned_rot = pos, r
        for angle in np.arange(1, math.ceil(self.open_angle / self.pull_step) + 1) * self.pull_step:
            swing = axis_rotation(up, min(angle, self.open_angle))
            self.step(hinge + swing @ (turned_pos - hinge), swing @ turned_rot, CLOSED)
        self.grip(hinge + swing @ (turned_pos - hinge), swing @ turned_rot, CLOSED, steps=6)
