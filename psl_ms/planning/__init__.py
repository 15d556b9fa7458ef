"""Plan: an LLM turns a task description into stages (region, termination condition).

`make_planner(cfg.planner).plan(description, labels)` returns a filtered :class:`Plan`; see
prompt (the paper's words), parser (tolerant parsing + hallucination filter), backends
(openai / local / paper) and cache.
"""

from .base import BackendUnavailable, EmptyPlanError, Plan, PlanError, PlanRequest, Step
from .cache import PlanCache
from .parser import LabelMatcher, filter_steps, normalize_label, parse_reply
from .planner import Planner, PlannerConfig, make_planner, planner_config
from .prompt import CONDITIONS, PAPER_TEMPLATE, build_prompt

__all__ = [
    "CONDITIONS", "PAPER_TEMPLATE", "BackendUnavailable", "EmptyPlanError", "LabelMatcher",
    "Plan", "PlanCache", "PlanError", "PlanRequest", "Planner", "PlannerConfig", "Step",
    "build_prompt", "filter_steps", "make_planner", "normalize_label", "parse_reply",
    "planner_config",
]
