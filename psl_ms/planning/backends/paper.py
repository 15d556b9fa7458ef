"""The GPT-4 replies the paper publishes in Appendix F, replayed as recorded.

The text is as the paper typesets it: LaTeX turns ``x" into “x” and a lone " into ”, so quotes
are curly and sometimes mismatched (“red can’), and the pick-place replies end in `)])`. Replaying
the text, not the plan, runs the parser and filter on what GPT-4 really produced.
"""

from __future__ import annotations

import re

from ..base import BackendUnavailable, PlanRequest

REPLIES: dict[str, str] = {
    "RS-PickPlaceCan": "[(“can”, “grasp”), (“bin 1”, “place”)])",
    "RS-PickPlaceCereal": "[(“cereal”, “grasp”), (“bin 3”, “place”)])",
    "RS-PickPlaceMilk": "[(“milk”, “grasp”), (“bin 2”, “place”)])",
    "RS-PickPlaceBread": "[(“bread slice”, “grasp”), (“bin 4”, ”place”)])",
    "RS-PickPlaceCanBread":
        "[(“can”, “grasp”), (“bin 1”, “place”), (“bread slice”, ”grasp”), (“bin 4”, ”place”)])",
    "RS-PickPlaceCerealMilk":
        "[(“cereal”, “grasp”), (“bin 3”, “place”), (“milk”, “grasp”), (“bin 2”, “place”)])",
    "RS-NutAssembly":
        "[(“silver nut”, “grasp”), (“silver peg”, “place”),(“gold nut”, “grasp”), "
        "(“gold peg”, “place”)]",
    "RS-NutAssemblySquare": "[(“gold nut”, “grasp”), (“gold peg”, “place”)]",
    "RS-NutAssemblyRound": "[(“silver nut”, “grasp”), (“silver peg”, “place”)]",
    "RS-Lift": "[(“red cube”, ”grasp”)]",
    "RS-Door": "[(“door handle”, “grasp”)]",
    "MW-Assembly": "[(“green wrench”, “grasp”), (“maroon peg”, “place”)]",
    "MW-Disassemble": "[(“green wrench”, “grasp”)]",
    "MW-Hammer": "[(“red hammer”, “grasp”), (“nail”, “push”)]",
    "MW-Bin-Picking": "[(“cube in red bin”, “grasp”), (“blue bin”, “place”)]",
    "K-Microwave": "[(“microwave door handle”, “open”)]",
    "K-Slide": "[(“rightmost vertical bar”, “open”)]",
    "K-Light": "[(“knob”, “turn”)]",
    "K-Burner": "[(“top left burner with the red tip”, “turn”)]",
    "K-Kettle": "[(“kettle”, “push”)]",
    "OS-Lift": "[(“red can’, “grasp”)]",
    "OS-Assembly": "[(“empty hole’, “place”)]",
    "OS-Push": "[(“red block”, “grasp”)]",
}


def _words(text: str) -> str:
    return " ".join(re.findall(r"[a-z0-9]+", text.lower()))


class PaperBackend:
    """Answers only the benchmark tasks, by task name or by the paper's exact description."""

    name = "paper"
    model = "gpt-4 (Appendix F)"
    cacheable = False

    def cache_extra(self, request: PlanRequest) -> str:
        return ""

    def complete(self, request: PlanRequest) -> str:
        from psl_ms.tasks.names import TASKS, spec

        paper_name = None
        if request.task:
            try:
                paper_name = spec(request.task).paper_name
            except KeyError:
                paper_name = None
        if paper_name is None:
            wanted = _words(request.description)
            paper_name = next((s.paper_name for s in TASKS if _words(s.description) == wanted),
                              None)
        if paper_name is None or paper_name not in REPLIES:
            raise BackendUnavailable(
                f"the paper records no reply for task {request.task!r} / description "
                f"{request.description!r}; it covers: {', '.join(REPLIES)}")
        return REPLIES[paper_name]
