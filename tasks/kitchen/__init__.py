"""D4RL's Franka kitchen on ManiSkill: the shared scene (`scene`), the paper's five
single-stage tasks (`singles`) and its multi-stage chains (`chains`)."""

from . import chains, singles  # noqa: F401  (registers the tasks)
