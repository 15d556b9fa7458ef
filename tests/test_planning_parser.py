"""The tolerant parser and the hallucination filter on reply shapes real models produce."""

from __future__ import annotations

import logging

import pytest

from psl_ms.planning import (
    CONDITIONS,
    EmptyPlanError,
    PlanRequest,
    Step,
    build_prompt,
    filter_steps,
    normalize_label,
    parse_reply,
)
from psl_ms.planning.planner import Planner, planner_config

NUTS = ("silver nut", "silver peg", "gold nut", "gold peg")
BINS = ("can", "bread slice", "bin 1", "bin 2", "bin 3", "bin 4")
NUT_PLAN = (("silver nut", "grasp"), ("silver peg", "place"))
CAN_PLAN = (("can", "grasp"), ("bin 1", "place"))

# (reply, scene labels, expected plan after filtering)
REPLIES = [
    pytest.param("[(“silver nut”, “grasp”), (“silver peg”, “place”),(“gold nut”, “grasp”), "
                 "(“gold peg”, “place”)]", NUTS,
                 NUT_PLAN + (("gold nut", "grasp"), ("gold peg", "place")), id="paper-curly"),
    pytest.param("[(“can”, “grasp”), (“bin 1”, ”place”)])", BINS, CAN_PLAN,
                 id="paper-trailing-paren"),
    pytest.param("[(“red can’, “grasp”)]", ("red can", "wooden bin"), (("red can", "grasp"),),
                 id="paper-mismatched-quotes"),
    pytest.param('[("silver nut", "grasp"), ("silver peg", "place")]', NUTS, NUT_PLAN,
                 id="python-double"),
    pytest.param("[('silver nut', 'grasp'), ('silver peg', 'place')]", NUTS, NUT_PLAN,
                 id="python-single"),
    pytest.param('[["silver nut", "grasp"], ["silver peg", "place"]]', NUTS, NUT_PLAN,
                 id="json-lists"),
    pytest.param("Sure! Here is a simple plan:\n```python\n[('silver nut', 'grasp'),\n"
                 " ('silver peg', 'place')]\n```\nThis grasps the nut (first) and places it.",
                 NUTS, NUT_PLAN, id="fence-prose-around"),
    pytest.param('```json\n[{"object": "silver nut", "condition": "grasp"},\n'
                 ' {"object": "silver peg", "condition": "place"}]\n```', NUTS, NUT_PLAN,
                 id="json-objects-fenced"),
    pytest.param('{"plan": [{"region": "can", "operator": "grasp"}, '
                 '{"region": "bin 1", "operator": "place"}]}', BINS, CAN_PLAN,
                 id="json-wrapper-dict"),
    pytest.param('{"silver nut": "grasp", "silver peg": "place"}', NUTS, NUT_PLAN,
                 id="dict-mapping"),
    pytest.param('[("silver nut", "grasp",), ("silver peg", "place"),]', NUTS, NUT_PLAN,
                 id="trailing-commas"),
    pytest.param("[(silver nut, grasp), (silver peg, place)]", NUTS, NUT_PLAN, id="unquoted"),
    pytest.param('1. ("silver nut", "grasp")\n2. ("silver peg", "place")', NUTS, NUT_PLAN,
                 id="numbered-tuples"),
    pytest.param('(("can", "grasp"), ("bin 1", "place"))', BINS, CAN_PLAN, id="tuple-of-tuples"),
    pytest.param('[("can", "grasp"),  # pick it up\n ("bin 1", "place")  # drop it\n]', BINS,
                 CAN_PLAN, id="python-comments"),
    pytest.param("- grasp: silver nut\n- place: silver peg", NUTS, NUT_PLAN, id="bullets-colon"),
    pytest.param("Step 1: Grasp the silver nut.\nStep 2: Place it onto the silver peg.", NUTS,
                 NUT_PLAN, id="prose-steps"),
    pytest.param('[("The Silver Nut", "GRASP"), ("the silver pegs", "Place")]', NUTS, NUT_PLAN,
                 id="case-articles-plural"),
    pytest.param('[("can", "grasp"), ("bin one", "place"), ("Bin_2", "push"), ("bin3", "open")]',
                 BINS, CAN_PLAN + (("bin 2", "push"), ("bin 3", "open")), id="bin-numbers"),
    pytest.param('[("grasp", "can"), ("place", "bin 1")]', BINS, CAN_PLAN, id="reversed-pairs"),
    pytest.param('[("can", "grasping"), ("bin 1", "placed")]', BINS, CAN_PLAN,
                 id="inflected-conditions"),
    pytest.param('[("can", "grasp"), ("bin 1", "place"', BINS, CAN_PLAN, id="truncated"),
    pytest.param("Plan: [(``can'', ``grasp''), (``bin 1'', ``place'')]", BINS, CAN_PLAN,
                 id="latex-quotes"),
    pytest.param("[（“can”，“grasp”），（“bin 1”，“place”）]", BINS, CAN_PLAN, id="fullwidth"),
    pytest.param('`[("can", "grasp"), ("bin 1", "place")]` is the plan.', BINS, CAN_PLAN,
                 id="inline-code"),
    pytest.param('[("robot\'s gripper", "grasp"), ("can", "grasp")]', BINS, (("can", "grasp"),),
                 id="apostrophe-inside"),
    pytest.param('[("can", "grasp"), ("shelf", "place"), ("bin 1", "place")]', BINS, CAN_PLAN,
                 id="hallucinated-object"),
    pytest.param('[("can", "pick up"), ("can", "grasp"), ("bin 1", "drop"), ("bin 1", "place")]',
                 BINS, CAN_PLAN, id="hallucinated-condition"),
    pytest.param("[\n  (\n    'silver nut',\n    'grasp'\n  ),\n  (\n    'silver peg',\n"
                 "    'place'\n  )\n]", NUTS, NUT_PLAN, id="multiline-indented"),
]


@pytest.mark.parametrize("reply, labels, expected", REPLIES)
def test_reply_shapes(reply: str, labels: tuple[str, ...], expected: tuple) -> None:
    steps, _ = filter_steps(parse_reply(reply), labels, CONDITIONS)
    assert tuple(s.as_tuple() for s in steps) == expected


def test_table_is_large_enough() -> None:
    assert len(REPLIES) >= 20


def test_parser_never_evaluates() -> None:
    hostile = '[(__import__("os").system("touch /tmp/psl_pwned"), "grasp")]'
    pairs = parse_reply(hostile)
    assert all(isinstance(a, str) and isinstance(b, str) for a, b in pairs)
    assert filter_steps(pairs, NUTS, CONDITIONS)[0] == []


def test_garbage_parses_to_nothing() -> None:
    assert parse_reply("I'm sorry, I can't help with that.") == []
    assert parse_reply("") == []


def test_dropped_steps_are_logged_with_reasons(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING, logger="psl_ms.planning.parser"):
        steps, dropped = filter_steps([("can", "grasp"), ("shelf", "place"), ("can", "lick")],
                                      BINS, CONDITIONS)
    assert steps == [Step("can", "grasp")]
    assert [d[0] for d in dropped] == ["('shelf', 'place')", "('can', 'lick')"]
    assert "matches no scene label" in dropped[0][1]
    assert "not one of grasp" in dropped[1][1]
    assert "shelf" in caplog.text and "lick" in caplog.text


@pytest.mark.parametrize("a, b", [
    ("bin one", "bin 1"), ("Bin_1", "bin 1"), ("bin1", "bin 1"), ("the gold pegs", "gold peg"),
    ("A Red Cube", "red cube"), ("boxes", "box"), ("top-left burner", "top left burner"),
])
def test_labels_that_agree(a: str, b: str) -> None:
    assert normalize_label(a) == normalize_label(b)


@pytest.mark.parametrize("a, b", [("bin 1", "bin 2"), ("gold peg", "silver peg"),
                                  ("red bin", "cube in red bin"), ("nut", "silver nut")])
def test_labels_that_differ(a: str, b: str) -> None:
    assert normalize_label(a) != normalize_label(b)


def test_label_normalised_to_scene_spelling() -> None:
    steps, _ = filter_steps([("The Top Left Burner with the red tip", "Turn")],
                            ("top left burner with the red tip",), CONDITIONS)
    assert steps == [Step("top left burner with the red tip", "turn")]


def test_prompt_is_the_papers() -> None:
    expected = (
        "Stage termination conditions: (grasp, place, push, open, close, turn).\n"
        "Task description: The gold nut goes on the gold peg. Give me a simple plan to solve the "
        "task using only the stage termination conditions. Make sure the plan follows the "
        "formatting specified below and make sure to take into account object geometry. "
        "Formatting of output: a list in which each element looks like: (<object/region>, "
        "<operator>). Don't output anything else.")
    assert build_prompt("The gold nut goes on the gold peg.") == expected
    assert "Task description: put the cube in the bin. Give me" in build_prompt(
        "put the cube in the bin")


def test_conditions_match_task_catalog() -> None:
    from psl_ms.tasks.names import CONDITIONS as catalog

    assert tuple(CONDITIONS) == tuple(catalog)


class _Scripted:
    """A backend that replies with fixed text and counts its calls."""

    name, model, cacheable = "scripted", "script-1", True

    def __init__(self, reply: str):
        self.reply, self.calls = reply, 0

    def cache_extra(self, request: PlanRequest) -> str:
        return ""

    def complete(self, request: PlanRequest) -> str:
        self.calls += 1
        return self.reply


def test_empty_plan_error_quotes_raw_reply(tmp_path) -> None:
    raw = '[("teleporter", "grasp"), ("can", "levitate")]'
    planner = Planner(planner_config({"cache": {"dir": str(tmp_path)}}), [_Scripted(raw)])
    with pytest.raises(EmptyPlanError) as err:
        planner.plan("can goes into bin 1.", BINS)
    assert raw in str(err.value) and "teleporter" in str(err.value)
    assert err.value.raw == raw and len(err.value.dropped) == 2
    assert not list(tmp_path.iterdir()), "a reply without a plan must not be cached"


def test_plan_result_fields(tmp_path) -> None:
    backend = _Scripted("Here you go: [('can', 'grasp'), ('shelf', 'place'), ('bin 1', 'place')]")
    planner = Planner(planner_config({"cache": {"dir": str(tmp_path)}}), [backend])
    plan = planner.plan("can goes into bin 1.", BINS)
    assert plan.steps == [Step("can", "grasp"), Step("bin 1", "place")]
    assert plan.backend == "scripted" and plan.model == "script-1" and not plan.cached
    assert plan.prompt == build_prompt("can goes into bin 1.")
    assert plan.raw == backend.reply and len(plan.dropped) == 1 and plan.seconds >= 0
    again = planner.plan("can goes into bin 1.", BINS)
    assert again.cached and again.steps == plan.steps and backend.calls == 1
