"""Shared geometry for the Meta-World tasks.

Meta-World measures its scene from the Sawyer's base with x to the robot's right and y forward
(objects sit about 0.6-0.85 m ahead); ManiSkill's table scene puts the Panda's base at
x = -0.615 facing +x, so +y is the robot's left. `from_metaworld` maps a Meta-World (x, y) to
the same place relative to the Panda's base.
"""

from __future__ import annotations

ROBOT_BASE_X = -0.615


def from_metaworld(x: float, y: float) -> tuple[float, float]:
    """A Meta-World (x right, y forward) point relative to the robot base, in ManiSkill's
    frame (x forward, y left)."""
    return ROBOT_BASE_X + y, -x
