"""Show what the Plan module does for one task: prompt, raw reply, dropped steps, final plan.

    python -m psl_ms.plan env=NutAssembly
    python -m psl_ms.plan env=NutAssembly planner=paper
    python -m psl_ms.plan task="put the cube in the bin" objects="[cube, bin]"
    python -m psl_ms.plan task="put the mug on the shelf, then close the cabinet" \
        objects="mug, shelf, cabinet"

`task=` and `objects=` take free text: commas, quotes, brackets and `${` are the user's words,
not Hydra's syntax (this command quotes them before Hydra parses its overrides). Other Hydra
commands need the quoting spelled out: 'task="put the mug on the shelf, then close it"'.
"""

from __future__ import annotations

import re
import sys

import hydra
from omegaconf import DictConfig

from psl_ms.planning import PlanError, make_planner

FREE_TEXT = ("task", "objects")
"""Overrides whose values are the user's words: quoted for Hydra unless already quoted (and,
for objects, unless a [list])."""


def hydra_quoted(text: str) -> str:
    """`text` as a single-quoted Hydra override value that reads back as exactly `text`:
    a quote and the backslashes before it are escaped, as are trailing backslashes (the
    closing quote follows) and `${` (OmegaConf would interpolate it)."""
    text = re.sub(r"(\\*)\$\{", lambda m: m.group(1) * 2 + "\\${", text)
    text = re.sub(r"(\\*)'", lambda m: m.group(1) * 2 + "\\'", text)
    text = re.sub(r"(\\+)$", lambda m: m.group(1) * 2, text)
    return f"'{text}'"


def quote_free_text(args: list[str]) -> list[str]:
    """Command-line overrides with the free-text ones quoted, so that
    `task=put the mug on the shelf, then close the cabinet` is one string, not a sweep."""
    out = []
    for arg in args:
        key, eq, value = arg.partition("=")
        bare = key.lstrip("+")
        quoted = len(value) >= 2 and value[0] == value[-1] and value[0] in "'\""
        listed = bare == "objects" and value.startswith("[")
        if eq and bare in FREE_TEXT and value not in ("", "null") and not quoted and not listed:
            arg = f"{key}={hydra_quoted(value)}"
        out.append(arg)
    return out


def _task(cfg: DictConfig) -> tuple[str, list[str], str | None]:
    """(description, labels, benchmark task name) from env=... and/or task=... objects=..."""
    description, labels, name = None, None, None
    if cfg.env is not None:
        from psl_ms.tasks.names import spec

        entry = spec(str(cfg.env))
        description, labels, name = entry.description, list(entry.labels), entry.paper_name
    if cfg.task is not None:
        description, name = str(cfg.task), None
    if cfg.objects is not None:
        objects = cfg.objects
        labels = [str(o) for o in objects] if not isinstance(objects, str) else [
            o.strip() for o in objects.strip("[]").split(",") if o.strip()]
    if description is None or not labels:
        raise SystemExit('give env=<task> or task="<description>" objects="[label, ...]"')
    return description, labels, name


@hydra.main(config_path="conf", config_name="plan", version_base="1.3")
def main(cfg: DictConfig) -> None:
    description, labels, name = _task(cfg)
    planner = make_planner(cfg.planner)
    print(f"task: {name or '(free text)'}\nobjects: {', '.join(labels)}\n"
          f"backends: {' -> '.join(planner.chain)}"
          f"{' (cache: ' + str(planner.cache.dir) + ')' if planner.cache else ''}")
    try:
        plan = planner.plan(description, labels, task=name)
    except PlanError as e:
        print(f"\nno plan: {e}", file=sys.stderr)
        raise SystemExit(1) from e
    source = f"{plan.backend}, {plan.model}{', cached' if plan.cached else ''}"
    print(f"\n--- prompt ---\n{plan.prompt}\n\n--- raw reply ({source}, {plan.seconds:.2f} s) ---"
          f"\n{plan.raw}\n\n--- dropped steps ---")
    for step, reason in plan.dropped or [("(none)", "")]:
        print(f"{step}{': ' + reason if reason else ''}")
    print("\n--- plan ---")
    for i, step in enumerate(plan.steps, 1):
        print(f"{i}. {step}")


if __name__ == "__main__":
    sys.argv[1:] = quote_free_text(sys.argv[1:])
    main()
