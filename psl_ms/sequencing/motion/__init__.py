"""Motion: move the Panda to a stage's target from the camera point cloud (never mplib).

`Mover` is the entry point: IK for the target (`ik`), OMPL AIT* in joint space (`planner`)
against the cloud with a sphere model of the arm and exact FCL checks on the simulator's hulls
(`robot_model`, `scene`, `collision`), then execution through ManiSkill's joint-position
controller or a teleport (`execute`). Settings: `MotionConfig`, the `motion:` node of
`conf/sequencer/default.yaml`.
"""

from psl_ms.sequencing.motion.config import MotionConfig
from psl_ms.sequencing.motion.mover import MoveOutcome, Mover

__all__ = ["MotionConfig", "MoveOutcome", "Mover"]
