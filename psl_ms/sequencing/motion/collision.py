"""Is a Panda configuration free? Joint limits, self-collision, the scene cloud, a held object.

`valid` is the planner's inner loop: spheres against the cloud, batched. `exact_valid` is the
slow, precise answer: python-fcl on the simulator's convex hulls. Every fitted sphere set covers
its hulls, so a configuration `valid` accepts is one `exact_valid` accepts too.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from psl_ms.sequencing.motion.robot_model import (
    ARM_JOINTS,
    GRIPPER_LINKS,
    STATIC_LINKS,
    PandaModel,
    cover_hulls,
    fcl_convex,
)
from psl_ms.sequencing.motion.scene import PointCloudScene

HAND_FRAME = 7  # the hand is rigid on the last arm link's frame


@dataclass
class Attached:
    """A held object: its points' convex hull, fixed in the hand frame."""

    hull: trimesh.Trimesh
    """In the frame of the last arm link (`HAND_FRAME`)."""
    centers: np.ndarray
    radii: np.ndarray


def points_hull(points: np.ndarray, min_size: float = 0.005) -> trimesh.Trimesh:
    """Convex hull of a few noisy points; a degenerate set becomes a small box around them."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) >= 4:
        try:
            hull = trimesh.convex.convex_hull(points)
            if hull.volume > min_size**3:
                return hull
        except Exception:  # qhull refuses flat or collinear sets
            pass
    lo, hi = points.min(0) - min_size / 2, points.max(0) + min_size / 2
    return trimesh.creation.box(hi - lo, transform=trimesh.transformations.translation_matrix(
        (lo + hi) / 2))


class CollisionChecker:
    """Collision queries for one scene, one finger opening and, optionally, one held object."""

    def __init__(self, model: PandaModel, scene: PointCloudScene | None = None,
                 margin: float = 0.01, exact_margin: float = 0.0, finger: float = 0.04,
                 max_step: float = 0.02, sphere_size: float = 0.05):
        self.model = model
        self.margin = float(margin)
        self.exact_margin = float(exact_margin)
        self.max_step = float(max_step)
        self.sphere_size = float(sphere_size)
        self.finger = float(finger)
        self.attached: Attached | None = None
        self.checks = 0
        """States evaluated by the sphere model."""
        self.dense_checks = 0
        """States a state-by-state check of the same motions would have evaluated."""
        self.check_time = 0.0
        self.scene = scene if scene is not None else PointCloudScene(np.zeros((0, 3)))
        self._build()

    # ---------------------------------------------------------------- set-up
    def set_scene(self, scene: PointCloudScene, q=None, clearance: float = 0.01) -> None:
        """New obstacles; while holding an object, pass the configuration `q` so the held
        object's own points (within `clearance` of its hull) leave the scene."""
        self.scene = scene
        if self.attached is not None and q is not None and len(scene):
            hull = self.attached.hull.copy()
            hull.apply_transform(self.hand_frame(q))
            self._drop_near(hull, clearance)

    def set_finger(self, finger: float) -> None:
        self.finger = float(finger)
        self._build()

    def attach(self, points: np.ndarray, q: np.ndarray, clearance: float = 0.01) -> None:
        """Hold the object whose (base-frame) points these are, at configuration `q`; its points,
        and the scene's points within `clearance` of its hull, leave the scene."""
        hull = points_hull(points)
        self._drop_near(hull, clearance)
        hull.apply_transform(np.linalg.inv(self.hand_frame(q)))
        spheres = cover_hulls([hull], self.sphere_size / 2)
        self.attached = Attached(hull, spheres.centers, spheres.radii)
        self._build()

    def within_reach(self, points: np.ndarray, allowance: float = 0.2) -> np.ndarray:
        """Mask of the (base-frame) points some moving sphere could come within margin of, with
        `allowance` (m) for an object grasped later."""
        origin = self.model.joints[ARM_JOINTS[0]].origin[:3, 3]
        far = self.reach[0] + self.margin + allowance
        return np.linalg.norm(points - origin, axis=1) <= far

    def _drop_near(self, hull: trimesh.Trimesh, clearance: float) -> None:
        if not len(self.scene):
            return
        eq = ConvexHull(hull.vertices).equations
        near = (self.scene.points @ eq[:, :3].T + eq[:, 3] <= clearance).all(1)
        if near.any():
            self.scene = self.scene.without(~near)

    def detach(self) -> None:
        self.attached = None
        self._build()

    def _build(self) -> None:
        m = self.model
        centers, radii, frame, owner = m.spheres(self.finger)
        static = np.isin(owner, [m.link_index[n] for n in STATIC_LINKS])
        order = np.concatenate([np.nonzero(static)[0], np.nonzero(~static)[0]])
        centers, radii, frame, owner = centers[order], radii[order], frame[order], owner[order]
        self._first_moving = int(static.sum())  # spheres from here on are checked against the scene
        i, j = m.self_pairs(owner)
        group = owner.copy()
        if self.attached is not None:
            n, k = len(radii), len(self.attached.radii)
            centers = np.concatenate([centers, self.attached.centers])
            radii = np.concatenate([radii, self.attached.radii])
            frame = np.concatenate([frame, np.full(k, HAND_FRAME)])
            group = np.concatenate([group, np.full(k, -1)])
            gripper = [m.link_index[g] for g in GRIPPER_LINKS if g in m.link_index]
            arm = np.nonzero(~np.isin(owner, gripper))[0]
            i = np.concatenate([i, np.repeat(arm, k)])
            j = np.concatenate([j, np.tile(np.arange(n, n + k), len(arm))])
        # One bounding sphere per link of a checked pair: most batches need nothing finer.
        keys = sorted(set(group[i]) | set(group[j]))
        slot = {key: len(radii) + n for n, key in enumerate(keys)}
        b_centers, b_radii, b_frame = [], [], []
        for key in keys:
            sel = group == key
            mid = (centers[sel].min(0) + centers[sel].max(0)) / 2
            b_centers.append(mid)
            b_radii.append((np.linalg.norm(centers[sel] - mid, axis=1) + radii[sel]).max())
            b_frame.append(frame[sel][0])
        sphere_links = [(slot[a], slot[b]) for a, b in zip(group[i], group[j], strict=True)]
        link_pairs = sorted(set(sphere_links))
        pair_of = {lp: n for n, lp in enumerate(link_pairs)}
        self._pair_link = np.array([pair_of[lp] for lp in sphere_links], dtype=int)
        link_pairs = np.array(link_pairs)
        all_c = np.concatenate([centers, np.array(b_centers).reshape(-1, 3)])
        all_r = np.concatenate([radii, b_radii])
        all_f = np.concatenate([frame, np.array(b_frame, dtype=int)])
        # homogeneous centres laid out to match `PandaModel.frame_stack`: (32, S + links)
        h = np.zeros((8, 4, len(all_r)))
        cols = np.arange(len(all_r))
        h[all_f, :3, cols] = all_c
        h[all_f, 3, cols] = 1.0
        self._h = h.reshape(32, -1)
        self._n_spheres = len(radii)
        self._owner = group  # link index of each sphere; -1: the held object
        self._radii = radii
        self._clearance = radii[self._first_moving:] + self.margin
        self._pair_i, self._pair_j = i, j
        self._pair_r = radii[i] + radii[j]
        self._link_i = link_pairs[:, 0] if len(link_pairs) else np.zeros(0, int)
        self._link_j = link_pairs[:, 1] if len(link_pairs) else np.zeros(0, int)
        self._link_r = all_r[self._link_i] + all_r[self._link_j]
        self.reach = m.reach_bound(centers, radii, frame)

    # --------------------------------------------------------- sphere model
    def sphere_centers(self, q) -> np.ndarray:
        """(B, 3, S + L) sphere centres in the base frame (then each link's bounding sphere)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 7)
        return (self.model.frame_stack(q) @ self._h)[:, :3]

    def valid(self, q) -> np.ndarray:
        """(B,) True where a configuration is within joint limits and free in the sphere model."""
        return self.slack(q) >= 0

    def slack(self, q) -> np.ndarray:
        """(B,) how far (m) every sphere could still move and keep the configuration free:
        scene clearance beyond the margin, half the self-collision gap; negative when not free
        (−inf out of joint limits)."""
        start = time.perf_counter()
        q = np.asarray(q, dtype=np.float64).reshape(-1, 7)
        inside = np.all((q >= self.model.lower - 1e-9) & (q <= self.model.upper + 1e-9), axis=1)
        c = self.sphere_centers(q)
        slack = np.minimum(self._self_gap(c) / 2, self.scene.clearance(
            c[:, :, self._first_moving:self._n_spheres], self._clearance).min(1))
        slack[~inside] = -np.inf
        self.checks += len(q)
        self.check_time += time.perf_counter() - start
        return slack

    def _self_gap(self, c: np.ndarray) -> np.ndarray:
        """(B,) smallest gap between spheres of link pairs the SRDF checks (a lower bound from
        each link's bounding sphere where those are apart)."""
        d = c[:, :, self._link_i] - c[:, :, self._link_j]
        gap = np.sqrt((d * d).sum(1)) - self._link_r  # (B, link pairs)
        near = gap < 0
        rows = near.any(1)
        out = gap.min(1)
        if rows.any():
            # sphere pairs of the link pairs whose bounding spheres meet somewhere in the batch
            close = near[rows].any(0)
            sel = close[self._pair_link]
            cn = c[rows]
            d = cn[:, :, self._pair_i[sel]] - cn[:, :, self._pair_j[sel]]
            fine = (np.sqrt((d * d).sum(1)) - self._pair_r[sel]).min(1)
            far = gap[rows][:, ~close]
            out[rows] = np.minimum(fine, far.min(1)) if far.shape[1] else fine
        return out

    def valid_one(self, q) -> bool:
        return bool(self.valid(q)[0])

    def motion_states(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """States along the joint-space segment, close enough that no point of the robot moves
        more than `max_step` between two of them."""
        q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
        travel = float((np.abs(q1 - q0) * self.reach).sum())
        n = max(1, math.ceil(travel / self.max_step))
        return q0 + (q1 - q0) * np.linspace(0.0, 1.0, n + 1)[:, None]

    def motion_valid(self, q0, q1, stride: int = 8) -> bool:
        """Is the straight joint-space motion free (end state included)?

        Every `stride`-th state is checked with its slack: no sphere moves farther than the
        chain's reach bound allows, so a stretch between two checked states whose slacks add up
        to its length is free throughout, with the full margin. Only the other stretches have
        their states checked one by one (then the margin covers the `max_step` between them).
        """
        q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
        states = self.motion_states(q0, q1)
        n = len(states) - 1
        self.dense_checks += n
        step = float((np.abs(q1 - q0) * self.reach).sum()) / n
        if n <= stride:
            return bool(self.valid(states[1:]).all())
        knots = np.unique(np.append(np.arange(0, n + 1, stride), n))
        slack = self.slack(states[knots])
        if not (slack[1:] >= 0).all():
            return False
        open_ = slack[:-1] + slack[1:] < np.diff(knots) * step
        if not open_.any():
            return True
        inner = np.concatenate([np.arange(a + 1, b) for a, b in
                                zip(knots[:-1][open_], knots[1:][open_], strict=True)])
        return bool(self.valid(states[inner]).all()) if len(inner) else True

    def path_valid(self, path: np.ndarray) -> bool:
        if not self.valid_one(path[0]):
            return False
        return all(self.motion_valid(a, b) for a, b in zip(path[:-1], path[1:], strict=True))

    def hand_frame(self, q) -> np.ndarray:
        """(4, 4) pose of the frame a held object is fixed in."""
        f = self.model.frame_stack(np.asarray(q, dtype=np.float64).reshape(1, 7))[0]
        return f[:, 4 * HAND_FRAME:4 * HAND_FRAME + 4]

    # ---------------------------------------------------------- exact model
    def _name(self, owner: int) -> str:
        return "held" if owner < 0 else self.model.link_names[owner]

    def exact_collisions(self, q, prefilter: bool = True) -> list[str]:
        """Names of what collides at one configuration (FCL on the convex hulls): `scene:<link>`,
        `self:<link>-<link>`, `limits`; empty when free.

        The spheres cover the hulls, so only links whose spheres come within `exact_margin` of
        a point, and link pairs whose spheres overlap, are handed to FCL (`prefilter=False`
        hands it every link and pair, for tests of that very claim).
        """
        import fcl

        q = np.asarray(q, dtype=np.float64).reshape(7)
        hits = []
        if np.any(q < self.model.lower - 1e-6) or np.any(q > self.model.upper + 1e-6):
            hits.append("limits")
        c = self.sphere_centers(q)
        moving = slice(self._first_moving, self._n_spheres)
        close = self.scene.clearance(c[:, :, moving], self._radii[moving] + self.exact_margin)[0]
        near_scene = {self._name(o) for o in self._owner[moving][close < 0]}
        d = c[0][:, self._pair_i] - c[0][:, self._pair_j]
        touching = np.sqrt((d * d).sum(0)) < self._pair_r
        if not prefilter:
            touching[:] = True
            near_scene = {self._name(o) for o in self._owner[moving]}
        near_self = sorted({(self._name(self._owner[a]), self._name(self._owner[b]))
                            for a, b in zip(self._pair_i[touching], self._pair_j[touching],
                                            strict=True)})
        needed = near_scene | {n for pair in near_self for n in pair}
        if not needed:
            return hits
        poses = self.model.link_poses_np(q, self.finger)[0]
        objects: dict[str, list] = {}
        for name in needed:
            if name == "held":
                tf = self.hand_frame(q)
                shapes = [fcl_convex(self.attached.hull)]
            else:
                tf = poses[self.model.link_index[name]]
                shapes = self.model.fcl_shapes[name]
            objects[name] = [fcl.CollisionObject(s, fcl.Transform(tf[:3, :3], tf[:3, 3]))
                             for s in shapes]
        scene = self.scene.fcl_object()
        for name in sorted(near_scene):
            if scene is not None and any(self._touch(o, scene) for o in objects[name]):
                hits.append(f"scene:{name}")
        for a, b in near_self:
            if any(fcl.collide(x, y, fcl.CollisionRequest(), fcl.CollisionResult())
                   for x in objects[a] for y in objects[b]):
                hits.append(f"self:{a}-{b}")
        return hits

    def _touch(self, a, b) -> bool:
        import fcl

        if self.exact_margin <= 0:
            return fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
        return fcl.distance(a, b, fcl.DistanceRequest(), fcl.DistanceResult()) < self.exact_margin

    def exact_valid(self, q, prefilter: bool = True) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64).reshape(-1, 7)
        return np.array([not self.exact_collisions(x, prefilter) for x in q])

    def exact_motion_valid(self, q0, q1, step: float = 0.005) -> bool:
        """FCL on states no farther apart than `step` (m of robot motion) along the segment."""
        q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
        travel = float((np.abs(q1 - q0) * self.reach).sum())
        n = max(1, math.ceil(travel / step))
        states = q0 + (q1 - q0) * np.linspace(0.0, 1.0, n + 1)[:, None]
        return bool(all(not self.exact_collisions(q) for q in states))

