"""The Panda as the planner sees it: kinematics and collision geometry from ManiSkill's URDF.

A planning query checks thousands of states, so each link is covered by a few spheres fitted to
its collision mesh (batched torch forward kinematics, then a distance-field lookup per sphere).
Where precision matters, the convex hulls of the same meshes are used as they are: SAPIEN
simulates each collision mesh as its convex hull, so these are the simulator's own shapes.
"""

from __future__ import annotations

import functools
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import torch
import trimesh
from scipy.cluster.vq import kmeans2
from scipy.spatial import ConvexHull

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
TCP_LINK = "panda_hand_tcp"
HAND_LINK = "panda_hand"
# Franka's datasheet (rad/s²); the URDF carries velocities only.
PANDA_ACCELERATION_LIMITS = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
# Links the base never moves: nothing planned can change their contacts (they rest on the table).
STATIC_LINKS = ("panda_link0",)
# Links a held object touches by design.
GRIPPER_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger", "panda_link7",
                 "panda_link8", "camera_link", "camera_base_link")


def panda_urdf(robot_uid: str = "panda_wristcam") -> str:
    """The URDF ManiSkill loads for a robot uid (`panda`: v2; `panda_wristcam`: v3, with camera)."""
    from mani_skill.agents.registration import REGISTERED_AGENTS

    return REGISTERED_AGENTS[robot_uid].agent_cls.urdf_path


def _rpy_matrix(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _origin(elem) -> np.ndarray:
    t = np.eye(4)
    if elem is not None:
        t[:3, :3] = _rpy_matrix([float(v) for v in elem.get("rpy", "0 0 0").split()])
        t[:3, 3] = [float(v) for v in elem.get("xyz", "0 0 0").split()]
    return t


@dataclass
class Joint:
    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    velocity: float


def parse_urdf(path: str) -> tuple[list[Joint], dict[str, list[trimesh.Trimesh]]]:
    """Joints and each link's collision shapes (convex hulls, in the link frame)."""
    root = ET.parse(path).getroot()
    base = os.path.dirname(path)
    joints = []
    for j in root.findall("joint"):
        limit = j.find("limit")
        axis = j.find("axis")
        joints.append(Joint(
            j.get("name"), j.get("type"), j.find("parent").get("link"), j.find("child").get("link"),
            _origin(j.find("origin")),
            np.array([float(v) for v in (axis.get("xyz") if axis is not None
                                         else "1 0 0").split()]),
            float(limit.get("lower", 0)) if limit is not None else 0.0,
            float(limit.get("upper", 0)) if limit is not None else 0.0,
            float(limit.get("velocity", 0)) if limit is not None else 0.0))
    shapes: dict[str, list[trimesh.Trimesh]] = {}
    for link in root.findall("link"):
        for col in link.findall("collision"):
            geom = col.find("geometry")
            tf = _origin(col.find("origin"))
            if geom.find("mesh") is not None:
                mesh = trimesh.load(os.path.join(base, geom.find("mesh").get("filename")),
                                    force="mesh")
                scale = geom.find("mesh").get("scale")
                if scale:
                    mesh.apply_scale([float(v) for v in scale.split()])
                mesh = mesh.convex_hull
                mesh.apply_transform(tf)
            elif geom.find("box") is not None:
                size = [float(v) for v in geom.find("box").get("size").split()]
                mesh = trimesh.creation.box(size, transform=tf)
            elif geom.find("sphere") is not None:
                mesh = trimesh.creation.icosphere(2, float(geom.find("sphere").get("radius")))
                mesh.apply_transform(tf)
            elif geom.find("cylinder") is not None:
                c = geom.find("cylinder")
                mesh = trimesh.creation.cylinder(float(c.get("radius")), float(c.get("length")),
                                                 transform=tf)
            else:
                continue
            shapes.setdefault(link.get("name"), []).append(mesh)
    return joints, shapes


def parse_srdf_disabled(path: str) -> set[frozenset[str]]:
    """Link pairs the SRDF says never need a self-collision check."""
    if not os.path.exists(path):
        return set()
    root = ET.parse(path).getroot()
    return {frozenset((d.get("link1"), d.get("link2"))) for d in root.findall("disable_collisions")}


@dataclass
class Spheres:
    centers: np.ndarray
    radii: np.ndarray


def fit_spheres(points: np.ndarray, count: int, tolerance: float, seed: int = 0) -> Spheres:
    """Spheres whose union holds every point (k-means groups, near-minimal enclosing balls)."""
    count = max(1, min(count, len(points)))
    if count == 1:
        labels = np.zeros(len(points), dtype=int)
    else:
        _, labels = kmeans2(points, count, minit="++", seed=seed)
    centers, radii = [], []
    for k in np.unique(labels):
        group = points[labels == k]
        c = group.mean(0)
        for i in range(1, 60):  # Badoiu–Clarkson: step towards the farthest point
            far = group[np.argmax(((group - c) ** 2).sum(1))]
            c = c + (far - c) / (i + 1)
        centers.append(c)
        radii.append(np.sqrt(((group - c) ** 2).sum(1).max()) + tolerance)
    return Spheres(np.array(centers), np.array(radii))


def sample_solid(mesh: trimesh.Trimesh, spacing: float, seed: int = 0) -> np.ndarray:
    """Points on and inside a convex mesh, about `spacing` apart, with its vertices."""
    rng = np.random.default_rng(seed)
    n_surface = int(np.clip(mesh.area / spacing**2 * 2, 200, 4000))
    surface = trimesh.sample.sample_surface_even(mesh, n_surface, seed=seed)[0]
    lo, hi = mesh.bounds
    n_volume = int(np.clip(np.prod(hi - lo) / spacing**3, 100, 4000))
    cube = rng.uniform(lo, hi, (n_volume, 3))
    eq = ConvexHull(mesh.vertices).equations
    inside = cube[np.all(cube @ eq[:, :3].T + eq[:, 3] <= 0, axis=1)]
    return np.concatenate([mesh.vertices, surface, inside])


def cover_hulls(hulls: list[trimesh.Trimesh], sphere_size: float, seed: int = 0) -> Spheres:
    """Fit spheres to a set of convex hulls and grow them until a fresh dense sample is covered."""
    spacing = 0.004
    points = np.concatenate([sample_solid(h, spacing, seed) for h in hulls])
    extent = np.ptp(points, axis=0).max()
    spheres = fit_spheres(points, math.ceil(extent / sphere_size) + 1, spacing / 2, seed)
    check = np.concatenate([trimesh.sample.sample_surface(h, 5000, seed=seed + 1)[0]
                            for h in hulls])
    excess = np.linalg.norm(check[:, None] - spheres.centers[None], axis=-1) - spheres.radii
    uncovered = excess.min(1) > 0
    if uncovered.any():  # grow the nearest sphere of every point still outside
        nearest = excess.argmin(1)
        for k in np.unique(nearest[uncovered]):
            sel = uncovered & (nearest == k)
            spheres.radii[k] += excess[sel, k].max() + 1e-4
    return spheres


@functools.lru_cache(maxsize=8)
def fitted_spheres(urdf_path: str, sphere_size: float) -> dict[str, Spheres]:
    """Each link's covering spheres (link frame); fitting takes about a second, so once per
    process and URDF."""
    _, shapes = parse_urdf(urdf_path)
    return {name: cover_hulls(hulls, sphere_size) for name, hulls in sorted(shapes.items())}


@dataclass
class LinkChain:
    """Every link as (moving frame, fixed offset); frame 0 is the base, i + 1 arm joint i's."""
    frame: list[int]
    offset: list[np.ndarray]


class PandaModel:
    """Panda kinematics, fitted collision spheres and exact hulls, from a ManiSkill URDF.

    Configurations are the 7 arm joints; the fingers are set per query (`finger`, metres each),
    since a planning query never moves them. Forward kinematics comes twice: `frame_stack` in
    numpy, for the planner's inner loop, where batches are small and per-operation overhead is
    what costs (numpy's is several times lower than torch's on CPU); `frames` / `link_poses` in
    batched torch on `device`, for large batches.
    """

    def __init__(self, urdf_path: str | None = None, sphere_size: float = 0.05,
                 device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32):
        self.urdf_path = urdf_path or panda_urdf("panda_wristcam")
        self.device = torch.device(device)
        self.dtype = dtype
        joints, shapes = parse_urdf(self.urdf_path)
        self.joints = {j.name: j for j in joints}
        arm = [self.joints[n] for n in ARM_JOINTS]
        self.lower = np.array([j.lower for j in arm])
        self.upper = np.array([j.upper for j in arm])
        self.velocity_limits = np.array([j.velocity for j in arm])
        self.acceleration_limits = np.array(PANDA_ACCELERATION_LIMITS)
        self._children: dict[str, list[Joint]] = {}
        for j in joints:
            self._children.setdefault(j.parent, []).append(j)
        self.root = next(iter({j.parent for j in joints} - {j.child for j in joints}))
        self.link_names = self._walk_links()
        self.link_index = {n: i for i, n in enumerate(self.link_names)}
        self.shapes = shapes
        self.disabled_pairs = parse_srdf_disabled(self.urdf_path.replace(".urdf", ".srdf"))
        # Rodrigues: origin @ R(q) = origin @ (I + K²) - cos q · origin @ K² + sin q · origin @ K
        terms = []
        for j in arm:
            k = np.zeros((4, 4))
            k[:3, :3] = [[0, -j.axis[2], j.axis[1]], [j.axis[2], 0, -j.axis[0]],
                         [-j.axis[1], j.axis[0], 0]]
            terms.append([j.origin @ (np.eye(4) + k @ k), -j.origin @ (k @ k), j.origin @ k])
        self._terms = np.array(terms)  # (7, 3, 4, 4)
        self._terms_t = torch.tensor(self._terms, dtype=dtype, device=self.device)
        self._link_spheres = fitted_spheres(self.urdf_path, sphere_size)
        self._finger_cache: dict[float, tuple] = {}
        self._chains: dict[float, LinkChain] = {}

    # ------------------------------------------------------------------ kinematics
    def _walk_links(self) -> list[str]:
        order, stack = [], [self.root]
        while stack:
            link = stack.pop()
            order.append(link)
            stack.extend(j.child for j in reversed(self._children.get(link, [])))
        return order

    def chain(self, finger: float) -> LinkChain:
        """Each link's moving frame and fixed offset for a finger opening."""
        key = round(float(finger), 5)
        if key not in self._chains:
            self._chains[key] = self._chain(key)
        return self._chains[key]

    def _chain(self, finger: float) -> LinkChain:
        frame, offset = {self.root: 0}, {self.root: np.eye(4)}
        stack = [self.root]
        while stack:
            link = stack.pop()
            for j in self._children.get(link, []):
                if j.name in ARM_JOINTS:
                    frame[j.child], offset[j.child] = ARM_JOINTS.index(j.name) + 1, np.eye(4)
                else:
                    motion = np.eye(4)
                    if j.kind == "prismatic":
                        motion[:3, 3] = j.axis * np.clip(finger, j.lower, j.upper)
                    frame[j.child] = frame[link]
                    offset[j.child] = offset[link] @ j.origin @ motion
                stack.append(j.child)
        return LinkChain([frame[n] for n in self.link_names], [offset[n] for n in self.link_names])

    def frame_stack(self, q: np.ndarray) -> np.ndarray:
        """(B, 4, 32): the base frame and each arm link's frame (1..7) side by side, so points
        fixed in those frames map to the base frame with one matmul (numpy)."""
        t = self._terms
        local = (t[:, 0] + np.cos(q)[..., None, None] * t[:, 1]
                 + np.sin(q)[..., None, None] * t[:, 2])
        out = [np.broadcast_to(np.eye(4), (len(q), 4, 4))]
        for i in range(7):
            out.append(out[-1] @ local[:, i])
        return np.concatenate(out, -1)

    def frames(self, q) -> torch.Tensor:
        """(B, 8, 4, 4) poses in the base frame of the base (0) and each arm link (1..7) (torch)."""
        q = self.as_tensor(q)
        t = self._terms_t
        local = t[:, 0] + torch.cos(q)[..., None, None] * t[:, 1] \
            + torch.sin(q)[..., None, None] * t[:, 2]
        out = [torch.eye(4, dtype=q.dtype, device=q.device).expand(q.shape[0], 4, 4)]
        for i in range(7):
            out.append(out[-1] @ local[:, i])
        return torch.stack(out, 1)

    def as_tensor(self, q) -> torch.Tensor:
        if not torch.is_tensor(q):
            q = torch.from_numpy(np.asarray(q, dtype=np.float64))
        return q.to(dtype=self.dtype, device=self.device).reshape(-1, 7)

    def link_poses(self, q, finger: float = 0.04) -> torch.Tensor:
        """(B, L, 4, 4) pose of every link (order `link_names`) in the base frame."""
        q = self.as_tensor(q)
        chain = self.chain(finger)
        offsets = torch.tensor(np.stack(chain.offset), dtype=q.dtype, device=q.device)
        return self.frames(q)[:, chain.frame] @ offsets

    def link_poses_np(self, q, finger: float = 0.04) -> np.ndarray:
        """(B, L, 4, 4) like `link_poses`, in numpy float64 (cheap for a few configurations)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 7)
        chain = self.chain(finger)
        frames = self.frame_stack(q).reshape(len(q), 4, 8, 4).transpose(0, 2, 1, 3)
        return frames[:, chain.frame] @ np.stack(chain.offset)

    def link_pose(self, q, link: str = TCP_LINK, finger: float = 0.04) -> np.ndarray:
        """(B, 4, 4) pose of one link, numpy float64."""
        return self.link_poses_np(q, finger)[:, self.link_index[link]]

    @functools.cached_property
    def tcp_reach(self) -> float:
        """Farthest (m) the TCP can be from the shoulder (joint 2's axis): the chain's length."""
        length, link = 0.0, TCP_LINK
        parents = {j.child: j for j in self.joints.values()}
        while link in parents and parents[link].name != "panda_joint2":
            length += float(np.linalg.norm(parents[link].origin[:3, 3]))
            link = parents[link].parent
        return length

    def reach_bound(self, centers: np.ndarray, radii: np.ndarray, frame: np.ndarray) -> np.ndarray:
        """For each arm joint, how far (m) from its axis any of these spheres beyond it can be
        (a path-length bound down the chain), so a joint step Δ moves none more than reach × Δ."""
        lengths = [np.linalg.norm(self.joints[n].origin[:3, 3]) for n in ARM_JOINTS]
        extent = np.linalg.norm(centers, axis=1) + radii
        reach = np.zeros(7)
        for i in range(7):
            beyond = frame >= i + 1
            if beyond.any():
                chain = np.array([sum(lengths[i + 1:f]) for f in frame[beyond]])
                reach[i] = (chain + extent[beyond]).max()
        return reach

    # ------------------------------------------------------------------- spheres
    def spheres(self, finger: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Sphere centres in their moving frame, radii, frame index and owning link index."""
        key = round(float(finger), 4)
        if key not in self._finger_cache:
            chain = self.chain(finger)
            centers, radii, frame, owner = [], [], [], []
            for name, sph in self._link_spheres.items():
                i = self.link_index[name]
                off = chain.offset[i]
                centers.append(sph.centers @ off[:3, :3].T + off[:3, 3])
                radii.append(sph.radii)
                frame += [chain.frame[i]] * len(sph.radii)
                owner += [i] * len(sph.radii)
            self._finger_cache[key] = (np.concatenate(centers), np.concatenate(radii),
                                       np.array(frame), np.array(owner))
        return self._finger_cache[key]

    @property
    def sphere_count(self) -> int:
        return sum(len(s.radii) for s in self._link_spheres.values())

    def self_pairs(self, owner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Index pairs of spheres on links the SRDF wants checked against each other."""
        names = [self.link_names[i] for i in owner]
        idx_i, idx_j = np.triu_indices(len(names), 1)
        keep = np.array([names[a] != names[b]
                         and frozenset((names[a], names[b])) not in self.disabled_pairs
                         and not self._adjacent(names[a], names[b])
                         for a, b in zip(idx_i, idx_j, strict=True)], dtype=bool)
        return idx_i[keep], idx_j[keep]

    def _adjacent(self, a: str, b: str) -> bool:
        return any(j.parent == a and j.child == b or j.parent == b and j.child == a
                   for j in self.joints.values())

    # -------------------------------------------------------------------- hulls
    @functools.cached_property
    def fcl_shapes(self) -> dict[str, list]:
        """python-fcl convex shapes of every link's collision hulls, in the link frame."""
        return {name: [fcl_convex(h) for h in hulls] for name, hulls in self.shapes.items()}

    @functools.cached_property
    def self_link_pairs(self) -> list[tuple[str, str]]:
        """Link pairs with geometry that the SRDF wants checked for self-collision."""
        names = sorted(self.shapes)
        return [(a, b) for i, a in enumerate(names) for b in names[i + 1:]
                if frozenset((a, b)) not in self.disabled_pairs and not self._adjacent(a, b)]


def fcl_convex(mesh: trimesh.Trimesh):
    import fcl

    hull = mesh.convex_hull
    faces = np.hstack([np.full((len(hull.faces), 1), 3), hull.faces]).ravel().astype(np.int32)
    return fcl.Convex(np.asarray(hull.vertices, dtype=np.float64), len(hull.faces), faces)
