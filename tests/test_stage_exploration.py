"""`scripts/stage_exploration.py`: how often exploration, or a scripted servo, meets a stage."""

import pytest

from psl_ms.env import PSLEnv


def test_a_servo_grasps_the_can_from_noisy_starts_where_a_still_hand_does_not(script):
    """Table 4's σ = 0.025 starts the grasp some 4 cm off: a servo on privileged state still
    meets it, so a learner that does not is what lags; zero noise (a hand that stays put
    over an off-centre can) meets none."""
    exploration = script("stage_exploration")
    env = PSLEnv("PickPlaceCan", obs="state",
                 sequencer={"perception": {"pose_noise_sigma": 0.025}})
    try:
        assert exploration.first_stage_rate(env, "servo", episodes=3, seed=1000) == 1.0
        assert exploration.first_stage_rate(env, "0", episodes=3, seed=1000) == 0.0
    finally:
        env.close()


def test_the_servo_takes_only_a_top_down_grasp(script):
    exploration = script("stage_exploration")
    env = PSLEnv("PickPlaceCan", plan=[("bin 1", "place")], obs="state")
    try:
        with pytest.raises(SystemExit, match="top-down grasp"):
            exploration.Servo(env)
    finally:
        env.close()
