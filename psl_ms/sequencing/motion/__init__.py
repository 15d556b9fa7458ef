"""Motion: bring the Panda's TCP to a stage's target (never mplib).

One interface, `move(targets, env_idx, held) -> MoveOutcome` (`movers`), two implementations:
`TeleportMover` (IK with the task's kinematics, set the joints; batched) and `PlannedMover`
(`Mover`: IK (`ik`), OMPL AIT* in joint space (`planner`) against the camera cloud with a sphere
model of the arm and exact FCL checks on the simulator's hulls (`robot_model`, `scene`,
`collision`), executed through ManiSkill's joint-position controller (`execute`)). Top-down TCP
poses: `poses`. Settings: `MotionConfig`, the `motion:` node of `conf/sequencer/default.yaml`.
"""

from psl_ms.sequencing.motion.config import MotionConfig
from psl_ms.sequencing.motion.movers import MoveOutcome, PlannedMover, TeleportMover

__all__ = ["MotionConfig", "MoveOutcome", "Mover", "PlanResult", "PlannedMover",
           "TeleportMover"]


def __getattr__(name: str):
    """The planning engine (FCL hulls, OMPL) loads on first use: teleport runs never need it."""
    if name in ("Mover", "PlanResult"):
        from psl_ms.sequencing.motion import mover

        return getattr(mover, name)
    raise AttributeError(name)
