"""The GPT-4 replies the paper publishes in Appendix F, replayed as recorded. Each task keeps its
own (`PSLTaskEnv.paper_reply`).

The text is as the paper typesets it: LaTeX turns ``x" into “x” and a lone " into ”, so quotes
are curly and sometimes mismatched (“red can’), and the pick-place replies end in `)])`. Replaying
the text, not the plan, runs the parser and filter on what GPT-4 really produced.
"""

from __future__ import annotations

import re

from ..base import BackendUnavailable, PlanRequest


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

        entry = None
        if request.task:
            try:
                entry = spec(request.task)
            except KeyError:
                entry = None
        if entry is None:
            wanted = _words(request.description)
            entry = next((s for s in TASKS if _words(s.description) == wanted), None)
        if entry is None or entry.reply is None:
            raise BackendUnavailable(
                f"the paper records no reply for task {request.task!r} / description "
                f"{request.description!r}; it covers: "
                f"{', '.join(s.paper_name for s in TASKS if s.reply)}")
        return entry.reply
