"""Scripted solutions that read privileged poses: proof that each task is solvable and that its
success check is right. They drive the robot only through ManiSkill's `pd_ee_pose` controller
(absolute TCP targets, interpolated); nothing is teleported. Not PSL: no vision, no planner.

Each task's oracle lives in the task's own file (`Oracle.solves`); this module holds their
shared primitives. Use: `Oracle.for_env(env).run(seed)` on an env made with
`control_mode="pd_ee_pose"`.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import torch
from mani_skill.utils.geometry.rotation_conversions import (
    matrix_to_euler_angles,
    quaternion_to_matrix,
)

from .base import CLOSED, OPEN, PSLTaskEnv


def top_down(closing_yaw: float) -> np.ndarray:
    """TCP rotation pointing down with the fingers closing along `closing_yaw` (world)."""
    closing = np.array([math.cos(closing_yaw), math.sin(closing_yaw), 0.0])
    approach = np.array([0.0, 0.0, -1.0])
    return np.stack([np.cross(closing, approach), closing, approach], axis=1)


def nearest_yaw(yaw: float, reference: float, period: float) -> float:
    """The yaw equivalent to `yaw` modulo `period` closest to `reference`."""
    return yaw + period * round((reference - yaw) / period)


class Oracle:
    """Moves the TCP through waypoints with the gripper held open or closed."""

    solves: ClassVar[tuple[type[PSLTaskEnv], ...]] = ()
    """The task classes this oracle solves (and their subclasses): defining it sets their
    `oracle`, so a task's file holds its oracle."""
    speed: ClassVar[float] = 0.01  # metres of TCP travel per control step
    turn_speed: ClassVar[float] = 0.08  # radians per control step

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        for task in cls.solves:
            task.oracle = cls

    def __init__(self, env):
        self.env = env
        self.task: PSLTaskEnv = env.unwrapped
        assert self.task.control_mode == "pd_ee_pose", "oracles drive pd_ee_pose"
        self.base = self.task.agent.robot.pose.p[0].cpu().numpy()
        self.steps = 0
        self.gripper = OPEN
        self.info: dict = {}

    @classmethod
    def for_env(cls, env) -> Oracle:
        task = env.unwrapped
        if getattr(task, "oracle", None) is None:
            raise KeyError(f"{task.spec_id()} has no oracle")
        return task.oracle(env)

    # ----------------------------------------------------------- primitives
    def tcp(self) -> tuple[np.ndarray, np.ndarray]:
        pose = self.task.agent.tcp_pose
        rot = quaternion_to_matrix(pose.q)[0].cpu().numpy()
        return pose.p[0].cpu().numpy(), rot

    def tcp_closing_yaw(self) -> float:
        _, rot = self.tcp()
        return math.atan2(rot[1, 1], rot[0, 1])

    def step(self, pos: np.ndarray, rot: np.ndarray, gripper: float):
        euler = matrix_to_euler_angles(torch.as_tensor(rot[None], dtype=torch.float32), "XYZ")[0]
        action = np.concatenate([pos - self.base, euler.numpy(), [gripper]]).astype(np.float32)
        _, _, _, _, self.info = self.env.step(action)
        self.steps += 1
        self.gripper = gripper

    def move(self, pos, rot, gripper: float, settle: int = 6):
        """Straight line (and slerp-free linear rotation blend) to a TCP pose, then settle."""
        p0, r0 = self.tcp()
        pos = np.asarray(pos, dtype=np.float64)
        angle = math.acos(np.clip((np.trace(r0.T @ rot) - 1) / 2, -1, 1))
        n = max(1, math.ceil(max(np.linalg.norm(pos - p0) / self.speed, angle / self.turn_speed)))
        for i in range(1, n + 1):
            t = i / n
            self.step(p0 + t * (pos - p0), _blend(r0, rot, t), gripper)
        for _ in range(settle):
            self.step(pos, rot, gripper)

    def grip(self, pos, rot, gripper: float, steps: int = 12):
        for _ in range(steps):
            self.step(np.asarray(pos), rot, gripper)

    def run(self, seed: int) -> dict:
        self.env.reset(seed=seed)
        self.steps = 0
        self.solve()
        p, r = self.tcp()
        for _ in range(5):  # let objects settle before judging
            self.step(p, r, self.gripper)
        return {"success": bool(self.info["success"][0]), "steps": self.steps}

    def solve(self):
        raise NotImplementedError

    def plan_order(self, plan: list[tuple[str, str]]) -> list[tuple[str, str]]:
        """The task's plan stages in the order `solve` does them (the plan's own by default),
        for whoever follows the oracle stage by stage."""
        return list(plan)

    def pick(self, grasp_pos: np.ndarray, closing_yaw: float, lift_z: float,
             hover: float = 0.08) -> np.ndarray:
        """Top-down grasp at `grasp_pos`, then straight up to `lift_z`; returns the rotation."""
        rot = top_down(nearest_yaw(closing_yaw, self.tcp_closing_yaw(), math.pi))
        above = grasp_pos + [0, 0, hover]
        self.move(above, rot, OPEN)
        self.move(grasp_pos, rot, OPEN, settle=8)
        self.grip(grasp_pos, rot, CLOSED)
        self.move(np.r_[grasp_pos[:2], lift_z], rot, CLOSED)
        return rot


def _blend(r0: np.ndarray, r1: np.ndarray, t: float) -> np.ndarray:
    """Rotation a fraction t of the way from r0 to r1 (axis-angle interpolation)."""
    rel = r0.T @ r1
    angle = math.acos(np.clip((np.trace(rel) - 1) / 2, -1, 1))
    if angle < 1e-6:
        return r1
    axis = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
    axis /= 2 * math.sin(angle)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = t * angle
    return r0 @ (np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * k @ k)


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of `angle` about the unit vector `axis` (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k
