"""Robosuite's tasks rebuilt from primitives on ManiSkill (NutAssembly family, Lift, ...)."""

from .lift import LiftEnv
from .nut_assembly import NutAssemblyEnv, NutAssemblyRoundEnv, NutAssemblySquareEnv

__all__ = ["LiftEnv", "NutAssemblyEnv", "NutAssemblyRoundEnv", "NutAssemblySquareEnv"]
