"""Meta-World's tasks rebuilt from primitives on ManiSkill, for the Panda."""

from .bin_picking import MWBinPickingEnv

__all__ = ["MWBinPickingEnv"]
