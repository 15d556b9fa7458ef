"""The local planner's synthetic training tasks: well-formed, decodable, free of the benchmark."""

from __future__ import annotations

import json
import re
from collections import Counter

import pytest

from psl_ms.planning.backends.local_llm import BUNDLED_ADAPTER, LocalConfig, PlanGrammar
from psl_ms.planning.base import PlanRequest
from psl_ms.planning.finetune import DEV_TASKS
from psl_ms.planning.prompt import CONDITIONS
from psl_ms.planning.synthetic import FAMILIES, _Draw, example, examples
from psl_ms.tasks.names import TASKS

BENCHMARK_NOUNS = ("nut", "peg", "can", "milk", "cereal", "bread", "bin", "cube", "wrench",
                   "hammer", "nail", "microwave", "kettle", "burner")
"""Object nouns only the benchmark uses; the generic ones (door, knob, block) may appear."""


@pytest.fixture(scope="module")
def data():
    """Every task the shipped adapter saw (its dev tasks, then its training tasks)."""
    record = json.loads((BUNDLED_ADAPTER / "training.json").read_text())
    return list(examples(record["examples_seen"] + DEV_TASKS, seed=record["seed"]))


def test_same_seed_same_tasks() -> None:
    first = list(examples(50, seed=0))
    assert list(examples(50, seed=0)) == first
    assert list(examples(50, seed=1)) != first


def test_plans_name_scene_labels_and_known_conditions(data) -> None:
    for e in data:
        assert len(set(e.labels)) == len(e.labels), e
        assert {r for r, _ in e.plan} <= set(e.labels), e
        assert {c for _, c in e.plan} <= set(CONDITIONS), e
        assert not any(ch in label for label in e.labels for ch in "\"()[]\n"), e
        assert e.reply.startswith('[("') and e.reply.endswith('")]')


def test_every_plan_is_one_the_constrained_decoder_can_write(data) -> None:
    """Training on a plan the grammar forbids would teach what decoding can never emit."""
    for e in data:
        grammar = PlanGrammar(LocalConfig(), PlanRequest("p", e.description, e.labels, CONDITIONS))
        assert grammar.writes(e.plan), e


def test_no_benchmark_label_object_or_description(data) -> None:
    labels = {label for t in TASKS for label in t.labels}
    descriptions = {t.description.lower().rstrip(".") for t in TASKS}
    nouns = re.compile(r"\b(" + "|".join(BENCHMARK_NOUNS) + r")s?\b")
    for e in data:
        assert not labels & set(e.labels), e
        assert e.description.lower().rstrip(".") not in descriptions, e
        assert not nouns.search(e.description.lower()), e
        assert not any(nouns.search(label) for label in e.labels), e


def test_every_family_and_condition_is_drawn(data) -> None:
    import random

    rng = random.Random(0)
    for family, _ in FAMILIES:  # each family alone, many times: none runs out of choices
        for _ in range(300):
            text, plan = family(_Draw(rng))
            assert text and plan
    counts = Counter(c for e in data for _, c in e.plan)
    assert set(counts) == set(CONDITIONS)
    lengths = Counter(len(e.plan) for e in data)
    assert {1, 2, 4, 6} <= set(lengths)
    assert example(random.Random(5)) == example(random.Random(5))
