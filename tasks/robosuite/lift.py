"""Robosuite's Lift: pick the red cube up off the table."""

from __future__ import annotations

import math
from typing import ClassVar

import sapien
import torch
from mani_skill.utils.structs import Actor
from mani_skill.utils.structs.pose import Pose

from ..base import PSLTaskEnv, quaternion_yaw, register, render_material, yaw_quaternions
from ..oracle import Oracle
from .common import from_robosuite


@register("Lift-v1", max_episode_steps=100)
class LiftEnv(PSLTaskEnv):
    """**Task Description:**
    Robosuite's Lift on ManiSkill: grasp the red cube and lift it off the table.

    **Randomizations:**
    - the cube's half size is drawn once per sub-scene from robosuite's [0.020, 0.022] m
    - the cube's xy is uniform in ±3 cm around robosuite's table centre, its yaw in [0, 2π)

    **Success Conditions:**
    - the cube's centre is more than 4 cm above the table top (robosuite's check) and the cube
      is grasped. The grasp is ours: an episode ends at success, and with height alone a
      learned policy flicked the cube 2 cm up with its fingers and "succeeded" in two steps
      (robosuite runs a fixed horizon, where a flick earns one step of reward, a lift many).
    """

    paper_name = "RS-Lift"
    suite = "robosuite"
    description = "lift the red cube."
    reference_plan = (("red cube", "grasp"),)
    labels = ("red cube",)
    paper_reply = "[(“red cube”, ”grasp”)]"
    grasp_offset = 0.04

    half_size_range: ClassVar[tuple[float, float]] = (0.020, 0.022)
    spawn_half_range: ClassVar[float] = 0.03
    lift_threshold: ClassVar[float] = 0.04
    cube_friction: ClassVar[float] = 1.0

    def _load_objects(self):
        material = sapien.physx.PhysxMaterial(self.cube_friction, self.cube_friction, 0.0)
        visual = render_material((1.0, 0.0, 0.0, 1.0))
        sizes = self._batched_episode_rng.uniform(*self.half_size_range)
        cubes = []
        for i, h in enumerate(sizes):
            builder = self.scene.create_actor_builder()
            builder.add_box_collision(half_size=[h] * 3, material=material)
            builder.add_box_visual(half_size=[h] * 3, material=visual)
            builder.initial_pose = sapien.Pose([*from_robosuite(0, 0), h])
            builder.set_scene_idxs([i])
            cubes.append(builder.build(name=f"red_cube_{i}"))
        self.cube = Actor.merge(cubes, name="red_cube")
        self.cube_half_size = torch.as_tensor(sizes, dtype=torch.float32, device=self.device)
        return {"red cube": [self.cube]}

    def _initialize_objects(self, env_idx: torch.Tensor):
        b = len(env_idx)
        r = self.spawn_half_range
        centre = torch.tensor(from_robosuite(0, 0))
        xyz = torch.zeros((b, 3))
        xyz[:, :2] = centre + self._uniform(b, (-r, -r), (r, r))
        xyz[:, 2] = self.cube_half_size[env_idx]
        yaw = torch.rand(b) * 2 * math.pi
        self.cube.set_pose(Pose.create_from_pq(xyz, yaw_quaternions(yaw)))

    def evaluate(self):
        grasped = self.agent.is_grasping(self.cube)
        lifted = self.cube.pose.p[:, 2] > self.lift_threshold
        return {"red_cube_grasped": grasped, "lifted": lifted, "success": lifted & grasped}

    def compute_dense_reward(self, obs, action, info):
        """robosuite's: 2.25 on success, else reach (1 - tanh 10d) + 0.25 when grasped."""
        dist = torch.linalg.norm(self.agent.tcp_pose.p - self.cube.pose.p, dim=-1)
        reward = 1 - torch.tanh(10 * dist) + 0.25 * info["red_cube_grasped"].float()
        return torch.where(info["success"], torch.full_like(reward, 2.25), reward)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info) / 2.25


class LiftOracle(Oracle):
    solves = (LiftEnv,)

    def solve(self):
        cube = self.task.cube.pose
        pos = cube.p[0].cpu().numpy()
        yaw = float(quaternion_yaw(cube.q)[0])
        self.pick(pos, yaw, lift_z=0.15)
