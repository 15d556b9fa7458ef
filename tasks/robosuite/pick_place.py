"""Robosuite's PickPlace family: move grocery items from a source bin into their compartments."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import sapien
import torch
from mani_skill.utils.structs import Actor
from mani_skill.utils.structs.pose import Pose

from ..base import PSLTaskEnv, register, render_material, yaw_quaternions
from .common import staged_progress

ROBOSUITE_BINS_BASE = (-0.5, -0.1)
"""The Panda's base in robosuite's bins arena (`base_xpos_offset["bins"]`), not the table's."""
REACH_SHIFT = (-0.07, -0.07)
"""Both bins moved by this much from robosuite's layout so that every compartment and spawn
position lies inside ManiSkill's Panda workspace (see `PickPlaceBase`)."""

LIGHT_WOOD = (0.76, 0.6, 0.42, 1.0)
DARK_WOOD = (0.42, 0.28, 0.17, 1.0)


def bins_from_robosuite(x: float, y: float) -> tuple[float, float]:
    """A robosuite bins-arena (x, y) relative to the robot base, moved by `REACH_SHIFT`."""
    return (x - ROBOSUITE_BINS_BASE[0] - 0.615 + REACH_SHIFT[0],
            y - ROBOSUITE_BINS_BASE[1] + REACH_SHIFT[1])


@dataclass(frozen=True)
class Item:
    """A grocery item: a primitive sized by the bounding box of robosuite's mesh."""

    label: str
    shape: str  # "cylinder" (axis up) or "box"
    half_size: tuple[float, float, float]  # box half extents; cylinder (radius, radius, half h)
    color: tuple[float, float, float, float]
    density: float  # robosuite's
    compartment: int  # robosuite's object id, which is also its target quadrant's id
    bin_label: str  # the paper's name of that quadrant
    wall_margin: float = 0.05  # robosuite's spawn range: this far in from the bin's edge

    @property
    def key(self) -> str:
        return self.label.replace(" ", "_")

    @property
    def footprint_radius(self) -> float:
        """Radius of the item's footprint whatever its yaw (spawn spacing)."""
        if self.shape == "cylinder":
            return self.half_size[0]
        return math.hypot(*self.half_size[:2])


# robosuite's object ids are Milk 0, Bread 1, Cereal 2, Can 3 (`object_to_id`); the id picks the
# target quadrant. The paper's Appendix F names the quadrants by the item bound for it.
CAN = Item("can", "cylinder", (0.025, 0.025, 0.04), (0.8, 0.08, 0.1, 1.0), 100, 3, "bin 1")
MILK = Item("milk", "box", (0.02, 0.02, 0.072), (0.95, 0.95, 0.97, 1.0), 100, 0, "bin 2")
CEREAL = Item("cereal", "box", (0.05, 0.015, 0.075), (0.95, 0.72, 0.1, 1.0), 150, 2, "bin 3")
# The slice is low enough that a top-down grasp puts the Panda's palm below the bin walls'
# top: it spawns 3 cm further in, so the 0.21 m palm clears the walls at any yaw.
BREAD = Item("bread slice", "box", (0.024, 0.02, 0.012), (0.7, 0.42, 0.18, 1.0), 50, 1, "bin 4",
             wall_margin=0.08)
ALL_ITEMS = (MILK, BREAD, CEREAL, CAN)
COMPARTMENT_LABELS = {item.compartment: item.bin_label for item in ALL_ITEMS}


class PickPlaceBase(PSLTaskEnv):
    """**Task Description:**
    Robosuite's PickPlace on ManiSkill: pick each item out of the source bin and put it into its
    compartment of the target bin, which walls divide into four quadrants "bin 1" … "bin 4".

    Geometry is robosuite's `bins_arena.xml`: bins with a 0.4 × 0.5 m floor (2 cm thick) and
    walls 10 cm high from the floor's mid-plane (8 cm above the floor); the target bin is split
    at its centre lines.
    Items are primitives sized by the bounds of robosuite's meshes: can (cylinder r 2.5 cm, 8 cm
    tall), milk (4 × 4 × 14.4 cm carton), cereal (10 × 3 × 15 cm box, standing), bread slice
    (robosuite's 4.8 × 4 cm bread footprint, its 4.8 cm height halved to the slice the paper
    names).

    Quadrants follow robosuite's object ids (`object_to_id`: milk 0, bread 1, cereal 2, can 3):
    ids 0 and 2 are the near half (toward the robot), ids 0 and 1 the half toward the source bin.
    The official PSL code calls them "bin id + 1"; the paper's Appendix F, whose descriptions and
    plans this benchmark uses, numbers them by item instead, so "bin 1" is the can's quadrant
    (far, away from the source bin), "bin 2" milk's (near, source side), "bin 3" cereal's (near,
    away from the source bin) and "bin 4" bread's (far, source side).

    Layout change: robosuite puts the bins at (0.1, -0.25) and (0.1, 0.28) with its Panda base at
    (-0.5, -0.1), so the can's quadrant centre is 0.86 m from the base and the source bin's far
    spawn corner 0.8 m: beyond ManiSkill's Panda for top-down grasps (≈ 0.78 m). The bins keep
    their layout relative to each other; the pair moves 7 cm toward the robot and 7 cm toward
    the source bin's side (`REACH_SHIFT`), bringing every quadrant centre and spawn position
    within 0.77 m of the base.

    **Randomizations:**
    - each item's xy is uniform in the source bin (robosuite's range: 5 cm in from the bin's
      edge, less the item's footprint radius; 8 cm for the flat bread slice, whose grasp brings
      the palm below the walls' top); a second item is resampled until the two keep 3 cm apart;
      yaw in [0, 2π)

    **Success Conditions:**
    - every item is inside its quadrant in x and y and its centre is between the bin's floor
      (mid-plane) and 10 cm above it (robosuite's `not_in_bin`), and the gripper has let go of
      it and moved ≥ 7 cm away
    """

    items: ClassVar[tuple[Item, ...]] = (CAN,)
    source_bin_xy: ClassVar[tuple[float, float]] = bins_from_robosuite(0.1, -0.25)
    target_bin_xy: ClassVar[tuple[float, float]] = bins_from_robosuite(0.1, 0.28)
    floor_half: ClassVar[tuple[float, float, float]] = (0.2, 0.25, 0.02)
    compartment_plate: ClassVar[float] = 0.005
    """Thickness of the target floor's top layer that is each compartment's own actor (its
    label's geometry, what a camera sees of it); the bin's body holds the floor beneath."""
    wall_half_thickness: ClassVar[float] = 0.01
    wall_half_height: ClassVar[float] = 0.05
    bin_size: ClassVar[tuple[float, float]] = (0.39, 0.49)  # robosuite's `bin_size` (x, y)
    spawn_gap: ClassVar[float] = 0.03
    placed_height: ClassVar[float] = 0.1
    lift_height: ClassVar[float] = 0.25  # robosuite's lift target above the bin
    item_friction: ClassVar[float] = 0.95

    # From above the far corners: the left view looks down into the quadrants, the right one
    # into the source bin.
    # Left above the target bin, so its walls do not hide the compartments' floors (xy error
    # 3-7 mm, from 1-3 cm at 0.8 m); right over the source bin.
    global_camera_eyes = {"global_left": (0.0, 0.5, 1.2), "global_right": (0.3, -0.4, 0.9)}
    global_camera_target = (-0.085, 0.045, 0.0)
    global_camera_fov = 1.1

    @property
    def bin_z(self) -> float:
        """Height of the bins' floor mid-plane (robosuite's bin body height): floors rest on the
        table."""
        return self.floor_half[2]

    @property
    def floor_top(self) -> float:
        return 2 * self.floor_half[2]

    @property
    def wall_top(self) -> float:
        return self.bin_z + 2 * self.wall_half_height

    # ---------------------------------------------------------------- build
    def _load_objects(self):
        self._build_bin("source_bin", self.source_bin_xy, LIGHT_WOOD, with_floor=True)
        self._build_bin("target_bin", self.target_bin_xy, DARK_WOOD, with_floor=False)
        vocab = {}
        self.compartment_actors: dict[int, Actor] = {}
        for compartment, label in COMPARTMENT_LABELS.items():
            floor = self._build_compartment_floor(compartment)
            self.compartment_actors[compartment] = floor
            vocab[label] = [floor]
        material = sapien.physx.PhysxMaterial(self.item_friction, self.item_friction, 0.0)
        self.item_actors: dict[str, Actor] = {}
        for item in self.items:
            actor = self._build_item(item, material)
            self.item_actors[item.key] = actor
            vocab[item.label] = [actor]
        self._quadrants = {c: self._quadrant_bounds(c) for c in COMPARTMENT_LABELS}
        return vocab

    def _build_bin(self, name: str, xy, color, with_floor: bool) -> Actor:
        builder = self.scene.create_actor_builder()
        visual = render_material(color)
        fx, fy, fz = self.floor_half
        t, h = self.wall_half_thickness, self.wall_half_height
        z = self.bin_z + h
        boxes = [((0, fy, z), (fx + t, t, h)), ((0, -fy, z), (fx + t, t, h)),
                 ((fx, 0, z), (t, fy, h)), ((-fx, 0, z), (t, fy, h))]
        if with_floor:
            boxes.append(((0, 0, self.bin_z), self.floor_half))
        else:  # the target bin's dividers and its floor below the four compartments' plates
            below = (self.floor_top - self.compartment_plate) / 2
            boxes += [((0, 0, z), (fx, t, h)), ((0, 0, z), (t, fy, h)),
                      ((0, 0, below), (fx, fy, below))]
        for centre, half in boxes:
            builder.add_box_collision(sapien.Pose(list(centre)), half)
            builder.add_box_visual(sapien.Pose(list(centre)), half, visual)
        builder.initial_pose = sapien.Pose([*xy, 0])
        return builder.build_kinematic(name=name)

    def _build_compartment_floor(self, compartment: int) -> Actor:
        """The top layer of one quadrant of the target bin's floor, its own actor so
        segmentation tells the compartments apart."""
        half = (self.floor_half[0] / 2, self.floor_half[1] / 2, self.compartment_plate / 2)
        sx, sy = self._quadrant_signs(compartment)
        builder = self.scene.create_actor_builder()
        builder.add_box_collision(half_size=half)
        builder.add_box_visual(half_size=half, material=render_material(DARK_WOOD))
        x, y = self.target_bin_xy
        z = self.floor_top - half[2]
        builder.initial_pose = sapien.Pose([x + sx * half[0], y + sy * half[1], z])
        return builder.build_kinematic(name=COMPARTMENT_LABELS[compartment].replace(" ", "_"))

    def _build_item(self, item: Item, material) -> Actor:
        builder = self.scene.create_actor_builder()
        visual = render_material(item.color)
        if item.shape == "cylinder":
            upright = sapien.Pose(q=[math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0])
            r, _, h = item.half_size
            builder.add_cylinder_collision(upright, r, h, material=material, density=item.density)
            builder.add_cylinder_visual(upright, r, h, material=visual)
        else:
            builder.add_box_collision(half_size=item.half_size, material=material,
                                      density=item.density)
            builder.add_box_visual(half_size=item.half_size, material=visual)
        x, y = self.source_bin_xy
        builder.initial_pose = sapien.Pose([x, y, self.floor_top + item.half_size[2]])
        return builder.build(name=item.key)

    def _initialize_objects(self, env_idx: torch.Tensor):
        b, candidates = len(env_idx), 32
        placed: list[tuple[torch.Tensor, float]] = []
        for item in self.items:
            reach = torch.tensor([self.bin_size[0] / 2, self.bin_size[1] / 2]) - (
                item.wall_margin + item.footprint_radius)
            xy = torch.tensor(self.source_bin_xy) + self._uniform(b * candidates, -reach, reach)
            xy = xy.view(b, candidates, 2)
            free = torch.ones((b, candidates), dtype=torch.bool)
            for other_xy, other_radius in placed:
                gap = torch.linalg.norm(xy - other_xy[:, None], dim=-1)
                free &= gap > item.footprint_radius + other_radius + self.spawn_gap
            choice = free.float().argmax(dim=1)  # first free candidate (0 if none is)
            xy = xy[torch.arange(b), choice]
            placed.append((xy, item.footprint_radius))
            xyz = torch.cat([xy, torch.full((b, 1), self.floor_top + item.half_size[2])], dim=1)
            yaw = torch.rand(b) * 2 * math.pi
            self.item_actors[item.key].set_pose(Pose.create_from_pq(xyz, yaw_quaternions(yaw)))

    # ------------------------------------------------------------ geometry
    @staticmethod
    def _quadrant_signs(compartment: int) -> tuple[int, int]:
        """robosuite's quadrant of an object id: ids 0, 2 on the near (-x) half, ids 0, 1 on the
        source-bin (-y) half."""
        return (-1 if compartment in (0, 2) else 1), (-1 if compartment < 2 else 1)

    def _quadrant_bounds(self, compartment: int) -> tuple[torch.Tensor, torch.Tensor]:
        sx, sy = self._quadrant_signs(compartment)
        x, y = self.target_bin_xy
        half_x, half_y = self.bin_size[0] / 2, self.bin_size[1] / 2
        low = torch.tensor([x - half_x * (sx < 0), y - half_y * (sy < 0)], device=self.device)
        return low, low + torch.tensor([half_x, half_y], device=self.device)

    def compartment_bounds(self, compartment: int) -> tuple[torch.Tensor, torch.Tensor]:
        """xy low and high corners of a quadrant (robosuite's `not_in_bin`)."""
        return self._quadrants[compartment]

    def compartment_center(self, compartment: int) -> torch.Tensor:
        """robosuite's `target_bin_placements` xy of a quadrant."""
        low, high = self.compartment_bounds(compartment)
        return (low + high) / 2

    # --------------------------------------------------------------- success
    def evaluate(self):
        info = {}
        placed = []
        for item in self.items:
            actor = self.item_actors[item.key]
            p = actor.pose.p
            low, high = self.compartment_bounds(item.compartment)
            inside = ((p[:, :2] > low) & (p[:, :2] < high)).all(dim=-1)
            inside &= (p[:, 2] > self.bin_z) & (p[:, 2] < self.bin_z + self.placed_height)
            in_bin = inside & self.gripper_away(actor)
            info[f"{item.key}_grasped"] = self.agent.is_grasping(actor)
            info[f"{item.key}_in_bin"] = in_bin
            placed.append(in_bin)
        placed = torch.stack(placed, dim=-1)
        info["num_in_bin"] = placed.sum(dim=-1)
        info["success"] = placed.all(dim=-1)
        return info

    def compute_dense_reward(self, obs, action, info):
        """Items placed + robosuite's staged reward (reach 0.1, grasp 0.35, lift 0.5, hover 0.7)
        over the items not yet placed."""
        inf = torch.tensor(float("inf"), device=self.device)
        reach_d, lift_d, grasped, hover_d, above = [], [], [], [], []
        for item in self.items:
            active = ~info[f"{item.key}_in_bin"]
            p = self.item_actors[item.key].pose.p
            target = self.compartment_center(item.compartment)
            reach_d.append(torch.where(active, torch.linalg.norm(
                self.agent.tcp_pose.p - p, dim=-1), inf))
            lift_d.append(torch.where(active, (self.bin_z + self.lift_height - p[:, 2]).clamp(
                min=0), inf))
            grasped.append(active & info[f"{item.key}_grasped"])
            hover_d.append(torch.where(active, torch.linalg.norm(p[:, :2] - target, dim=-1), inf))
            offset = (p[:, :2] - target).abs()
            above.append(active & (offset[:, 0] < self.bin_size[0] / 4)
                         & (offset[:, 1] < self.bin_size[1] / 4))
        hover_d, above = torch.stack(hover_d), torch.stack(above)

        def hover(r_lift: torch.Tensor) -> torch.Tensor:
            # Items above their quadrant get the full lift bonus (robosuite encourages the drop).
            closeness = (1 - torch.tanh(10 * hover_d)) * 0.2
            base = torch.where(above, torch.full_like(closeness, 0.5), r_lift[None])
            return torch.where(torch.isfinite(hover_d), base + closeness,
                               torch.zeros_like(closeness)).max(dim=0).values

        staged = staged_progress(torch.stack(reach_d), torch.stack(grasped), torch.stack(lift_d),
                                 hover)
        return info["num_in_bin"].float() + staged

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info) / len(self.items)


def _single(item: Item) -> str:
    return (PickPlaceBase.__doc__.replace("each item", f"the {item.label}")
            .replace("every item", f"the {item.label}"))


@register("PickPlaceCan-v1", max_episode_steps=250)
class PickPlaceCanEnv(PickPlaceBase):
    __doc__ = _single(CAN)
    items = (CAN,)


@register("PickPlaceMilk-v1", max_episode_steps=250)
class PickPlaceMilkEnv(PickPlaceBase):
    __doc__ = _single(MILK)
    items = (MILK,)


@register("PickPlaceCereal-v1", max_episode_steps=250)
class PickPlaceCerealEnv(PickPlaceBase):
    __doc__ = _single(CEREAL)
    items = (CEREAL,)


@register("PickPlaceBread-v1", max_episode_steps=250)
class PickPlaceBreadEnv(PickPlaceBase):
    __doc__ = _single(BREAD)
    items = (BREAD,)


@register("PickPlaceCanBread-v1", max_episode_steps=500)
class PickPlaceCanBreadEnv(PickPlaceBase):
    __doc__ = PickPlaceBase.__doc__
    items = (CAN, BREAD)


@register("PickPlaceCerealMilk-v1", max_episode_steps=500)
class PickPlaceCerealMilkEnv(PickPlaceBase):
    __doc__ = PickPlaceBase.__doc__
    items = (CEREAL, MILK)
