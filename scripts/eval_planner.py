"""Exact-match accuracy of each reachable planner backend on every benchmark task description.

The reference is the paper's GPT-4 plan for each task (Appendix F, all suites, built or not).
Backends: `paper` (the recorded replies, a check of parser + filter), `local` (the embedded
SmolLM2), `openai` when an endpoint is configured (--base-url / OPENAI_BASE_URL / OPENAI_API_KEY).
For `local` it also scores five held-out sets (--no-held-out skips them): the few-shot pool of
worked examples, each answered with itself left out of the pool; FRESH, free text written after
the few-shot settings were chosen (the fine-tuning's development set); INDEPENDENT, _2 and _3,
40 cases each, each written by a different agent that never saw the planner, its examples, its
training tasks or the other sets (`planner_cases.py` says which guided what; _3, which no
choosing rule or generator change used, is the figure for new text).
Beside exact matches it counts the plans that PSLEnv runs exactly like the reference
(`psl_ms.env.runs_alike`: they differ at most in the last stage's condition, which ends nothing).
`--envs` also scores registered tasks the benchmark leaves out (the kitchen chains, which
Appendix F gives no reply for) against their own reference plans. Plans are fresh calls unless
--cache. Ends with one JSON line of the figures.

    python scripts/eval_planner.py
    python scripts/eval_planner.py --backends local --set local.adapter=null \
        --set local.shots=3 --set local.calibration=0.5   # the base model, few-shot
    python scripts/eval_planner.py --backends local --no-held-out --tasks K-Kettle \
        --envs KitchenMS3 KitchenMS4 KitchenMS5 KitchenMS7 KitchenMS10
    python scripts/eval_planner.py --backends openai --base-url http://127.0.0.1:11434/v1 \
        --model llama3.1
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import time

from omegaconf import OmegaConf
from planner_cases import FRESH, INDEPENDENT, INDEPENDENT_2, INDEPENDENT_3

from psl_ms.env import runs_alike
from psl_ms.planning import BackendUnavailable, PlanError, make_planner
from psl_ms.planning.backends.openai_api import is_configured
from psl_ms.planning.planner import planner_config
from psl_ms.tasks import resolve
from psl_ms.tasks.names import TASKS, registered


def _args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--backends", nargs="+", default=["paper", "local", "openai"],
                   choices=["paper", "local", "openai"])
    p.add_argument("--base-url", default=None, help="OpenAI-compatible endpoint")
    p.add_argument("--model", default=None, help="model name at that endpoint")
    p.add_argument("--api-key-env", default=None, help="env var holding the key")
    p.add_argument("--tasks", nargs="*", default=None, help="paper names (default: all)")
    p.add_argument("--envs", nargs="*", default=[], metavar="ID",
                   help="registered task ids outside the benchmark (the kitchen chains) also "
                        "scored against their reference plans, by every backend but paper")
    p.add_argument("--cache", action="store_true", help="use the plan cache (default: off)")
    p.add_argument("--no-held-out", dest="held_out", action="store_false",
                   help="local: skip the held-out sets (pool left one out, FRESH, INDEPENDENT*)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="planner config override, repeatable: --set local.max_steps=4")
    return p.parse_args()


def _config(backend: str, args: argparse.Namespace) -> dict:
    cfg = OmegaConf.merge(
        {"backend": backend, "cache": {"enabled": args.cache}},
        {"openai": {k: v for k, v in (("base_url", args.base_url), ("model", args.model),
                                      ("api_key_env", args.api_key_env)) if v is not None}},
        OmegaConf.from_dotlist(args.overrides))
    return OmegaConf.to_container(cfg)


def _reachable(backend: str, cfg: dict) -> str | None:
    """Why a backend cannot run here, or None."""
    if backend == "openai" and not is_configured(planner_config(cfg).openai):
        return "no endpoint configured (--base-url, OPENAI_BASE_URL or OPENAI_API_KEY)"
    try:
        make_planner(cfg).backends()
    except BackendUnavailable as e:
        return str(e)
    return None


def _load_seconds(cfg: dict) -> float:
    """Model load time of the local backend, measured apart from the per-plan figures."""
    from psl_ms.planning.backends.local_llm import find_adapter, find_gguf, load

    local = planner_config(cfg).local
    t0 = time.perf_counter()
    load(find_gguf(local.gguf), local.device, find_adapter(local.adapter))
    return time.perf_counter() - t0


def _attempt(planner, description: str, labels, task: str | None = None) -> tuple[tuple, str]:
    """(the plan's steps, its raw reply) from one call; ((), the error) when planning fails."""
    try:
        plan = planner.plan(description, labels, task=task)
    except PlanError as e:
        return (), f"{type(e).__name__}: {e}"
    return plan.as_tuples(), plan.raw


def _verdict(got: tuple, want: tuple) -> str:
    """'ok' for an exact match, 'alike' for a plan PSLEnv runs the same way, else 'MISS'."""
    return "ok" if got == want else "alike" if runs_alike(got, want) else "MISS"


def _score(planner_for, cases, tag: str) -> dict:
    """Exact matches (and plans that run alike) on (description, labels, expected plan) cases;
    `planner_for(description)` gives the planner that answers it."""
    correct, alike, misses = 0, 0, []
    for description, labels, want in cases:
        got, _ = _attempt(planner_for(description), description, labels)
        verdict = _verdict(got, want)
        correct += verdict == "ok"
        alike += verdict != "MISS"
        print(f"  {verdict:5s} {tag} {description[:48]:48s} {list(got)}", flush=True)
        if verdict != "ok":
            misses.append(description)
    return {"correct": correct, "runs_alike": alike, "total": len(cases), "missed": misses}


def held_out(cfg: dict) -> dict:
    """Local planner on its few-shot pool, each example planned with the others as the pool
    (with no shots: 19 more unseen cases), on FRESH and on the three INDEPENDENT sets."""
    from psl_ms.planning.backends.local_llm import EXAMPLES
    from psl_ms.planning.parser import parse_reply

    pool = [list(e) for e in planner_config(cfg).local.examples or EXAMPLES]

    def without(description: str):
        others = [e for e in pool if e[0] != description]
        return make_planner(OmegaConf.to_container(OmegaConf.merge(
            cfg, {"local": {"examples": others}})))

    cases = [(d, tuple(o.strip() for o in objects.split(",")), tuple(parse_reply(reply)))
             for d, objects, reply in pool]
    planner = make_planner(cfg)
    sets = (("fresh", FRESH, "fresh"), ("independent", INDEPENDENT, "indep"),
            ("independent_2", INDEPENDENT_2, "ind-2"), ("independent_3", INDEPENDENT_3, "ind-3"))
    return {"pool": _score(without, cases, "pool ")} | {
        name: _score(lambda _: planner, held, tag) for name, held, tag in sets}


def registered_tasks(planner, env_ids) -> dict:
    """The planner on registered tasks' own descriptions and labels, against each task's
    `reference_plan`: for tasks Appendix F gives no GPT-4 reply for (the kitchen chains)."""
    found = registered()
    cases = [(found[e].description, tuple(found[e].labels), tuple(found[e].reference_plan))
             for e in map(resolve, env_ids)]
    return _score(lambda _: planner, cases, "env  ")


def evaluate(backend: str, cfg: dict, tasks) -> dict:
    planner = make_planner(cfg)
    result: dict = {"model": planner.backends()[0].model}
    if backend == "local":
        result["load_s"] = round(_load_seconds(cfg), 2)
    correct, alike, seconds, misses = 0, 0, [], []
    for task in tasks:
        t0 = time.perf_counter()
        got, note = _attempt(planner, task.description, task.labels, task=task.paper_name)
        seconds.append(time.perf_counter() - t0)
        verdict = _verdict(got, task.plan)
        correct += verdict == "ok"
        alike += verdict != "MISS"
        print(f"  {verdict:5s} {seconds[-1]:6.2f}s {task.paper_name:24s} {list(got)}", flush=True)
        if verdict != "ok":
            misses.append({"task": task.paper_name, "got": [list(s) for s in got],
                           "expected": [list(s) for s in task.plan],
                           "runs_alike": verdict == "alike", "raw": note[:300]})
    result.update(correct=correct, runs_alike=alike, total=len(tasks),
                  accuracy=round(correct / len(tasks), 4),
                  seconds_per_plan=round(statistics.mean(seconds), 3),
                  seconds_max=round(max(seconds), 3), misses=misses)
    return result


def main() -> None:
    logging.basicConfig(level=logging.ERROR)  # dropped steps show in the misses, not as noise
    args = _args()
    tasks = [t for t in TASKS if args.tasks is None or t.paper_name in args.tasks]
    results, skipped = {}, {}
    for backend in dict.fromkeys(args.backends):
        cfg = _config(backend, args)
        why = _reachable(backend, cfg)
        if why is not None:
            print(f"{backend}: skipped ({why})")
            skipped[backend] = why
            continue
        print(f"{backend}:")
        results[backend] = evaluate(backend, cfg, tasks)
        r = results[backend]
        print(f"{backend}: {r['correct']}/{r['total']} exact, {r['runs_alike']} run alike, "
              f"{r['seconds_per_plan']:.2f} s/plan")
        if args.envs and backend != "paper":  # paper: Appendix F has no reply for them
            r["envs"] = registered_tasks(make_planner(cfg), args.envs)
            print(f"{backend} registered tasks: {r['envs']['correct']}/{r['envs']['total']} "
                  f"exact, {r['envs']['runs_alike']} run alike")
        if backend == "local" and args.held_out:
            r["held_out"] = held_out(cfg)
            h = r["held_out"]
            print("local held-out (exact, run alike): " + ", ".join(
                f"{name} {h[name]['correct']}/{h[name]['runs_alike']}/{h[name]['total']}"
                for name in h))
    summary = {b: {k: v for k, v in r.items() if k != "misses"} | {
        "missed": [m["task"] for m in r["misses"]]} for b, r in results.items()}
    print(json.dumps({"tasks": len(tasks), "overrides": args.overrides, "backends": summary,
                      "skipped": skipped}))


if __name__ == "__main__":
    main()
