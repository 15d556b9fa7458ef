"""Stage termination conditions: has the current stage of the plan been achieved?

Each condition (grasp, place, push, open, close, turn) is computed two ways behind one call,
`condition_met(name, now, start, stage, robot)`:

- from vision, when `now` / `start` are perception Scenes: pose estimates from the global cameras,
  the robot's finger-pad poses from its own kinematics, thresholds from the task;
- from simulator truth (`conditions.source=sim`, no rendering), when they are TruthSnapshots:
  actor/link poses, joint positions and ManiSkill's contact-based grasp test.

`start` is the observation taken when the stage began (grasp needs the rise since then; push,
turn and open measure change from it unless the task gives a closed/zero reference; a close
towards a closed reference holds only for a door open at the start, as a task that counts the
close only after the open does).
Task-specific numbers (target tolerances, hinge geometry, thresholds) come in `stage.params`,
over the defaults of the `conditions:` config.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch

from psl_ms.sequencing.perception import Scene, plane_basis, principal_axis_angle
from psl_ms.settings import shipped

DEFAULTS: dict[str, dict[str, Any]] = shipped("sequencer/default.yaml", "conditions")
"""Per-condition defaults (the yaml's); a task's `condition_params()`, a run's
`conditions.<name>` and `stage_params` override them."""

PAD_OFFSET = 0.0455
"""Fingertip pad centre (inner face) along the Panda finger link's z axis."""
PAD_HALF_WIDTH = 0.00875
"""Half the width of the Panda's rubber fingertip (17.5 mm box in ManiSkill's panda_v2.urdf)."""
PAD_HALF_LENGTH = 0.00925
"""Half its length along the finger (18.5 mm); the pad link sits at the tip's inner face."""


@dataclass
class Stage:
    """One plan step as the condition sees it."""

    label: str
    """The step's region: the object grasped / pushed / turned / opened, or the place target."""
    held: str | None = None
    """For place: the object carried into this stage (the previous grasp's label)."""
    params: Mapping[str, Any] = field(default_factory=dict)


@dataclass
class RobotState:
    """What the robot knows of itself: world poses (4×4) of its two finger-pad links."""

    left_pad: torch.Tensor
    right_pad: torch.Tensor

    @classmethod
    def from_agent(cls, agent: Any, env_idx: int = 0) -> RobotState:
        """From a ManiSkill Panda agent (forward kinematics of the measured joints). The pads sit
        `PAD_OFFSET` along each finger link's z (panda_v2's pad links; panda_v3 has none)."""
        links = agent.robot.links_map
        offset = torch.eye(4)
        offset[2, 3] = PAD_OFFSET
        poses = [links[name].pose.to_transformation_matrix()[env_idx].cpu().float() @ offset
                 for name in ("panda_leftfinger", "panda_rightfinger")]
        return cls(*poses)

    @property
    def gap(self) -> float:
        return float((self.right_pad[:3, 3] - self.left_pad[:3, 3]).norm())


@dataclass
class Result:
    met: bool
    value: float
    """The measured quantity compared with the threshold (rise, distance, angle …); NaN if none."""
    valid: bool = True
    reason: str = ""


# --------------------------------------------------------------------------------------------
# Simulator truth


@dataclass
class TruthSnapshot:
    """Privileged state of some labels at one instant (for `conditions.source=sim`): of one env
    (positions (3,), bools, floats) or, from `capture(env_idx=None)`, of every env at once
    (positions (B, 3), bool/float tensors (B,)) for `StageConditions.met_batch`."""

    positions: Mapping[str, torch.Tensor]
    rotations: Mapping[str, torch.Tensor]
    """World rotation matrix of each label's first object."""
    grasped: Mapping[str, Any]
    joints: Mapping[str, Any]
    """Position of the nearest active joint at or above each label's link (articulations)."""

    @classmethod
    def capture(cls, env: Any, labels: Sequence[str] | None = None, env_idx: int | None = 0,
                objects: Mapping[str, Sequence[Any]] | None = None,
                lazy: bool = False, contacts: bool = True) -> TruthSnapshot:
        """Read labels' truth from a ManiSkill env whose `vocabulary` maps label → actors/links
        (or from `objects`); positions from the task's `object_pose(label)` where it has one.
        `env_idx=None`: every env, batched (tensors stay on the sim's device).

        `lazy`: contact queries and rotations, which cost more than the rest of a step's check,
        are read only when a condition asks: only for a snapshot used before the sim steps on.
        `contacts=False` leaves `grasped` empty: a stage-start snapshot, as no condition compares
        a grasp with the stage's start."""
        u = getattr(env, "unwrapped", env)
        vocab = objects if objects is not None else u.vocabulary
        labels = list(vocab) if labels is None else list(labels)

        def rows(value: torch.Tensor) -> torch.Tensor:
            if env_idx is None:
                return value
            return value[min(env_idx, len(value) - 1)].cpu()

        positions, joints = {}, {}
        for label in labels:
            objs = list(vocab[label])
            if objects is None and hasattr(u, "object_pose"):  # the PSL task base's truth
                positions[label] = rows(u.object_pose(label).p.float())
            else:
                positions[label] = torch.stack([rows(o.pose.p.float()) for o in objs]).mean(0)
            q = _joint_qpos(objs[0])
            if q is not None:
                joints[label] = rows(q) if env_idx is None else float(rows(q))
        rotations = _Lazy(labels, lambda label: rows(
            vocab[label][0].pose.to_transformation_matrix()[:, :3, :3]))

        def grasp(label: str):
            held = torch.stack([u.agent.is_grasping(o) for o in vocab[label]]).any(0)
            return rows(held) if env_idx is None else bool(rows(held))

        grasped = _Lazy(labels if contacts else [], grasp)
        if not lazy:
            rotations, grasped = dict(rotations), dict(grasped)
        return cls(positions, rotations, grasped, joints)

    @property
    def batched(self) -> bool:
        return any(p.dim() == 2 for p in self.positions.values())

    def as_batch(self) -> TruthSnapshot:
        """This snapshot with a leading env axis of 1 if it has none (values read lazily)."""
        if self.batched or not self.positions:
            return self
        keys = list(self.positions)

        def one(mapping, make):
            return _Lazy([k for k in keys if k in mapping], lambda k: make(mapping[k]))

        return TruthSnapshot({k: v.unsqueeze(0) for k, v in self.positions.items()},
                             one(self.rotations, lambda r: r.unsqueeze(0)),
                             one(self.grasped, lambda g: torch.tensor([bool(g)])),
                             {k: torch.tensor([float(q)]) for k, q in self.joints.items()})

    def select(self, rows: torch.Tensor) -> TruthSnapshot:
        """The envs `rows` of a batched snapshot (lazy values stay lazy)."""
        def pick(mapping):
            return _Lazy(list(mapping), lambda k: mapping[k][rows])

        return TruthSnapshot({k: v[rows] for k, v in self.positions.items()},
                             pick(self.rotations), pick(self.grasped),
                             {k: v[rows] for k, v in self.joints.items()})

    def update(self, rows: torch.Tensor, other: TruthSnapshot) -> None:
        """Overwrite envs `rows` of this batched, eager snapshot with those of `other`."""
        for field_name in ("positions", "rotations", "grasped", "joints"):
            mine, theirs = getattr(self, field_name), getattr(other, field_name)
            for k in mine:
                mine[k][rows] = theirs[k][rows].to(mine[k].device)


class _Lazy(Mapping):
    """A read-once mapping over fixed keys whose values are computed on first access."""

    def __init__(self, keys: Sequence[str], compute):
        self._keys, self._compute, self._values = list(keys), compute, {}

    def __getitem__(self, key: str):
        if key not in self._values:
            if key not in self._keys:
                raise KeyError(key)
            self._values[key] = self._compute(key)
        return self._values[key]

    def __iter__(self):
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)


def _joint_qpos(obj: Any) -> torch.Tensor | None:
    """Positions (B,) of the nearest active joint at or above a link; None for actors."""
    link = obj
    while link is not None and getattr(link, "joint", None) is not None:
        joint = link.joint
        if joint.active_index is not None:
            return joint.articulation.get_qpos()[:, int(joint.active_index)].float()
        link = joint.parent_link
    return None


# --------------------------------------------------------------------------------------------
# Vision helpers


def caged_points(points: torch.Tensor, robot: RobotState, margin: float = 0.005,
                 lateral: float = 0.03, palm_depth: float = 0.04) -> tuple[torch.Tensor, float]:
    """The points inside the region the closed fingers enclose, and the fingers' gap.

    The region spans the pad faces along the closing axis (± margin), ± `lateral` across the pad
    width and, along the finger, from the pad's tip edge back `palm_depth` towards the palm.
    """
    left, right = robot.left_pad.to(points), robot.right_pad.to(points)
    c_left, c_right = left[:3, 3], right[:3, 3]
    closing = c_right - c_left
    gap = float(closing.norm())
    closing = closing / max(gap, 1e-9)
    across, along = left[:3, 0], left[:3, 2]  # pad width axis; finger axis (hand → tip)
    mid = (c_left + c_right) / 2
    q = points - c_left
    s = q @ closing
    r = points - mid
    inside = ((s >= -margin) & (s <= gap + margin)
              & ((r @ across).abs() <= lateral + margin)
              & (r @ along <= PAD_HALF_LENGTH + margin)
              & (r @ along >= -palm_depth - margin))
    return points[inside], gap


def is_caged(points: torch.Tensor, robot: RobotState, p: Mapping[str, Any]
             ) -> tuple[bool, int]:
    """Tightly caged: enough points between the pads, and the pads close around their extent."""
    inside, gap = caged_points(points, robot, p["cage_margin"], p["cage_lateral"],
                               p["cage_palm_depth"])
    if len(inside) < p["min_caged_points"]:
        return False, len(inside)
    left, right = robot.left_pad.to(points), robot.right_pad.to(points)
    closing = (right[:3, 3] - left[:3, 3]) / max(gap, 1e-9)
    s = inside @ closing
    extent = float(s.max() - s.min())
    return gap - extent <= p["tight_tol"], len(inside)


def fold_half_pi(delta: float) -> float:
    """|difference| of two axis angles (each defined mod π), in [0, π/2]."""
    d = abs((delta + math.pi / 2) % math.pi - math.pi / 2)
    return min(d, math.pi - d)


def _hinge_angle(handle: torch.Tensor, hinge_point: Sequence[float], axis: Sequence[float]
                 ) -> float:
    a = torch.as_tensor(axis, dtype=handle.dtype)
    a = a / a.norm()
    e1, e2 = plane_basis(a)
    v = handle - torch.as_tensor(hinge_point, dtype=handle.dtype)
    return math.atan2(float(v @ e2), float(v @ e1))


def _wrap_pi(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


# --------------------------------------------------------------------------------------------
# Conditions


class StageConditions:
    """The condition checker; counts outcomes (met, invalid estimate …) in `stats`."""

    def __init__(self, cfg: Any = None):
        cfg = _to_dict(cfg)
        self.source = cfg.pop("source", "vision")
        if self.source not in ("vision", "sim"):
            raise ValueError(f"conditions.source must be vision or sim, not {self.source!r}")
        unknown = set(cfg) - set(DEFAULTS)
        if unknown:
            raise KeyError(f"unknown conditions {sorted(unknown)}; known: {sorted(DEFAULTS)}")
        self.defaults = {}
        for name, d in DEFAULTS.items():
            given = _to_dict(cfg.get(name))
            bad = set(given) - set(d)
            if bad:
                raise KeyError(f"unknown {name} parameters {sorted(bad)}; known: {sorted(d)}")
            self.defaults[name] = {**d, **given}
        self.stats: Counter = Counter()

    def params(self, name: str, stage: Stage) -> dict[str, Any]:
        if name not in self.defaults:
            raise KeyError(f"unknown condition {name!r}; known: {sorted(self.defaults)}")
        p = dict(self.defaults[name])
        for key, value in stage.params.items():
            if key not in p:
                raise KeyError(f"unknown {name} parameter {key!r}; known: {sorted(p)}")
            p[key] = value
        return p

    def evaluate(self, name: str, now: Scene | TruthSnapshot, start: Scene | TruthSnapshot,
                 stage: Stage | str, robot: RobotState | None = None) -> Result:
        stage = stage if isinstance(stage, Stage) else Stage(str(getattr(stage, "region", stage)))
        p = self.params(name, stage)
        if isinstance(now, TruthSnapshot):
            met, value = _SIM[name](now.as_batch(), start.as_batch(), stage, p)
            value = float(value[0])
            result = Result(bool(met[0]), value, not math.isnan(value),
                            "label has no joint" if math.isnan(value) else f"{name} {value:.3f}")
            kind = "sim"
        else:
            if name == "place":
                p["cage"] = self.defaults["grasp"]
            result = _VISION[name](now, start, stage, robot, p)
            kind = "vision"
        self.stats[f"{name}/{kind}/{'met' if result.met else 'not_met'}"] += 1
        if not result.valid:
            self.stats[f"{name}/{kind}/invalid"] += 1
        return result

    def met_batch(self, name: str, now: TruthSnapshot, start: TruthSnapshot,
                  stage: Stage) -> torch.Tensor:
        """Simulator-truth condition of many envs at once: batched snapshots in, (B,) bools
        out, no host round trip per env (the GPU sim's path)."""
        met, _ = _SIM[name](now.as_batch(), start.as_batch(), stage, self.params(name, stage))
        return met

    def met(self, name: str, now: Scene | TruthSnapshot, start: Scene | TruthSnapshot,
            stage: Stage | str, robot: RobotState | None = None) -> bool:
        return self.evaluate(name, now, start, stage, robot).met


def condition_met(name: str, now: Scene | TruthSnapshot, start: Scene | TruthSnapshot,
                  stage: Stage | str, robot: RobotState | None = None, cfg: Any = None) -> bool:
    """One-shot form of `StageConditions(cfg).met(...)`."""
    return StageConditions(cfg).met(name, now, start, stage, robot)


def _to_dict(cfg: Any) -> dict:
    if cfg is None:
        return {}
    if isinstance(cfg, Mapping):
        return dict(cfg)
    from omegaconf import OmegaConf

    return dict(OmegaConf.to_container(cfg, resolve=True))


def _invalid(reason: str) -> Result:
    return Result(False, float("nan"), False, reason)


def _position(scene: Scene, label: str) -> torch.Tensor | None:
    """Noise-free estimate on the CPU (the conditions are a few scalars), None if invalid."""
    est = scene.estimate(label, noise=False)
    return est.position.cpu() if est.valid else None


# vision ---------------------------------------------------------------------------------------


def _grasp_vision(now: Scene, start: Scene, stage: Stage, robot: RobotState | None, p) -> Result:
    if robot is None:
        raise ValueError("the vision grasp condition needs the robot's finger-pad poses")
    z_now, z_start = _position(now, stage.label), _position(start, stage.label)
    if z_now is None or z_start is None:
        return _invalid("no target points")
    rise = float(z_now[2] - z_start[2])
    caged, n = is_caged(now.points(stage.label).cpu(), robot, p)
    reason = f"rise {rise:.3f}, {n} points between the pads, caged={caged}"
    return Result(_risen(rise, p) and caged, rise, True, reason)


def _risen(rise: float, p) -> bool:
    """`min_rise: null` drops the rise test: a held lever or handle turns, it does not rise."""
    return p["min_rise"] is None or rise > p["min_rise"]


def _in_region(obj: torch.Tensor, target: torch.Tensor, p) -> tuple[bool, float]:
    """Within `xy_tol` of the target in xy (or inside the world-axis box of half-sizes `xy_box`,
    e.g. a bin compartment) and `dz_min` ≤ z − z_target ≤ `dz_max`."""
    inside, dxy = _in_region_batch((obj - target).view(1, 3), p)
    return bool(inside[0]), float(dxy[0])


def _place_vision(now: Scene, start, stage: Stage, robot, p) -> Result:
    if stage.held is None:
        raise ValueError("place needs stage.held: the label of the object being placed")
    obj, target = _position(now, stage.held), _position(now, stage.label)
    if obj is None or target is None:
        return _invalid("no object or target points")
    inside, dxy = _in_region(obj, target, p)
    released = True
    if p["require_release"] and robot is not None:
        released = not is_caged(now.points(stage.held).cpu(), robot, p["cage"])[0]
    return Result(inside and released, dxy, True, f"dxy {dxy:.3f}, released={released}")


def _pushed(now: torch.Tensor, start: torch.Tensor, p) -> tuple[torch.Tensor, torch.Tensor]:
    """A push's test on positions (B, 3) now and at the stage start: (met, how far it moved
    along the push). With a `goal` (world xy) the object must stand within `within` of it,
    not merely have gone `distance`: a push through the goal has not brought the object
    there. With `max_rise` it must also be at its starting height: one tipped or lifted has
    not been pushed."""
    moved = _along(now[:, :2] - start[:, :2], p["direction"])
    if p.get("goal") is None:
        met = moved >= p["distance"]
    else:
        goal = torch.as_tensor(p["goal"], dtype=now.dtype, device=now.device)[:2]
        met = (now[:, :2] - goal).norm(dim=-1) < p["within"]
    if p.get("max_rise") is not None:
        met = met & ((now[:, 2] - start[:, 2]).abs() < p["max_rise"])
    return met, moved


def _push_vision(now: Scene, start: Scene, stage: Stage, robot, p) -> Result:
    a, b = _position(now, stage.label), _position(start, stage.label)
    if a is None or b is None:
        return _invalid("no target points")
    met, moved = _pushed(a.view(1, 3), b.view(1, 3), p)
    return Result(bool(met[0]), float(moved[0]), True, f"moved {float(moved[0]):.3f}")


def _opening_vision(now: Scene, start: Scene, stage: Stage, p) -> tuple[float | None, str]:
    """How far the door/drawer is from its reference (closed pose, or the stage start)."""
    h_now, h_start = _position(now, stage.label), _position(start, stage.label)
    if h_now is None or (h_start is None and p["closed_reference"] is None):
        return None, "no handle points"
    if p["joint"] == "prismatic":
        axis = torch.as_tensor(p["hinge_axis"], dtype=h_now.dtype)
        ref = (torch.as_tensor(p["closed_reference"], dtype=h_now.dtype)
               if p["closed_reference"] is not None else h_start)
        return abs(float((h_now - ref) @ (axis / axis.norm()))), "prismatic"
    if p["hinge_point"] is None:
        raise ValueError("revolute open/close from vision needs params.hinge_point")
    angle = _hinge_angle(h_now, p["hinge_point"], p["hinge_axis"])
    if p["closed_reference"] is not None:
        ref_point = torch.as_tensor(p["closed_reference"], dtype=h_now.dtype)
    else:
        ref_point = h_start
    ref = _hinge_angle(ref_point, p["hinge_point"], p["hinge_axis"])
    return abs(_wrap_pi(angle - ref)), "revolute"


def _open_vision(now, start, stage, robot, p) -> Result:
    opening, how = _opening_vision(now, start, stage, p)
    if opening is None:
        return _invalid(how)
    return Result(opening >= p["threshold"], opening, True, f"{how} opening {opening:.3f}")


def _close_vision(now, start, stage, robot, p) -> Result:
    opening, how = _opening_vision(now, start, stage, p)
    if opening is None:
        return _invalid(how)
    if p["closed_reference"] is not None:
        was, _ = _opening_vision(start, start, stage, p)
        if was is None:
            return _invalid("no handle points at the stage's start")
        if was <= p["threshold"]:  # closed already: a door never opened is not closed by it
            return Result(False, opening, True, f"{how} closed at the start ({was:.3f})")
        return Result(opening <= p["threshold"], opening, True, f"{how} opening {opening:.3f}")
    return Result(opening >= p["threshold"], opening, True, f"{how} moved {opening:.3f}")


def _turn_vision(now: Scene, start: Scene, stage: Stage, robot, p) -> Result:
    """The knob's turn as its visible points' principal axis about `axis`, from the stage's
    start (or `zero_angle`). A view that says nothing of the direction is no reading: too few
    points, fewer than `min_visible_fraction` of those seen at the stage's start (a hand over
    the knob leaves a stub pointing anywhere), or no clear axis (anisotropy under
    `min_anisotropy`: the round hub alone). A lever turning about a pivot off its centre
    (`pivot`, a world point) reads as the direction from the pivot to its points' centroid,
    which any visible stretch of it keeps."""
    def direction(pts: torch.Tensor, when: str) -> float | str:
        if len(pts) < now.cfg.min_points:
            return f"no knob points{when}"
        if p["pivot"] is not None:
            return _hinge_angle(pts.mean(0), p["pivot"], p["axis"])
        angle, anisotropy = principal_axis_angle(pts, p["axis"])
        if anisotropy < p["min_anisotropy"]:
            return f"knob points{when} show no direction (anisotropy {anisotropy:.2f})"
        return angle

    pts_now = now.points(stage.label)
    angle = direction(pts_now, "")
    if isinstance(angle, str):
        return _invalid(angle)
    if p["zero_angle"] is not None:
        ref: float | str = float(p["zero_angle"])
    else:
        pts_start = start.points(stage.label)
        if len(pts_now) < p["min_visible_fraction"] * len(pts_start):
            return _invalid(f"knob occluded: {len(pts_now)} of {len(pts_start)} points seen")
        ref = direction(pts_start, " at stage start")
    if isinstance(ref, str):
        return _invalid(ref)
    turned = abs(_wrap_pi(angle - ref)) if p["pivot"] is not None else fold_half_pi(angle - ref)
    return Result(turned >= p["threshold"], turned, True, f"turned {turned:.3f}")


# sim ------------------------------------------------------------------------------------------
# Batched over envs: each takes snapshots with a leading env axis and returns (met, value), (B,).


def _grasp_sim(now: TruthSnapshot, start: TruthSnapshot, stage, p):
    rise = now.positions[stage.label][:, 2] - start.positions[stage.label][:, 2]
    risen = torch.ones_like(rise, dtype=torch.bool) if p["min_rise"] is None else \
        rise > p["min_rise"]
    if not bool(risen.any()):  # skip the contact query: nothing rose
        return risen, rise
    return risen & now.grasped[stage.label].to(risen.device), rise


def _place_sim(now: TruthSnapshot, start, stage: Stage, p):
    if stage.held is None:
        raise ValueError("place needs stage.held: the label of the object being placed")
    d = now.positions[stage.held] - now.positions[stage.label]
    inside, dxy = _in_region_batch(d, p)
    if p["require_release"] and bool(inside.any()):
        inside = inside & ~now.grasped[stage.held].to(inside.device)
    return inside, dxy


def _push_sim(now: TruthSnapshot, start: TruthSnapshot, stage, p):
    return _pushed(now.positions[stage.label], start.positions[stage.label], p)


def _joint_change(now: TruthSnapshot, start: TruthSnapshot, stage: Stage, ref_key: str, p
                  ) -> torch.Tensor | None:
    label = p["joint_label"] or stage.label
    if label not in now.joints:
        return None
    ref = start.joints[label] if p[ref_key] is None else float(p[ref_key])
    return (now.joints[label] - ref).abs()


def _no_joint(now: TruthSnapshot):
    n = len(next(iter(now.positions.values())))
    return torch.zeros(n, dtype=torch.bool), torch.full((n,), float("nan"))


def _open_sim(now, start, stage, p):
    opening = _joint_change(now, start, stage, "closed_qpos", p)
    if opening is None:
        return _no_joint(now)
    return opening >= p["threshold"], opening


def _close_sim(now, start, stage, p):
    opening = _joint_change(now, start, stage, "closed_qpos", p)
    if opening is None:
        return _no_joint(now)
    if p["closed_qpos"] is not None:  # and it was open when the stage began
        was_open = _joint_change(start, start, stage, "closed_qpos", p) > p["threshold"]
        return (opening <= p["threshold"]) & was_open.to(opening.device), opening
    return opening >= p["threshold"], opening  # no closed reference: moved since the start


def _turn_sim(now: TruthSnapshot, start: TruthSnapshot, stage: Stage, p):
    turned = _joint_change(now, start, stage, "zero_qpos", p)
    if turned is None:  # a free body: rotation about the axis between the two snapshots
        rel = now.rotations[stage.label] @ start.rotations[stage.label].transpose(-1, -2)
        axis = torch.as_tensor(p["axis"], dtype=rel.dtype, device=rel.device)
        e1, e2 = plane_basis(axis / axis.norm())
        v = rel @ e1
        turned = torch.atan2(v @ e2, v @ e1).abs()
    return turned >= p["threshold"], turned


def _in_region_batch(d: torch.Tensor, p) -> tuple[torch.Tensor, torch.Tensor]:
    """Which offsets d (B, 3) of an object from its target are inside the target region (see
    `_in_region`), and their xy distances."""
    dxy = d[:, :2].norm(dim=-1)
    if p["xy_box"] is not None:
        box = torch.as_tensor(p["xy_box"], dtype=d.dtype, device=d.device)
        inside = (d[:, :2].abs() <= box).all(-1)
    else:
        inside = dxy <= p["xy_tol"]
    return inside & (d[:, 2] >= p["dz_min"]) & (d[:, 2] <= p["dz_max"]), dxy


def _along(d: torch.Tensor, direction) -> torch.Tensor:
    """Length of xy displacements (B, 2), or their component along `direction`."""
    if direction is None:
        return d.norm(dim=-1)
    u = torch.as_tensor(direction, dtype=d.dtype, device=d.device)[:2]
    return d @ (u / u.norm())


_SIM: dict[str, Callable[..., tuple[torch.Tensor, torch.Tensor]]] = {
    "grasp": _grasp_sim, "place": _place_sim, "push": _push_sim,
    "open": _open_sim, "close": _close_sim, "turn": _turn_sim,
}


_VISION: dict[str, Callable[..., Result]] = {
    "grasp": _grasp_vision, "place": _place_vision, "push": _push_vision,
    "open": _open_vision, "close": _close_vision, "turn": _turn_vision,
}


# --------------------------------------------------------------------------------------------
# Where a running episode's conditions come from: one object, chosen once


PlanStage = tuple[str, Stage]
"""A plan step as the conditions see it: (condition, Stage)."""


class SimConditionSource:
    """Stage conditions of a batched task from simulator truth: one read of every env per step,
    grouped by stage, with no host round trip per env (the GPU sim's path)."""

    def __init__(self, task: Any, checker: StageConditions, labels: Sequence[str]):
        self.task, self.checker, self.labels = task, checker, list(labels)
        self.start: TruthSnapshot | None = None

    def restart(self, env_idx: torch.Tensor, stage: torch.Tensor,
                stages: Sequence[PlanStage]) -> None:
        """Envs `env_idx` begin a stage now: their rows of the stage-start truth restart."""
        now = TruthSnapshot.capture(self.task, self.labels, env_idx=None, contacts=False)
        if self.start is None:
            self.start = now
        else:
            self.start.update(env_idx, now)

    def met(self, stage: torch.Tensor, stages: Sequence[PlanStage]) -> torch.Tensor:
        """(B,) whether each env's current stage condition holds."""
        now = TruthSnapshot.capture(self.task, self.labels, env_idx=None, lazy=True)
        current = [int(stage[0])] if len(stage) == 1 else torch.unique(stage).tolist()
        met = torch.zeros(len(stage), dtype=torch.bool, device=stage.device)
        for s in current:
            if s >= len(stages):
                continue
            condition, step = stages[s]
            if len(current) == 1:  # every env at this stage: no row selection
                return self.checker.met_batch(condition, now, self.start, step).to(stage.device)
            rows = (stage == s).nonzero().squeeze(1)
            met[rows] = self.checker.met_batch(condition, now.select(rows),
                                               self.start.select(rows), step).to(stage.device)
        return met


class VisionConditionSource:
    """Stage conditions from the global RGB-D cameras (the paper's way), one env at a time: the
    view of the stage's labels at its start and now, and the robot's finger pads."""

    def __init__(self, task: Any, checker: StageConditions, perceiver: Any):
        self.task, self.checker, self.perceiver = task, checker, perceiver
        self.start: list[Scene | None] = [None] * task.num_envs

    def restart(self, env_idx: torch.Tensor, stage: torch.Tensor,
                stages: Sequence[PlanStage]) -> None:
        for i in env_idx.tolist():
            if int(stage[i]) < len(stages):
                self.start[i] = self._view(i, stages[int(stage[i])][1])

    def met(self, stage: torch.Tensor, stages: Sequence[PlanStage]) -> torch.Tensor:
        met = torch.zeros(len(stage), dtype=torch.bool, device=stage.device)
        for i in range(len(stage)):
            s = int(stage[i])
            if s >= len(stages):
                continue
            condition, step = stages[s]
            robot = RobotState.from_agent(self.task.agent, i)
            met[i] = self.checker.met(condition, self._view(i, step), self.start[i], step, robot)
        return met

    def _view(self, i: int, step: Stage) -> Scene:
        """The cameras' view of env i's stage labels (its region and what it carries)."""
        labels = sorted({step.label, *([step.held] if step.held else [])})
        return self.perceiver.look(self.task, labels, env_idx=i)
