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


def test_reward_path_finds_no_drop_on_mw_assemblys_place(script):
    """scripts/reward_path.py: MWAssembly's scripted solution meets no step that pays less
    than the one before (its place reward had paid the last 2 cm above the peg less than
    hovering); a made-up trace's drop is found within its primitive, not across two."""
    module = script("reward_path")
    (row,) = module.main(["--env", "MWAssembly", "--seeds", "1"])["envs"]["MWAssembly"]
    assert row["success"] and row["drops"] == 0
    trace = [("grasp a", None, False), ("grasp a", 0.3, False), ("grasp a", 0.1, False),
             ("place b", None, False), ("place b", 0.05, False), ("place b", 0.9, True),
             ("place b", 0.2, True)]
    assert module.drops(trace, 0.02) == [("grasp a", 0.3, 0.1)]


@pytest.mark.render
def test_a_held_hammer_drives_the_nail():
    """Tool use, the paper's "hit nail with hammer": with vision estimates (the held hammer's
    points taken as it was picked up, carried with the hand) the hammer's face leads the push
    and drives the nail home; a push with the hand alone would not count."""
    baseline = SayCan("MWHammer", {"estimates": "vision", "motion": {"mode": "teleport"}})
    try:
        for seed in (0, 1):
            out = baseline.run(baseline.task.reference_plan, seed=seed)
            info = baseline.task.evaluate()
            assert out["no_skill"] == [] and out["success"], (seed, out)
            assert float(info["hammer_drive"][0]) > baseline.task.success_travel
    finally:
        baseline.close()
