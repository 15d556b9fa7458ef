"""MoPA's obstructed Lift: a can in a tall box whose walls the arm must reach over."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import sapien
import torch
from mani_skill.utils.structs.pose import Pose

from ..base import PSLTaskEnv, register, render_material, yaw_quaternions
from ..oracle import CLOSED, OPEN, Oracle, nearest_yaw, top_down

WOOD = (0.62, 0.45, 0.28, 1.0)
CAN_RED = (0.8, 0.08, 0.1, 1.0)


@register("ObstructedLift-v1", max_episode_steps=200)
class ObstructedLiftEnv(PSLTaskEnv):
    """**Task Description:**
    MoPA-RL's obstructed Lift (`SawyerLiftObstacleEnv`) on ManiSkill: a red can stands inside a
    tall open wooden box; grasp it and lift it out over the walls. The walls are what make
    motion planning matter: from the rest pose, a straight move to a grasp runs the arm
    through them.

    MoPA's box (`sawyer_lift_obstacle.xml`): a 0.4 × 0.4 m floor 4 cm thick, walls 2 cm thick
    rising 0.38 m above the floor's top, the box 0.5 m in front of the Sawyer's base and 0.25 m
    to its right; the can (robosuite's can mesh: r ≈ 2.5 cm, 8 cm tall) 5 cm in front of the
    box's centre.

    Scaled to the Panda (each where it must be):
    - the walls rise 0.25 m above the floor, not 0.38 m: reaching down to a top-down grasp of
      the can, the Panda's forearm leans back over the wall nearest the robot, and the
      oracle's forearm struck that wall's top for one can in eight at 0.30 m and one in three at
      0.36 m (the Sawyer's longer links come down from higher); at 0.25 m, none in 50. That is
      still well above the rest pose's TCP (0.18 m): a straight joint-space move from the rest
      pose to a grasp runs the arm through the walls (tests/test_new_suites.py);
    - the box stands 0.45 m in front of the base and 0.30 m to its right (MoPA's 0.5, 0.25):
      inside the Panda's top-down reach at the box floor, with the rest pose's hand clear of
      its walls; its floor is 2 cm thick, on the table.
    The box's inside (0.38 m square), the walls' thickness, the can and MoPA's 5 cm offset of
    the can in front of the box centre are MoPA's.

    **Randomizations:**
    - the can's xy is uniform within ±3 cm of MoPA's spot (MoPA varies only the robot's initial
      joints, which ManiSkill's table scene does as well), its yaw in [0, 2π)

    **Success Conditions:**
    - the can is grasped and lifted clear of the box: its bottom above the walls' top. MoPA:
      both fingers touching it and its centre within 5 cm of 0.45 m above the floor's mid-plane,
      i.e. from the walls' top up; ours asks for the whole can above the walls (the issue's
      "clear of the box") and no upper bound, as an episode ends at success
    """

    paper_name = "OS-Lift"
    aliases = ("ObstructedLift", "OS-ObstructedLift")
    suite = "obstructed"
    description = "lift red can from wooden bin."
    reference_plan = (("red can", "grasp"),)
    labels = ("red can", "wooden bin")
    paper_reply = "[(“red can’, “grasp”)]"
    grasp_offset = 0.04

    box_xy: ClassVar[tuple[float, float]] = (-0.615 + 0.45, -0.30)
    inner_half: ClassVar[float] = 0.19
    wall_half_thickness: ClassVar[float] = 0.01
    wall_height: ClassVar[float] = 0.25
    """Walls' top above the floor's top (m)."""
    floor_thickness: ClassVar[float] = 0.02
    can_radius: ClassVar[float] = 0.025
    can_half_height: ClassVar[float] = 0.04
    can_offset: ClassVar[tuple[float, float]] = (0.05, 0.0)  # MoPA's, from the box centre
    spawn_half_range: ClassVar[float] = 0.03
    can_friction: ClassVar[float] = 1.0
    can_density: ClassVar[float] = 100.0  # robosuite's

    # High, in front of the box on either side, looking down into it past the walls: the arm
    # reaches in from behind, so both see the can's far side between the fingers.
    global_camera_eyes = {"global_left": (0.27, -0.27, 1.05), "global_right": (0.05, -0.72, 1.05)}
    global_camera_target = (-0.115, -0.3, 0.06)
    global_camera_fov = 0.75

    @property
    def floor_top(self) -> float:
        return self.floor_thickness

    @property
    def wall_top(self) -> float:
        return self.floor_top + self.wall_height

    # ---------------------------------------------------------------- build
    def _load_objects(self):
        builder = self.scene.create_actor_builder()
        visual = render_material(WOOD)
        a, t = self.inner_half, self.wall_half_thickness
        h = self.wall_height / 2 + self.floor_thickness / 2  # walls stand on the table
        zc = h
        boxes = [
            ((0, a + t, zc), (a + 2 * t, t, h)),
            ((0, -(a + t), zc), (a + 2 * t, t, h)),
            ((a + t, 0, zc), (t, a, h)),
            ((-(a + t), 0, zc), (t, a, h)),
            ((0, 0, self.floor_top / 2), (a, a, self.floor_top / 2)),
        ]
        for centre, half in boxes:
            builder.add_box_collision(sapien.Pose(list(centre)), half)
            builder.add_box_visual(sapien.Pose(list(centre)), half, visual)
        builder.initial_pose = sapien.Pose([*self.box_xy, 0])
        self.box = builder.build_kinematic(name="wooden_bin")

        builder = self.scene.create_actor_builder()
        material = sapien.physx.PhysxMaterial(self.can_friction, self.can_friction, 0.0)
        upright = sapien.Pose(q=[math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0])
        r, hh = self.can_radius, self.can_half_height
        builder.add_cylinder_collision(upright, r, hh, material=material, density=self.can_density)
        builder.add_cylinder_visual(upright, r, hh, material=render_material(CAN_RED))
        builder.initial_pose = sapien.Pose([*self.can_home, self.floor_top + hh])
        self.can = builder.build(name="red_can")
        return {"red can": [self.can], "wooden bin": [self.box]}

    @property
    def can_home(self) -> tuple[float, float]:
        return (self.box_xy[0] + self.can_offset[0], self.box_xy[1] + self.can_offset[1])

    def _initialize_objects(self, env_idx: torch.Tensor):
        b, r = len(env_idx), self.spawn_half_range
        xyz = torch.zeros((b, 3))
        xyz[:, :2] = torch.tensor(self.can_home) + self._uniform(b, (-r, -r), (r, r))
        xyz[:, 2] = self.floor_top + self.can_half_height
        yaw = torch.rand(b) * 2 * math.pi
        self.can.set_pose(Pose.create_from_pq(xyz, yaw_quaternions(yaw)))

    # ------------------------------------------------------------- evaluate
    def evaluate(self):
        p = self.can.pose.p
        grasped = self.agent.is_grasping(self.can)
        bottom = p[:, 2] - self.can_half_height
        lifted = bottom > self.wall_top
        return {
            "red_can_grasped": grasped,
            "can_lifted": lifted,
            "can_height": bottom - self.floor_top,
            "success": grasped & lifted,
        }

    def compute_dense_reward(self, obs, action, info):
        """MoPA's stages (reach ≤ 0.1, grasp 0.35, success 1) with a lift that pays along the
        whole lift: 0.35–0.9 in proportion to the can's height towards the walls' top, as
        MW-Disassemble's lift off its peg does. MoPA's lift, 0.35 + 0.15 (1 − tanh 15 d) of the
        distance d to go, is flat until the last ~10 cm of the 25 cm lift (0.36 at 14 cm up);
        MoPA's agent learned past that on a success bonus of 150 (its `success_reward`), which a
        normalized reward lacks."""
        p = self.can.pose.p
        reach = (1 - torch.tanh(10 * torch.linalg.norm(self.agent.tcp_pose.p - p, dim=-1))) * 0.1
        grasped = info["red_can_grasped"].float()
        raised = (info["can_height"] / self.wall_height).clamp(0, 1)
        lift = grasped * (0.35 + raised * 0.55)
        staged = torch.stack([reach, grasped * 0.35, lift]).max(dim=0).values
        return torch.where(info["success"], torch.ones_like(staged), staged)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info)


class ObstructedLiftOracle(Oracle):
    """Up above the walls first, over the can, straight down into the box, grasp, straight up
    and out: the TCP stays inside the box's footprint while below the walls' top."""

    solves = (ObstructedLiftEnv,)
    grasp_depth: ClassVar[float] = 0.025  # TCP below the can's top
    clearance: ClassVar[float] = 0.08  # TCP above the walls' top while outside the box
    lift_above: ClassVar[float] = 0.03  # can bottom above the walls' top at the end

    def solve(self):
        task: ObstructedLiftEnv = self.task
        can = task.can.pose.p[0].cpu().numpy()
        high = task.wall_top + self.clearance
        tcp, rot0 = self.tcp()
        heading = math.atan2(can[1] - self.base[1], can[0] - self.base[0])
        rest = self.tcp_closing_yaw() - math.atan2(tcp[1] - self.base[1], tcp[0] - self.base[0])
        rot = top_down(nearest_yaw(rest + heading, self.tcp_closing_yaw(), math.pi))
        self.move(np.r_[tcp[:2], high], rot0, OPEN)
        self.move(np.r_[can[:2], high], rot, OPEN)
        grasp_z = can[2] + task.can_half_height - self.grasp_depth
        self.move(np.r_[can[:2], grasp_z + 0.05], rot, OPEN, settle=2)
        self.move(np.r_[can[:2], grasp_z], rot, OPEN, settle=8)
        self.grip(np.r_[can[:2], grasp_z], rot, CLOSED)
        lift_z = task.wall_top + self.lift_above + task.can_half_height + (grasp_z - can[2])
        self.move(np.r_[can[:2], lift_z], rot, CLOSED, settle=4)
