"""The paper's planning prompt (Appendix F, "Overall prompt structure"), word for word."""

from __future__ import annotations

from collections.abc import Sequence

CONDITIONS: tuple[str, ...] = ("grasp", "place", "push", "open", "close", "turn")
"""Stage termination conditions; the paper holds this set constant across all tasks."""

PAPER_TEMPLATE = (
    "Stage termination conditions: ({conditions}).\n"
    "Task description: {description} Give me a simple plan to solve the task using only the "
    "stage termination conditions. Make sure the plan follows the formatting specified below and "
    "make sure to take into account object geometry. Formatting of output: a list in which each "
    "element looks like: (<object/region>, <operator>). Don't output anything else."
)


def build_prompt(description: str, conditions: Sequence[str] = CONDITIONS,
                 template: str = PAPER_TEMPLATE) -> str:
    """The prompt for one task description; `template` exists for ablations, not daily use.

    A description without final punctuation gets a full stop, as all of the paper's have.
    """
    description = description.strip()
    if description and description[-1] not in ".!?":
        description += "."
    return template.format(conditions=", ".join(conditions), description=description)
