"""The obstacles as the planner sees them: the camera point cloud, in the robot's base frame.

Two views of the same points. A coarse Euclidean distance field (scipy's EDT) answers most
sphere queries with one lookup, as a lower bound on the clearance; a sphere the field cannot
decide (within its error band) is settled exactly with a k-d tree, so answers are exact for the
spheres whatever the cell size, and the cell size only trades build time against tree queries.
For mesh checks the points become a python-fcl BVH of point-sized triangles (GJK against a convex
hull then sees a point inside the hull as well as one on its surface).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from scipy import ndimage
from scipy.spatial import cKDTree


class PointCloudScene:
    """Point obstacles with a distance field for fast clearance queries.

    `reach`: the largest clearance any query will ask for (sphere radius + margin); cells farther
    than that from every point need no distance, so the field stops there.
    """

    def __init__(self, points, voxel: float = 0.01, reach: float = 0.12):
        pts = points.detach().cpu().numpy() if torch.is_tensor(points) else np.asarray(points)
        pts = pts.reshape(-1, 3).astype(np.float64)
        self.points = pts[np.isfinite(pts).all(1)]
        self.voxel = float(voxel)
        self.reach = float(reach)
        self.slack = math.sqrt(3) * self.voxel
        self._fcl = None
        # an unbalanced tree builds about twice as fast and queries about as fast here
        self.tree = cKDTree(self.points, balanced_tree=False, compact_nodes=False) \
            if len(self.points) else None
        if self.tree is None:
            self.field = None
            return
        lo = shape = None
        while shape is None or np.prod(shape) > 2**24:  # flat indices stay exact in float32
            if shape is not None:
                self.voxel *= 1.25
                self.slack = math.sqrt(3) * self.voxel
            pad = self.reach + self.slack + self.voxel
            lo = self.points.min(0) - pad
            shape = np.ceil((self.points.max(0) + pad - lo) / self.voxel).astype(int) + 1
        occupied = np.zeros(shape, dtype=bool)
        idx = np.floor((self.points - lo) / self.voxel).astype(int)
        occupied[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        dist = ndimage.distance_transform_edt(~occupied, sampling=self.voxel)
        self._scale = 1.0 / self.voxel
        self._offset = (-lo / self.voxel)[:, None]
        self._last = (shape - 1).astype(np.float64)[:, None]
        self._strides = np.array([shape[1] * shape[2], shape[2], 1], dtype=np.float64)
        self.field = dist.astype(np.float32).ravel()

    def __len__(self) -> int:
        return len(self.points)

    def clearance(self, centers: np.ndarray, required: np.ndarray) -> np.ndarray:
        """(B, S) a lower bound on (distance to the nearest point − `required`) for `centers`
        (B, 3, S); negative means too close. Exact (k-d tree) where the field cannot decide.

        Cells clamp to the grid's border; projecting onto the grid brings a point no closer to
        any obstacle, so the border cell's bound holds for centres beyond it too.
        """
        if self.field is None:
            return np.full(centers.shape[::2], np.inf)
        cell = np.floor(centers * self._scale + self._offset)
        np.clip(cell, 0.0, self._last, out=cell)
        d = self.field[np.einsum("i,bis->bs", self._strides, cell).astype(np.int64)]
        lower = d - (required + self.slack)
        undecided = lower < 0
        if not undecided.any():
            return lower
        blocked = (d + self.slack < required).any(1)
        # only rows not already blocked need their undecided spheres settled exactly
        band = undecided & ~blocked[:, None]
        if band.any():
            b, s = np.nonzero(band)
            bound = float(required[s].max()) + 2 * self.slack
            nearest, _ = self.tree.query(centers[b, :, s], k=1, distance_upper_bound=bound)
            lower[b, s] = np.minimum(nearest, bound) - required[s]
        lower[blocked] = np.minimum(lower[blocked], -1.0)
        return lower

    def clear(self, centers: np.ndarray, required: np.ndarray) -> np.ndarray:
        """(B,) True where no point lies within `required` (S,) of any of `centers` (B, 3, S)."""
        return (self.clearance(centers, required) >= 0).all(1)

    def nearest_distance(self, centers: np.ndarray) -> np.ndarray:
        if self.tree is None:
            return np.full(len(centers), np.inf)
        return self.tree.query(np.asarray(centers).reshape(-1, 3), k=1)[0]

    def without(self, keep: np.ndarray) -> PointCloudScene:
        """The same scene with only the points where `keep` is true."""
        return PointCloudScene(self.points[keep], self.voxel, self.reach)

    def fcl_object(self):
        """The points as one python-fcl collision object (built on first use)."""
        import fcl

        if self._fcl is None and len(self.points):
            eps = 1e-4
            n = len(self.points)
            verts = np.concatenate([self.points, self.points + [eps, 0, 0],
                                    self.points + [0, eps, 0]])
            tris = np.stack([np.arange(n), np.arange(n) + n, np.arange(n) + 2 * n], 1)
            bvh = fcl.BVHModel()
            bvh.beginModel(len(verts), len(tris))
            bvh.addSubModel(verts, tris)
            bvh.endModel()
            self._fcl = fcl.CollisionObject(bvh, fcl.Transform())
        return self._fcl
