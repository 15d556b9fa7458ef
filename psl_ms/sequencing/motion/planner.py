"""Joint-space planning with OMPL's AIT*, then a trajectory the Panda can follow.

The search space is the 7 arm joints within their real limits (the official code widens them by
10 %; a state outside them is one the controller cannot reach, so we do not). Motions are checked
in batches by the sphere model (`CollisionChecker.motion_valid`); AIT*'s samples are left to the
edge checks that reach them, so the planner makes one Python call per edge, not per state. The
search stops at the first solution, restarts when it stalls, and the path gets one simplification
pass; `parameterize` then times it within the Panda's joint limits.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from psl_ms.sequencing.motion.collision import CollisionChecker


def load_ompl():
    """`ompl.base`, `ompl.geometric` without a second libompl in the process.

    The 1.7.0 wheel's extension modules link the libompl bundled in `ompl.libs`, but
    `ompl.util` also dlopens the copy in site-packages through `ompl.dll_loader`; two copies
    corrupt the heap and the interpreter aborts at exit. Making the loader a no-op before the
    first import keeps only the linked copy.
    """
    if "ompl.util" not in sys.modules:
        import ompl

        ompl.dll_loader = lambda lib, path: None
    from ompl import base, geometric, util

    util.setLogLevel(util.LogLevel.LOG_WARN)
    return base, geometric


@dataclass
class PlanResult:
    success: bool
    status: str
    """`direct`, `solved`, `start_invalid`, `goal_invalid`, `timeout`, `invalid_path`, `error`."""
    path: np.ndarray | None = None
    """(N, 7) waypoints, start to goal; straight joint-space segments between them are free."""
    plan_time: float = 0.0
    checks: int = 0
    check_time: float = 0.0
    info: dict = field(default_factory=dict)


class JointPlanner:
    """AIT* from a start to a goal configuration for one `CollisionChecker`."""

    def __init__(self, checker: CollisionChecker, planning_time: float = 2.0,
                 simplify_time: float = 0.02, resolution: float = 0.005,
                 stop_on_first_solution: bool = True, seed: int | None = None,
                 lazy_samples: bool = True, batch_size: int = 100, restart_time: float = 0.25):
        self.checker = checker
        self.planning_time = float(planning_time)
        self.simplify_time = float(simplify_time)
        self.resolution = float(resolution)
        self.stop_on_first_solution = stop_on_first_solution
        self.lazy_samples = lazy_samples
        self.batch_size = int(batch_size)
        self.restart_time = float(restart_time)
        self.ob, self.og = load_ompl()
        if seed is not None:
            from ompl import util

            util.RNG.setSeed(int(seed))

    def plan(self, start, goal, planning_time: float | None = None) -> PlanResult:
        """A free joint path from `start` to `goal`, or a status saying why not."""
        t0 = time.perf_counter()
        c0, ct0 = self.checker.checks, self.checker.check_time
        start = np.asarray(start, dtype=np.float64).reshape(7)
        goal = np.asarray(goal, dtype=np.float64).reshape(7)

        def done(success: bool, status: str, path=None, **info) -> PlanResult:
            return PlanResult(success, status, path, time.perf_counter() - t0,
                              self.checker.checks - c0, self.checker.check_time - ct0, info)

        if not (np.isfinite(start).all() and np.isfinite(goal).all()):
            return done(False, "error", reason="non-finite configuration")
        if not self.checker.valid_one(start):
            return done(False, "start_invalid")
        if not self.checker.valid_one(goal):
            return done(False, "goal_invalid")
        if self.checker.motion_valid(start, goal):
            return done(True, "direct", np.stack([start, goal]))
        budget = planning_time or self.planning_time
        deadline = t0 + budget
        attempt = self.restart_time if self.restart_time > 0 else budget
        path, attempts = None, 0
        try:
            # AIT*'s time to a first solution is heavy-tailed: a fresh search with new samples
            # usually beats waiting on a stuck one, so restart with doubling time limits.
            while path is None and time.perf_counter() < deadline - 1e-3:
                attempts += 1
                left = deadline - time.perf_counter()
                path = self._search(start, goal, min(attempt, left))
                attempt *= 2
        except Exception as err:  # OMPL or a callback raised: report, never crash the caller
            return done(False, "error", reason=repr(err))
        if path is None:
            return done(False, "timeout", attempts=attempts)
        path[0], path[-1] = start, goal
        if not self.checker.path_valid(path):
            return done(False, "invalid_path")
        return done(True, "solved", path, attempts=attempts)

    def _search(self, start: np.ndarray, goal: np.ndarray, budget: float) -> np.ndarray | None:
        ob, og = self.ob, self.og
        checker = self.checker
        space = ob.RealVectorStateSpace(7)
        bounds = ob.RealVectorBounds(7)
        for i, (lo, hi) in enumerate(zip(checker.model.lower, checker.model.upper, strict=True)):
            bounds.setLow(i, float(lo))
            bounds.setHigh(i, float(hi))
        space.setBounds(bounds)
        si = ob.SpaceInformation(space)

        def as_array(state) -> np.ndarray:
            return np.array([state[i] for i in range(7)])

        if self.lazy_samples:
            # Samples are settled by the motion checks of the edges that reach them (each edge
            # check includes its end state), so AIT* spends no Python call per sample.
            si.setStateValidityChecker(ob.StateValidityCheckerFn(lambda state: True))
        else:
            si.setStateValidityChecker(ob.StateValidityCheckerFn(
                lambda state: checker.valid_one(as_array(state))))

        # With lazy samples, AIT* offers many edges into the same invalid sample; remembering
        # each end state's verdict makes every such edge after the first free to reject.
        verdicts: dict[tuple, bool] = {}

        class SegmentValidator(ob.MotionValidator):
            def checkMotion(self, s1, s2, *last_valid):  # noqa: N802 (OMPL's name)
                end = as_array(s2)
                key = tuple(end)
                if key not in verdicts:
                    verdicts[key] = checker.valid_one(end)
                return verdicts[key] and checker.motion_valid(as_array(s1), end)

        validator = SegmentValidator(si)
        si.setMotionValidator(validator)
        si.setStateValidityCheckingResolution(self.resolution)
        si.setup()
        problem = ob.ProblemDefinition(si)
        s, g = ob.State(space), ob.State(space)
        for i in range(7):
            s[i], g[i] = float(start[i]), float(goal[i])
        problem.setStartAndGoalStates(s, g)
        objective = ob.PathLengthOptimizationObjective(si)
        if self.stop_on_first_solution:
            objective.setCostThreshold(ob.Cost(math.inf))
        problem.setOptimizationObjective(objective)
        planner = og.AITstar(si)
        planner.setBatchSize(self.batch_size)
        planner.setProblemDefinition(problem)
        planner.setup()
        planner.solve(budget)
        if not problem.hasExactSolution():
            return None
        path = problem.getSolutionPath()
        # One pass of each: a full `simplify` loop costs as much as the search and shortens the
        # first solution little more than this does.
        simplifier = og.PathSimplifier(si)
        deadline = time.perf_counter() + self.simplify_time
        simplifier.reduceVertices(path)
        simplifier.ropeShortcutPath(path)
        if time.perf_counter() < deadline:
            simplifier.reduceVertices(path)
        simplifier.collapseCloseVertices(path)
        del validator
        return np.array([as_array(path.getState(i)) for i in range(path.getStateCount())])


@dataclass
class Trajectory:
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0


def parameterize(path: np.ndarray, max_velocity: np.ndarray, max_acceleration: np.ndarray,
                 dt: float) -> Trajectory:
    """Trapezoidal, rest-to-rest velocity profile along each straight segment of the path.

    Every joint shares one profile per segment, so the arm stays on the checked segment
    exactly (a spline through the waypoints would leave it), and no joint exceeds its velocity or
    acceleration limit. Sampled every `dt`, ending on the last waypoint.
    """
    path = np.asarray(path, dtype=np.float64)
    vmax, amax = np.asarray(max_velocity, float), np.asarray(max_acceleration, float)
    times, positions, velocities = [0.0], [path[0]], [np.zeros(path.shape[1])]
    t_offset = 0.0
    for a, b in zip(path[:-1], path[1:], strict=True):
        delta = b - a
        moving = np.abs(delta) > 1e-12
        if not moving.any():
            continue
        # s in [0, 1] along the segment; joint i moves delta_i * s
        sv = np.min(vmax[moving] / np.abs(delta[moving]))
        sa = np.min(amax[moving] / np.abs(delta[moving]))
        t_acc = sv / sa
        if sa * t_acc**2 >= 1.0:  # triangular: never reaches sv
            t_acc = math.sqrt(1.0 / sa)
            sv = sa * t_acc
            t_cruise = 0.0
        else:
            t_cruise = (1.0 - sa * t_acc**2) / sv
        total = 2 * t_acc + t_cruise
        n = max(1, math.ceil(total / dt))
        for t in np.linspace(total / n, total, n):
            if t < t_acc:
                s, ds = 0.5 * sa * t**2, sa * t
            elif t < t_acc + t_cruise:
                s, ds = 0.5 * sa * t_acc**2 + sv * (t - t_acc), sv
            else:
                r = total - t
                s, ds = 1.0 - 0.5 * sa * r**2, sa * r
            times.append(t_offset + t)
            positions.append(a + delta * s)
            velocities.append(delta * ds)
        t_offset += total
    return Trajectory(np.array(times), np.array(positions), np.array(velocities))
