"""MoPA's obstructed Push: a block inside a bin lying on its side, pushed along its floor."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import sapien
import torch
from mani_skill.utils.structs.pose import Pose

from ..base import PSLTaskEnv, register, render_material, yaw_quaternions
from ..oracle import Oracle, top_down

WOOD = (0.45, 0.3, 0.18, 1.0)
BLOCK_RED = (0.85, 0.08, 0.08, 1.0)
CIRCLE_GREEN = (0.2, 0.8, 0.2, 1.0)


@register("ObstructedPush-v1", max_episode_steps=200)
class ObstructedPushEnv(PSLTaskEnv):
    """**Task Description:**
    MoPA-RL's obstructed Push (`SawyerPushObstacleEnv`) on ManiSkill: a red block lies inside a
    wooden bin turned on its side (a floor, a ceiling and two side walls, open towards the robot
    and away from it); push it along the bin's floor onto the green circle. The arm starts
    beside the bin, its hand left of the bin's left wall: the hand has to come round in front
    of the bin and in through its open side, below the ceiling, with its upper joints too (the
    paper's "bin that forces the agent to adjust its motion in order to avoid being blocked by
    its upper joints"). A straight joint-space move from the start to the block runs the arm
    through the wall (tests/test_obstructed_push_assembly.py).

    MoPA's scene (`sawyer_push_obstacle.xml`, the released version): the bin's walls are 2 cm
    thick, its inside 0.36 m wide, 0.40 m deep (along the push) and 0.38 m high, its open side
    facing the robot; a 6 cm cube 0.14 m inside its open side and the target (a 3 cm-radius green
    disc) 0.12 m beyond the cube; success when the cube's centre is within the threshold of the
    target in xy. (An early draft of MoPA's scene, which REFERENCE.md describes, had an 8 cm
    cube in a frame of capsules; the released scene, the one MoPA-RL and PSL report, is this
    bin.)

    Scaled to the Panda (each where it must be):
    - the bin is 0.52 m high inside, not 0.38 m: the Panda reaches in with a top-down hand,
      whose wrist rides 0.27 m above the fingertips, and the Sequencer's planned grasp stops
      6 cm above its target before going down (`motion.grasp_approach`): that pose, over the
      block, and the way to it, the forearm rising through the open side, have to fit under
      the ceiling with the planner's clearance;
    - the block starts 0.08 m inside the open side, not 0.14 m: the push ends within the
      Panda's top-down reach on the floor (the Sawyer's arm is 0.4 m longer), and the forearm
      clears the ceiling's edge above the wrist;
    - the bin stands straight in front of the base, its open side 0.615 m from it;
    - the arm starts with its hand low beside the bin, not stretched out above it as MoPA's
      Sawyer does: from above, the Panda's way in (back over the front edge, down, and in
      under the ceiling, the wrist 0.27 m over the fingertips) is a passage too narrow for the
      Sequencer's planner to find within its time bound; from the side the walls still stand
      between the start and the block.
    The bin's width, depth and walls, the cube, MoPA's 0.12 m push, the disc and the ±1 cm
    target noise are MoPA's.

    **Randomizations:**
    - the block's xy is uniform within ±2 cm of its spot, its yaw within ±0.3 rad (MoPA's cube
      does not vary; ManiSkill's convention is that objects do)
    - the circle's xy is uniform within ±1 cm of its spot (MoPA's)
    - the arm's start joints, by ManiSkill's `robot_init_qpos_noise` (MoPA: ±0.02 rad Gaussian)

    **Success Conditions:**
    - the block's centre is within 2 cm (xy) of the circle's centre (REFERENCE.md's ±2 cm; the
      released MoPA config's `distance_threshold` is 6 cm, half of its 12 cm push)
    """

    paper_name = "OS-Push"
    aliases = ("ObstructedPush", "OS-ObstructedPush")
    suite = "obstructed"
    description = "push the red block onto the green circle."
    reference_plan = (("red block", "grasp"),)
    """The paper's plan, verbatim: a single stage, so its condition ends nothing (the stage runs
    until the task succeeds) and the Sequencer reads it only as not-a-place: it brings the open
    hand over the block, where the learner takes over and pushes. The plan runs exactly as
    `[("red block", "push")]` would (`psl_ms.env.runs_alike`)."""
    labels = ("red block", "green circle")
    paper_reply = "[(“red block”, “grasp”)]"
    grasp_offset = 0.04

    bin_front_x: ClassVar[float] = 0.0
    """World x of the bin's open side facing the robot (its walls' front edge)."""
    inner_half_width: ClassVar[float] = 0.18
    inner_depth: ClassVar[float] = 0.40
    inner_height: ClassVar[float] = 0.52
    """Floor's top to the ceiling's underside (m)."""
    wall_half_thickness: ClassVar[float] = 0.01
    floor_thickness: ClassVar[float] = 0.02
    block_half: ClassVar[float] = 0.03
    block_inset: ClassVar[float] = 0.08
    """Block centre behind the open side (m)."""
    push_distance: ClassVar[float] = 0.12  # MoPA's, block start to circle
    circle_radius: ClassVar[float] = 0.03
    block_half_range: ClassVar[float] = 0.02
    block_yaw_range: ClassVar[float] = 0.3
    circle_half_range: ClassVar[float] = 0.01
    success_radius: ClassVar[float] = 0.02
    block_friction: ClassVar[float] = 0.5
    block_density: ClassVar[float] = 300.0  # MoPA's
    start_qpos: ClassVar[tuple[float, ...]] = (0.387, 1.135, 0.068, -0.601, -0.062, 1.735, -0.36)
    """Arm joints with the TCP top down at (0.12, 0.32, 0.20), 0.12 m left of the bin's left
    wall (ManiSkill's rest pose would put the hand inside the bin)."""

    # High on either side of the robot, looking down past the bin's front edge: both see its
    # ceiling and near side, which the planner's cloud must hold, and the block through the
    # open side.
    global_camera_eyes = {"global_left": (-0.45, 0.4, 0.7), "global_right": (-0.45, -0.4, 0.7)}
    global_camera_target = (0.1, 0.0, 0.1)
    global_camera_fov = 1.0

    @property
    def floor_top(self) -> float:
        return self.floor_thickness

    @property
    def ceiling_bottom(self) -> float:
        return self.floor_top + self.inner_height

    @property
    def block_home(self) -> tuple[float, float]:
        return (self.bin_front_x + self.block_inset, 0.0)

    @property
    def circle_home(self) -> tuple[float, float]:
        return (self.block_home[0] + self.push_distance, 0.0)

    # ---------------------------------------------------------------- build
    def _load_objects(self):
        builder = self.scene.create_actor_builder()
        visual = render_material(WOOD)
        a, d, t = self.inner_half_width, self.inner_depth / 2, self.wall_half_thickness
        h = self.inner_height / 2
        zc = self.floor_top + h
        boxes = [
            ((0, a + t, zc), (d, t, h + 2 * t)),  # side walls, floor to ceiling top
            ((0, -(a + t), zc), (d, t, h + 2 * t)),
            ((0, 0, self.ceiling_bottom + t), (d, a + 2 * t, t)),
            ((0, 0, self.floor_top / 2), (d, a, self.floor_top / 2)),
        ]
        for centre, half in boxes:
            builder.add_box_collision(sapien.Pose(list(centre)), half)
            builder.add_box_visual(sapien.Pose(list(centre)), half, visual)
        builder.initial_pose = sapien.Pose([self.bin_front_x + d, 0, 0])
        self.bin = builder.build_kinematic(name="bin")

        builder = self.scene.create_actor_builder()
        material = sapien.physx.PhysxMaterial(self.block_friction, self.block_friction, 0.0)
        s = self.block_half
        builder.add_box_collision(half_size=[s] * 3, material=material,
                                  density=self.block_density)
        builder.add_box_visual(half_size=[s] * 3, material=render_material(BLOCK_RED))
        builder.initial_pose = sapien.Pose([*self.block_home, self.floor_top + s])
        self.block = builder.build(name="red_block")

        # The target is a mark on the floor: visual only, as MoPA's (contype 0).
        builder = self.scene.create_actor_builder()
        flat = sapien.Pose(q=[math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0])
        builder.add_cylinder_visual(flat, self.circle_radius, 0.001,
                                    material=render_material(CIRCLE_GREEN))
        builder.initial_pose = sapien.Pose([*self.circle_home, self.floor_top + 0.001])
        self.circle = builder.build_kinematic(name="green_circle")
        return {"red block": [self.block], "green circle": [self.circle]}

    def _initialize_objects(self, env_idx: torch.Tensor):
        b = len(env_idx)
        start = torch.tensor(self.start_qpos)
        qpos = torch.full((b, len(start) + 2), 0.04)  # the gripper open
        qpos[:, : len(start)] = start + self.robot_init_qpos_noise * torch.randn((b, len(start)))
        self.agent.reset(qpos)

        r = self.block_half_range
        xyz = torch.zeros((b, 3))
        xyz[:, :2] = torch.tensor(self.block_home) + self._uniform(b, (-r, -r), (r, r))
        xyz[:, 2] = self.floor_top + self.block_half
        yaw = self._uniform(b, -self.block_yaw_range, self.block_yaw_range)
        self.block.set_pose(Pose.create_from_pq(xyz, yaw_quaternions(yaw)))
        r = self.circle_half_range
        xyz = torch.zeros((b, 3))
        xyz[:, :2] = torch.tensor(self.circle_home) + self._uniform(b, (-r, -r), (r, r))
        xyz[:, 2] = self.floor_top + 0.001
        self.circle.set_pose(Pose.create_from_pq(xyz))

    def condition_params(self):
        """The plan's stage is a grasp only in name (see `reference_plan`); were the stage a
        push, its condition would be this task's success: the block carried along the bin's
        axis (+x) to within `success_radius` of the circle."""
        return {"push": {"distance": self.push_distance - self.success_radius,
                         "direction": [1.0, 0.0, 0.0]}}

    # ------------------------------------------------------------- evaluate
    def evaluate(self):
        block, circle = self.block.pose.p, self.circle.pose.p
        to_circle = torch.linalg.norm(block[:, :2] - circle[:, :2], dim=-1)
        reach = torch.linalg.norm(self.agent.tcp_pose.p - block, dim=-1)
        return {
            "red_block_reached": reach < 0.1,
            "block_to_circle": to_circle,
            "block_on_circle": to_circle < self.success_radius,
            "success": to_circle < self.success_radius,
        }

    def compute_dense_reward(self, obs, action, info):
        """MoPA's: reach 0.1·(1 − tanh 10d) within 10 cm of the block, push 0.5·(1 − tanh 5d)
        within 10 cm of the circle; success 1."""
        block = self.block.pose.p
        d_reach = torch.linalg.norm(self.agent.tcp_pose.p - block, dim=-1)
        reach = torch.where(d_reach < 0.1, 0.1 * (1 - torch.tanh(10 * d_reach)), 0.0)
        d = info["block_to_circle"]
        push = torch.where(d < 0.1, 0.5 * (1 - torch.tanh(5 * d)), 0.0)
        return torch.where(info["success"], torch.ones_like(d), reach + push)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info)


class ObstructedPushOracle(Oracle):
    """Back from beside the bin, round in front of its open side, in below the ceiling behind
    the block, then along the floor: the fingers half open, so that both touch the block's near
    face, and the push aimed from the block's measured offset to the TCP."""

    solves = (ObstructedPushEnv,)
    push_z: ClassVar[float] = 0.035  # TCP above the floor's top
    standoff: ClassVar[float] = 0.13  # TCP in front of the open side before going in
    behind: ClassVar[float] = 0.03  # gap to the block's near face before the push
    fingers: ClassVar[float] = 0.2  # gripper action: 2 cm per finger, straddling no cube

    def solve(self):
        task: ObstructedPushEnv = self.task
        tcp, rot0 = self.tcp()
        rot = top_down(math.pi / 2)  # fingers side by side across the push
        block = task.block.pose.p[0].cpu().numpy()
        circle = task.circle.pose.p[0].cpu().numpy()
        z = task.floor_top + self.push_z
        front = task.bin_front_x - self.standoff
        self.move(np.r_[front, tcp[1], tcp[2]], rot, self.fingers)
        self.move(np.r_[front, block[1], z], rot, self.fingers)
        near = block[0] - task.block_half - self.behind - 0.01
        self.move(np.r_[near, block[1], z], rot, self.fingers, settle=4)
        # Aim the line through the block's centre at the circle, from behind it.
        push = circle[:2] - block[:2]
        push /= np.linalg.norm(push)
        offset = task.block_half + 0.012  # finger half-thickness beyond the near face
        start = block[:2] - push * (offset + 0.02)
        self.move(np.r_[start, z], rot, self.fingers, settle=4)
        for _ in range(2):  # push, re-measure, finish
            block = task.block.pose.p[0].cpu().numpy()
            gap = circle[:2] - block[:2]
            tcp, _ = self.tcp()
            end = tcp[:2] + gap
            self.move(np.r_[end, z], rot, self.fingers, settle=6)
        tcp, _ = self.tcp()
        self.move(np.r_[tcp[0] - 0.05, tcp[1], z], rot, self.fingers, settle=2)
