"""The Sequencing module's front door: estimate a stage's region, turn it into a TCP target and
bring the arm there.

Estimates come from the simulator (`estimates=sim`, privileged and fast) or from the global
RGB-D cameras (`estimates=vision`, the paper's way, through `perception`). The Sequencer keeps
estimate → target; the arm gets there through the one motion interface
(`motion.movers`: `move(targets, env_idx, held) -> MoveOutcome`), by `teleport` (IK, then set the
joints; batched, for fast training, as the official code's default) or by `plan` (OMPL AIT*
against the camera point cloud, executed through the joint controller).

Targets follow the official code: a top-down TCP over the estimate with the fingers closing
across the object's principal axis (yaw + π/2), raised by a per-task offset for grasps and by
`place_offset` for places, where a held object comes square to the robot's axes as at the
official code's reset orientation. A part the task approaches horizontally
(`PSLTaskEnv.approach`) gets a TCP pointing that way, the offset short of it, the fingers
closing across a vertical bar or, for `closes_vertically`, a horizontal one. A push with a
held tool (a hammer to a nail) starts with the tool's leading part just behind the region, as a
place brings the held object, not the TCP, to its target.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sapien
import torch
from mani_skill.utils.geometry.rotation_conversions import quaternion_to_matrix
from mani_skill.utils.structs.pose import Pose

from psl_ms.sequencing.motion.config import MotionConfig
from psl_ms.sequencing.motion.movers import MoveOutcome, PlannedMover, TeleportMover
from psl_ms.sequencing.motion.poses import horizontal_quaternion, top_down_quaternion
from psl_ms.sequencing.perception import Perceiver, PerceptionConfig
from psl_ms.settings import shipped
from psl_ms.tasks.base import PSLTaskEnv, quaternion_yaw


@dataclass
class Estimate:
    """Where a label is, batched over envs: position (B, 3), yaw (B,), how sure (B,) in [0, 1],
    and where a grasp closes (B, 3): the position, or a handle's point when the object is held
    by one."""

    position: torch.Tensor
    yaw: torch.Tensor
    confidence: torch.Tensor
    grasp: torch.Tensor | None = None

    def __post_init__(self):
        if self.grasp is None:
            self.grasp = self.position


def rigid_bodies(entity) -> list[sapien.physx.PhysxRigidBaseComponent]:
    """Each sub-scene's PhysX body of an actor or link."""
    return [obj if isinstance(obj, sapien.physx.PhysxRigidBaseComponent) else
            obj.find_component_by_type(sapien.physx.PhysxRigidBaseComponent)
            for obj in entity._objs]


def collision_corners(entity, i: int = 0) -> np.ndarray:
    """(N, 3) world points outlining sub-scene `i`'s body of an actor or link: each collision
    shape's corners in its own frame (a primitive's box: SAPIEN's capsules and cylinders lie
    along x), or a mesh's vertices. One box round a body of several shapes is not its outline:
    a hammer's would put its face in the middle of the box's side."""
    body = rigid_bodies(entity)[i]
    raw = entity.pose.raw_pose[i].double().cpu().numpy()  # kept current on the GPU sim too
    frame = sapien.Pose(raw[:3], raw[3:])
    points = []
    for shape in body.get_collision_shapes():
        if isinstance(shape, (sapien.physx.PhysxCollisionShapeConvexMesh,
                              sapien.physx.PhysxCollisionShapeTriangleMesh)):
            local = np.asarray(shape.get_vertices(), dtype=np.float64) * shape.get_scale()
        elif isinstance(shape, sapien.physx.PhysxCollisionShapePlane):
            continue
        else:
            if isinstance(shape, sapien.physx.PhysxCollisionShapeBox):
                half = np.asarray(shape.get_half_size(), dtype=np.float64)
            elif isinstance(shape, sapien.physx.PhysxCollisionShapeSphere):
                half = np.full(3, shape.get_radius())
            else:  # capsule or cylinder, along x
                r = shape.get_radius()
                cap = r if isinstance(shape, sapien.physx.PhysxCollisionShapeCapsule) else 0.0
                half = np.array([shape.get_half_length() + cap, r, r])
            local = np.array(list(itertools.product(*zip(-half, half, strict=True))))
        pose = (frame * shape.get_local_pose()).to_transformation_matrix()
        points.append(local @ pose[:3, :3].T + pose[:3, 3])
    return np.concatenate(points)


def leading_point(points: np.ndarray, direction: np.ndarray, depth: float) -> np.ndarray:
    """Where points (N, 3) lead a move along the unit `direction`: the centre of their part
    within `depth` of the foremost (a hammer's striking face, not its head's middle), brought
    forward to the foremost's plane."""
    along = points @ direction
    part = points[along > along.max() - depth].mean(0)
    return part + (along.max() - part @ direction) * direction


def behind(points: np.ndarray, direction: np.ndarray, gap: float) -> np.ndarray:
    """The point `gap` behind points' (N, 3) rearmost extent along the unit `direction`, in
    line with their centre: where a push of them starts."""
    centre = points.mean(0)
    return centre + ((points @ direction).min() - centre @ direction - gap) * direction


def collision_boxes(entity) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each sub-scene's world-axis collision box (PhysX's own tight AABB) of an actor or link,
    as (low, high) corners."""
    return [tuple(np.array(v, dtype=np.float64) for v in body.compute_global_aabb_tight())
            for body in rigid_bodies(entity)]


def visible_centre(entity, floor: float = 0.0) -> torch.Tensor:
    """Centre of each sub-scene's collision box above the table top: what the vision estimate
    of an object's points approximates, so sim and vision targets agree."""
    rows = []
    for lo, hi in collision_boxes(entity):
        lo[2] = max(lo[2], floor)
        hi[2] = max(hi[2], lo[2])
        rows.append((lo + hi) / 2)
    return torch.as_tensor(np.stack(rows), dtype=torch.float32)


class SimEstimator:
    """Privileged estimates straight from the simulator, with optional Gaussian noise: the
    centre of the object's collision box above the table (on the GPU sim, where PhysX boxes are
    not kept on the host, the object's frame origin). The noise comes from a generator seeded
    with `noise_seed`, as the Perceiver's does, or with none from torch's global one (which
    training seeds)."""

    def __init__(self, task: PSLTaskEnv, pose_noise_sigma: float = 0.0,
                 noise_seed: int | None = None):
        self.task, self.sigma = task, pose_noise_sigma
        self.generator = (None if noise_seed is None
                          else torch.Generator().manual_seed(noise_seed))

    def estimate(self, label: str, part: str = "centre") -> Estimate:
        """`part="handle"`: grasp at the task's grasp site for the label, where it has one, and
        take the object's frame origin (its body's centre) as the position."""
        entity = self.task.vocabulary[label][0]
        device = self.task.device
        site = self.task.grasp_site(label) if part == "handle" else None
        if self.task.gpu_sim_enabled or site is not None:
            position = entity.pose.p.to(device).float()
        else:
            position = visible_centre(entity).to(device)
        grasp = position if site is None else site.to(device).float()
        if self.sigma > 0:
            shift = self.sigma * (torch.randn_like(position) if self.generator is None else
                                  torch.randn(position.shape, generator=self.generator)
                                  .to(position))
            position, grasp = position + shift, grasp + shift
        yaw = quaternion_yaw(entity.pose.q).to(device)
        return Estimate(position, yaw, torch.ones(len(position), device=device), grasp)


class VisionEstimator:
    """The paper's estimates: segment the label in the two global RGB-D views, back-project,
    clean, and locate its points (`perception.position_estimator`: the centre of their extent by
    default, their mean as in the paper; yaw from their principal axis)."""

    def __init__(self, task: PSLTaskEnv, perceiver):
        self.task, self.perceiver = task, perceiver

    def scene(self, i: int, labels: list[str] | None = None, scene_cloud: bool = False):
        labels = sorted(self.task.vocabulary) if labels is None else labels
        return self.perceiver.look(self.task, labels, env_idx=i, scene_cloud=scene_cloud)

    def estimate(self, label: str, part: str = "centre",
                 handle: tuple[float, float] = (0.025, 0.018)) -> Estimate:
        """`part="handle"`: grasp on the narrow end of the label's points (`handle_part`, with
        `handle` = (slab, inset)), position at the rest's centre, where such an end is found;
        for a label the task reaches from the front (`approach`), on its lever
        (`front_handle_part`)."""
        is_handle = part == "handle"
        approach = self.task.approach.get(label) if is_handle else None
        rows = [self.scene(i, [label]).estimate(label, handle=handle if is_handle else None,
                                                approach=approach)
                for i in range(self.task.num_envs)]
        device = self.task.device
        position = torch.stack([r.position.float() for r in rows]).to(device)
        grasp = torch.stack([(r.position if r.grasp is None else r.grasp).float()
                             for r in rows]).to(device)
        return Estimate(position, torch.tensor([r.yaw for r in rows], device=device),
                        torch.tensor([r.confidence for r in rows], device=device), grasp)


def _estimates(cfg: Mapping[str, Any]) -> str:
    estimates = cfg.get("estimates", shipped("sequencer/default.yaml")["estimates"])
    if estimates not in ("sim", "vision"):
        raise ValueError(f"sequencer.estimates must be sim or vision, got {estimates!r}")
    return estimates


def looks(cfg: Mapping[str, Any] | None) -> bool:
    """Whether a Sequencer with this config looks through the global cameras: for vision
    estimates, or to plan against the cameras' cloud."""
    cfg = dict(cfg or {})
    return _estimates(cfg) == "vision" or MotionConfig.from_cfg(cfg.get("motion")).mode == "plan"


class Sequencer:
    """Moves the arm of a (batched) PSL task to the start of each plan stage."""

    def __init__(self, task: PSLTaskEnv, cfg: Mapping[str, Any] | None = None):
        cfg = dict(cfg or {})
        self.task = task
        self.motion = MotionConfig.from_cfg(cfg.get("motion"))
        self.mode = self.motion.mode
        estimates = _estimates(cfg)
        perception = PerceptionConfig.from_cfg(cfg.get("perception"))
        self.perceiver = None
        if looks(cfg):
            self.perceiver = Perceiver(perception, task.device)
        noise = perception.pose_noise_sigma
        self.estimator = (VisionEstimator(task, self.perceiver) if estimates == "vision"
                          else SimEstimator(task, noise, perception.noise_seed))
        self.mover: TeleportMover | PlannedMover = (
            PlannedMover(task, self.motion, VisionEstimator(task, self.perceiver).scene)
            if self.mode == "plan" else TeleportMover(task, self.motion))

    # ---------------------------------------------------------------- targets
    def offset(self, condition: str) -> float:
        kind = "place" if condition == "place" else "grasp"
        return self.motion.offset(kind, self.task)

    def estimate(self, label: str, part: str = "centre") -> Estimate:
        if isinstance(self.estimator, VisionEstimator):
            return self.estimator.estimate(
                label, part, (self.motion.handle_slab, self.motion.handle_inset))
        return self.estimator.estimate(label, part)

    def target(self, label: str, condition: str, held: str | None = None,
               turn: int = 0) -> tuple[Pose, Estimate]:
        """TCP target for a stage (world frame, batched) and the estimate it came from.

        Grasps close over the estimate, or over its handle where the task grasps by handles;
        a place brings the held object's centre, not the TCP, over the region: an object held
        off-centre (a nut by its handle) lands on its target. A push with a held tool brings
        its leading part behind the region (`_tool_behind`)."""
        targets, est = self.targets(label, condition, held, (turn,))
        return targets[0], est

    def targets(self, label: str, condition: str, held: str | None = None,
                turns: Sequence[int] = (0,)) -> tuple[list[Pose], Estimate]:
        """`target` for each of several extra `place_turn` steps of a held object, from one
        estimate of the region and of the held object."""
        if condition == "place":
            est = self.estimate(label)
            closing = self._current_closing_yaw()  # the hand's yaw now; `_carry` turns it
            carries = (self._carry(held, est.position, turns) if held is not None
                       else [(0.0, 0.0)] * len(turns))
            poses = []
            for shift, swing in carries:
                p = est.position.clone()
                p[:, :2] += shift
                p[:, 2] += self.offset(condition)
                poses.append(Pose.create_from_pq(p, top_down_quaternion(closing + swing)))
            return poses, est
        est = self.estimate(label, self.motion.part(self.task))
        p = est.grasp.clone()
        approach = self.task.approach.get(label)
        if approach is not None:  # horizontal, stopping short of the part
            a = torch.tensor(approach, dtype=p.dtype, device=p.device)
            a = a / a.norm()
            p -= self.offset(condition) * a
            yaw = torch.atan2(a[1], a[0]).expand(len(p))
            q = horizontal_quaternion(yaw, vertical=label in self.task.closes_vertically)
            return [Pose.create_from_pq(p, q)] * len(turns), est
        p[:, 2] += self.offset(condition)
        closing = self._nearest_closing(est.yaw + math.pi / 2)
        if held is not None:  # a tool in the hand (a hammer to a nail) arrives as it is held,
            # not swung about the hand to the region's yaw, which is no grasp's
            grasped = self.task.is_grasped(held).to(closing.device)
            closing = torch.where(grasped, self._current_closing_yaw(), closing)
            if condition == "push" and (d := self.push_direction(label)) is not None:
                lead = self._tool_behind(held, label, d, closing)
                p = torch.where(grasped[:, None] & torch.isfinite(lead), lead, p)
        return [Pose.create_from_pq(p, top_down_quaternion(closing))] * len(turns), est

    def push_direction(self, label: str) -> np.ndarray | None:
        """The horizontal unit direction (3,) of the task's push of `label`; None where it
        gives none."""
        direction = self.task.stage_params(label, "push").get("direction")
        if direction is None:
            return None
        d = np.r_[np.asarray(direction, dtype=np.float64)[:2], 0.0]
        return d / np.linalg.norm(d)

    def points(self, label: str, i: int = 0) -> np.ndarray:
        """The label's points (N, 3) in env `i` as this Sequencer sees them: from the cameras
        with vision estimates, else its collision shapes' corners."""
        return self.points_of([label], i)[label]

    def points_of(self, labels: Sequence[str], i: int = 0) -> dict[str, np.ndarray]:
        """`points` of several labels, from one look of the cameras."""
        if isinstance(self.estimator, VisionEstimator):
            scene = self.estimator.scene(i, list(labels))
            return {label: scene.points(label).cpu().numpy().astype(np.float64)
                    for label in labels}
        return {label: np.concatenate([collision_corners(e, i)
                                       for e in self.task.vocabulary[label]])
                for label in labels}

    def _tool_behind(self, tool: str, region: str, direction: np.ndarray,
                     closing: torch.Tensor) -> torch.Tensor:
        """TCP positions (B, 3) that put a held tool's leading part along a push (a hammer's
        striking face) `tool_gap` behind the region, level with its centre, the hand turned to
        `closing` top-down: the tool then meets what it pushes as a place's held object meets
        its target. NaN for an env where either has no points."""
        tcp = self.task.agent.tcp_pose
        now = quaternion_to_matrix(tcp.q).double().cpu().numpy()
        goal = quaternion_to_matrix(top_down_quaternion(closing)).double().cpu().numpy()
        hand = tcp.p.double().cpu().numpy()
        rows = []
        for i in range(len(hand)):
            seen = self.points_of([tool, region], i)
            tool_points, region_points = seen[tool], seen[region]
            if len(tool_points) == 0 or len(region_points) == 0:
                rows.append(np.full(3, np.nan))
                continue
            lead = leading_point(tool_points, direction, self.motion.tool_lead_depth)
            in_hand = now[i].T @ (lead - hand[i])
            rows.append(behind(region_points, direction, self.motion.tool_gap)
                        - goal[i] @ in_hand)
        return torch.as_tensor(np.stack(rows), dtype=tcp.p.dtype, device=closing.device)

    def _carry(self, held: str, region: torch.Tensor,
               extras: Sequence[int]) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """For each of `extras`: the TCP shift (B, 2) from the region that puts a held object's
        centre over it, and the turn (B,) about the vertical that goes with it.

        The object turns square to the robot's axes (its yaw a whole number of `place_turn`
        steps from the base's), to the one that brings the TCP nearest the robot's side of the
        region (within reach), then that many extra steps. The official code places at the
        reset orientation to the same end: a nut held by its handle arrives square to its peg,
        whatever its spawn yaw (a square nut at 45° clears its peg by 0.15 mm). Envs whose hand
        holds nothing get neither; an object with no estimate turns from the hand's yaw."""
        task = self.task
        grasped = task.is_grasped(held)
        est = self.estimate(held, self.motion.part(self.task))
        lever = (task.agent.tcp_pose.p - est.position)[:, :2]
        # A small held object can vanish inside the hand from both cameras (a bread slice):
        # with no estimate, it is taken to sit where the grasp closed, under the TCP.
        lever = torch.where(torch.isfinite(lever), lever, 0.0)
        small = lever.norm(dim=-1) < self.motion.place_turn_min_lever
        step = self.motion.place_turn
        base = torch.zeros(len(lever), device=lever.device)
        if step > 0:
            home = task.agent.robot.pose.p[:, :2].to(lever) - region[:, :2]
            want = torch.atan2(home[:, 1], home[:, 0]) - torch.atan2(lever[:, 1], lever[:, 0])
            want = torch.remainder(want + math.pi, 2 * math.pi) - math.pi
            square = quaternion_yaw(task.agent.robot.pose.q).to(lever) - self._held_yaw(est)
            square = torch.remainder(torch.where(torch.isfinite(square), square, 0.0), step)
            base = square + step * torch.round((want - square) / step)
        out = []
        for extra in extras:
            turn = base + step * extra
            c, s = torch.cos(turn), torch.sin(turn)
            swung = torch.stack([c * lever[:, 0] - s * lever[:, 1],
                                 s * lever[:, 0] + c * lever[:, 1]], -1)
            turn = torch.where(grasped & ~small, turn, 0.0)
            swung = torch.where(small[:, None], lever, swung)
            out.append((torch.where(grasped[:, None], swung, 0.0), turn))
        return out

    def _held_yaw(self, held: Estimate) -> torch.Tensor:
        """Yaw of a held object: its estimate's from the simulator, which is exact even where the
        policy turned the hand while grasping. The global cameras see little of an object in
        the hand (a held nut's yaw from them was 4-36° off), so with vision it is read off the
        hand, which closed across the object's axis (yaw + π/2) as the grasp target put it."""
        if isinstance(self.estimator, VisionEstimator):
            return self._current_closing_yaw() - math.pi / 2
        return held.yaw

    def _current_closing_yaw(self) -> torch.Tensor:
        """Yaw of the TCP's closing axis (its y), read from the quaternion's rotation matrix's
        second column."""
        w, x, y, z = self.task.agent.tcp_pose.q.unbind(-1)
        return torch.atan2(1 - 2 * (x * x + z * z), 2 * (x * y - w * z))

    def _nearest_closing(self, yaw: torch.Tensor) -> torch.Tensor:
        """A parallel gripper is the same at yaw and yaw + π: pick the one nearer the current
        wrist so joint 7 stays inside its range."""
        current = self._current_closing_yaw()
        return yaw + math.pi * torch.round((current - yaw) / math.pi)

    # ----------------------------------------------------------------- moving
    UNREACHED = ("ik_failed", "unreachable")

    def move_to(self, label: str, condition: str, env_idx: torch.Tensor,
                held: str | None = None) -> MoveOutcome:
        """Bring the TCP of envs `env_idx` to the stage target; carry `held` if grasped. A place
        the arm cannot reach with the held object turned one way is tried with it turned by
        another `place_turn` step (each retry is a fallback)."""
        start = time.perf_counter()
        turns = (0, 1, -1, 2) if condition == "place" and held and self.motion.place_turn else (0,)
        reached = torch.zeros(len(env_idx), dtype=torch.bool, device=self.task.device)
        out = MoveOutcome(reached, 0.0, self.mode, reason=[""] * len(env_idx),
                          plans=[None] * len(env_idx))
        todo = torch.arange(len(env_idx), device=self.task.device)
        targets, _ = self.targets(label, condition, held, turns)  # one estimate for all tries
        for k, (turn, target) in enumerate(zip(turns, targets, strict=True)):
            step = self.mover.move(target, env_idx[todo], held, region=label, condition=condition)
            out.fallback += step.fallback
            for j, (row, r) in enumerate(zip(todo.tolist(), step.reason, strict=True)):
                out.reason[row] = r
                if step.plans:
                    out.plans[row] = step.plans[j]
            reached[todo] = step.reached
            if k:
                out.fallback += [f"place_turn {turn:+d}"] * int(step.reached.sum())
            retry = torch.tensor([not ok and r in self.UNREACHED for ok, r in
                                  zip(step.reached.tolist(), step.reason, strict=True)],
                                 dtype=torch.bool, device=todo.device)
            todo = todo[retry]
            if len(todo) == 0:
                break
        out.seconds = time.perf_counter() - start
        return out
