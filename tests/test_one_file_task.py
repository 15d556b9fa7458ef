"""Adding a task is one file: tests/toy_task.py, registered there, runs through `env=`
resolution, its oracle, and PSLEnv in teleport and in plan mode, with no other file changed."""

import pytest
import torch
import toy_task  # noqa: F401  (registers ToyBlueBlock-v1)

from psl_ms.env import PSLEnv
from psl_ms.tasks import resolve
from psl_ms.tasks.names import TASKS, registered_ids, spec
from psl_ms.tasks.oracle import Oracle

GRASP_AND_LIFT = ([[0, 0, -0.3, 0, 0, 0, 1.0]] * 8 + [[0, 0, 0, 0, 0, 0, -1.0]] * 8
                  + [[0, 0, 0.3, 0, 0, 0, -1.0]] * 10)


def test_the_task_is_found_by_its_names_but_is_no_paper_task():
    assert "ToyBlueBlock-v1" in registered_ids()
    for name in ("ToyBlueBlock", "BlueBlock", "Toy-BlueBlock", "ToyBlueBlock-v1"):
        assert resolve(name) == "ToyBlueBlock-v1"
    assert spec("BlueBlock").plan == (("blue block", "grasp"),)
    assert "Toy-BlueBlock" not in {t.paper_name for t in TASKS}


def test_its_oracle_solves_it(make_env):
    env = make_env("ToyBlueBlock-v1", control_mode="pd_ee_pose", max_episode_steps=500)
    assert Oracle.for_env(env).run(seed=3)["success"]


def _grasp_and_lift(env: PSLEnv) -> dict:
    info = {}
    for a in GRASP_AND_LIFT:
        _, _, terminated, _, info = env.step(torch.tensor(a))
        if terminated.any():
            break
    return info


def test_psl_env_teleports_to_its_grasp_and_judges_it():
    env = PSLEnv("BlueBlock", obs="state")
    try:
        _, info = env.reset(seed=0)
        block, tcp = env.task.block.pose.p[0], env.task.agent.tcp_pose.p[0]
        assert info["sequence_failed"] == 0
        assert torch.allclose(tcp[:2], block[:2], atol=0.01)
        assert tcp[2] - block[2] == pytest.approx(env.task.grasp_offset, abs=0.01)
        assert _grasp_and_lift(env)["success"].all()
    finally:
        env.close()


@pytest.mark.render
def test_psl_env_plans_its_way_there_from_the_cameras():
    env = PSLEnv("BlueBlock", obs="state", conditions="vision",
                 sequencer={"estimates": "vision", "motion": {"mode": "plan"}})
    try:
        _, info = env.reset(seed=0)
        block, tcp = env.task.block.pose.p[0], env.task.agent.tcp_pose.p[0]
        assert info["sequence_failed"] == 0 and info["mp_time"] > 0
        assert torch.allclose(tcp[:2], block[:2], atol=0.015)
        assert tcp[2] - block[2] == pytest.approx(env.task.grasp_offset, abs=0.015)
        assert _grasp_and_lift(env)["success"].all()
    finally:
        env.close()
