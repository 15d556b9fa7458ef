"""The paper's planning prompt (Appendix F, "Overall prompt structure"), word for word."""

from __future__ import annotations

import re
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


_LIST_SEP = re.compile(r"\s*[,;]\s*")
_LEAD = re.compile(r"^(?:(?:and\s+)?(?:then|finally)|and)\s+", re.IGNORECASE)


def listed_clauses(description: str, at_least: int = 3, min_words: int = 3) -> list[str]:
    """The clauses of a description that lists its steps ("a, b, then c"), or [] if it does not.

    A list is at least `at_least` pieces between commas or semicolons, the last led by "then",
    "and" or "finally", and every piece, with that lead word dropped, an instruction of its own
    (`min_words` words or more). So "pull the door open, move the kettle, then turn the knob"
    is a list, while "move the leg, which is in your hand, into the hole" (no lead word) and
    "load the glasses: small first, then medium, then large" (pieces too short to stand alone)
    are not.
    """
    raw = _LIST_SEP.split(description.strip().rstrip(".!?").strip())
    pieces = [_LEAD.sub("", piece) for piece in raw]
    if len(raw) < max(at_least, 2) or not _LEAD.match(raw[-1]):
        return []
    if any(len(piece.split()) < min_words for piece in pieces):
        return []
    return pieces
