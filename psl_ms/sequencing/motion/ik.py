"""Inverse kinematics for the stage targets: SAPIEN's bundled Pinocchio, filtered.

Pinocchio's CLIK is fast (well under a millisecond) but knows nothing of joint limits or
obstacles, and about a third of its answers leave the limits. So each target is solved from
several seeds (the current configuration, ManiSkill's rest pose, random ones), answers are wrapped
into the limits where a turn of 2π allows, and only in-limit answers are kept, closest to the
current configuration first. Collision filtering is the caller's (it knows the scene).
"""

from __future__ import annotations

import numpy as np
import sapien
from sapien.pysapien_pinocchio import PinocchioModel

from psl_ms.sequencing.motion.robot_model import ARM_JOINTS, FINGER_JOINTS, TCP_LINK, PandaModel

# ManiSkill's Panda `rest` keyframe.
REST_QPOS = np.array([0.0, np.pi / 8, 0.0, -np.pi * 5 / 8, 0.0, np.pi * 3 / 4, np.pi / 4])


class PandaIK:
    """Multi-seed, limit-filtered IK for the TCP."""

    def __init__(self, model: PandaModel, seeds: int = 12, iterations: int = 100,
                 seed: int | None = None):
        self.model = model
        self.seeds = int(seeds)
        self.iterations = int(iterations)
        self.rng = np.random.default_rng(seed)
        with open(model.urdf_path) as f:
            self.pinocchio = PinocchioModel(f.read(), np.array([0.0, 0.0, -9.81]))
        self.pinocchio.set_joint_order(list(ARM_JOINTS) + list(FINGER_JOINTS))
        self.pinocchio.set_link_order(model.link_names)
        self.tcp = model.link_index[TCP_LINK]
        self.calls = 0

    def _wrap(self, q: np.ndarray) -> np.ndarray | None:
        """Bring revolute angles into the limits by whole turns; None if some joint cannot be."""
        q = q.copy()
        lo, hi = self.model.lower, self.model.upper
        for i in range(7):
            if q[i] < lo[i] or q[i] > hi[i]:
                turned = q[i] - 2 * np.pi * np.round((q[i] - (lo[i] + hi[i]) / 2) / (2 * np.pi))
                if not lo[i] <= turned <= hi[i]:
                    return None
                q[i] = turned
        return q

    def solve_one(self, target: np.ndarray, seed_q: np.ndarray, finger: float = 0.04
                  ) -> np.ndarray | None:
        """One CLIK run from one seed; the in-limit answer or None."""
        self.calls += 1
        init = np.concatenate([seed_q, [finger, finger]])
        q, ok, _ = self.pinocchio.compute_inverse_kinematics(
            self.tcp, sapien.Pose(target), initial_qpos=init, active_qmask=[1] * 7 + [0, 0],
            max_iterations=self.iterations)
        if not ok:
            return None
        return self._wrap(np.asarray(q[:7], dtype=np.float64))

    def seed_configs(self, current: np.ndarray, count: int | None = None) -> list[np.ndarray]:
        count = self.seeds if count is None else count
        rand = self.rng.uniform(self.model.lower, self.model.upper, (max(0, count - 2), 7))
        return [np.asarray(current, dtype=np.float64), REST_QPOS, *rand][:max(count, 1)]

    def solve(self, target: np.ndarray, current: np.ndarray, finger: float = 0.04,
              count: int | None = None) -> list[np.ndarray]:
        """Distinct in-limit solutions for a base-frame TCP pose, nearest `current` first."""
        out: list[np.ndarray] = []
        for seed_q in self.seed_configs(current, count):
            q = self.solve_one(target, seed_q, finger)
            if q is not None and all(np.abs(q - o).max() > 1e-2 for o in out):
                out.append(q)
        return sorted(out, key=lambda q: float(np.abs(q - current).sum()))
