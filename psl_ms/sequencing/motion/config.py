"""Motion settings: the `motion:` node of `conf/sequencer/default.yaml` holds the defaults."""

from __future__ import annotations

from typing import Any

from psl_ms.settings import config_kwargs, defaults_from
from psl_ms.tasks.base import PSLTaskEnv


@defaults_from("sequencer/default.yaml", "motion")
class MotionConfig:
    mode: str
    """`teleport` (IK → set joints; the official code's training default) or `plan` (IK → OMPL
    AIT* on the camera cloud → joint-position controller; the paper's full Seq module)."""
    planning_time: float
    """Upper bound (s) on one AIT* search; the official code allows 20 s."""
    simplify_time: float
    stop_on_first_solution: bool
    """AIT* is anytime; stopping at its first solution and simplifying keeps queries fast."""
    batch_size: int
    """AIT* samples per batch."""
    restart_time: float
    """First AIT* attempt's time limit (s); unsolved, it restarts with new samples and twice the
    limit, until `planning_time` is spent (first-solution times are heavy-tailed). 0: one try."""
    lazy_samples: bool
    """Leave AIT*'s samples unchecked: the edge checks that reach them include them."""
    resolution: float
    """OMPL state-validity resolution (fraction of the space's extent), as in the official code."""
    max_step: float
    """Largest distance (m) any point of the robot moves between two checked states of a motion."""
    margin: float
    """Clearance (m) the sphere model keeps from every cloud point; ≥ max_step / 2 makes a motion
    valid between its checked states too."""
    exact_margin: float
    """Clearance (m) the exact mesh check (FCL on the simulator's convex hulls) asks for."""
    voxel_size: float
    """Cell (m) of the distance field; spheres near its error band are settled exactly."""
    sphere_size: float
    """About how long (m) a stretch of link one fitted sphere covers."""
    velocity_scale: float
    acceleration_scale: float
    """Fractions of the Panda's joint velocity/acceleration limits the trajectory may use."""
    exact_goal: bool
    """A goal the spheres reject but the exact meshes accept is reached by a final straight
    approach checked with FCL (grasps close to the table need this)."""
    ik_seeds: int
    ik_iterations: int
    yaw_symmetric: bool
    """A parallel gripper grasps the same at yaw and yaw + π; try both."""
    backoff_step: float
    backoff_max: float
    """A goal in collision moves back along the approach (then up) in these steps, this far."""
    start_lift_max: float
    """A start in collision (e.g. right after a grasp) is first lifted up to this far."""
    settle_steps: int
    joint_tolerance: float
    """Execution ends when every arm joint is this close (rad) to the goal, or after settling."""
    grasp_offset: float | None
    """Height (m) of the TCP above a grasp estimate; None: the task's
    (`PSLTaskEnv.grasp_offset`)."""
    place_offset: float | None
    """Height (m) of the TCP above a place target; None: the task's."""
    grasp_part: str | None
    """Where a grasp closes: `centre` (over the estimate) or `handle` (a narrow part at one end
    of the object's principal axis, e.g. a nut's handle); None: the task's."""
    grasp_approach: float
    """m: a planned grasp first goes this far above its target with the target an obstacle,
    then down to it (the target allowed), so the path does not sweep the fingers through the
    object (a tall box is knocked over); 0: plan straight to the target."""
    level_carry: bool
    """A held object is first carried level (up, across, down, the hand upright; see
    `Mover.level_path`); AIT* plans the carries that way cannot make."""
    level_heights: list[float]
    """Heights (m) above the higher of start and goal tried in turn for the level stretch."""
    level_step: float
    """Largest TCP move (m) between two IK waypoints of a level carry."""
    level_max_joint_step: float
    """A joint moving more than this (rad) between waypoints has left its IK branch."""
    handle_slab: float
    """Depth (m) of each end's slab compared when looking for a handle."""
    handle_inset: float
    """Distance (m) in from the handle's tip where the fingers close."""
    place_turn: float
    """Steps (rad) in which a held object turns about the vertical on its way to a place: it
    ends a whole number of steps from the robot base's yaw, the TCP on the robot's side of the
    region (π/2: a nut arrives square to the robot's axes, and to its peg); 0: never turns."""
    place_turn_min_lever: float
    """Objects held closer than this (m) to their centre are not turned."""
    tool_gap: float
    """m between a held tool's leading part and the region's back at a push's start."""
    tool_lead_depth: float
    """m behind a held tool's foremost point along a push that is its leading part."""
    device: str

    @classmethod
    def from_cfg(cls, cfg: Any = None) -> MotionConfig:
        """Build from a Hydra/OmegaConf node, a mapping or an instance; unknown keys are errors."""
        if isinstance(cfg, cls):
            return cfg
        kw = config_kwargs(cls, cfg, "motion")
        if kw.get("mode", cls.mode) not in ("plan", "teleport"):
            raise ValueError(f"motion.mode must be plan or teleport, not {kw['mode']!r}")
        if kw.get("grasp_part") not in (None, "centre", "handle"):
            raise ValueError(f"motion.grasp_part must be centre or handle, not "
                             f"{kw['grasp_part']!r}")
        return cls(**kw)

    def offset(self, kind: str, task: PSLTaskEnv | type[PSLTaskEnv] = PSLTaskEnv) -> float:
        """Height above the estimate for a `grasp` or `place` target: this run's setting, else
        the task's."""
        own = self.grasp_offset if kind == "grasp" else self.place_offset
        if own is not None:
            return float(own)
        return float(task.grasp_offset if kind == "grasp" else task.place_offset)

    def part(self, task: PSLTaskEnv | type[PSLTaskEnv] = PSLTaskEnv) -> str:
        """How the task's objects are grasped: `centre` or `handle`."""
        return str(self.grasp_part or task.grasp_part)
