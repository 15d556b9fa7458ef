"""RGB-D perception for the Sequencing module: camera depth → cleaned world point cloud → poses.

The paper's Appendix C pipeline, from the global cameras only: back-project each camera's depth
with its calibration, crop to the workspace, 5 mm voxel downsampling, statistical outlier removal
(20 neighbours, std ratio 2.0; per label, or over the scene: `PerceptionConfig.outlier_scope`),
robot points removed by the robot's mask, target position from the target's points (the centre
of their extent by default, their mean as in the paper by choice: see
`PerceptionConfig.position_estimator`), yaw from the points' principal axis.
Back-projection and voxelisation run batched in torch on the configured device; neighbour search
uses a k-d tree on CPU and chunked `cdist` elsewhere.

Every point carries a bit mask of what it belongs to (bit 0 the robot, bit k+1 the k-th label), so
label clouds, the robot-free scene cloud and "the scene without the held object" are all views of
one voxelised cloud.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from psl_ms.sequencing.segmentation import ROBOT_BIT, label_bit, make_segmenter
from psl_ms.settings import config_kwargs, defaults_from

MAX_LABELS = 62


@defaults_from("sequencer/default.yaml", "perception")
class PerceptionConfig:
    cameras: tuple[str, ...]
    workspace: tuple[tuple[float, float], ...]
    """Crop box, world (x, y, z) bounds in metres; keeps the table top, drops the floor."""
    voxel_size: float
    outlier_neighbors: int
    outlier_std_ratio: float
    outlier_scope: str
    """`label`: each label's points are tested on their own (also drops a mask's stray bleed);
    `scene`: labels are read from one test over every non-robot point. `scene`'s statistics
    are the dense surfaces': the few points of a can half hidden in the fingers fall out as
    outliers, and the vision grasp condition stops holding (BENCHMARKS.md, perception)."""
    min_points: int
    """A target with fewer points than this after cleaning gets no estimate (confidence 0)."""
    full_confidence_points: int
    position_estimator: str
    """`bbox`: centre of the points' 2nd–98th percentile box; `mean`: their mean (the paper's).
    Cameras see one side of an object, so the mean leans towards them and up by about a quarter
    of its size (1–3 cm here); the box of an outlined object is centred on it (≤ 1 cm)."""
    pose_noise_sigma: float
    """Std of zero-mean Gaussian noise added to each position estimate (paper Table 4)."""
    noise_seed: int | None
    max_depth: float
    segmentation: dict

    def __post_init__(self):
        self.cameras = tuple(self.cameras)
        self.workspace = tuple(tuple(float(v) for v in b) for b in self.workspace)
        self.segmentation = dict(self.segmentation or {})
        if self.position_estimator not in ("mean", "bbox"):
            raise ValueError(f"position_estimator must be mean or bbox, "
                             f"not {self.position_estimator!r}")
        if self.outlier_scope not in ("scene", "label"):
            raise ValueError(f"outlier_scope must be scene or label, not {self.outlier_scope!r}")

    @classmethod
    def from_cfg(cls, cfg: Any = None) -> PerceptionConfig:
        """Build from a Hydra/OmegaConf node, a mapping or an instance; unknown keys are errors."""
        if isinstance(cfg, cls):
            return cfg
        return cls(**config_kwargs(cls, cfg, "perception"))


@dataclass
class Estimate:
    """A label's pose estimate; `valid` is False (position NaN) when the mask was empty or tiny."""

    position: torch.Tensor
    yaw: float
    confidence: float
    n_points: int
    yaw_confidence: float = 0.0
    """1 - λ₂/λ₁ of the xy covariance: 0 for a round or square footprint, where yaw is arbitrary."""
    grasp: torch.Tensor | None = None
    """Where a grasp closes when it differs from `position` (a handle; see `handle_part`)."""

    @property
    def valid(self) -> bool:
        return self.confidence > 0


# --------------------------------------------------------------------------------------------
# Geometry (pure torch, batched)


def depth_to_camera(depth: torch.Tensor, intrinsic: torch.Tensor) -> torch.Tensor:
    """[B, H, W] metric z-depth → [B, H, W, 3] OpenCV camera-frame points (pixel centres)."""
    b, h, w = depth.shape
    v, u = torch.meshgrid(torch.arange(h, device=depth.device, dtype=depth.dtype) + 0.5,
                          torch.arange(w, device=depth.device, dtype=depth.dtype) + 0.5,
                          indexing="ij")
    fx, fy = intrinsic[:, 0, 0].view(b, 1, 1), intrinsic[:, 1, 1].view(b, 1, 1)
    cx, cy = intrinsic[:, 0, 2].view(b, 1, 1), intrinsic[:, 1, 2].view(b, 1, 1)
    x = (u - cx) / fx * depth
    y = (v - cy) / fy * depth
    return torch.stack([x, y, depth], dim=-1)


def camera_to_world(points: torch.Tensor, extrinsic_cv: torch.Tensor) -> torch.Tensor:
    """[B, N, 3] camera points → world, with `extrinsic_cv` [B, 3, 4] mapping world → camera."""
    rot, trans = extrinsic_cv[:, :3, :3], extrinsic_cv[:, :3, 3]
    return (points - trans[:, None]) @ rot


def backproject(depth_raw: torch.Tensor, intrinsic: torch.Tensor, extrinsic_cv: torch.Tensor,
                depth_scale: float = 1e-3, max_depth: float = 10.0
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """ManiSkill depth ([B, H, W, 1] int16 mm) → world points [B, H·W, 3] and validity [B, H·W].

    Pixels with no geometry (depth 0) or beyond `max_depth` are invalid.
    """
    depth = depth_raw[..., 0].to(torch.float32) * depth_scale
    cam = depth_to_camera(depth, intrinsic.to(depth))
    b = depth.shape[0]
    world = camera_to_world(cam.reshape(b, -1, 3), extrinsic_cv.to(depth))
    valid = ((depth > 0) & (depth < max_depth)).reshape(b, -1)
    return world, valid


def in_box(points: torch.Tensor, bounds: Sequence[Sequence[float]]) -> torch.Tensor:
    lo = torch.tensor([b[0] for b in bounds], device=points.device, dtype=points.dtype)
    hi = torch.tensor([b[1] for b in bounds], device=points.device, dtype=points.dtype)
    return ((points >= lo) & (points <= hi)).all(dim=-1)


def voxel_downsample(points: torch.Tensor, voxel: float, groups: torch.Tensor | None = None,
                     origin: torch.Tensor | None = None
                     ) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Average the points of each occupied voxel; points of different `groups` never merge.

    Returns the voxel centroids [M, 3] and each centroid's group [M] (None if no groups).
    """
    if len(points) == 0:
        return points, groups
    lo = points.min(0).values if origin is None else origin.to(points)
    idx = torch.floor((points - lo) / voxel).long()
    idx = idx - idx.min(0).values
    dims = idx.max(0).values + 1
    key = (idx[:, 0] * dims[1] + idx[:, 1]) * dims[2] + idx[:, 2]
    n_vox = int(dims.prod())
    if groups is not None:
        group_values, group_idx = torch.unique(groups, return_inverse=True)
        key = group_idx * n_vox + key
    uniq, inverse = torch.unique(key, return_inverse=True)
    counts = torch.zeros(len(uniq), device=points.device, dtype=points.dtype)
    counts.index_add_(0, inverse, torch.ones_like(points[:, 0]))
    sums = torch.zeros(len(uniq), 3, device=points.device, dtype=points.dtype)
    sums.index_add_(0, inverse, points)
    out_groups = None
    if groups is not None:
        out_groups = group_values[torch.div(uniq, n_vox, rounding_mode="floor")]
    return sums / counts[:, None], out_groups


def knn_mean_distance(points: torch.Tensor, k: int, chunk: int = 2048) -> torch.Tensor:
    """Mean distance of each point to its k nearest other points."""
    if points.device.type == "cpu":
        from scipy.spatial import cKDTree

        pts = points.detach().numpy().astype(np.float64)
        dist, _ = cKDTree(pts).query(pts, k=k + 1)
        return torch.from_numpy(dist[:, 1:].mean(1)).to(points.dtype)
    out = []
    for start in range(0, len(points), chunk):
        d = torch.cdist(points[start:start + chunk], points)
        out.append(d.topk(k + 1, largest=False).values[:, 1:].mean(1))
    return torch.cat(out)


def statistical_outlier_mask(points: torch.Tensor, neighbors: int = 20, std_ratio: float = 2.0
                             ) -> torch.Tensor:
    """Open3D-style statistical outlier removal: keep points whose mean distance to their
    neighbours is within mean + std_ratio·std of all such distances. Small clouds use fewer
    neighbours; clouds of under 3 points are kept whole."""
    n = len(points)
    if n < 3:
        return torch.ones(n, dtype=torch.bool, device=points.device)
    d = knn_mean_distance(points, min(neighbors, n - 1))
    return d <= d.mean() + std_ratio * d.std()


def principal_axis_angle(points: torch.Tensor, axis: Sequence[float] = (0.0, 0.0, 1.0)
                         ) -> tuple[float, float]:
    """Angle of the points' principal axis in the plane normal to `axis`, in (-π/2, π/2], and its
    anisotropy 1 - λ₂/λ₁ (0: no preferred direction). For axis z the angle is the yaw from +x."""
    a = torch.as_tensor(axis, dtype=points.dtype, device=points.device)
    a = a / a.norm()
    e1, e2 = plane_basis(a)
    q = points - points.mean(0)
    uv = torch.stack([q @ e1, q @ e2], dim=1)
    if len(uv) < 2:
        return 0.0, 0.0
    cov = uv.T @ uv / len(uv)
    evals, evecs = torch.linalg.eigh(cov)
    major = evecs[:, 1]
    angle = math.atan2(float(major[1]), float(major[0]))
    angle = wrap_half_pi(angle)
    lam2, lam1 = float(evals[0]), float(evals[1])
    anisotropy = 0.0 if lam1 <= 0 else 1.0 - max(lam2, 0.0) / lam1
    return angle, anisotropy


def handle_part(points: torch.Tensor, yaw: float, slab: float = 0.025, inset: float = 0.018,
                narrow: float = 0.7) -> tuple[torch.Tensor, torch.Tensor, float] | None:
    """(grasp point, body centre, handle direction's yaw) of an object held by a handle: a part
    narrower than the rest (width below `narrow` times the other end's) at one end of the
    points' principal axis `yaw`.

    Each end's slab of depth `slab` is measured across the axis; the narrow one is the handle,
    grasped `inset` in from its tip, at its lateral and vertical centre; the body is the centre
    of the points' extent without that slab. None when neither end is clearly narrower."""
    if len(points) < 10:
        return None
    q = torch.tensor([0.02, 0.98], dtype=points.dtype, device=points.device)
    u = torch.tensor([math.cos(yaw), math.sin(yaw)], dtype=points.dtype, device=points.device)
    v = torch.stack([-u[1], u[0]])
    s, t = points[:, :2] @ u, points[:, :2] @ v
    ordered = s.sort().values  # tips from the 3rd point in: a narrow end has few points
    lo, hi = ordered[2], ordered[-3]
    ends = []
    for sign, tip in ((1.0, hi), (-1.0, lo)):
        inside = sign * (s - tip) > -slab
        if int(inside.sum()) < 3:
            return None
        t_lo, t_hi = torch.quantile(t[inside], q)
        ends.append((float(t_hi - t_lo), sign, tip, inside, (t_lo + t_hi) / 2))
    ends.sort(key=lambda e: e[0])
    (width, sign, tip, inside, t_mid), (other_width, *_) = ends
    if width >= narrow * other_width or bool(inside.all()):
        return None
    z_lo, z_hi = torch.quantile(points[inside, 2], q)
    rest = points[~inside]
    body = (torch.quantile(rest, q[0], dim=0) + torch.quantile(rest, q[1], dim=0)) / 2
    # The principal axis of a near-square body with a short handle wobbles: the handle's
    # direction is the line from the body's centre through the handle's points.
    u = points[inside, :2].mean(0) - body[:2]
    u = u / u.norm().clamp(min=1e-9)
    v = torch.stack([-u[1], u[0]])
    s, t = points[:, :2] @ u, points[:, :2] @ v
    ordered = s.sort().values
    tip, tail = ordered[-3], ordered[2]
    near = s > tip - slab
    t_lo, t_hi = torch.quantile(t[near], q)
    grasp_xy = (tip - inset) * u + (t_lo + t_hi) / 2 * v
    grasp = torch.cat([grasp_xy, ((z_lo + z_hi) / 2).view(1)])
    # The body's centre: half its width in from its far end (a ring, a pan: as deep as wide),
    # which the handle's root, hard to tell from the body, does not pull toward itself.
    far = s < tail + slab
    body_lo, body_hi = torch.quantile(t[~near], q)
    width = body_hi - body_lo
    if int(far.sum()) >= 3 and width > 0:
        body_xy = (tail + width / 2) * u + (body_lo + body_hi) / 2 * v
        body = torch.cat([body_xy, body[2:]])
    return grasp, body, float(torch.atan2(u[1], u[0]))


def front_handle_part(points: torch.Tensor, approach: Sequence[float], inset: float = 0.04,
                      depth: float = 0.045, stem_gap: float = 0.06, slab: float = 0.02
                      ) -> tuple[torch.Tensor, torch.Tensor, float] | None:
    """(grasp point, centre, the lever's yaw) of a handle reached from the front along
    `approach` (horizontal, into the surface it stands off): a lever across the approach on a
    stem that runs back to that surface, as a door's lever handle.

    From above, such a handle's points form an L, and `handle_part` finds no narrow end on it.
    Seen along the approach, the lever is the points within `depth` of the front-most (its
    thickness, and the depth a long lever spans when it stands a little turned from the
    approach: 2 cm for 15 cm at 0.13 rad), and the stem is what lies more than `stem_gap` behind
    them. The grasp closes `inset` in from the lever's free end, the end of its span away from
    the stem, half-way up the lever and half-way through its seen depth there. None where no
    stem is seen."""
    if len(points) < 10:
        return None
    q = torch.tensor([0.02, 0.98], dtype=points.dtype, device=points.device)
    a = torch.as_tensor(approach, dtype=points.dtype, device=points.device)[:2]
    a = a / a.norm()
    side = torch.stack([-a[1], a[0]])
    s, u = points[:, :2] @ a, points[:, :2] @ side  # depth into the surface, along the lever
    front = torch.quantile(s, q[0])
    lever, stem = s < front + depth, s > front + stem_gap
    if int(lever.sum()) < 10 or int(stem.sum()) < 3:
        return None
    ordered = u[lever].sort().values  # its tips from the 3rd point in, as `handle_part`'s
    u_lo, u_hi = ordered[2], ordered[-3]
    stem_u = u[stem].median()
    toward_free = 1.0 if u_hi - stem_u > stem_u - u_lo else -1.0
    grasp_u = (u_hi if toward_free > 0 else u_lo) - toward_free * inset
    near = lever & ((u - grasp_u).abs() < slab)
    if int(near.sum()) < 3:
        return None
    s_lo, s_hi = torch.quantile(s[near], q)
    z_lo, z_hi = torch.quantile(points[lever, 2], q)  # the whole lever: its ends show its sides
    grasp = torch.cat([(s_lo + s_hi) / 2 * a + grasp_u * side, ((z_lo + z_hi) / 2).view(1)])
    centre = (torch.quantile(points, q[0], dim=0) + torch.quantile(points, q[1], dim=0)) / 2
    lever_dir = toward_free * side
    return grasp, centre, float(torch.atan2(lever_dir[1], lever_dir[0]))


def plane_basis(axis: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Right-handed orthonormal (e1, e2) spanning the plane normal to `axis`; (x, y) for axis z."""
    ref = torch.tensor([1.0, 0.0, 0.0], dtype=axis.dtype, device=axis.device)
    if abs(float(axis @ ref)) > 0.9:
        ref = torch.tensor([0.0, 1.0, 0.0], dtype=axis.dtype, device=axis.device)
    e1 = ref - (ref @ axis) * axis
    e1 = e1 / e1.norm()
    return e1, torch.linalg.cross(axis, e1)


def wrap_half_pi(angle: float) -> float:
    """An axis direction (defined up to sign) as an angle in (-π/2, π/2]."""
    angle = (angle + math.pi / 2) % math.pi - math.pi / 2
    return math.pi / 2 if math.isclose(angle, -math.pi / 2) else angle


# --------------------------------------------------------------------------------------------
# Scene


class Scene:
    """One environment's cleaned point cloud at one instant, with per-point membership bits."""

    def __init__(self, cloud: torch.Tensor, bits: torch.Tensor, labels: Sequence[str],
                 cfg: PerceptionConfig, generator: torch.Generator | None = None,
                 stats: Counter | None = None, complete: bool = True):
        self.cloud = cloud
        """Voxelised points [N, 3] of everything seen in the workspace (robot included)."""
        self.bits = bits
        self.complete = complete
        """False when only labelled and robot points were kept (no scene cloud)."""
        self.labels = list(labels)
        self.cfg = cfg
        self._generator = generator
        self.stats = stats if stats is not None else Counter()
        self._label_points: dict[str, torch.Tensor] = {}
        self._inlier: torch.Tensor | None = None

    @property
    def inlier(self) -> torch.Tensor:
        """Scene-level outlier test over the non-robot points (robot points marked True); over
        the labelled points alone when the scene was observed with `scene_cloud=False`."""
        if self._inlier is None:
            inlier = torch.ones(len(self.cloud), dtype=torch.bool, device=self.cloud.device)
            not_robot = (self.bits & ROBOT_BIT) == 0
            inlier[not_robot] = statistical_outlier_mask(
                self.cloud[not_robot], self.cfg.outlier_neighbors, self.cfg.outlier_std_ratio)
            self._inlier = inlier
        return self._inlier

    @classmethod
    def from_points(cls, labelled: Mapping[str, torch.Tensor], cfg: Any = None,
                    robot: torch.Tensor | None = None, other: torch.Tensor | None = None,
                    generator: torch.Generator | None = None) -> Scene:
        """A Scene from already-clean point sets (label → [N, 3]), e.g. from another sensor."""
        cfg = PerceptionConfig.from_cfg(cfg)
        labels = list(labelled)
        clouds, bits = [], []
        for k, label in enumerate(labels):
            clouds.append(torch.as_tensor(labelled[label], dtype=torch.float32).reshape(-1, 3))
            bits.append(torch.full((len(clouds[-1]),), label_bit(k), dtype=torch.long))
        for extra, bit in ((robot, ROBOT_BIT), (other, 0)):
            if extra is not None:
                clouds.append(torch.as_tensor(extra, dtype=torch.float32).reshape(-1, 3))
                bits.append(torch.full((len(clouds[-1]),), bit, dtype=torch.long))
        cloud = torch.cat(clouds) if clouds else torch.zeros(0, 3)
        bit = torch.cat(bits) if bits else torch.zeros(0, dtype=torch.long)
        return cls(cloud, bit, labels, cfg, generator)

    def _bit(self, label: str) -> int:
        try:
            return label_bit(self.labels.index(label))
        except ValueError:
            raise KeyError(f"label {label!r} not in the scene's labels {self.labels}") from None

    def mask(self, label: str) -> torch.Tensor:
        return (self.bits & self._bit(label)) != 0

    def points(self, label: str) -> torch.Tensor:
        """The label's voxelised points that pass the outlier test of `outlier_scope` (cached)."""
        if label not in self._label_points:
            if self.cfg.outlier_scope == "scene":
                pts = self.cloud[self.mask(label) & self.inlier]
            else:
                pts = self.cloud[self.mask(label)]
                pts = pts[statistical_outlier_mask(pts, self.cfg.outlier_neighbors,
                                                   self.cfg.outlier_std_ratio)]
            self._label_points[label] = pts
        return self._label_points[label]

    @property
    def scene_cloud(self) -> torch.Tensor:
        """Every cleaned point that is not the robot's: what the arm must not hit."""
        return self.cloud_without()

    @property
    def robot_cloud(self) -> torch.Tensor:
        return self.cloud[(self.bits & ROBOT_BIT) != 0]

    def cloud_without(self, *labels: str) -> torch.Tensor:
        """The scene cloud minus some labels' points (e.g. the grasped object)."""
        if not self.complete:
            raise RuntimeError("observed with scene_cloud=False: only label points kept")
        drop = ROBOT_BIT
        for label in labels:
            drop |= self._bit(label)
        return self.cloud[self.inlier & ((self.bits & drop) == 0)]

    def estimate(self, label: str, noise: bool = True,
                 handle: tuple[float, float] | None = None,
                 approach: Sequence[float] | None = None) -> Estimate:
        """Position (centre or mean of the label's points), yaw (principal axis in xy) and
        confidence; with `handle` = (slab, inset), also the grasp point on a handle and the body's
        centre as the position (`handle_part`), where one is found; with `approach` instead, on
        a handle reached from the front along it (`front_handle_part`).

        An empty or tiny mask gives confidence 0 and a NaN position, counted in `stats`; noise of
        `pose_noise_sigma` is added to valid positions unless `noise` is False.
        """
        pts = self.points(label)
        n = len(pts)
        if n < max(self.cfg.min_points, 1):
            self.stats["empty_mask" if n == 0 else "tiny_mask"] += 1
            nan = torch.full((3,), float("nan"), device=self.cloud.device)
            return Estimate(nan, 0.0, 0.0, n)
        if self.cfg.position_estimator == "bbox":
            lo = torch.quantile(pts, 0.02, dim=0)
            hi = torch.quantile(pts, 0.98, dim=0)
            position = (lo + hi) / 2
        else:
            position = pts.mean(0)
        yaw, yaw_conf = principal_axis_angle(pts)
        grasp = None
        if handle is not None or approach is not None:
            part = (front_handle_part(pts, approach) if approach is not None
                    else handle_part(pts, yaw, *handle))
            if part is None:
                self.stats["no_handle"] += 1
            else:
                grasp, position, yaw = part
                yaw = wrap_half_pi(yaw)
        if noise and self.cfg.pose_noise_sigma > 0:
            shift = self.cfg.pose_noise_sigma * torch.randn(
                3, generator=self._generator, device="cpu").to(position)
            position = position + shift
            grasp = None if grasp is None else grasp + shift
        confidence = min(1.0, n / max(self.cfg.full_confidence_points, 1))
        return Estimate(position, yaw, confidence, n, yaw_conf, grasp)


# --------------------------------------------------------------------------------------------
# Perceiver


class Perceiver:
    """Turns ManiSkill observations of the global cameras into Scenes."""

    def __init__(self, cfg: Any = None, device: str | torch.device = "cpu"):
        self.cfg = PerceptionConfig.from_cfg(cfg)
        self.device = torch.device(device)
        self.segmenter = make_segmenter(self.cfg.segmentation, self.device)
        self.generator = torch.Generator()
        if self.cfg.noise_seed is not None:
            self.generator.manual_seed(self.cfg.noise_seed)
        self.stats: Counter = Counter()

    def observe(self, obs: Mapping, vocabulary_ids: Mapping[str, Sequence[int]],
                robot_ids: Sequence[int], env_idx: int = 0, scene_cloud: bool = True) -> Scene:
        """The Scene of one environment of a (possibly batched) observation.

        `scene_cloud=False` keeps only labelled and robot points: enough for estimates and stage
        conditions, and much cheaper than the whole table.
        """
        return self.observe_batch(obs, vocabulary_ids, robot_ids, [env_idx], scene_cloud)[0]

    def look(self, task: Any, labels: Sequence[str], env_idx: int = 0,
             scene_cloud: bool = False) -> Scene:
        """Render this perceiver's cameras of a PSL task now and observe env `env_idx`'s
        `labels` (segmented by the task's own ids) and its robot."""
        views = capture_cameras(task, list(self.cfg.cameras))
        ids = {label: task.segmentation_ids(label) for label in labels}
        return self.observe(views, ids, task.robot_segmentation_ids(), env_idx=env_idx,
                            scene_cloud=scene_cloud)

    def observe_batch(self, obs: Mapping, vocabulary_ids: Mapping[str, Sequence[int]],
                      robot_ids: Sequence[int], env_idx: Sequence[int] | None = None,
                      scene_cloud: bool = True) -> list[Scene]:
        """Scenes of several environments (all by default), back-projected and voxelised as one
        batch."""
        labels = list(vocabulary_ids)
        if len(labels) > MAX_LABELS:
            raise ValueError(f"at most {MAX_LABELS} labels per scene, got {len(labels)}")
        sensor_data, sensor_param = obs["sensor_data"], obs["sensor_param"]
        missing = [c for c in self.cfg.cameras if c not in sensor_data]
        if missing:
            raise KeyError(f"cameras {missing} not in the observation; it has "
                           f"{sorted(sensor_data)} (obs_mode needs depth + segmentation/rgb)")
        all_pts, all_valid, all_bits = [], [], []
        for cam in self.cfg.cameras:
            images = {k: _select(v, env_idx).to(self.device) for k, v in sensor_data[cam].items()}
            param = {k: _select(v, env_idx).to(self.device) for k, v in sensor_param[cam].items()}
            pts, valid = backproject(images["depth"], param["intrinsic_cv"],
                                     param["extrinsic_cv"], max_depth=self.cfg.max_depth)
            bits = self.segmenter.bits(images, labels, vocabulary_ids, robot_ids)
            all_pts.append(pts)
            all_valid.append(valid)
            all_bits.append(bits.reshape(bits.shape[0], -1))
        pts, valid, bits = torch.cat(all_pts, 1), torch.cat(all_valid, 1), torch.cat(all_bits, 1)
        valid &= in_box(pts, self.cfg.workspace)
        if not scene_cloud:
            valid &= bits != 0
        n_env = pts.shape[0]
        env_of = torch.arange(n_env, device=self.device)[:, None].expand_as(valid)
        origin = torch.tensor([b[0] for b in self.cfg.workspace], device=self.device)
        # One voxelisation for all envs: env index and membership bits keep groups apart.
        bit_values, bit_idx = torch.unique(bits[valid], return_inverse=True)
        n_bits = max(len(bit_values), 1)
        group = env_of[valid] * n_bits + bit_idx
        vox, vox_group = voxel_downsample(pts[valid], self.cfg.voxel_size, group, origin)
        vox_env = torch.div(vox_group, n_bits, rounding_mode="floor")
        vox_bits = bit_values[vox_group - vox_env * n_bits]
        scenes = []
        for e in range(n_env):
            sel = vox_env == e
            scenes.append(Scene(vox[sel], vox_bits[sel], labels, self.cfg, self.generator,
                                self.stats, complete=scene_cloud))
        return scenes


def _select(value: torch.Tensor, env_idx: Sequence[int] | None) -> torch.Tensor:
    value = torch.as_tensor(value)
    if env_idx is None:
        return value
    if len(env_idx) == 1:
        return value[env_idx[0]:env_idx[0] + 1]
    return value[list(env_idx)]


def capture_cameras(env: Any, cameras: Sequence[str],
                    textures: Sequence[str] = ("rgb", "depth", "segmentation")) -> dict:
    """Render only some cameras, whatever the env's obs_mode, in the layout of a ManiSkill
    observation (`{"sensor_data": …, "sensor_param": …}`). Lets a policy run on state or wrist
    images while the global cameras render only when the Sequencing module looks."""
    u = getattr(env, "unwrapped", env)
    missing = [c for c in cameras if c not in u.scene.sensors]
    if missing:
        raise KeyError(f"cameras {missing} not in the env; it has {sorted(u.scene.sensors)}")
    for obj in u._hidden_objects:
        obj.hide_visual()
    u.scene.update_render(update_sensors=True, update_human_render_cameras=False)
    for name in cameras:
        u.scene.sensors[name].capture()
    data, params = {}, {}
    for name in cameras:
        sensor = u.scene.sensors[name]
        data[name] = sensor.get_obs(rgb="rgb" in textures, depth="depth" in textures,
                                    position="position" in textures,
                                    segmentation="segmentation" in textures)
        params[name] = sensor.get_params()
    return {"sensor_data": data, "sensor_param": params}
