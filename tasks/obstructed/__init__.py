"""MoPA-RL's Obstructed Suite rebuilt from primitives on ManiSkill, for the Panda: tasks whose
obstacles make collision-free motion planning matter."""

from .lift import ObstructedLiftEnv

__all__ = ["ObstructedLiftEnv"]
