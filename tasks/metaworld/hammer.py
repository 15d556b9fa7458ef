"""Meta-World's hammer: grasp the red hammer and drive the nail into the box with it."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import sapien
import torch
from mani_skill.utils.structs import Articulation, Link
from mani_skill.utils.structs.pose import Pose

from ..base import PSLTaskEnv, quaternion_yaw, register, render_material
from ..oracle import CLOSED, Oracle, nearest_yaw
from .common import from_metaworld

HAMMER_RED = (0.65, 0.0, 0.0, 1.0)
METAL = (0.65, 0.65, 0.65, 1.0)
WOOD = (0.62, 0.45, 0.28, 1.0)

# SAPIEN cylinders and capsules lie along their frame's x axis.
_ALONG_Y = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]


@register("MWHammer-v1", max_episode_steps=200)
class MWHammerEnv(PSLTaskEnv):
    """**Task Description:**
    Meta-World v2's hammer on ManiSkill: grasp the red hammer lying on the table and drive the
    nail that sticks out of the wooden box into it with the hammer's head, by more than 9 cm of
    its 10 cm travel.

    Geometry is Meta-World's (`hammer.xml`, `hammerblock.xml`, `sawyer_hammer.xml`), mapped
    with `from_metaworld`:
    - the hammer: a red handle (capsule r 2 cm, 28 cm between its caps) and a metal head 16 cm
      along it, a T across the handle (neck r 2.6 cm, discs r 2 cm and r 3.8 cm out to 7.2 cm
      either side); its striking face looks forward (Meta-World's +y, here +x) and the head
      lies on the robot's right of the handle (Meta-World's +x, here -y), as there;
    - the box: 20 × 20 × 22 cm, its centre at Meta-World's (0.24, 0.85), with the slot
      (3.2 cm wide, 2.8 cm tall, 11 cm up) the nail's shaft runs in;
    - the nail: one prismatic joint along +x (Meta-World's `NailSlideJoint`, range 0–0.1 m),
      its head (r 3 cm, 1.8 cm thick) 11 cm up and 11 cm out from the box's face at the start,
      its shaft (r 1 cm, 12 cm long) reaching back into the slot. The joint has Meta-World's
      damping (2 N·s/m) and a little friction, so the nail stays where it was pushed.

    Scaled to the Panda (each where it must be):
    - the hammer weighs about 0.26 kg (density 300), not Meta-World's 1.1 kg: held by the
      handle near its middle, 14 cm from the head, a 1.1 kg hammer turns in the Panda's
      parallel grip as soon as it is lifted, its head pitching about 40° down; at 0.26 kg it
      keeps its resting pitch within a degree;
    - the nail is its own link for its head only, the shaft a second link fixed to it: the
      "nail" label is the head, whose whole body moves with the joint, so what the cameras
      see of it moves as far as the nail does (a shaft sliding into the box would show a
      shrinking stub whose centre moves half as far).
    The hammer lies in its resting pose on the table (head discs and the handle's end both
    touching it: pitched 3.4° head-up), not dropped from Meta-World's spawn height.

    **Randomizations:**
    - the hammer's xy is uniform in Meta-World's range (x ∈ [-0.1, 0.1], y ∈ [0.4, 0.5] in its
      frame: 10 cm forward, 20 cm sideways); its yaw fixed (Meta-World's). The box and the
      nail do not move (Meta-World's).

    **Success Conditions:**
    - the hammer has driven the nail in by more than 9 cm (Meta-World's `NailSlideJoint`
      qpos > 0.09, counted only over steps that the hammer's striking face began or ended on
      the nail head's back: within `face_on_nail` of it along the joint, the two discs
      overlapping across it).
      Meta-World asks only for the joint; a policy trained on that pushes the nail home with
      its fingers before it ever holds the hammer, and the task is named for the hammer.
    """

    paper_name = "MW-Hammer"
    aliases = ("Hammer", "MWHammer")
    suite = "metaworld"
    description = "use the red hammer to push in the nail."
    reference_plan = (("red hammer", "grasp"), ("nail", "push"))
    labels = ("red hammer", "nail")
    paper_reply = "[(“red hammer”, “grasp”), (“nail”, “push”)]"
    grasp_offset = 0.04

    # Meta-World's hammer (hammer.xml), in its own frame: handle along +x, head at +x, its
    # T across y with the striking face at +y.
    handle_radius: ClassVar[float] = 0.02
    handle_half_length: ClassVar[float] = 0.14
    head_x: ClassVar[float] = 0.16
    head_parts: ClassVar[tuple[tuple[float, float, float], ...]] = (
        (0.026, 0.02, 0.015), (0.056, 0.038, 0.016))
    """(y of the centre, radius, half-length along y) of the discs on each side of the neck."""
    neck: ClassVar[tuple[float, float]] = (0.026, 0.025)  # radius, half-length along x
    hammer_density: ClassVar[float] = 300.0
    hammer_friction: ClassVar[float] = 1.0
    hammer_spawn: ClassVar[tuple[tuple[float, float], tuple[float, float]]] = (
        (-0.1, 0.4), (0.1, 0.5))
    """Meta-World's (x, y) spawn range of the hammer's frame."""

    # Meta-World's box (hammerblock.xml, its frame at the table) and nail.
    box_mw: ClassVar[tuple[float, float]] = (0.24, 0.85)
    box_half: ClassVar[float] = 0.1
    slot_z: ClassVar[float] = 0.11
    slot_half_width: ClassVar[float] = 0.016
    slot_half_height: ClassVar[float] = 0.014
    box_height: ClassVar[float] = 0.22
    nail_out: ClassVar[float] = 0.21
    """Nail head's centre in front of the box's centre at the start (m)."""
    nail_head_radius: ClassVar[float] = 0.03
    nail_head_half: ClassVar[float] = 0.009
    shaft_radius: ClassVar[float] = 0.01
    shaft_half: ClassVar[float] = 0.06
    shaft_centre: ClassVar[float] = 0.057
    nail_travel: ClassVar[float] = 0.1
    nail_damping: ClassVar[float] = 2.0
    nail_friction: ClassVar[float] = 0.05
    success_travel: ClassVar[float] = 0.09
    episode_buffers = ("hammer_drive", "nail_seen", "face_was_on_nail")
    face_on_nail: ClassVar[float] = 0.03
    """How far along the joint the hammer's face may be from the nail head's back to count as
    on it (m): a strike's follow-through, within a step, leaves the nail that far ahead."""

    # Low on either side, 0.3 m up: the hammer lies on the table and the nail head hangs 11 cm
    # above it, so high views see only their tops (their estimates rose 1.1-1.3 cm). The right
    # one, behind the nail, sees the head's struck face whole; the left one sees the head's
    # top and front past the hammer pressed on its back. 192 px resolve the handle's far end.
    global_camera_eyes = {"global_left": (0.2, 0.55, 0.3), "global_right": (-0.25, -0.65, 0.3)}
    global_camera_target = (-0.05, -0.12, 0.05)
    global_camera_size = 192
    global_camera_fov = 1.0

    @property
    def box_xy(self) -> tuple[float, float]:
        return from_metaworld(*self.box_mw)

    @property
    def nail_start(self) -> tuple[float, float, float]:
        """World position of the nail head's centre, not driven in."""
        x, y = self.box_xy
        return (x - self.nail_out, y, self.slot_z)

    @property
    def hammer_pitch(self) -> float:
        """Head-up pitch of the resting hammer: its head discs and its handle's end cap both on
        the table."""
        drop = self.head_parts[1][1] - self.handle_radius
        return math.asin(drop / (self.head_x + self.handle_half_length))

    @property
    def hammer_rest_z(self) -> float:
        """Height of the resting hammer's frame origin (the handle's midpoint)."""
        return self.head_parts[1][1] - self.head_x * math.sin(self.hammer_pitch)

    def condition_params(self):
        """A push of the nail is Meta-World's success: the head driven along the joint's +x
        by `success_travel`."""
        return {"push": {"distance": self.success_travel, "direction": (1.0, 0.0, 0.0)}}

    # ---------------------------------------------------------------- build
    def _load_objects(self):
        self.hammer = self._build_hammer()
        self.box = self._build_box_and_nail()
        self.nail_joint = self.box.active_joints_map["nail_slide"]
        self.nail: Link = self.box.links_map["nail"]
        return {"red hammer": [self.hammer], "nail": [self.nail]}

    def _build_hammer(self):
        builder = self.scene.create_actor_builder()
        material = sapien.physx.PhysxMaterial(self.hammer_friction, self.hammer_friction, 0.0)
        red, metal, rho = render_material(HAMMER_RED), render_material(METAL), self.hammer_density
        builder.add_capsule_collision(radius=self.handle_radius,
                                      half_length=self.handle_half_length,
                                      material=material, density=rho)
        builder.add_capsule_visual(radius=self.handle_radius,
                                   half_length=self.handle_half_length, material=red)
        neck = sapien.Pose([self.head_x, 0, 0])
        builder.add_cylinder_collision(neck, *self.neck, material=material, density=rho)
        builder.add_cylinder_visual(neck, *self.neck, material=metal)
        for y, radius, half in self.head_parts:
            for side in (-1, 1):
                pose = sapien.Pose([self.head_x, side * y, 0], _ALONG_Y)
                builder.add_cylinder_collision(pose, radius, half, material=material,
                                               density=rho)
                builder.add_cylinder_visual(pose, radius, half, material=metal)
        builder.initial_pose = sapien.Pose([-0.2, 0, self.hammer_rest_z])
        return builder.build(name="red_hammer")

    def _build_box_and_nail(self) -> Articulation:
        """The box is the articulation's fixed root; the nail's head slides out of it on the
        prismatic joint, the shaft fixed to the head."""
        builder = self.scene.create_articulation_builder()
        box = builder.create_link_builder()
        box.set_name("box")
        b, w, h, z = self.box_half, self.slot_half_width, self.slot_half_height, self.slot_z
        top = self.box_height - (z + h)
        side = (b - w) / 2
        wood = render_material(WOOD)
        for centre, half in (
            ((0, 0, (z - h) / 2), (b, b, (z - h) / 2)),  # below the slot
            ((0, 0, z + h + top / 2), (b, b, top / 2)),  # above it
            ((0, w + side, z), (b, side, h)),  # beside it
            ((0, -(w + side), z), (b, side, h)),
        ):
            box.add_box_collision(sapien.Pose(list(centre)), half)
            box.add_box_visual(sapien.Pose(list(centre)), half, wood)

        head = builder.create_link_builder(box)
        head.set_name("nail")
        head.set_joint_name("nail_slide")
        head.set_joint_properties(
            "prismatic", limits=[[0.0, self.nail_travel]],
            pose_in_parent=sapien.Pose([-self.nail_out, 0, z]), pose_in_child=sapien.Pose(),
            friction=self.nail_friction, damping=self.nail_damping)
        metal = render_material(METAL)
        head.add_cylinder_collision(radius=self.nail_head_radius, half_length=self.nail_head_half,
                                    density=2000)
        head.add_cylinder_visual(radius=self.nail_head_radius, half_length=self.nail_head_half,
                                 material=metal)

        shaft = builder.create_link_builder(head)
        shaft.set_name("nail_shaft")
        shaft.set_joint_name("nail_shaft_fixed")
        shaft.set_joint_properties("fixed", limits=[], pose_in_parent=sapien.Pose(),
                                   pose_in_child=sapien.Pose())
        pose = sapien.Pose([self.shaft_centre, 0, 0])
        shaft.add_cylinder_collision(pose, self.shaft_radius, self.shaft_half, density=2000)
        shaft.add_cylinder_visual(pose, self.shaft_radius, self.shaft_half, material=metal)

        builder.initial_pose = sapien.Pose([*self.box_xy, 0])
        return builder.build(name="nail_box", fix_root_link=True)

    def _initialize_objects(self, env_idx: torch.Tensor):
        b = len(env_idx)
        (x0, y0), (x1, y1) = self.hammer_spawn
        mw = self._uniform(b, (x0, y0), (x1, y1))
        xyz = torch.zeros((b, 3))
        xyz[:, 0], xyz[:, 1] = from_metaworld(mw[:, 0], mw[:, 1])
        xyz[:, 2] = self.hammer_rest_z
        self.hammer.set_pose(Pose.create_from_pq(xyz, self.hammer_rest_quaternion().expand(b, 4)))
        self.hammer.set_linear_velocity(torch.zeros((b, 3)))
        self.hammer.set_angular_velocity(torch.zeros((b, 3)))
        zeros = torch.zeros((b, self.box.max_dof))
        self.box.set_qpos(zeros)
        self.box.set_qvel(zeros)
        self._reset_episode_buffer("hammer_drive", env_idx)
        self._reset_episode_buffer("nail_seen", env_idx)
        self._reset_episode_buffer("face_was_on_nail", env_idx, dtype=torch.bool)

    def hammer_rest_quaternion(self) -> torch.Tensor:
        """The hammer's frame turned from Meta-World's (yaw -π/2: its handle's +x to -y, the
        face's +y to +x), pitched head-up to rest on the table."""
        yaw = sapien.Pose(q=[math.cos(-math.pi / 4), 0, 0, math.sin(-math.pi / 4)])
        pitch = sapien.Pose(q=[math.cos(-self.hammer_pitch / 2), 0,
                               math.sin(-self.hammer_pitch / 2), 0])
        return torch.tensor((yaw * pitch).q, dtype=torch.float32)

    # ------------------------------------------------------------ privileged
    @property
    def nail_qpos(self) -> torch.Tensor:
        return self.nail_joint.qpos

    def hammer_face(self) -> torch.Tensor:
        """World centre (B, 3) of the head's striking face."""
        y, _, half = self.head_parts[1]
        offset = Pose.create_from_pq(torch.tensor([[self.head_x, y + half, 0.0]],
                                                  device=self.device))
        return (self.hammer.pose * offset).p

    def nail_back(self) -> torch.Tensor:
        """World centre (B, 3) of the nail head's face the hammer strikes."""
        p = self.nail.pose.p.clone()
        p[:, 0] -= self.nail_head_half
        return p

    def _get_obs_extra(self, info: dict):
        obs = super()._get_obs_extra(info)
        if "state" in self.obs_mode:
            obs["nail_qpos"] = self.box.get_qpos()
        return obs

    # ------------------------------------------------------------- evaluate
    def evaluate(self):
        """Also books the nail's travel since the last call to the hammer when its face was
        on the nail head then or is now: a strike sends the nail on ahead of the face, which
        catches up at the next. A delta, so a second call on the same state adds nothing."""
        grasped = self.agent.is_grasping(self.hammer)
        q = self.nail_qpos
        to_nail = self.nail_back() - self.hammer_face()
        lifted = self.hammer.pose.p[:, 2] > self.hammer_rest_z + 0.02
        # Seen along the joint, the face (a disc of the head's outer radius) overlaps the nail
        # head: its rim drives the nail as well as its centre does
        aligned = to_nail[:, 1:].norm(dim=-1) < self.nail_head_radius + self.head_parts[1][1]
        on_nail = aligned & (to_nail[:, 0].abs() < self.face_on_nail)
        struck = on_nail | self.face_was_on_nail
        self.hammer_drive += torch.where(struck, (q - self.nail_seen).clamp(min=0), 0.0)
        self.nail_seen, self.face_was_on_nail = q.clone(), on_nail
        return {
            "red_hammer_grasped": grasped,
            "hammer_lifted": lifted,
            "head_behind_nail": aligned & (to_nail[:, 0] > -0.01),
            "face_to_nail": to_nail.norm(dim=-1),
            "nail_qpos": q,
            "hammer_drive": self.hammer_drive.clone(),
            "success": self.hammer_drive > self.success_travel,
        }

    def compute_dense_reward(self, obs, action, info):
        """Staged: reach the handle ≤ 0.1, grasp 0.25, lift 0.25–0.35, head to the nail
        0.35–0.6, nail driven by the hammer 0.6–0.95 (by its travel), success 1."""
        hammer = self.hammer.pose.p
        reach = (1 - torch.tanh(10 * torch.linalg.norm(self.agent.tcp_pose.p - hammer, dim=-1)))
        grasped = info["red_hammer_grasped"].float()
        lift_z = self.slot_z
        lift = grasped * (0.25 + (1 - torch.tanh(10 * (lift_z - hammer[:, 2]).clamp(min=0))) * 0.1)
        approach = grasped * info["hammer_lifted"].float() * (
            0.35 + (1 - torch.tanh(5 * info["face_to_nail"])) * 0.25)
        driven = (info["hammer_drive"] / self.success_travel).clamp(0, 1)
        drive = info["head_behind_nail"].float() * grasped * (0.6 + driven * 0.35)
        staged = torch.stack([reach * 0.1, grasped * 0.25, lift, approach, drive]).max(0).values
        return torch.where(info["success"], torch.ones_like(staged), staged)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info)


class MWHammerOracle(Oracle):
    """Top-down grasp across the handle at the hammer's middle, lifted to the nail's height;
    the head's face brought up behind the nail head (read off the held hammer's pose, so its
    slip in the grip counts), then pushed forward along the joint past the full travel."""

    solves = (MWHammerEnv,)
    grasp_along: ClassVar[float] = 0.02
    """Where the fingers close: this far from the handle's midpoint towards the head (m)."""
    grasp_above_axis: ClassVar[float] = 0.004
    standoff: ClassVar[float] = 0.04
    """Face behind the nail head before the push (m)."""
    overdrive: ClassVar[float] = 0.01
    """How far past the nail's full travel the push aims (m): the joint limit stops it."""
    push_speed: ClassVar[float] = 0.005

    def solve(self):
        task: MWHammerEnv = self.task
        pose = task.hammer.pose
        site = Pose.create_from_pq(torch.tensor([[self.grasp_along, 0.0, 0.0]]))
        grasp = (pose * site).p[0].cpu().numpy()
        grasp[2] += self.grasp_above_axis
        handle_yaw = float(quaternion_yaw(pose.q)[0])
        closing = nearest_yaw(handle_yaw + math.pi / 2, self.tcp_closing_yaw(), math.pi)
        lift_z = task.slot_z + 0.05
        rot = self.pick(grasp, closing, lift_z=lift_z, hover=0.06)
        tcp, _ = self.tcp()
        face = task.hammer_face()[0].cpu().numpy()
        lever = face - tcp  # the face from the TCP, as held
        back = task.nail_back()[0].cpu().numpy()
        start = back - lever - [self.standoff, 0, 0]
        self.move(np.r_[start[:2], lift_z], rot, CLOSED, settle=4)
        self.move(start, rot, CLOSED, settle=6)
        tcp, _ = self.tcp()
        face = task.hammer_face()[0].cpu().numpy()
        lever = face - tcp
        start = back - lever - [self.standoff, 0, 0]
        end = start + [self.standoff + task.nail_travel + self.overdrive, 0, 0]
        saved, self.speed = self.speed, self.push_speed
        try:
            self.move(end, rot, CLOSED, settle=8)
        finally:
            self.speed = saved
