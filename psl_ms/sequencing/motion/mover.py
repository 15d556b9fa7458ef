"""The planning engine of the planned mover: IK, OMPL AIT* against a point cloud, execution.

One `Mover` per robot (its collision model is built once, about a second), for env 0 of a
ManiSkill env. `movers.PlannedMover` drives it for the Sequencer; benchmarks and tests use it
directly. Each call returns a `PlanResult` whatever happens: unreachable targets, goals or
starts in collision, planner time outs and empty clouds are counted outcomes with a failure or
fallback name, never exceptions.

Fallbacks, in the order tried:
- `exact_approach`: the spheres reject the goal but the simulator's hulls (FCL) accept it, as
  for grasps close to the table: plan to a point backed off along the approach, then take the last
  straight stretch checked exactly; `exact_lift` / `exact_toward_base` when that point is only
  free above the goal or towards the robot (a wrist just under a wall cabinet); `exact_direct`
  when the start itself, only the hulls accept, is on the approach behind the goal (the first
  leg of a grasp under a cabinet ended there) and the stretch from it is free;
- `backoff` / `lift` / `toward_base`: the goal itself collides: move the target back along the
  approach axis, then up (what the official code does), then horizontally towards the robot (a
  top-down reach whose wrist runs into a wall cabinet above), in `backoff_step`s up to
  `backoff_max`;
- `exact_depart` / `start_lift`: the spheres reject the start (e.g. just after a grasp, close to
  the table): lift the TCP straight up until they accept it, and plan from there; `exact_depart`
  when FCL finds the start and the lift free, `start_lift` when the start truly touches something;
  `exact_retreat` / `start_retreat` back the TCP out towards the robot where no lift is free.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field

import numpy as np

from psl_ms.sequencing.motion.collision import CollisionChecker
from psl_ms.sequencing.motion.config import MotionConfig
from psl_ms.sequencing.motion.execute import base_pose, execute_path, robot_state
from psl_ms.sequencing.motion.ik import PandaIK
from psl_ms.sequencing.motion.planner import JointPlanner, parameterize
from psl_ms.sequencing.motion.poses import pose_to_matrix
from psl_ms.sequencing.motion.robot_model import TCP_LINK, PandaModel, panda_urdf
from psl_ms.sequencing.motion.scene import PointCloudScene

FLIP = np.diag([-1.0, -1.0, 1.0, 1.0])  # half a turn about the TCP's approach axis
UP = np.array([0.0, 0.0, 1.0])


def toward_base(position: np.ndarray) -> np.ndarray | None:
    """The horizontal unit direction from a base-frame point towards the robot's base (the
    wrist out from under a cabinet a top-down reach runs into); None right above the base."""
    inward = np.r_[-position[:2], 0.0]
    norm = float(np.linalg.norm(inward))
    return inward / norm if norm > 1e-6 else None


@dataclass
class Goal:
    q: np.ndarray | None = None
    """Goal of the search (free in the sphere model); under `exact_direct` the start itself,
    and no search."""
    approach: np.ndarray | None = None
    """With `exact_approach`: the true goal, a straight, exactly checked stretch beyond `q`."""
    target: np.ndarray | None = None
    """TCP pose (base frame) the goal reaches."""
    fallback: str | None = None
    failure: str | None = None
    ik_solutions: int = 0

    @property
    def final(self) -> np.ndarray | None:
        return self.approach if self.approach is not None else self.q


@dataclass
class PlanResult:
    """What one planned move of env 0 did: the search, its timing and the execution."""

    success: bool
    mp_time: float = 0.0
    """Seconds spent deciding the motion: scene model, IK, search, simplification, timing."""
    plan_time: float = 0.0
    scene_time: float = 0.0
    exec_time: float = 0.0
    fallback: str | None = None
    failure: str | None = None
    """`unreachable`, `goal_in_collision`, `start_in_collision`, `timeout`, `empty_cloud`,
    `tracking`, `invalid_input`, `planner_error`…; None on success."""
    planner_status: str | None = None
    checks: int = 0
    checks_per_s: float = 0.0
    steps: int = 0
    joint_error: float = float("nan")
    contacts: dict[str, int] = field(default_factory=dict)
    goal: np.ndarray | None = None
    path: np.ndarray | None = None

    def info(self, prefix: str = "mp_") -> dict:
        """Flat scalars for an env's `info`."""
        skip = {"goal", "path", "contacts"}
        out = {f"{prefix}{k}": v for k, v in asdict(self).items() if k not in skip}
        out[f"{prefix}contacts"] = int(sum(self.contacts.values()))
        return out


class Mover:
    """IK + planning + execution for one Panda, against the latest scene cloud."""

    def __init__(self, cfg=None, robot_uid: str = "panda_wristcam", urdf_path: str | None = None,
                 seed: int | None = None, model: PandaModel | None = None):
        self.cfg = MotionConfig.from_cfg(cfg)
        self.model = model or PandaModel(urdf_path or panda_urdf(robot_uid), self.cfg.sphere_size,
                                         device=self.cfg.device)
        self.ik = PandaIK(self.model, self.cfg.ik_seeds, self.cfg.ik_iterations, seed)
        self.checker = CollisionChecker(self.model, None, self.cfg.margin, self.cfg.exact_margin,
                                        max_step=self.cfg.max_step,
                                        sphere_size=self.cfg.sphere_size)
        self.planner = JointPlanner(self.checker, self.cfg.planning_time, self.cfg.simplify_time,
                                    self.cfg.resolution, self.cfg.stop_on_first_solution, seed,
                                    self.cfg.lazy_samples, self.cfg.batch_size,
                                    self.cfg.restart_time)
        self.base = np.eye(4)

    # ------------------------------------------------------------------ scene
    def to_base(self, points_world) -> np.ndarray:
        pts = points_world.detach().cpu().numpy() if hasattr(points_world, "detach") \
            else np.asarray(points_world)
        pts = pts.reshape(-1, 3).astype(np.float64)
        inv = np.linalg.inv(self.base)
        return pts @ inv[:3, :3].T + inv[:3, 3]

    def set_scene(self, points_world, base=None, finger: float | None = None,
                  q: np.ndarray | None = None) -> float:
        """Replace the obstacle cloud (world frame; leave out the target being grasped). While
        holding an object, give the arm's configuration `q` so its points leave the cloud."""
        start = time.perf_counter()
        if base is not None:
            self.base = pose_to_matrix(base)
        if finger is not None and abs(finger - self.checker.finger) > 1e-4:
            self.checker.set_finger(finger)
        reach = float(self.checker._radii.max()) + self.cfg.margin
        points = self.to_base(points_world)
        points = points[self.checker.within_reach(points)]
        scene = PointCloudScene(points, self.cfg.voxel_size, reach)
        self.checker.set_scene(scene, q)
        return time.perf_counter() - start

    def hold(self, points_world, q: np.ndarray) -> bool:
        """The object these points belong to is now in the hand at configuration `q`. An object
        the cameras do not see at all (a bread slice hidden between the fingers) is within the
        hand's own outline: nothing is attached, and False says so."""
        if len(points_world) == 0:
            return False
        self.checker.attach(self.to_base(points_world), q)
        return True

    def release(self) -> None:
        self.checker.detach()

    # ------------------------------------------------------------------ goals
    def tcp_pose(self, q: np.ndarray) -> np.ndarray:
        return self.model.link_pose(q, TCP_LINK, self.checker.finger)[0]

    def _solutions(self, target: np.ndarray, q_start: np.ndarray, count: int) -> list[np.ndarray]:
        # The flipped hand grasps the same, but it would swing a held object around.
        symmetric = self.cfg.yaw_symmetric and self.checker.attached is None
        variants = [target, target @ FLIP] if symmetric else [target]
        sols = [q for t in variants for q in self.ik.solve(t, q_start, self.checker.finger, count)]
        return sorted(sols, key=lambda q: float(np.abs(q - q_start).sum()))

    def select_goal(self, target: np.ndarray, q_start: np.ndarray,
                    off_axis: bool = True) -> Goal:
        """The nearest free IK solution for a base-frame TCP target, with fallbacks.
        `off_axis=False` keeps an exact approach's last stretch on the approach axis: where the
        target has been taken out of the cloud (the last leg of a grasp), a stretch from the
        side, which FCL checks against the cloud alone, could sweep the fingers through it."""
        shoulder = self.model.joints["panda_joint2"].origin[:3, 3] + \
            self.model.joints["panda_joint1"].origin[:3, 3]
        if np.linalg.norm(target[:3, 3] - shoulder) > self.model.tcp_reach + self.cfg.backoff_max:
            return Goal(failure="unreachable")
        seen = 0
        for count in (2, self.cfg.ik_seeds):
            sols = self._solutions(target, q_start, count)
            seen += len(sols)
            free = [q for q in sols if self.checker.valid_one(q)]
            if free:
                return Goal(free[0], None, target, None, None, seen)
        back = -target[:3, 2]
        directions = [("backoff", back)]
        if abs(back @ UP) < 0.99:
            directions.append(("lift", UP))
        if (inward := toward_base(target[:3, 3])) is not None:
            directions.append(("toward_base", inward))
        if self.cfg.exact_goal:
            # The target itself, reached by a straight last stretch the hulls accept, before any
            # shifted target: a goal moved off the target can sit on another IK branch (an
            # elbow swung out), and the moves after it start from there.
            ways = directions if off_axis else directions[:1]
            on_axis = self._behind(target, q_start)
            for q in (q for q in sols if self.checker.exact_valid(q)[0]):  # nearest first
                if on_axis and self.checker.exact_motion_valid(q_start, q):
                    return Goal(q_start, q, target, "exact_direct", None, seen)
                for name, direction in ways:
                    if (pre := self._exact_pre_goal(target, q, direction)) is not None:
                        fallback = "exact_approach" if name == "backoff" else f"exact_{name}"
                        return Goal(pre, q, target, fallback, None, seen)
        for name, direction in directions:
            for shifted in self._along(target, direction):
                sols = self._solutions(shifted, q_start, self.cfg.ik_seeds)
                seen += len(sols)
                free = [q for q in sols if self.checker.valid_one(q)]
                if free:
                    return Goal(free[0], None, shifted, name, None, seen)
        return Goal(failure="goal_in_collision" if seen else "unreachable", ik_solutions=seen)

    def _along(self, target: np.ndarray, direction: np.ndarray) -> Iterator[np.ndarray]:
        """The TCP target moved along `direction` in `backoff_step` steps, out to
        `backoff_max`: the shifted goals and the exact approaches' pre-goals."""
        for k in range(1, int(round(self.cfg.backoff_max / self.cfg.backoff_step)) + 1):
            moved = target.copy()
            moved[:3, 3] += direction * k * self.cfg.backoff_step
            yield moved

    def _exact_pre_goal(self, target: np.ndarray, q: np.ndarray,
                        direction: np.ndarray) -> np.ndarray | None:
        """A configuration the spheres accept, up to `backoff_max` from the TCP target along
        `direction` (IK from `q`, the target's solution, to stay on its branch), whose straight
        stretch to `q` FCL accepts: where an exact approach's last stretch starts."""
        for pre_target in self._along(target, direction):
            pre = self.ik.solve_one(pre_target, q, self.checker.finger)
            if pre is not None and self.checker.valid_one(pre) \
                    and self.checker.exact_motion_valid(pre, q):
                return pre
        return None

    def _behind(self, target: np.ndarray, q_start: np.ndarray) -> bool:
        """The start is a configuration only the hulls accept, on the target's approach axis
        within `backoff_max` behind it: where the first leg of a grasp left the hand above a
        target under a cabinet. The last stretch can then start right there."""
        back = -target[:3, 2]
        offset = self.tcp_pose(q_start)[:3, 3] - target[:3, 3]
        along = float(offset @ back)
        return (0.0 < along <= self.cfg.backoff_max + 1e-6
                and float(np.linalg.norm(offset - along * back)) < self.cfg.backoff_step
                and not self.checker.valid_one(q_start)
                and bool(self.checker.exact_valid(q_start)[0]))

    def escape_start(self, q_start: np.ndarray) -> tuple[np.ndarray | None, str]:
        """A free configuration straight above a start the spheres reject: `exact_depart` when
        the hulls accept the start and the lift (checked with FCL), else `start_lift` (the start
        truly touches something; the lift is the way out). Where no lift is free (a wrist just
        under a wall cabinet, reached by `exact_toward_base`), the TCP backs out horizontally
        towards the robot instead: `exact_retreat`, `start_retreat`."""
        tcp = self.tcp_pose(q_start)
        exact = self.cfg.exact_goal and bool(self.checker.exact_valid(q_start)[0])
        n = int(round(self.cfg.start_lift_max / self.cfg.backoff_step))
        ways = [(UP, "exact_depart", "start_lift")]
        if (inward := toward_base(tcp[:3, 3])) is not None:
            ways.append((inward, "exact_retreat", "start_retreat"))
        for direction, exact_name, name in ways:
            for k in range(1, n + 1):
                moved = tcp.copy()
                moved[:3, 3] += direction * k * self.cfg.backoff_step
                q = self.ik.solve_one(moved, q_start, self.checker.finger)
                if q is None or not self.checker.valid_one(q):
                    continue
                if exact and self.checker.exact_motion_valid(q_start, q):
                    return q, exact_name
                return q, name
        return None, "start_lift"

    def joint_goal(self, q_goal: np.ndarray) -> Goal:
        """A joint-space goal, with the exact-approach fallback when only the hulls accept it."""
        q_goal = np.asarray(q_goal, dtype=np.float64).reshape(7)
        target = self.tcp_pose(q_goal)
        if self.checker.valid_one(q_goal):
            return Goal(q_goal, None, target)
        if self.cfg.exact_goal and self.checker.exact_valid(q_goal)[0]:
            pre = self._exact_pre_goal(target, q_goal, -target[:3, 2])
            if pre is not None:
                return Goal(pre, q_goal, target, "exact_approach")
        return Goal(failure="goal_in_collision")

    # ------------------------------------------------------------------ plans
    def level_path(self, q_start: np.ndarray, target: np.ndarray) -> np.ndarray | None:
        """A carry that keeps the hand upright: straight up, across at the higher of the two
        heights (turning only about the vertical), straight down to `target` (base frame),
        followed by IK from each waypoint to the next and checked like any motion; None when a
        stretch is blocked at every height tried or IK leaves its branch. A joint-space path
        tilts the hand, and a tall held box swings in the fingers with it."""
        start = self.tcp_pose(q_start)
        turn = target[:3, :3] @ start[:3, :3].T
        if turn[2, 2] < math.cos(math.radians(5.0)):  # not a turn about the vertical
            return None
        yaw = math.atan2(turn[1, 0], turn[0, 0])
        step = self.cfg.level_step
        for extra in self.cfg.level_heights:
            high = max(start[2, 3], target[2, 3]) + extra
            corners = [start[:3, 3], np.r_[start[:2, 3], high], np.r_[target[:2, 3], high],
                       target[:3, 3]]
            poses = []
            for leg, (a, b) in enumerate(zip(corners[:-1], corners[1:], strict=True)):
                n = max(1, math.ceil(np.linalg.norm(b - a) / step),
                        math.ceil(abs(yaw) / 0.05) if leg == 1 else 1)
                for k in range(1, n + 1):
                    t = k / n
                    turned = {0: 0.0, 1: t, 2: 1.0}[leg] * yaw
                    c, s_ = math.cos(turned), math.sin(turned)
                    pose = np.eye(4)
                    pose[:3, :3] = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]]) @ start[:3, :3]
                    pose[:3, 3] = a + t * (b - a)
                    poses.append(pose)
            poses[-1] = target
            path = self._follow(q_start, poses)
            if path is not None:
                return path
        return None

    def _follow(self, q_start: np.ndarray, poses: list[np.ndarray]) -> np.ndarray | None:
        path, q = [q_start], q_start
        for pose in poses:
            nxt = self.ik.solve_one(pose, q, self.checker.finger)
            if nxt is None or np.abs(nxt - q).max() > self.cfg.level_max_joint_step \
                    or not self.checker.motion_valid(q, nxt):
                return None
            path.append(nxt)
            q = nxt
        return np.array(path)

    def plan_joints(self, q_start: np.ndarray, q_goal: np.ndarray) -> PlanResult:
        """Plan (no execution) between two configurations."""
        q_goal = np.asarray(q_goal, dtype=np.float64).reshape(-1)
        if q_goal.shape != (7,) or not np.isfinite(q_goal).all():
            return PlanResult(False, failure="invalid_input")
        return self.plan(q_start, None, self.joint_goal(q_goal))[0]

    def plan(self, q_start: np.ndarray, target: np.ndarray | None,
             goal: Goal | None = None, off_axis: bool = True) -> tuple[PlanResult, Goal]:
        """Plan (no execution) from a configuration to a base-frame TCP target (or a goal;
        `off_axis` as in `select_goal`)."""
        t0 = time.perf_counter()
        checks0, ctime0 = self.checker.checks, self.checker.check_time
        q_start = np.asarray(q_start, dtype=np.float64).reshape(-1)

        def result(success: bool, failure=None, fallback=None, goal=None, path=None,
                   status=None, plan_time=0.0) -> tuple[PlanResult, Goal]:
            goal = goal or Goal()
            checks = self.checker.checks - checks0
            ctime = self.checker.check_time - ctime0
            out = PlanResult(success, time.perf_counter() - t0, plan_time,
                             fallback=fallback, failure=failure, planner_status=status,
                             checks=checks, checks_per_s=checks / ctime if ctime > 0 else 0.0,
                             goal=goal.final, path=path)
            return out, goal

        if q_start.shape != (7,) or not np.isfinite(q_start).all():
            return result(False, "invalid_input")
        if goal is None:
            target = np.asarray(target, dtype=np.float64)
            if target.shape != (4, 4) or not np.isfinite(target).all():
                return result(False, "invalid_input")
            goal = self.select_goal(target, q_start, off_axis)
        if goal.failure:
            return result(False, goal.failure, goal=goal)
        fallback = goal.fallback
        if fallback == "exact_direct":  # the start is on the approach: its stretch, FCL-checked
            return result(True, None, fallback, goal, np.array([q_start, goal.approach]),
                          "direct")
        prefix = [q_start]
        start = q_start
        if not self.checker.valid_one(q_start):
            start, how = self.escape_start(q_start)
            if start is None:
                return result(False, "start_in_collision", fallback, goal)
            prefix.append(start)
            fallback = ",".join(f for f in (fallback, how) if f)
        if self.checker.attached is not None and self.cfg.level_carry:
            # To the search's goal; an exact approach's last stretch follows as it would.
            level = self.level_path(start, self.tcp_pose(goal.q))
            if level is not None and self.checker.motion_valid(level[-1], goal.q):
                tail = [goal.q] if goal.approach is None else [goal.q, goal.approach]
                path = np.concatenate([np.array(prefix[:-1]).reshape(-1, 7), level, tail])
                return result(True, None, fallback, goal, path, "level")
        planned = self.planner.plan(start, goal.q)
        if not planned.success:
            failure = {"timeout": "timeout", "start_invalid": "start_in_collision",
                       "goal_invalid": "goal_in_collision"}.get(planned.status, "planner_error")
            return result(False, failure, fallback, goal, status=planned.status,
                          plan_time=planned.plan_time)
        path = np.concatenate([np.array(prefix[:-1]).reshape(-1, 7), planned.path])
        if goal.approach is not None:
            path = np.concatenate([path, goal.approach[None]])
        return result(True, None, fallback, goal, path, planned.status, planned.plan_time)

    def move_to_pose(self, env, target_world, cloud=None, allowed=(),
                     execute: bool = True, open_hand: bool = False, carried=(),
                     off_axis: bool = True) -> PlanResult:
        """Plan env 0's TCP to a world-frame pose (4×4 or 7-vector) avoiding `cloud` (or the
        scene last set), and run the path through `pd_joint_pos` (`off_axis`: `select_goal`'s)."""
        t0 = time.perf_counter()
        q_start, finger = robot_state(env)
        scene_time = 0.0
        self.base = base_pose(env)
        if cloud is not None:
            scene_time = self.set_scene(cloud, finger=finger, q=q_start)
        elif abs(finger - self.checker.finger) > 1e-4:
            self.checker.set_finger(finger)
        if len(self.checker.scene) == 0:
            return PlanResult(False, time.perf_counter() - t0, scene_time=scene_time,
                             failure="empty_cloud")
        try:
            target = np.linalg.inv(self.base) @ pose_to_matrix(target_world)
        except Exception:
            return PlanResult(False, failure="invalid_input")
        out, _ = self.plan(q_start, target, off_axis=off_axis)
        out.scene_time = scene_time
        out.mp_time += scene_time
        if not out.success or not execute:
            return out
        traj = parameterize(out.path, self.model.velocity_limits * self.cfg.velocity_scale,
                            self.model.acceleration_limits * self.cfg.acceleration_scale,
                            float(env.unwrapped.control_timestep))
        out.mp_time = time.perf_counter() - t0
        run = execute_path(env, traj.positions[1:] if len(traj.positions) > 1 else traj.positions,
                           self.cfg.settle_steps, self.cfg.joint_tolerance, allowed,
                           open_hand=open_hand, carried=carried)
        out.exec_time, out.steps, out.joint_error = run.exec_time, run.steps, run.joint_error
        out.contacts = run.contacts
        if not run.success:
            out.success, out.failure = False, run.failure
        return out
