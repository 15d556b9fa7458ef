"""Meta-World's tasks rebuilt from primitives on ManiSkill, for the Panda."""

from .assembly import MWAssemblyEnv, MWDisassembleEnv
from .bin_picking import MWBinPickingEnv
from .hammer import MWHammerEnv

__all__ = ["MWAssemblyEnv", "MWDisassembleEnv", "MWBinPickingEnv", "MWHammerEnv"]
