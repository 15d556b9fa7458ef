"""A task defined in one file, as a new task should be: the class says what it is and how its
objects are approached, its oracle solves it, and registering it is all it takes for PSLEnv,
the oracle scripts and `env=` to find it (tests/test_one_file_task.py)."""

from __future__ import annotations

import math
from typing import ClassVar

import torch
from mani_skill.utils.structs.pose import Pose

from psl_ms.tasks.base import PSLTaskEnv, register, render_material, yaw_quaternions
from psl_ms.tasks.oracle import Oracle


@register("ToyBlueBlock-v1", max_episode_steps=100)
class ToyBlueBlockEnv(PSLTaskEnv):
    """**Task Description:**
    Pick the blue block up off the table.

    **Randomizations:**
    - the block's xy is uniform in ±5 cm around (-0.05, 0), its yaw in [0, 2π)

    **Success Conditions:**
    - the block is grasped and its centre is more than 5 cm above the table
    """

    paper_name = "Toy-BlueBlock"
    aliases = ("BlueBlock",)
    description = "pick up the blue block."
    reference_plan = (("blue block", "grasp"),)
    labels = ("blue block",)
    grasp_offset = 0.05

    half_size: ClassVar[float] = 0.02
    spawn_half_range: ClassVar[float] = 0.05
    lift_threshold: ClassVar[float] = 0.05

    def _load_objects(self):
        builder = self.scene.create_actor_builder()
        builder.add_box_collision(half_size=[self.half_size] * 3)
        builder.add_box_visual(half_size=[self.half_size] * 3,
                               material=render_material((0.1, 0.2, 0.9, 1.0)))
        self.block = builder.build(name="blue_block")
        return {"blue block": [self.block]}

    def _initialize_objects(self, env_idx: torch.Tensor):
        b, r = len(env_idx), self.spawn_half_range
        xyz = torch.zeros((b, 3))
        xyz[:, :2] = torch.tensor([-0.05, 0.0]) + self._uniform(b, (-r, -r), (r, r))
        xyz[:, 2] = self.half_size
        yaw = torch.rand(b) * 2 * math.pi
        self.block.set_pose(Pose.create_from_pq(xyz, yaw_quaternions(yaw)))

    def evaluate(self):
        grasped = self.agent.is_grasping(self.block)
        lifted = self.block.pose.p[:, 2] > self.lift_threshold
        return {"blue_block_grasped": grasped, "lifted": lifted, "success": grasped & lifted}

    def compute_dense_reward(self, obs, action, info):
        reach = 1 - torch.tanh(10 * torch.linalg.norm(self.agent.tcp_pose.p - self.block.pose.p,
                                                      dim=-1))
        reward = reach + info["blue_block_grasped"].float()
        return torch.where(info["success"], torch.full_like(reward, 3.0), reward)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info) / 3.0


class ToyBlueBlockOracle(Oracle):
    solves = (ToyBlueBlockEnv,)

    def solve(self):
        from psl_ms.tasks.base import quaternion_yaw

        pose = self.task.block.pose
        self.pick(pose.p[0].cpu().numpy(), float(quaternion_yaw(pose.q)[0]), lift_z=0.15)
