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
        # Unwind the wrist before the next nut, so its turn stays inside joint 7's range.
        self.move(tcp_p + [0, 0, 0.1], top_down(0.0), OPEN, settle=5)


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of `angle` about the unit vector `axis` (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


class DoorOracle(Oracle):
    """Grasp the lever from the handle side, roll the wrist to turn it past the latch, then pull
    the door round its hinge, the grasp riding on the door."""

    env_ids = ("Door-v1",)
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


class PickPlaceOracle(Oracle):
    """Top-down grasp of each item in plan order, carried over the bin walls into its quadrant.

    The wrist's roll is kept near where the reset pose has it relative to the arm's heading: the
    grasp yaw is the symmetry-equivalent yaw nearest that which keeps the hand clear of the bin's
    walls and the other items, and the item turns with the arm on the way over, so the last joint
    never runs into its limit."""

    env_ids = ("PickPlaceCan-v1", "PickPlaceMilk-v1", "PickPlaceCereal-v1", "PickPlaceBread-v1",
               "PickPlaceCanBread-v1", "PickPlaceCerealMilk-v1")
    grasp_depth: ClassVar[float] = 0.025  # TCP below the item's top
    floor_clearance: ClassVar[float] = 0.018  # lowest TCP height above the bin floor
    carry_clearance: ClassVar[float] = 0.04  # item bottom above walls and placed items
    release_gap: ClassVar[float] = 0.008  # item bottom above the floor at release
    hover: ClassVar[float] = 0.06
    # The Panda hand in the TCP frame (ManiSkill's collision shapes): the palm is 0.208 m along
    # the closing axis, 0.064 m across, its underside 0.037 m above the TCP; open fingers span
    # 0.04-0.066 m out along the closing axis and reach 0.01 m below it.
    palm_half: ClassVar[tuple[float, float]] = (0.104, 0.032)
    palm_above_tcp: ClassVar[float] = 0.037
    finger_out: ClassVar[float] = 0.053
    finger_radius: ClassVar[float] = 0.017
    finger_below_tcp: ClassVar[float] = 0.01
    max_opening: ClassVar[float] = 0.07  # widest item side a grasp closes across
    safe_gap: ClassVar[float] = 0.01

    def solve(self):
        self.rest_yaw = self.tcp_closing_yaw() - self.heading(self.tcp()[0])
        for item in self.task.items:
            self.place(item)

    def heading(self, pos: np.ndarray) -> float:
        return math.atan2(pos[1] - self.base[1], pos[0] - self.base[0])

    def carry_height(self, item) -> float:
        """Lowest item-centre height that clears the walls and every other item."""
        task = self.task
        top = task.wall_top
        for other in task.items:
            if other is not item:
                top = max(top, task.item_actors[other.key].pose.p[0, 2].item()
                          + other.half_size[2])
        return top + self.carry_clearance + item.half_size[2]

    def clearance(self, item, xy: np.ndarray, tcp_z: float, closing: float) -> float:
        """Smallest gap (m) between the open hand at a grasp pose and the source bin's walls or
        the other items, counting only what reaches the hand's height."""
        task = self.task
        along = np.array([math.cos(closing), math.sin(closing)])
        across = np.array([-along[1], along[0]])
        gaps = [1.0]
        palm_z = tcp_z + self.palm_above_tcp
        if palm_z < task.wall_top + self.safe_gap:
            extent = np.abs(along) * self.palm_half[0] + np.abs(across) * self.palm_half[1]
            inner = np.array(task.floor_half[:2]) - task.wall_half_thickness
            gaps += list(inner - np.abs(xy - np.array(task.source_bin_xy)) - extent)
        for other in task.items:
            if other is item:
                continue
            pose = task.item_actors[other.key].pose.p[0].cpu().numpy()
            top, rel = pose[2] + other.half_size[2], pose[:2] - xy
            if tcp_z - self.finger_below_tcp < top:
                for side in (1, -1):
                    gaps.append(np.linalg.norm(rel - side * self.finger_out * along)
                                - other.footprint_radius - self.finger_radius)
            if palm_z < top:
                off = np.abs([rel @ along, rel @ across]) - np.array(self.palm_half)
                gaps.append(np.linalg.norm(np.maximum(off, 0)) - other.footprint_radius)
        return min(gaps)

    def grasp_yaw(self, item, xy: np.ndarray, yaw: float, tcp_z: float) -> float:
        """The closing yaw nearest the wrist's rest roll among those that fit the item and keep
        the hand clear (the clearest one if none is)."""
        preferred = self.rest_yaw + self.heading(xy)
        if item.shape == "cylinder":
            base, period = preferred, math.pi / 8
        else:  # across the item's short side (its y), or either side if both fit the fingers
            base = yaw + math.pi / 2
            fits = 2 * max(item.half_size[:2]) <= self.max_opening
            period = math.pi / 2 if fits else math.pi
        base = nearest_yaw(base, preferred, period)
        candidates = [base + k * period for k in range(-8, 9)
                      if abs(base + k * period - preferred) <= math.pi / 2 + 1e-6]
        scored = [(self.clearance(item, xy, tcp_z, c), c) for c in candidates]
        safe = [c for gap, c in scored if gap >= self.safe_gap]
        if safe:
            return min(safe, key=lambda c: abs(c - preferred))
        return max(scored)[1]

    def place(self, item):
        task = self.task
        actor = task.item_actors[item.key]
        pos = actor.pose.p[0].cpu().numpy()
        yaw = float(quaternion_yaw(actor.pose.q)[0])
        grasp_z = max(pos[2] + item.half_size[2] - self.grasp_depth,
                      task.floor_top + self.floor_clearance)
        grasp = np.r_[pos[:2], grasp_z]
        rot = top_down(self.grasp_yaw(item, pos[:2], yaw, grasp_z))
        carry_tcp = self.carry_height(item) + grasp_z - pos[2]

        tcp, _ = self.tcp()
        self.move(np.r_[tcp[:2], max(tcp[2], carry_tcp)], self.tcp()[1], self.gripper)
        self.move(np.r_[grasp[:2], max(carry_tcp, grasp_z + self.hover)], rot, OPEN)
        self.move(grasp, rot, OPEN, settle=8)
        self.grip(grasp, rot, CLOSED)
        self.move(np.r_[grasp[:2], carry_tcp], rot, CLOSED)

        # The item is rigid in the hand now: put its centre over the quadrant's centre.
        tcp_p, tcp_r = self.tcp()
        offset = tcp_r.T @ (actor.pose.p[0].cpu().numpy() - tcp_p)
        target = task.compartment_center(item.compartment).cpu().numpy()
        turn = self.heading(np.r_[target, 0.0]) - self.heading(tcp_p)
        new_rot = top_down(self.tcp_closing_yaw() + turn)
        carry_item = np.r_[target, self.carry_height(item)]
        self.move(carry_item - new_rot @ offset, new_rot, CLOSED, settle=8)
        item_p = actor.pose.p[0].cpu().numpy()
        tcp_p, _ = self.tcp()
        # Lower until the item nearly touches the floor, the palm staying above the walls.
        release = task.floor_top + item.half_size[2] + self.release_gap - item_p[2]
        release = max(tcp_p[2] + release, task.wall_top + self.safe_gap - self.palm_above_tcp)
        self.move(np.r_[tcp_p[:2] + target - item_p[:2], release], new_rot, CLOSED, settle=6)
        tcp_p, _ = self.tcp()
        self.grip(tcp_p, new_rot, OPEN, steps=10)
        self.move(np.r_[tcp_p[:2], carry_tcp], new_rot, OPEN, settle=4)
