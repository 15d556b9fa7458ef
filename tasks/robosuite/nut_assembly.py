"""Robosuite's NutAssembly family: square (gold) and round (silver) nuts onto their pegs."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import sapien
import torch
from mani_skill.utils.structs import Actor
from mani_skill.utils.structs.pose import Pose

from ..base import PSLTaskEnv, quaternion_yaw, register, render_material, yaw_quaternions
from ..oracle import CLOSED, OPEN, Oracle, top_down
from .common import from_robosuite, staged_progress

GOLD = (0.85, 0.65, 0.15, 1.0)
SILVER = (0.72, 0.72, 0.76, 1.0)
GOLD_PEG = (0.75, 0.55, 0.2, 1.0)
SILVER_PEG = (0.55, 0.55, 0.6, 1.0)


@dataclass(frozen=True)
class NutGeometry:
    """One nut and its peg, in robosuite's dimensions (metres, robosuite table frame)."""

    label: str  # "gold nut" / "silver nut"
    peg_label: str
    shape: str  # "square" / "round"
    color: tuple[float, float, float, float]
    peg_color: tuple[float, float, float, float]
    peg_xy: tuple[float, float]
    spawn_x: tuple[float, float]
    spawn_y: tuple[float, float]
    handle_x: float  # handle box centre along the nut's +x
    handle_half: tuple[float, float, float] = (0.025, 0.016, 0.01)
    bar_half_width: float = 0.0105
    thickness: float = 0.02

    @property
    def key(self) -> str:
        return self.label.replace(" ", "_")


SQUARE = NutGeometry("gold nut", "gold peg", "square", GOLD, GOLD_PEG, (0.23, 0.10),
                     (-0.115, -0.11), (0.11, 0.225), handle_x=0.054)
ROUND = NutGeometry("silver nut", "silver peg", "round", SILVER, SILVER_PEG, (0.23, -0.10),
                    (-0.115, -0.11), (-0.225, -0.11), handle_x=0.06)


class NutAssemblyBase(PSLTaskEnv):
    """**Task Description:**
    Robosuite's NutAssembly on ManiSkill: pick each nut up by its handle and drop it over its peg
    (gold/square nut → gold/square peg, silver/round nut → silver/round peg).

    **Randomizations:**
    - each nut's xy in robosuite's spawn box on the robot's side of the pegs
      (x ∈ [-0.115, -0.11], y ∈ [0.11, 0.225] square / [-0.225, -0.11] round, robosuite frame)
    - each nut's yaw is uniform in [0, 2π)

    **Success Conditions:**
    - every nut is within 3 cm of its peg in x and y and lower than table + 5 cm (robosuite's
      `on_peg`), and the gripper has let go of it with its TCP more than 4.24 cm from the nut's
      ring centre (robosuite's `r_reach < 0.6`)
    """

    paper_name = "RS-NutAssembly"
    suite = "robosuite"
    description = ("The silver nut goes on the silver peg and the gold nut goes on the gold "
                   "peg.")
    reference_plan = (("silver nut", "grasp"), ("silver peg", "place"),
                      ("gold nut", "grasp"), ("gold peg", "place"))
    labels = ("silver nut", "silver peg", "gold nut", "gold peg")
    paper_reply = ("[(“silver nut”, “grasp”), (“silver peg”, “place”"
                   "),(“gold nut”, “grasp”), (“gold peg”, “place”)]")
    grasp_part = "handle"  # robosuite's nuts are held by their handles
    # The pegs sit at the edge of the Panda's top-down reach from ManiSkill's (lower) base: 9 cm
    # above the peg, not the official 12.5, keeps the nut 1.5 cm clear of it.
    place_offset = 0.09

    nuts: ClassVar[tuple[NutGeometry, ...]] = (SQUARE, ROUND)
    pegs: ClassVar[tuple[NutGeometry, ...]] = (SQUARE, ROUND)
    square_ring_side: ClassVar[float] = 0.03325
    round_ring_radius: ClassVar[float] = 0.042
    square_peg_half: ClassVar[float] = 0.016
    round_peg_radius: ClassVar[float] = 0.02
    peg_half_height: ClassVar[float] = 0.1
    peg_center_z: ClassVar[float] = 0.03  # robosuite: peg body at 0.85 over a 0.82 table top
    on_peg_xy: ClassVar[float] = 0.03
    on_peg_z: ClassVar[float] = 0.05
    nut_friction: ClassVar[float] = 1.0
    lift_height: ClassVar[float] = 0.2  # robosuite's lift target above the table

    @property
    def peg_top(self) -> float:
        return self.peg_center_z + self.peg_half_height

    # ---------------------------------------------------------------- build
    def _load_objects(self):
        material = sapien.physx.PhysxMaterial(self.nut_friction, self.nut_friction, 0.0)
        self.nut_actors: dict[str, Actor] = {}
        self.peg_actors: dict[str, Actor] = {}
        vocab = {}
        for geo in self.pegs:
            peg = self._build_peg(geo)
            self.peg_actors[geo.key] = peg
            vocab[geo.peg_label] = [peg]
        for geo in self.nuts:
            nut = self._build_nut(geo, material)
            self.nut_actors[geo.key] = nut
            vocab[geo.label] = [nut]
        return vocab

    def _build_nut(self, geo: NutGeometry, material) -> Actor:
        builder = self.scene.create_actor_builder()
        visual = render_material(geo.color)
        half_t = geo.thickness / 2
        w = geo.bar_half_width
        if geo.shape == "square":
            side, outer = self.square_ring_side, self.square_ring_side + w
            bars = [(sapien.Pose([side * sx, side * sy, 0]), (w if sx else outer,
                                                              w if sy else outer, half_t))
                    for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1))]
        else:
            r = self.round_ring_radius
            half_len = (r + w) * math.tan(math.pi / 8)
            bars = []
            for k in range(8):
                a = k * math.pi / 4
                q = [math.cos(a / 2), 0, 0, math.sin(a / 2)]
                bars.append((sapien.Pose([r * math.cos(a), r * math.sin(a), 0], q),
                             (w, half_len, half_t)))
        bars.append((sapien.Pose([geo.handle_x, 0, 0]), geo.handle_half))
        for pose, half in bars:
            builder.add_box_collision(pose=pose, half_size=half, material=material)
            builder.add_box_visual(pose=pose, half_size=half, material=visual)
        x, y = from_robosuite(sum(geo.spawn_x) / 2, sum(geo.spawn_y) / 2)
        builder.initial_pose = sapien.Pose([x, y, half_t])
        return builder.build(name=geo.key)

    def _build_peg(self, geo: NutGeometry) -> Actor:
        builder = self.scene.create_actor_builder()
        visual = render_material(geo.peg_color)
        h = self.peg_half_height
        if geo.shape == "square":
            half = (self.square_peg_half, self.square_peg_half, h)
            builder.add_box_collision(half_size=half)
            builder.add_box_visual(half_size=half, material=visual)
        else:
            upright = sapien.Pose(q=[math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0])
            builder.add_cylinder_collision(pose=upright, radius=self.round_peg_radius,
                                           half_length=h)
            builder.add_cylinder_visual(pose=upright, radius=self.round_peg_radius,
                                        half_length=h, material=visual)
        x, y = from_robosuite(*geo.peg_xy)
        builder.initial_pose = sapien.Pose([x, y, self.peg_center_z])
        return builder.build_kinematic(name=geo.peg_label.replace(" ", "_"))

    def _initialize_objects(self, env_idx: torch.Tensor):
        b = len(env_idx)
        for geo in self.nuts:
            lo = from_robosuite(geo.spawn_x[0], geo.spawn_y[0])
            hi = from_robosuite(geo.spawn_x[1], geo.spawn_y[1])
            xyz = torch.zeros((b, 3))
            xyz[:, :2] = self._uniform(b, lo, hi)
            xyz[:, 2] = geo.thickness / 2
            yaw = torch.rand(b) * 2 * math.pi
            self.nut_actors[geo.key].set_pose(Pose.create_from_pq(xyz, yaw_quaternions(yaw)))

    # ------------------------------------------------------------ privileged
    def handle_position(self, key: str) -> torch.Tensor:
        """World position of a nut's handle centre: where a top-down grasp closes."""
        geo = next(g for g in self.nuts if g.key == key)
        nut = self.nut_actors[key]
        offset = Pose.create_from_pq(torch.tensor([[geo.handle_x, 0.0, 0.0]], device=self.device))
        return (nut.pose * offset).p

    def grasp_site(self, label: str) -> torch.Tensor | None:
        geo = next((g for g in self.nuts if g.label == label), None)
        return None if geo is None else self.handle_position(geo.key)

    def peg_position(self, key: str) -> torch.Tensor:
        return self.peg_actors[key].pose.p

    # --------------------------------------------------------------- success
    def evaluate(self):
        info = {}
        placed = []
        for geo in self.nuts:
            nut = self.nut_actors[geo.key]
            delta = nut.pose.p - self.peg_position(geo.key)
            near = (delta[:, :2].abs() < self.on_peg_xy).all(dim=-1)
            low = nut.pose.p[:, 2] < self.on_peg_z
            grasped = self.agent.is_grasping(nut)
            on_peg = near & low & self.gripper_away(nut, grasped)
            info[f"{geo.key}_grasped"] = grasped
            info[f"{geo.key}_on_peg"] = on_peg
            placed.append(on_peg)
        placed = torch.stack(placed, dim=-1)
        info["num_on_peg"] = placed.sum(dim=-1)
        info["success"] = placed.all(dim=-1)
        return info

    def compute_dense_reward(self, obs, action, info):
        """Placed nuts + robosuite's staged reward (reach 0.1, grasp 0.35, lift 0.5, hover 0.7)
        over the nuts not yet placed; robosuite's for one nut, and it counts progress for two."""
        inf = torch.tensor(float("inf"), device=self.device)
        reach_d, lift_d, hover_d, grasped = [], [], [], []
        for geo in self.nuts:
            active = ~info[f"{geo.key}_on_peg"]
            nut = self.nut_actors[geo.key]
            handle = self.handle_position(geo.key)
            reach_d.append(torch.where(active, torch.linalg.norm(
                self.agent.tcp_pose.p - handle, dim=-1), inf))
            lift_d.append(torch.where(active, (self.lift_height - nut.pose.p[:, 2]).clamp(min=0),
                                      inf))
            hover_d.append(torch.where(active, torch.linalg.norm(
                nut.pose.p[:, :2] - self.peg_position(geo.key)[:, :2], dim=-1), inf))
            grasped.append(active & info[f"{geo.key}_grasped"])
        nearest_peg = torch.stack(hover_d).min(dim=0).values
        staged = staged_progress(
            torch.stack(reach_d), torch.stack(grasped), torch.stack(lift_d),
            lambda r_lift: r_lift + (1 - torch.tanh(10 * nearest_peg)) * 0.2)
        return info["num_on_peg"].float() + staged

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info) / len(self.nuts)


@register("NutAssembly-v1", max_episode_steps=500)
class NutAssemblyEnv(NutAssemblyBase):
    __doc__ = NutAssemblyBase.__doc__


@register("NutAssemblySquare-v1", max_episode_steps=250)
class NutAssemblySquareEnv(NutAssemblyBase):
    __doc__ = NutAssemblyBase.__doc__.replace("each nut", "the gold (square) nut").replace(
        "every nut", "the gold nut")
    paper_name = "RS-NutAssemblySquare"
    aliases = ("RS-NutSquare", "NutSquare")
    description = "The gold nut goes on the gold peg."
    reference_plan = (("gold nut", "grasp"), ("gold peg", "place"))
    labels = ("gold nut", "gold peg", "silver peg")
    paper_reply = "[(“gold nut”, “grasp”), (“gold peg”, “place”)]"
    nuts = (SQUARE,)


@register("NutAssemblyRound-v1", max_episode_steps=250)
class NutAssemblyRoundEnv(NutAssemblyBase):
    __doc__ = NutAssemblyBase.__doc__.replace("each nut", "the silver (round) nut").replace(
        "every nut", "the silver nut")
    paper_name = "RS-NutAssemblyRound"
    aliases = ("RS-NutRound", "NutRound")
    description = "The silver nut goes on the silver peg."
    reference_plan = (("silver nut", "grasp"), ("silver peg", "place"))
    labels = ("silver nut", "silver peg", "gold peg")
    paper_reply = "[(“silver nut”, “grasp”), (“silver peg”, “place”)]"
    nuts = (ROUND,)


class NutAssemblyOracle(Oracle):
    solves = (NutAssemblyBase,)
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
