"""Meta-World's bin-picking: move the cube from the red bin into the blue bin."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import sapien
import torch
from mani_skill.utils.structs import Actor
from mani_skill.utils.structs.pose import Pose

from ..base import PSLTaskEnv, register, render_material
from ..oracle import CLOSED, OPEN, Oracle
from .common import from_metaworld

RED = (0.75, 0.12, 0.1, 1.0)
BLUE = (0.12, 0.25, 0.8, 1.0)
GREEN = (0.15, 0.7, 0.2, 1.0)


@register("MWBinPicking-v1", max_episode_steps=200)
class MWBinPickingEnv(PSLTaskEnv):
    """**Task Description:**
    Meta-World v2's bin-picking on ManiSkill: grasp the cube in the red bin, carry it over the
    walls and put it down in the blue bin.

    Geometry is Meta-World's `binA.xml` / `objA.xml` where the Panda allows it: open bins with a
    1 cm floor and walls 1 cm thick and 6 cm high (their tops 6 cm above the table), a 4 cm
    cube, the two bins side by side with a 4 cm gap, the red one on the robot's left
    (Meta-World's x = -0.12), the blue one on its right (x = +0.12), both 0.7 m in front of the
    Sawyer's base (Meta-World's frame: x to the robot's right, y forward; here x forward, y left).

    Scaled to the Panda (each where it must be):
    - the bins are 27 cm square instead of 20 cm (inner half 12.5 cm): Meta-World's spawn range
      (18 cm across, 10 cm deep) fills its 18 cm inner bin edge to edge, and the Panda's open
      fingers reach 6.6 cm out from the TCP along the closing axis (the Sawyer's far less), so a
      cube 5 cm from a wall could not be grasped without the fingers hitting it. At 12.5 cm a
      grasp closing along x (the bins' 10 cm spawn depth) keeps 9 mm clear of the walls anywhere
      in the range; the bins' centres move out to ±15.5 cm to keep the 4 cm gap;
    - the pair sits 0.58 m in front of the base, not 0.7 m: with the wider bins the red bin's far
      spawn corner would be 0.79 m from the base, beyond the Panda's top-down reach with the
      hand low in a bin (≈ 0.78 m); at 0.58 m it is 0.68 m away.
    Meta-World's spawn range itself is kept (18 × 10 cm, the cube's yaw fixed, as there).

    The blue bin's label is the top 5 mm of its floor, its own actor, so its estimate (the
    centre of what the cameras see of it) is the bin's centre where the cube goes down.

    **Randomizations:**
    - the cube's xy is uniform in Meta-World's range around the red bin's centre (±5 cm forward,
      ±9 cm sideways); it rests on the bin floor, its yaw 0 (Meta-World's)

    **Success Conditions:**
    - the cube's centre is within 5 cm (xy) of the blue bin's centre (Meta-World's
      `obj_to_target <= 0.05`, measured there in 3-D to a point at the resting cube's height:
      for a cube resting on the floor the same distance), between the bin's floor and its walls'
      top, and the robot has let go of it (ours: Meta-World counts a cube held inside the bin)
    """

    paper_name = "MW-Bin-Picking"
    aliases = ("BinPicking", "MW-BinPicking")
    suite = "metaworld"
    description = "move the cube in the red bin into the blue bin."
    reference_plan = (("cube in red bin", "grasp"), ("blue bin", "place"))
    labels = ("cube in red bin", "red bin", "blue bin")
    paper_reply = "[(“cube in red bin”, “grasp”), (“blue bin”, “place”)]"
    grasp_offset = 0.04

    # Meta-World's bins (binA.xml), widened for the Panda's fingers (see the docstring).
    bin_half: ClassVar[float] = 0.135
    """Half the outer side of a bin."""
    wall_half_thickness: ClassVar[float] = 0.005
    wall_height: ClassVar[float] = 0.06
    floor_thickness: ClassVar[float] = 0.01
    bin_gap: ClassVar[float] = 0.04
    bins_forward: ClassVar[float] = 0.58
    """Distance of the bins' centres in front of the robot base (m)."""
    floor_plate: ClassVar[float] = 0.005
    """Thickness of the blue floor's top layer that is the "blue bin" actor."""
    cube_half: ClassVar[float] = 0.02
    spawn_half: ClassVar[tuple[float, float]] = (0.05, 0.09)  # (forward, sideways)
    success_radius: ClassVar[float] = 0.05
    cube_friction: ClassVar[float] = 1.0
    lift_clearance: ClassVar[float] = 0.03
    """Cube bottom above the walls' top that counts as lifted out (reward stage)."""

    # Front-left and back-right, high: together they see every side of both bins' floors
    # past the walls, the cube wherever it is and the blue floor's whole extent.
    global_camera_eyes = {"global_left": (0.3, 0.4, 0.95), "global_right": (-0.35, -0.5, 0.95)}
    global_camera_target = (-0.035, 0.0, 0.0)
    global_camera_fov = 1.0

    @property
    def red_bin_xy(self) -> tuple[float, float]:
        return from_metaworld(-self.bin_centre_offset, self.bins_forward)

    @property
    def blue_bin_xy(self) -> tuple[float, float]:
        return from_metaworld(self.bin_centre_offset, self.bins_forward)

    @property
    def bin_centre_offset(self) -> float:
        return self.bin_half + self.bin_gap / 2

    @property
    def inner_half(self) -> float:
        return self.bin_half - 2 * self.wall_half_thickness

    @property
    def wall_top(self) -> float:
        return self.wall_height

    @property
    def floor_top(self) -> float:
        return self.floor_thickness

    def condition_params(self):
        """A place is the success region seen from the blue floor plate's centre: the cube's
        centre within `success_radius` in xy, between the floor and the walls' top."""
        plate_z = self.floor_top - self.floor_plate / 2
        return {
            "place": {
                "xy_tol": self.success_radius,
                "xy_box": None,
                "dz_min": self.floor_top - plate_z,
                "dz_max": self.wall_top - plate_z,
            }
        }

    # ---------------------------------------------------------------- build
    def _load_objects(self):
        self.red_bin = self._build_bin("red_bin", self.red_bin_xy, RED, floor=True)
        self.blue_walls = self._build_bin("blue_bin_walls", self.blue_bin_xy, BLUE, floor=False)
        self.blue_floor = self._build_blue_floor()
        builder = self.scene.create_actor_builder()
        material = sapien.physx.PhysxMaterial(self.cube_friction, self.cube_friction, 0.0)
        h = self.cube_half
        builder.add_box_collision(half_size=[h] * 3, material=material, density=500)
        builder.add_box_visual(half_size=[h] * 3, material=render_material(GREEN))
        builder.initial_pose = sapien.Pose([*self.red_bin_xy, self.floor_top + h])
        self.cube = builder.build(name="cube")
        return {
            "cube in red bin": [self.cube],
            "red bin": [self.red_bin],
            "blue bin": [self.blue_floor],
        }

    def _build_bin(self, name: str, xy, color, floor: bool) -> Actor:
        """Four walls (and the floor, for the red bin; the blue one's is `_build_blue_floor`
        over a base of the rest of its thickness)."""
        builder = self.scene.create_actor_builder()
        visual = render_material(color)
        b, t, h = self.bin_half, self.wall_half_thickness, self.wall_height / 2
        boxes = [
            ((0, b - t, h), (b, t, h)),
            ((0, -(b - t), h), (b, t, h)),
            ((b - t, 0, h), (t, b - 2 * t, h)),
            ((-(b - t), 0, h), (t, b - 2 * t, h)),
        ]
        inner = b - 2 * t
        if floor:
            boxes.append(((0, 0, self.floor_top / 2), (inner, inner, self.floor_top / 2)))
        else:
            below = (self.floor_top - self.floor_plate) / 2
            boxes.append(((0, 0, below), (inner, inner, below)))
        for centre, half in boxes:
            builder.add_box_collision(sapien.Pose(list(centre)), half)
            builder.add_box_visual(sapien.Pose(list(centre)), half, visual)
        builder.initial_pose = sapien.Pose([*xy, 0])
        return builder.build_kinematic(name=name)

    def _build_blue_floor(self) -> Actor:
        half = (self.inner_half, self.inner_half, self.floor_plate / 2)
        builder = self.scene.create_actor_builder()
        builder.add_box_collision(half_size=half)
        builder.add_box_visual(half_size=half, material=render_material(BLUE))
        builder.initial_pose = sapien.Pose([*self.blue_bin_xy, self.floor_top - half[2]])
        return builder.build_kinematic(name="blue_bin")

    def _initialize_objects(self, env_idx: torch.Tensor):
        b = len(env_idx)
        fx, sy = self.spawn_half
        xyz = torch.zeros((b, 3))
        xyz[:, :2] = torch.tensor(self.red_bin_xy) + self._uniform(b, (-fx, -sy), (fx, sy))
        xyz[:, 2] = self.floor_top + self.cube_half
        self.cube.set_pose(Pose.create_from_pq(xyz, torch.tensor([1.0, 0, 0, 0]).expand(b, 4)))

    # ------------------------------------------------------------- evaluate
    def blue_bin_centre(self) -> torch.Tensor:
        return torch.tensor(self.blue_bin_xy, device=self.device)

    def evaluate(self):
        p = self.cube.pose.p
        grasped = self.agent.is_grasping(self.cube)
        to_target = torch.linalg.norm(p[:, :2] - self.blue_bin_centre(), dim=-1)
        bottom = p[:, 2] - self.cube_half
        lifted = bottom > self.wall_top + self.lift_clearance
        inside = (
            (to_target <= self.success_radius)
            & (p[:, 2] > self.floor_top)
            & (p[:, 2] < self.wall_top)
        )
        over_blue = ((p[:, :2] - self.blue_bin_centre()).abs() < self.inner_half).all(-1)
        return {
            "cube_grasped": grasped,
            "cube_lifted": lifted,
            "cube_over_blue_bin": over_blue,
            "cube_in_blue_bin": inside,
            "released": ~grasped,
            "obj_to_target": to_target,
            "success": inside & ~grasped,
        }

    def compute_dense_reward(self, obs, action, info):
        """Staged (robosuite's shape): reach ≤ 0.1, grasp 0.35, lift to the carry height
        0.35–0.5, carried over the blue bin 0.5–0.7, in the bin 0.7–0.9 (closer to the centre,
        lower), success 1."""
        p = self.cube.pose.p
        reach = (1 - torch.tanh(10 * torch.linalg.norm(self.agent.tcp_pose.p - p, dim=-1))) * 0.1
        grasped = info["cube_grasped"].float()
        carry_z = self.wall_top + self.lift_clearance + self.cube_half
        lift = grasped * (0.35 + (1 - torch.tanh(15 * (carry_z - p[:, 2]).clamp(min=0))) * 0.15)
        xy_d = info["obj_to_target"]
        high = (p[:, 2] > self.wall_top + self.cube_half).float()
        hover = grasped * high * (0.5 + (1 - torch.tanh(10 * xy_d)) * 0.2)
        down = info["cube_over_blue_bin"].float() * (
            0.7
            + (1 - torch.tanh(10 * xy_d)) * 0.1
            + (1 - torch.tanh(10 * (p[:, 2] - self.floor_top - self.cube_half).clamp(min=0))) * 0.1
        )
        staged = torch.stack([reach, grasped * 0.35, lift, hover, down]).max(dim=0).values
        return torch.where(info["success"], torch.ones_like(staged), staged)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info)


class MWBinPickingOracle(Oracle):
    """Top-down grasp closing along x (the cube's faces; the bins' short spawn axis, so the
    fingers keep clear of the walls), carried over the walls, set down on the blue bin's centre
    and let go."""

    solves = (MWBinPickingEnv,)
    grasp_above_centre: ClassVar[float] = 0.005
    carry_clearance: ClassVar[float] = 0.05  # cube bottom above the walls' top
    release_gap: ClassVar[float] = 0.01  # cube bottom above the floor at release

    def solve(self):
        task: MWBinPickingEnv = self.task
        cube = task.cube.pose.p[0].cpu().numpy()
        grasp = np.r_[cube[:2], cube[2] + self.grasp_above_centre]
        carry_tcp = task.wall_top + self.carry_clearance + task.cube_half + self.grasp_above_centre
        rot = self.pick(grasp, 0.0, lift_z=carry_tcp, hover=0.06)
        target = np.asarray(task.blue_bin_xy)
        tcp_p, tcp_r = self.tcp()
        offset = task.cube.pose.p[0].cpu().numpy()[:2] - tcp_p[:2]  # keep the cube's slip
        self.move(np.r_[target - offset, carry_tcp], rot, CLOSED, settle=6)
        release = task.floor_top + task.cube_half + self.release_gap + self.grasp_above_centre
        self.move(np.r_[target - offset, release], rot, CLOSED, settle=6)
        tcp_p, _ = self.tcp()
        self.grip(tcp_p, rot, OPEN, steps=10)
        self.move(np.r_[tcp_p[:2], carry_tcp + 0.05], rot, OPEN, settle=4)
