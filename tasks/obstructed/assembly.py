"""MoPA's obstructed Assembly: a table leg, already in the hand, into the one empty hole of an
upturned table top whose other three legs stand in the way."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import sapien
import torch
from mani_skill.utils.structs.pose import Pose

from ..base import PSLTaskEnv, register, render_material
from ..oracle import CLOSED, Oracle

WOOD = (0.82, 0.71, 0.55, 1.0)  # MoPA's furniture colour
SOCKET = (0.55, 0.4, 0.25, 1.0)
LEG = (0.72, 0.55, 0.35, 1.0)


@register("ObstructedAssembly-v1", max_episode_steps=200)
class ObstructedAssemblyEnv(PSLTaskEnv):
    """**Task Description:**
    MoPA-RL's obstructed Assembly (`SawyerAssemblyObstacleEnv`) on ManiSkill: a toy table lies
    upside down on the table with three of its legs standing up in their holes at three corners;
    the fourth leg starts in the Panda's hand, hanging head down, on the far side of a standing
    leg from the empty hole. Bring it over the empty hole and put its head in. The standing legs
    are the obstacles: a straight joint-space move from the start to over the hole sweeps the
    held leg through the standing leg between them (tests/test_obstructed_push_assembly.py);
    the arm has to lift the leg over it or go around.

    MoPA's scene (`sawyer_assembly_obstacle.xml`): a 0.4 m table top with a 2.8 cm rim, a hole at
    each corner 0.225 m from its centre, each a square socket of 3 cm-thick boxes 6 cm tall with
    6 mm of play around a leg (r ≈ 2.2 cm at its head); three legs in their holes, 0.66 m long;
    the fourth, the same leg, held in the gripper (welded to it); success when the leg's head is
    within 2.5 cm of the hole's bottom (MoPA's code; REFERENCE.md rounds it to 4 cm, which would
    count a head level with the socket's rim as in).

    Scaled to the Panda (each where it must be):
    - the table top is 0.30 m square, 2 cm thick, its holes 0.10 m from its centre along each
      axis, the legs 0.20 m long, r = 2 cm: the Panda's shorter arm carries a 0.66 m leg
      neither over its neighbours nor down into a hole within reach (a held leg's head hangs
      0.16 m below the TCP here);
    - the leg is grasped by the Panda, 4 cm below its top, not welded: the episode starts with
      the fingers squeezing it (a few physics steps at reset settle the grip, so ManiSkill's
      contact test, and the PSL sequencer's held logic, see it held from the first
      observation); `held_at_start` names it;
    - the sockets' walls are 2 cm thick (MoPA's 3 cm) so four fit on the smaller top; their
      6 cm height and 6 mm play are MoPA's;
    - the table top is kinematic (MoPA's is a free body the arm can shove).

    **Randomizations:**
    - the table top's xy within ±2 cm of its spot (MoPA's does not move; ManiSkill's objects do)
    - the arm's start joints, by ManiSkill's `robot_init_qpos_noise` (MoPA: ±0.02 rad Gaussian),
      so the held leg's start varies with them

    **Success Conditions:**
    - the held leg's head within 2.5 cm (3-D) of the empty hole's bottom (MoPA's), i.e. inside
      the socket, down to its floor; the leg need not be let go of (MoPA's is welded)
    """

    paper_name = "OS-Assembly"
    aliases = ("ObstructedAssembly", "OS-ObstructedAssembly")
    suite = "obstructed"
    description = "move the table leg, which is already in your hand, into the empty hole."
    reference_plan = (("empty hole", "place"),)
    labels = ("empty hole", "table leg", "table top")
    paper_reply = "[(“empty hole’, “place”)]"
    held_at_start = "table leg"
    place_offset = 0.21
    """TCP over the empty socket's centre for the place: the held leg's head 2 cm above the
    socket's rim, where the learner takes over to put it in (the default 0.125 would plan the
    head straight down into the hole)."""

    top_xy: ClassVar[tuple[float, float]] = (-0.05, -0.10)
    top_half: ClassVar[float] = 0.15
    top_thickness: ClassVar[float] = 0.02
    hole_offset: ClassVar[float] = 0.10
    """Each hole's centre from the top's centre, along x and along y."""
    empty_corner: ClassVar[tuple[int, int]] = (1, -1)
    """Which corner's hole is empty (signs of x, y): the far right one, a standing leg between
    it and the start on the left."""
    socket_height: ClassVar[float] = 0.06
    socket_play: ClassVar[float] = 0.006
    socket_wall: ClassVar[float] = 0.02
    leg_radius: ClassVar[float] = 0.02
    leg_half_length: ClassVar[float] = 0.10
    grip_below_top: ClassVar[float] = 0.04
    leg_density: ClassVar[float] = 200.0
    leg_friction: ClassVar[float] = 1.5
    success_radius: ClassVar[float] = 0.025
    top_half_range: ClassVar[float] = 0.02
    settle_steps: ClassVar[int] = 10
    start_qpos: ClassVar[tuple[float, ...]] = (0.23, 0.511, 0.076, -1.526, -0.042, 2.035, -0.47)
    """Arm joints with the TCP top down at (0.05, 0.20, 0.26): the held leg's head 10 cm above
    the table, left of the standing leg at the top's far left corner."""

    # Right of the table top, front and back, high: both see the empty socket's rim and floor
    # and the held leg on the left beyond the standing ones.
    global_camera_eyes = {"global_left": (0.5, -0.45, 0.6), "global_right": (-0.3, -0.6, 0.6)}
    global_camera_target = (0.0, -0.05, 0.08)
    global_camera_fov = 1.0

    @property
    def top_surface(self) -> float:
        return self.top_thickness

    @property
    def grip_to_centre(self) -> float:
        """TCP to the held leg's centre, along the hand's approach axis."""
        return self.leg_half_length - self.grip_below_top

    def hole_xy(self, corner: tuple[int, int]) -> tuple[float, float]:
        return (corner[0] * self.hole_offset, corner[1] * self.hole_offset)

    # ---------------------------------------------------------------- build
    def _socket_boxes(self, cx: float, cy: float, z0: float):
        inner = self.leg_radius + self.socket_play
        t = self.socket_wall / 2
        h = self.socket_height / 2
        outer = inner + 2 * t
        return [
            ((cx + inner + t, cy, z0 + h), (t, outer, h)),
            ((cx - inner - t, cy, z0 + h), (t, outer, h)),
            ((cx, cy + inner + t, z0 + h), (inner, t, h)),
            ((cx, cy - inner - t, z0 + h), (inner, t, h)),
        ]

    def _load_objects(self):
        top_material, socket_material = render_material(WOOD), render_material(SOCKET)
        builder = self.scene.create_actor_builder()
        s, th = self.top_half, self.top_thickness
        builder.add_box_collision(sapien.Pose([0, 0, th / 2]), [s, s, th / 2])
        builder.add_box_visual(sapien.Pose([0, 0, th / 2]), [s, s, th / 2], top_material)
        corners = [(1, 1), (1, -1), (-1, 1), (-1, -1)]
        r, hl = self.leg_radius, self.leg_half_length
        upright = sapien.Pose([0, 0, 0], [0.7071068, 0, 0.7071068, 0])
        for corner in corners:
            if corner == self.empty_corner:
                continue
            cx, cy = self.hole_xy(corner)
            for centre, half in self._socket_boxes(cx, cy, th):
                builder.add_box_collision(sapien.Pose(list(centre)), half)
                builder.add_box_visual(sapien.Pose(list(centre)), half, socket_material)
            leg = sapien.Pose([cx, cy, th + hl]) * upright
            builder.add_cylinder_collision(leg, r, hl)
            builder.add_cylinder_visual(leg, r, hl, material=render_material(LEG))
        builder.initial_pose = sapien.Pose([*self.top_xy, 0])
        self.table_top = builder.build_kinematic(name="table_top")

        # The empty hole, its own actor so a label names it; its origin at the socket's centre.
        builder = self.scene.create_actor_builder()
        for centre, half in self._socket_boxes(0, 0, -self.socket_height / 2):
            builder.add_box_collision(sapien.Pose(list(centre)), half)
            builder.add_box_visual(sapien.Pose(list(centre)), half, socket_material)
        builder.initial_pose = sapien.Pose(self._hole_centre(torch.tensor([self.top_xy]))[0]
                                           .tolist())
        self.hole = builder.build_kinematic(name="empty_hole")

        # The held leg: its axis along its local z, its head at local +z (down, in the hand).
        builder = self.scene.create_actor_builder()
        material = sapien.physx.PhysxMaterial(self.leg_friction, self.leg_friction, 0.0)
        along_z = sapien.Pose(q=[0.7071068, 0, 0.7071068, 0])
        builder.add_cylinder_collision(along_z, r, hl, material=material, density=self.leg_density)
        builder.add_cylinder_visual(along_z, r, hl, material=render_material(LEG))
        builder.initial_pose = sapien.Pose([0.05, 0.2, 0.2])
        self.leg = builder.build(name="table_leg")
        return {"empty hole": [self.hole], "table leg": [self.leg], "table top": [self.table_top]}

    def _hole_centre(self, top_xy: torch.Tensor) -> torch.Tensor:
        hx, hy = self.hole_xy(self.empty_corner)
        xyz = torch.zeros((len(top_xy), 3))
        xyz[:, 0], xyz[:, 1] = top_xy[:, 0] + hx, top_xy[:, 1] + hy
        xyz[:, 2] = self.top_surface + self.socket_height / 2
        return xyz

    def _initialize_objects(self, env_idx: torch.Tensor):
        b = len(env_idx)
        r = self.top_half_range
        top_xy = torch.tensor(self.top_xy) + self._uniform(b, (-r, -r), (r, r))
        self.table_top.set_pose(Pose.create_from_pq(torch.cat([top_xy, torch.zeros((b, 1))], 1)))
        self.hole.set_pose(Pose.create_from_pq(self._hole_centre(top_xy)))

        # The arm at its start, the fingers on the leg's surface and driven shut on it.
        start = torch.tensor(self.start_qpos)
        qpos = torch.full((b, len(start) + 2), self.leg_radius)
        qpos[:, : len(start)] = start + self.robot_init_qpos_noise * torch.randn((b, len(start)))
        self.agent.reset(qpos)
        targets = qpos.clone()
        targets[:, len(start):] = self.agent.controller.controllers["gripper"].config.lower
        robot = self.agent.robot
        robot.set_joint_drive_targets(targets, robot.get_active_joints())
        self._refresh()
        tcp = self.agent.tcp_pose
        approach = tcp.to_transformation_matrix()[:, :3, 2]
        centre = tcp.p + self.grip_to_centre * approach
        self.leg.set_pose(Pose.create_from_pq(centre, tcp.q))
        self.leg.set_linear_velocity(torch.zeros((b, 3)))
        self.leg.set_angular_velocity(torch.zeros((b, 3)))
        self._settle()

    def _refresh(self) -> None:
        """Forward kinematics of the state just set (the GPU sim computes it on request)."""
        if self.gpu_sim_enabled:
            self.scene._gpu_apply_all()
            self.scene.px.gpu_update_articulation_kinematics()
            self.scene._gpu_fetch_all()

    def _settle(self) -> None:
        """A few physics steps with the fingers squeezing the leg, so its contacts (what
        `is_grasping` reads) exist at the first observation. On the GPU sim the other
        sub-scenes of a partial reset take these steps too, holding their drive targets."""
        if self.gpu_sim_enabled:
            self.scene._gpu_apply_all()
            self.scene.px.gpu_apply_articulation_target_position()
        for _ in range(self.settle_steps):
            self.scene.step()
        if self.gpu_sim_enabled:
            self.scene._gpu_fetch_all()

    def condition_params(self):
        """The place stage is met, as success is, with the held leg's head down in the empty
        socket: its centre over the hole (within the socket's play and a little of vision's
        noise) and its centre's height over the socket's centre that of a head no more than
        3.5 cm above the hole's bottom (success allows 2.5 cm). The leg stays in the hand, so
        no release is asked for."""
        head_to_hole_centre = self.leg_half_length - self.socket_height / 2
        return {"place": {"xy_tol": 0.02, "xy_box": None,
                          "dz_min": head_to_hole_centre - 0.02,
                          "dz_max": head_to_hole_centre + 0.035,
                          "require_release": False}}

    # ------------------------------------------------------------- evaluate
    def leg_head(self) -> torch.Tensor:
        pose = self.leg.pose
        axis = pose.to_transformation_matrix()[:, :3, 2]
        return pose.p + self.leg_half_length * axis

    def hole_bottom(self) -> torch.Tensor:
        p = self.hole.pose.p.clone()
        p[:, 2] -= self.socket_height / 2
        return p

    def evaluate(self):
        head, bottom = self.leg_head(), self.hole_bottom()
        d = torch.linalg.norm(head - bottom, dim=-1)
        over = torch.linalg.norm(head[:, :2] - bottom[:, :2], dim=-1) < self.socket_play + 0.004
        return {
            "table_leg_grasped": self.agent.is_grasping(self.leg),
            "leg_over_hole": over,
            "head_to_hole_bottom": d,
            "success": d < self.success_radius,
        }

    def compute_dense_reward(self, obs, action, info):
        """MoPA's reach term, 0.4·(1 − tanh 15d) of the head to the hole's site 2 cm above its
        bottom, then 0.4 more for the head going down over the hole; success 1."""
        head, bottom = self.leg_head(), self.hole_bottom()
        site = bottom.clone()
        site[:, 2] += 0.02
        reach = 0.4 * (1 - torch.tanh(15 * torch.linalg.norm(head - site, dim=-1)))
        down = info["leg_over_hole"].float() * 0.4 * (1 - torch.tanh(
            15 * info["head_to_hole_bottom"]))
        return torch.where(info["success"], torch.ones_like(reach), reach + down)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info)


class ObstructedAssemblyOracle(Oracle):
    """Up until the leg's head clears the standing legs, across over the empty hole, down to
    just above its socket, then slowly in to its floor, the fingers shut all along."""

    solves = (ObstructedAssemblyEnv,)
    clearance: ClassVar[float] = 0.06  # head above the standing legs' tops while crossing
    hover: ClassVar[float] = 0.02  # head above the socket's rim before going in

    def solve(self):
        task: ObstructedAssemblyEnv = self.task
        tcp, rot = self.tcp()
        head = task.leg_head()[0].cpu().numpy()
        drop = tcp[2] - head[2]  # TCP above the head
        lever = (tcp - head)[:2]  # head under the TCP, off by the grip's tilt
        bottom = task.hole_bottom()[0].cpu().numpy()
        legs_top = task.top_surface + 2 * task.leg_half_length
        high = legs_top + self.clearance + drop
        self.move(np.r_[tcp[:2], high], rot, CLOSED)
        self.move(np.r_[bottom[:2] + lever, high], rot, CLOSED)
        rim = task.top_surface + task.socket_height
        self.move(np.r_[bottom[:2] + lever, rim + self.hover + drop], rot, CLOSED, settle=8)
        head = task.leg_head()[0].cpu().numpy()
        tcp, _ = self.tcp()
        lever = (tcp - head)[:2]
        self.move(np.r_[bottom[:2] + lever, rim + self.hover + drop], rot, CLOSED, settle=4)
        self.move(np.r_[bottom[:2] + lever, bottom[2] + 0.005 + drop], rot, CLOSED, settle=10)
