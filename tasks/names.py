"""Task names: what `env=...` accepts, and the paper's benchmark for the planner.

A built task says what it is on its own class (`PSLTaskEnv.paper_name`, `description`,
`reference_plan`, `labels`, `aliases`); :func:`resolve` finds it in ManiSkill's registry by any
of its names, so `NutAssembly`, `RS-NutAssembly` and `NutAssembly-v1` all name the same task,
and a task registered in a file of its own is found with no change here. `TASKS`, the
paper's benchmark for the planner's evaluation, is every registered task of the paper's suites
(all 23 are built).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from .base import PSLTaskEnv

CONDITIONS = ("grasp", "place", "push", "open", "close", "turn")
PAPER_SUITES = ("robosuite", "metaworld", "kitchen", "obstructed")


@dataclass(frozen=True)
class TaskSpec:
    paper_name: str
    env_id: str
    suite: str
    description: str
    plan: tuple[tuple[str, str], ...]
    labels: tuple[str, ...]
    """Text labels of the scene: what a plan may name (its regions plus other scene objects)."""
    aliases: tuple[str, ...] = ()
    reply: str | None = None
    """GPT-4's reply as the paper typesets it (`PSLTaskEnv.paper_reply`)."""

    @property
    def short_name(self) -> str:
        return self.env_id.removesuffix("-v1")

    @classmethod
    def of(cls, task: type[PSLTaskEnv]) -> TaskSpec:
        """The entry of a built task, read off its class."""
        return cls(task.paper_name, task.spec_id(), task.suite, task.description,
                   tuple(tuple(s) for s in task.reference_plan), tuple(task.labels),
                   tuple(task.aliases), task.paper_reply)


def registered() -> dict[str, type[PSLTaskEnv]]:
    """Every PSL task in ManiSkill's registry (id → class), the paper's and any other."""
    from mani_skill.utils.registration import REGISTERED_ENVS

    return {env_id: entry.cls for env_id, entry in REGISTERED_ENVS.items()
            if isinstance(entry.cls, type) and issubclass(entry.cls, PSLTaskEnv)}


def registered_ids() -> list[str]:
    """Ids of the PSL tasks in ManiSkill's registry."""
    return list(registered())


def _key(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower().removesuffix("-v1"))


def _names(entry: TaskSpec) -> tuple[str, ...]:
    return (entry.paper_name, entry.env_id, entry.short_name, *entry.aliases)


def _paper_tasks() -> tuple[TaskSpec, ...]:
    built = [TaskSpec.of(cls) for cls in registered().values() if cls.suite in PAPER_SUITES]
    return tuple(sorted(built, key=lambda s: PAPER_SUITES.index(s.suite)))


TASKS: tuple[TaskSpec, ...] = _paper_tasks()
"""The paper's benchmark, in its suites' order."""


def _lookup(name: str) -> TaskSpec | None:
    key = _key(name)
    for cls in registered().values():
        entry = TaskSpec.of(cls)
        if key in {_key(n) for n in _names(entry)}:
            return entry
    return None


def spec(name: str) -> TaskSpec:
    """The entry for any of a task's names."""
    entry = _lookup(name)
    if entry is None:
        raise KeyError(f"unknown task {name!r}; benchmark tasks: "
                       f"{', '.join(s.paper_name for s in TASKS)}")
    return entry


def resolve(name: str) -> str:
    """Registry id for `env=...`; raises a ValueError listing the PSL tasks that exist."""
    entry = _lookup(name)
    if entry is not None:
        return entry.env_id
    raise ValueError(f"unknown env {name!r}; PSL tasks: "
                     + ", ".join(f"{i.removesuffix('-v1')} ({cls.paper_name})"
                                 for i, cls in registered().items()))
