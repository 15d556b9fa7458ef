"""Robosuite's PickPlace family: move grocery items from a source bin into their compartments."""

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
from ..oracle import CLOSED, OPEN, Oracle, nearest_yaw, top_down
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
      it and moved its TCP more than 4.24 cm from the item's centre (robosuite's `r_reach < 0.6`)
    """

    items: ClassVar[tuple[Item, ...]] = (CAN,)
    suite = "robosuite"
    grasp_offset = 0.08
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

    def __init_subclass__(cls, **kwargs):
        """Every PickPlace task's labels: its items and the four quadrants; its names: the
        paper's `RS-PickPlaceCan` and the short `Can`, `RS-Can`."""
        super().__init_subclass__(**kwargs)
        cls.labels = (*(item.label for item in cls.items), *sorted(COMPARTMENT_LABELS.values()))
        # The paper's GPT-4 plans take the items in `items` order.
        cls.reference_plan = tuple(step for item in cls.items
                                   for step in ((item.label, "grasp"), (item.bin_label, "place")))
        short = cls.__name__.removesuffix("Env").removeprefix("PickPlace")
        cls.paper_name = f"RS-PickPlace{short}"
        cls.aliases = (short, f"RS-{short}")

    def condition_params(self):
        """A place is inside its compartment: robosuite's `not_in_bin` (inside the quadrant,
        centre between the floor's mid-plane and `placed_height` above it), measured from
        the compartment's estimate, the centre of its floor plate."""
        plate_z = self.floor_top - self.compartment_plate / 2
        return {"place": {"xy_box": [self.floor_half[0] / 2, self.floor_half[1] / 2],
                          "dz_min": self.bin_z - plate_z,
                          "dz_max": self.bin_z + self.placed_height - plate_z}}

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
            grasped = self.agent.is_grasping(actor)
            in_bin = inside & self.gripper_away(actor, grasped)
            info[f"{item.key}_grasped"] = grasped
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
    description = "can goes into bin 1."
    paper_reply = "[(“can”, “grasp”), (“bin 1”, “place”)])"
    items = (CAN,)


@register("PickPlaceMilk-v1", max_episode_steps=250)
class PickPlaceMilkEnv(PickPlaceBase):
    __doc__ = _single(MILK)
    description = "milk goes into bin 2."
    paper_reply = "[(“milk”, “grasp”), (“bin 2”, “place”)])"
    items = (MILK,)


@register("PickPlaceCereal-v1", max_episode_steps=250)
class PickPlaceCerealEnv(PickPlaceBase):
    __doc__ = _single(CEREAL)
    description = "cereal goes into bin 3."
    paper_reply = "[(“cereal”, “grasp”), (“bin 3”, “place”)])"
    items = (CEREAL,)


@register("PickPlaceBread-v1", max_episode_steps=250)
class PickPlaceBreadEnv(PickPlaceBase):
    __doc__ = _single(BREAD)
    description = "bread slice goes into bin 4."
    paper_reply = "[(“bread slice”, “grasp”), (“bin 4”, ”place”)])"
    items = (BREAD,)


@register("PickPlaceCanBread-v1", max_episode_steps=500)
class PickPlaceCanBreadEnv(PickPlaceBase):
    __doc__ = PickPlaceBase.__doc__
    description = "can goes into bin 1, bread slice in bin 4."
    paper_reply = ("[(“can”, “grasp”), (“bin 1”, “place”), (“bread slice”, ”grasp”), "
                   "(“bin 4”, ”place”)])")
    items = (CAN, BREAD)


@register("PickPlaceCerealMilk-v1", max_episode_steps=500)
class PickPlaceCerealMilkEnv(PickPlaceBase):
    __doc__ = PickPlaceBase.__doc__
    description = "milk goes into in bin 2, cereal in bin 3."
    paper_reply = ("[(“cereal”, “grasp”), (“bin 3”, “place”), (“milk”, “grasp”), "
                   "(“bin 2”, “place”)])")
    items = (CEREAL, MILK)


class PickPlaceOracle(Oracle):
    """Top-down grasp of each item in plan order, carried over the bin walls into its quadrant.

    The wrist's roll is kept near where the reset pose has it relative to the arm's heading: the
    grasp yaw is the symmetry-equivalent yaw nearest that which keeps the hand clear of the bin's
    walls and the other items, and the item turns with the arm on the way over, so the last joint
    never runs into its limit."""

    solves = (PickPlaceBase,)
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
