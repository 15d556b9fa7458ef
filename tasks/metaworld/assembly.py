"""Meta-World's assembly and disassembly: the green wrench's ring onto, and off, the maroon peg."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import sapien
import torch
from mani_skill.utils.structs import Actor
from mani_skill.utils.structs.pose import Pose

from ..base import PSLTaskEnv, quaternion_yaw, register, render_material, yaw_quaternions
from ..oracle import CLOSED, OPEN, Oracle
from .common import from_metaworld

GREEN = (0.15, 0.6, 0.2, 1.0)
METAL = (0.6, 0.6, 0.63, 1.0)
MAROON = (0.5, 0.05, 0.12, 1.0)


_SCENE = """
    The wrench (`assembly_peg.xml`): a ring of eight capsules (radius 1.9 cm, 3 cm long between
    their caps) on a 4.8 cm circle, so its hole is 2.9 cm in radius and its rim 6.7 cm out, 3.8
    cm thick; a green handle box (half 1.9 × 3.8 × 1.6 cm) centred 13 cm from the ring's centre,
    joined to the ring by a 1.2 cm-radius bar from 5 to 15 cm out. It lies flat with its handle
    to the robot's right (Meta-World's quaternion (1, 0, 0, 1)). The peg: a 2 cm-radius cylinder
    10 cm tall standing on the table, so the ring passes over it with 9 mm to spare.

    Scaled to the Panda (each where it must be):
    - the whole layout sits 0.15 m closer to the robot's base than Meta-World's (in MW-Assembly
      the wrench 0.45 m in front of it, not 0.6, the peg's range 0.60–0.70 m, not 0.75–0.85):
      the hand holds the handle 13 cm to the right of the ring, and with the ring over the far
      corner of the peg's range it would be 0.88 m from the base, beyond the Panda's top-down
      reach (≈ 0.78 m); at 0.15 m closer it is 0.74 m away;
    - the peg stands on the table (Meta-World's floats 5 mm above it in the disassembly scene).
    Meta-World's sizes and ranges are otherwise kept.

    The "green wrench" label is the whole wrench (one rigid body); its frame's origin is the
    ring's centre (Meta-World's `RoundNut` site), and a grasp closes on the handle box's centre
    (its `RoundNut-8` site, `grasp_site`).
"""
"""The scene both tasks share (their docstrings' middle part)."""


class WrenchAndPegEnv(PSLTaskEnv):
    """The wrench and the peg of Meta-World v2's `sawyer_assembly_peg.xml` (shared by
    MW-Assembly and MW-Disassemble), as `_SCENE` describes."""

    suite = "metaworld"
    grasp_part = "handle"  # Meta-World's wrench is held by its handle
    grasp_offset = 0.04

    layout_shift: ClassVar[float] = 0.15
    """How much closer to the robot base than Meta-World the layout sits (m)."""
    ring_radius: ClassVar[float] = 0.048
    """Radius of the circle through the ring capsules' axes."""
    ring_tube_radius: ClassVar[float] = 0.019
    ring_capsule_half_length: ClassVar[float] = 0.015
    handle_centre: ClassVar[float] = 0.13
    handle_half: ClassVar[tuple[float, float, float]] = (0.038, 0.019, 0.016)
    """Half-sizes of the handle box along the wrench (x), across it and up."""
    bar_radius: ClassVar[float] = 0.012
    bar_span: ClassVar[tuple[float, float]] = (0.05, 0.15)
    wrench_density: ClassVar[float] = 300.0
    wrench_friction: ClassVar[float] = 1.0
    wrench_yaw: ClassVar[float] = -math.pi / 2
    """The handle (the wrench's +x) points to the robot's right, as in Meta-World."""
    peg_radius: ClassVar[float] = 0.02
    peg_half_height: ClassVar[float] = 0.05
    peg_label: ClassVar[str] = "maroon peg"

    # One in front on the left, below the rest pose's hand, one behind on the right: between
    # them they see the ring's near and far rims (a front view alone misses the far one, under
    # the tube's top), the handle's end and the peg's height.
    global_camera_eyes = {"global_left": (0.2, 0.55, 0.5), "global_right": (-0.35, -0.55, 0.6)}
    global_camera_target = (-0.07, -0.07, 0.03)
    global_camera_fov = 0.75

    @property
    def peg_top(self) -> float:
        return 2 * self.peg_half_height

    @property
    def ring_outer_radius(self) -> float:
        return self.ring_radius + self.ring_tube_radius

    @property
    def ring_hole_radius(self) -> float:
        return self.ring_radius - self.ring_tube_radius

    @property
    def rest_z(self) -> float:
        """Height of the wrench's frame (the ring's mid-plane) lying on the table."""
        return self.ring_tube_radius

    def metaworld(self, x: float, y: float) -> tuple[float, float]:
        """A Meta-World (x, y) in ManiSkill's frame, the layout moved `layout_shift` closer."""
        return from_metaworld(x, y - self.layout_shift)

    # ---------------------------------------------------------------- build
    def _load_objects(self):
        self.wrench = self._build_wrench()
        builder = self.scene.create_actor_builder()
        upright = sapien.Pose(q=[math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0])
        r, h = self.peg_radius, self.peg_half_height
        builder.add_cylinder_collision(upright, r, h)
        builder.add_cylinder_visual(upright, r, h, material=render_material(MAROON))
        builder.initial_pose = sapien.Pose([0, 0, h])
        self.peg = builder.build_kinematic(name=self.peg_label.replace(" ", "_"))
        return {"green wrench": [self.wrench], self.peg_label: [self.peg]}

    def _build_wrench(self) -> Actor:
        builder = self.scene.create_actor_builder()
        material = sapien.physx.PhysxMaterial(self.wrench_friction, self.wrench_friction, 0.0)
        density = self.wrench_density
        metal, green = render_material(METAL), render_material(GREEN)
        r, tube, half = self.ring_radius, self.ring_tube_radius, self.ring_capsule_half_length
        for k in range(8):  # capsules along the ring's tangent (SAPIEN's capsules lie along x)
            a = k * math.pi / 4
            pose = sapien.Pose([r * math.cos(a), r * math.sin(a), 0],
                               [math.cos((a + math.pi / 2) / 2), 0, 0,
                                math.sin((a + math.pi / 2) / 2)])
            builder.add_capsule_collision(pose, tube, half, material=material, density=density)
            builder.add_capsule_visual(pose, tube, half, material=metal)
        lo, hi = self.bar_span
        bar = sapien.Pose([(lo + hi) / 2, 0, 0])
        builder.add_cylinder_collision(bar, self.bar_radius, (hi - lo) / 2, material=material,
                                       density=density)
        builder.add_cylinder_visual(bar, self.bar_radius, (hi - lo) / 2, material=metal)
        handle = sapien.Pose([self.handle_centre, 0, 0])
        builder.add_box_collision(handle, self.handle_half, material=material, density=density)
        builder.add_box_visual(handle, self.handle_half, material=green)
        builder.initial_pose = sapien.Pose([0, 0, self.rest_z])
        return builder.build(name="green_wrench")

    def _place_wrench(self, ring_xy: torch.Tensor):
        b = len(ring_xy)
        xyz = torch.zeros((b, 3))
        xyz[:, :2] = ring_xy
        xyz[:, 2] = self.rest_z
        q = yaw_quaternions(torch.full((b,), self.wrench_yaw))
        self.wrench.set_pose(Pose.create_from_pq(xyz, q))
        self.wrench.set_linear_velocity(torch.zeros((b, 3)))
        self.wrench.set_angular_velocity(torch.zeros((b, 3)))

    def _place_peg(self, peg_xy: torch.Tensor):
        xyz = torch.zeros((len(peg_xy), 3))
        xyz[:, :2] = peg_xy
        xyz[:, 2] = self.peg_half_height
        self.peg.set_pose(Pose.create_from_pq(xyz))

    # ------------------------------------------------------------ privileged
    def ring_centre(self) -> torch.Tensor:
        """World position (B, 3) of the ring's centre (Meta-World's `RoundNut` site)."""
        return self.wrench.pose.p

    def handle_position(self) -> torch.Tensor:
        """World position (B, 3) of the handle box's centre (Meta-World's `RoundNut-8`)."""
        offset = Pose.create_from_pq(
            torch.tensor([[self.handle_centre, 0.0, 0.0]], device=self.device))
        return (self.wrench.pose * offset).p

    def grasp_site(self, label: str) -> torch.Tensor | None:
        return self.handle_position() if label == "green wrench" else None

    def peg_position(self) -> torch.Tensor:
        return self.peg.pose.p

    def ring_to_peg(self) -> torch.Tensor:
        """xy distance (B,) of the ring's centre from the peg's axis."""
        return torch.linalg.norm(self.ring_centre()[:, :2] - self.peg_position()[:, :2], dim=-1)

    def ring_bottom(self) -> torch.Tensor:
        """Height (B,) of the ring's lowest point. Tipped by θ, the ring's circle dips
        `ring_radius`·sin θ below its centre: a wrench tipped about its far rim lifts its
        centre and not that rim, which still hooks the peg."""
        up = self.wrench.pose.to_transformation_matrix()[:, 2, 2]  # the ring's axis, world z
        dip = self.ring_radius * (1 - up.square()).clamp(min=0).sqrt()
        return self.ring_centre()[:, 2] - dip - self.ring_tube_radius

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info)


@register("MWAssembly-v1", max_episode_steps=200)
class MWAssemblyEnv(WrenchAndPegEnv):
    __doc__ = """**Task Description:**
    Meta-World v2's assembly (`SawyerNutAssemblyEnvV2`) on ManiSkill: grasp the green wrench
    by its handle, carry it over the maroon peg and put its ring down over the peg.
    """ + _SCENE + """
    **Randomizations:**
    - the peg's top is uniform in Meta-World's range, x ∈ [-0.1, 0.1] (sideways) × y ∈ [0.75,
      0.85] (forward) in its frame, moved as above; the wrench starts at Meta-World's fixed
      (0, 0.6), lying flat (Meta-World varies only the peg)

    **Success Conditions:**
    - the ring's centre is within 2 cm (xy) of the peg's axis and below the peg's top
      (Meta-World's `aligned` and `hooked`), and the robot has let go of the wrench (ours:
      Meta-World counts a ring still held on the peg, as PSL's place does not)
    """

    paper_name = "MW-Assembly"
    aliases = ("assembly-v2",)
    description = "put the green wrench on the maroon peg."
    reference_plan = (("green wrench", "grasp"), ("maroon peg", "place"))
    labels = ("green wrench", "maroon peg")
    paper_reply = "[(“green wrench”, “grasp”), (“maroon peg”, “place”)]"

    wrench_home: ClassVar[tuple[float, float]] = (0.0, 0.6)  # Meta-World's frame
    peg_range: ClassVar[tuple[tuple[float, float], tuple[float, float]]] = (
        (-0.1, 0.75), (0.1, 0.85))  # Meta-World's goal_low / goal_high (x, y)
    success_radius: ClassVar[float] = 0.02
    carry_clearance: ClassVar[float] = 0.02
    """Ring bottom above the peg's top that counts as carried over it (reward stage)."""

    def condition_params(self):
        """A place is success seen from the peg's frame (its centre, half-way up): the wrench
        let go of, between the table and the peg's top, within the ring's outer radius (6.7 cm)
        of the peg's axis. The simulator measures the ring's centre: below the peg's top, a
        rigid wrench gets that near the axis only with the peg through its hole (ring centre
        within 0.9 cm; beside the peg it is 8.7 cm out or more), so this is success's 2 cm. The
        cameras see the whole wrench, whose centre lies 5 cm from the ring's along the handle:
        4–6 cm from the axis with the ring on the peg, so the same radius holds for them."""
        h = self.peg_half_height
        return {
            "place": {
                "xy_tol": self.ring_outer_radius,
                "xy_box": None,
                "dz_min": -h,
                "dz_max": h,
                "require_release": True,
            }
        }

    def _initialize_objects(self, env_idx: torch.Tensor):
        b = len(env_idx)
        self._place_wrench(torch.tensor(self.metaworld(*self.wrench_home)).expand(b, 2))
        (x0, y0), (x1, y1) = self.peg_range
        lo, hi = self.metaworld(x1, y0), self.metaworld(x0, y1)  # Meta-World's x is our -y
        self._place_peg(self._uniform(b, lo, hi))

    def evaluate(self):
        ring = self.ring_centre()
        grasped = self.agent.is_grasping(self.wrench)
        to_peg = self.ring_to_peg()
        aligned = to_peg < self.success_radius
        hooked = ring[:, 2] < self.peg_top
        height = self.ring_bottom()
        over = height > self.peg_top + self.carry_clearance
        on_peg = aligned & hooked
        return {
            "wrench_grasped": grasped,
            "ring_height": height,
            "ring_over_peg_height": over,
            "ring_aligned": aligned,
            "ring_on_peg": on_peg,
            "released": ~grasped,
            "ring_to_peg": to_peg,
            "success": on_peg & ~grasped,
        }

    def compute_dense_reward(self, obs, action, info):
        """Staged (robosuite's shape): reach the handle ≤ 0.1, grasp 0.35, lift above the peg's
        top 0.35–0.5, carried towards the peg 0.5–0.7, over its axis (within success's 2 cm)
        0.7–0.9, more the lower the ring, success 1. Over the axis pays from any height, as
        Meta-World's funnel does: gated to below the peg's top, the last 2 cm of the way down
        paid less than hovering, and hovering anywhere high paid as well as coming down."""
        ring = self.ring_centre()
        reach_d = torch.linalg.norm(self.agent.tcp_pose.p - self.handle_position(), dim=-1)
        reach = (1 - torch.tanh(10 * reach_d)) * 0.1
        grasped = info["wrench_grasped"].float()
        lift_d = (self.peg_top + self.carry_clearance - info["ring_height"]).clamp(min=0)
        lift = grasped * (0.35 + (1 - torch.tanh(15 * lift_d)) * 0.15)
        xy_d = info["ring_to_peg"]
        hover = grasped * info["ring_over_peg_height"].float() * (
            0.5 + (1 - torch.tanh(10 * xy_d)) * 0.2)
        down_d = (ring[:, 2] - self.rest_z).clamp(min=0)
        down = info["ring_aligned"].float() * (0.7 + (1 - torch.tanh(5 * down_d)) * 0.2)
        staged = torch.stack([reach, grasped * 0.35, lift, hover, down]).max(dim=0).values
        return torch.where(info["success"], torch.ones_like(staged), staged)


@register("MWDisassemble-v1", max_episode_steps=200)
class MWDisassembleEnv(WrenchAndPegEnv):
    __doc__ = """**Task Description:**
    Meta-World v2's disassembly (`SawyerNutDisassembleEnvV2`) on ManiSkill: the green wrench
    starts with its ring over the peg; grasp it by its handle and lift the ring off the peg.
    """ + _SCENE + """
    **Randomizations:**
    - the ring's centre (and the peg through it) is uniform in Meta-World's range, x ∈ [0, 0.1]
      (sideways) × y ∈ [0.6, 0.75] (forward) in its frame, moved as above; the wrench lies flat
      on the table around the peg

    **Success Conditions:**
    - the ring is off the peg: its lowest point above the peg's top, with the wrench held.
      Meta-World asks the handle to rise 15 cm (the ring's bottom then 5.6 cm above the peg's
      top) and no grasp; ours asks for the ring clear of the peg, held (a wrench above the peg
      and not held is in flight), and no more height, as an episode ends at success
    """

    paper_name = "MW-Disassemble"
    aliases = ("Disassemble", "disassemble-v2")
    description = "remove the green wrench from the peg."
    reference_plan = (("green wrench", "grasp"),)
    labels = ("green wrench", "peg")
    paper_reply = "[(“green wrench”, “grasp”)]"
    peg_label = "peg"

    ring_range: ClassVar[tuple[tuple[float, float], tuple[float, float]]] = (
        (0.0, 0.6), (0.1, 0.75))  # Meta-World's obj range (x, y)

    def _initialize_objects(self, env_idx: torch.Tensor):
        b = len(env_idx)
        (x0, y0), (x1, y1) = self.ring_range
        ring = self._uniform(b, self.metaworld(x1, y0), self.metaworld(x0, y1))
        self._place_peg(ring)
        self._place_wrench(ring)

    def evaluate(self):
        grasped = self.agent.is_grasping(self.wrench)
        height = self.ring_bottom()
        clear = height > self.peg_top
        return {
            "wrench_grasped": grasped,
            "ring_clear_of_peg": clear,
            "ring_height": height,
            "success": grasped & clear,
        }

    def compute_dense_reward(self, obs, action, info):
        """Meta-World's shape, staged: reach the handle ≤ 0.1, grasp 0.35, the ring raised
        towards the peg's top 0.35–0.9, success 1, the raise scaled by Meta-World's
        `_reward_quat` (`lying_as_placed`), with the ring's height read at its lowest point.
        Both keep a tilt from paying as a lift: a learner that pressed the handle down and
        rolled the wrist tipped the wrench about its far rim, raising the ring's centre and not
        the rim still on the peg. Meta-World scales its grasp term too; here that would pay a
        straight lift less than holding still while the hanging ring tips the wrench."""
        reach_d = torch.linalg.norm(self.agent.tcp_pose.p - self.handle_position(), dim=-1)
        reach = (1 - torch.tanh(10 * reach_d)) * 0.1
        grasped = info["wrench_grasped"].float()
        raised = (info["ring_height"] / self.peg_top).clamp(0, 1) * self.lying_as_placed()
        lift = grasped * (0.35 + raised * 0.55)
        staged = torch.stack([reach, grasped * 0.35, lift]).max(dim=0).values
        return torch.where(info["success"], torch.ones_like(staged), staged)

    def lying_as_placed(self) -> torch.Tensor:
        """Meta-World's `_reward_quat` (B,): 1 − ‖q − q₀‖ / 0.4, floored at 0, for the
        wrench's orientation q against q₀, the one it was placed in (either sign of q)."""
        q = self.wrench.pose.q
        q0 = yaw_quaternions(torch.full((len(q),), self.wrench_yaw)).to(q.device)
        error = torch.minimum((q - q0).norm(dim=-1), (q + q0).norm(dim=-1))
        return (1 - error / 0.4).clamp(min=0)


class WrenchOracle(Oracle):
    """Top-down grasp on the handle box, closing across it; the wrench then moves with the
    hand, its orientation kept (Meta-World's hand does not turn)."""

    grasp_below_top: ClassVar[float] = 0.012  # TCP below the handle's top face

    def grasp_handle(self, ring_z: float) -> np.ndarray:
        """Grasp, then lift until the ring's centre is at `ring_z`; returns the rotation."""
        task: WrenchAndPegEnv = self.task
        handle = task.handle_position()[0].cpu().numpy()
        grasp = np.r_[handle[:2], handle[2] + task.handle_half[2] - self.grasp_below_top]
        above_ring = grasp[2] - task.ring_centre()[0, 2].item()
        yaw = float(quaternion_yaw(task.wrench.pose.q)[0])
        return self.pick(grasp, yaw + math.pi / 2, lift_z=ring_z + above_ring, hover=0.06)


class MWAssemblyOracle(WrenchOracle):
    """Up above the peg's top, the ring's centre over the peg (one correction from the measured
    ring), straight down until the ring nears the table, let go, up."""

    solves = (MWAssemblyEnv,)
    carry_clearance: ClassVar[float] = 0.04  # ring bottom above the peg's top while carrying
    release_above_rest: ClassVar[float] = 0.01  # ring centre above its resting height

    def solve(self):
        task: MWAssemblyEnv = self.task
        carry_ring_z = task.peg_top + self.carry_clearance + task.ring_tube_radius
        rot = self.grasp_handle(carry_ring_z)
        peg = task.peg_position()[0].cpu().numpy()
        for settle in (10, 6):  # move, then correct once with the measured ring
            tcp_p, _ = self.tcp()
            ring = task.ring_centre()[0].cpu().numpy()
            target = tcp_p + np.r_[peg[:2] - ring[:2], carry_ring_z - ring[2]]
            self.move(target, rot, CLOSED, settle=settle)
        tcp_p, _ = self.tcp()
        ring = task.ring_centre()[0].cpu().numpy()
        drop = task.rest_z + self.release_above_rest - ring[2]
        self.move(tcp_p + [0, 0, drop], rot, CLOSED, settle=6)
        tcp_p, _ = self.tcp()
        self.grip(tcp_p, rot, OPEN, steps=10)
        self.move(tcp_p + [0, 0, 0.08], rot, OPEN, settle=4)


class MWDisassembleOracle(WrenchOracle):
    """Grasp the handle and lift straight up until the ring's bottom clears the peg's top."""

    solves = (MWDisassembleEnv,)
    clearance: ClassVar[float] = 0.03  # ring bottom above the peg's top at the end

    def solve(self):
        task: MWDisassembleEnv = self.task
        self.grasp_handle(task.peg_top + self.clearance + task.ring_tube_radius)
