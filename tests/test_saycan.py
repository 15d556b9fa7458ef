"""The SayCan baseline's primitives, on the simulator's poses with teleported Seq moves (no
rendering): the kitchen's push and turns solve K-MS-3, stages without a skill are reported."""

from __future__ import annotations

import math

import pytest

from psl_ms.saycan import SayCan

SIM = {"estimates": "sim", "motion": {"mode": "teleport"}}


@pytest.fixture(scope="module")
def ms3():
    baseline = SayCan("KitchenMS3", SIM)
    yield baseline
    baseline.close()


def test_a_turn_command_turns_the_hand_that_way(ms3):
    """ManiSkill scales a rotation action by `rot_lower` (negative): `act`'s yaw is the
    world's."""
    ms3.env.reset(seed=0)
    ms3.raise_tcp(0.05)
    start = ms3.tcp_yaw()
    turned = ms3.turn_by(0.4)
    assert turned == pytest.approx(0.4, abs=0.05)
    assert (ms3.tcp_yaw() - start + math.pi) % (2 * math.pi) - math.pi > 0.3


@pytest.mark.parametrize("seed", [1000, 1001])
def test_push_and_turns_solve_the_three_stage_kitchen(ms3, seed):
    out = ms3.run(ms3.task.reference_plan, seed=seed)
    info = ms3.task.evaluate()
    assert out["no_skill"] == [] and out["sequence_failed"] == 0
    assert bool(info["kettle_done"][0]) and bool(info["light_switch_done"][0])
    assert bool(info["top_left_burner_done"][0]) and out["success"]


def test_stages_without_a_skill_are_reported_not_run():
    baseline = SayCan("KitchenMicrowave", SIM)
    try:
        out = baseline.run((("microwave door handle", "close"),), seed=0)
        assert out["no_skill"] == ["close microwave door handle"] and not out["success"]
    finally:
        baseline.close()


@pytest.mark.parametrize("env", ["KitchenMicrowave", "KitchenSlide", "KitchenKettle"])
def test_opens_and_pushes_do_their_element(env):
    """The microwave door by its handle from above, the slide cabinet's bar from the front
    (`approach`), the kettle pushed onto the back burner."""
    baseline = SayCan(env, SIM)
    try:
        out = baseline.run(baseline.task.reference_plan, seed=0)
        assert out["no_skill"] == [] and out["sequence_failed"] == 0 and out["success"]
    finally:
        baseline.close()
