"""Scripted solutions that read privileged poses: proof that each task is solvable and that its
success check is right. They drive the robot only through ManiSkill's `pd_ee_pose` controller
(absolute TCP targets, interpolated); nothing is teleported. Not PSL: no vision, no planner.

Use: `Oracle.for_env(env).run(seed)` on an env made with `control_mode="pd_ee_pose"`.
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

from .base import PSLTaskEnv, quaternion_yaw

OPEN, CLOSED = 1.0, -1.0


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

    registry: ClassVar[dict[str, type[Oracle]]] = {}
    env_ids: ClassVar[tuple[str, ...]] = ()
    speed: ClassVar[float] = 0.01  # metres of TCP travel per control step
    turn_speed: ClassVar[float] = 0.08  # radians per control step

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        for env_id in cls.env_ids:
            Oracle.registry[env_id] = cls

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
        env_id = env.unwrapped.spec_id()
        if env_id not in cls.registry:
            raise KeyError(f"no oracle for {env_id}; oracles: {sorted(cls.registry)}")
        return cls.registry[env_id](env)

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


class LiftOracle(Oracle):
    env_ids = ("Lift-v1",)

    def solve(self):
        cube = self.task.cube.pose
        pos = cube.p[0].cpu().numpy()
        yaw = float(quaternion_yaw(cube.q)[0])
        self.pick(pos, yaw, lift_z=0.15)


class NutAssemblyOracle(Oracle):
    env_ids = ("NutAssembly-v1", "NutAssemblySquare-v1", "NutAssemblyRound-v1")
    carry_clearance: ClassVar[float] = 0.05  # nut bottom above the peg top while carrying
    release_height: ClassVar[float] = 0.025  # nut centre above the peg top at release

    def solve(self):
        for geo in self.task.nuts:
            self.place_nut(geo)

    def place_nut(self, geo):
        task = self.task
        nut = task.nut_actors[geo.key]
        handle = task.handle_position(geo.key)[0].cpu().numpy()
        nut_yaw = float(quaternion_yaw(nut.pose.q)[0])
        carry_z = task.peg_top + geo.thickness / 2 + self.carry_clearance
        self.pick(handle, nut_yaw + math.pi / 2, lift_z=carry_z + 0.02)

        # The nut is now rigid in the hand: express it in the TCP frame, then choose a TCP pose
        # that puts the nut's centre over the peg (square nuts also turn square to the peg).
        tcp_p, tcp_r = self.tcp()
        nut_p = nut.pose.p[0].cpu().numpy()
        nut_yaw = float(quaternion_yaw(nut.pose.q)[0])
        offset = tcp_r.T @ (nut_p - tcp_p)
        # Pegs sit near the edge of the Panda's reach: turn the nut so its handle (where the
        # TCP is) points back toward the robot, keeping square nuts square to their peg.
        turn = (math.pi - nut_yaw + math.pi) % (2 * math.pi) - math.pi
        closing = self.tcp_closing_yaw() + turn
        new_rot = top_down(closing)
        peg = task.peg_position(geo.key)[0].cpu().numpy()
        target_nut = np.r_[peg[:2], carry_z]
        self.move(target_nut - new_rot @ offset, new_rot, CLOSED, settle=10)
        # Correct residual error once with the measured nut pose.
        nut_p = nut.pose.p[0].cpu().numpy()
        tcp_p, _ = self.tcp()
        self.move(tcp_p + np.r_[peg[:2] - nut_p[:2], 0.0], new_rot, CLOSED, settle=6)
        tcp_p, _ = self.tcp()
        drop = task.peg_top + self.release_height - nut.pose.p[0, 2].item()
        self.move(tcp_p + [0, 0, drop], new_rot, CLOSED, settle=6)
        tcp_p, _ = self.tcp()
        self.grip(tcp_p, new_rot, OPEN, steps=10)
        self.move(tcp_p + [0, 0, 0.1], new_rot, OPEN, settle=15)
