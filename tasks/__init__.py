"""ManiSkill task classes for the paper's benchmarks; importing this registers them all.

These are plain ManiSkill tasks: nothing here imports the PSL pipeline.
"""

import os

os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")

from . import kitchen, metaworld, obstructed, robosuite  # noqa: E402,F401  (registers the tasks)
from .base import PSLTaskEnv  # noqa: E402
from .names import TASKS, TaskSpec, resolve, spec  # noqa: E402

__all__ = ["PSLTaskEnv", "TASKS", "TaskSpec", "resolve", "spec"]
