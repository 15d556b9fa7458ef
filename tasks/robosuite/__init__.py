"""Robosuite's tasks rebuilt from primitives on ManiSkill (NutAssembly family, Lift, ...)."""

from .door import DoorEnv
from .lift import LiftEnv
from .nut_assembly import NutAssemblyEnv, NutAssemblyRoundEnv, NutAssemblySquareEnv
from .pick_place import (
    PickPlaceBreadEnv,
    PickPlaceCanBreadEnv,
    PickPlaceCanEnv,
    PickPlaceCerealEnv,
    PickPlaceCerealMilkEnv,
    PickPlaceMilkEnv,
)

__all__ = [
    "DoorEnv",
    "LiftEnv",
    "NutAssemblyEnv",
    "NutAssemblyRoundEnv",
    "NutAssemblySquareEnv",
    "PickPlaceBreadEnv",
    "PickPlaceCanBreadEnv",
    "PickPlaceCanEnv",
    "PickPlaceCerealEnv",
    "PickPlaceCerealMilkEnv",
    "PickPlaceMilkEnv",
]
