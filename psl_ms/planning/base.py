"""What a planner hands the rest of the system: steps, the plan with its provenance, and errors."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Step:
    """One stage: the region to reach (a scene label) and the condition that ends the stage."""

    region: str
    condition: str

    def as_tuple(self) -> tuple[str, str]:
        return (self.region, self.condition)

    def __str__(self) -> str:
        return f'("{self.region}", "{self.condition}")'


@dataclass
class Plan:
    """A filtered plan plus everything needed to audit it (prompt, raw reply, what was dropped)."""

    steps: list[Step]
    raw: str
    prompt: str
    dropped: list[tuple[str, str]] = field(default_factory=list)
    """(raw step, reason) for every step the hallucination filter removed."""
    backend: str = ""
    model: str = ""
    seconds: float = 0.0
    cached: bool = False

    def as_tuples(self) -> tuple[tuple[str, str], ...]:
        return tuple(s.as_tuple() for s in self.steps)

    def __iter__(self) -> Iterator[Step]:
        return iter(self.steps)

    def __len__(self) -> int:
        return len(self.steps)

    def __getitem__(self, i: int) -> Step:
        return self.steps[i]


@dataclass(frozen=True)
class PlanRequest:
    """What a backend may use: the prompt always, the scene vocabulary for constrained decoding."""

    prompt: str
    description: str
    labels: tuple[str, ...]
    conditions: tuple[str, ...]
    task: str | None = None


class PlanError(RuntimeError):
    """Base class of planning failures."""


class EmptyPlanError(PlanError):
    """The reply held no usable step once hallucinations were removed."""

    def __init__(self, raw: str, dropped: Sequence[tuple[str, str]], backend: str = ""):
        self.raw = raw
        self.dropped = list(dropped)
        self.backend = backend
        why = "; ".join(f"{step} ({reason})" for step, reason in self.dropped) or "no step parsed"
        source = f" from backend {backend!r}" if backend else ""
        super().__init__(f"empty plan{source} after filtering: {why}. Raw reply: {raw!r}")


class BackendUnavailable(PlanError):
    """A backend that cannot answer here (not configured, not installed, unreachable)."""
