"""MoPA-RL's Obstructed Suite rebuilt from primitives on ManiSkill, for the Panda: tasks whose
obstacles make collision-free motion planning matter."""

from .assembly import ObstructedAssemblyEnv
from .lift import ObstructedLiftEnv
from .push import ObstructedPushEnv

__all__ = ["ObstructedAssemblyEnv", "ObstructedLiftEnv", "ObstructedPushEnv"]
