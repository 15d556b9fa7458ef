"""The Meta-World and Obstructed suites' first tasks (MWBinPicking, ObstructedLift): the success
checks on placed poses, the cameras, and that ObstructedLift's walls make motion planning
matter; and that the lifts of OS-Lift and MW-Disassemble fit in a PSL stage. ManiSkill's
conventions for every registered task are in tests/test_tasks.py."""

import numpy as np
import pytest
import torch
from scene_edit import place

from psl_ms.sequencing.conditions import Stage, StageConditions, TruthSnapshot
from psl_ms.tasks.oracle import Oracle

NEW = ["MWBinPicking-v1", "ObstructedLift-v1"]


# ------------------------------------------------------------------------- MW-Bin-Picking
def test_bin_picking_success_in_the_blue_bin_only(make_env):
    env = make_env("MWBinPicking-v1")
    task = env.unwrapped
    env.reset(seed=0)
    info = task.evaluate()
    assert not info["success"].any() and not info["cube_in_blue_bin"].any()
    rest_z = task.floor_top + task.cube_half
    x, y = task.blue_bin_xy
    place(task.cube, [x + 0.03, y - 0.03, rest_z])  # 4.2 cm from the centre, let go
    info = task.evaluate()
    assert info["success"].all() and info["cube_in_blue_bin"].all()
    assert torch.allclose(task.compute_normalized_dense_reward(None, None, info), torch.ones(1))
    place(task.cube, [x + 0.06, y, rest_z])  # in the bin, beyond Meta-World's 5 cm
    info = task.evaluate()
    assert not info["success"].any() and info["cube_over_blue_bin"].all()
    place(task.cube, [x, y, task.wall_top + 0.05])  # over the centre, above the walls
    assert not task.evaluate()["success"].any()
    place(task.cube, [*task.red_bin_xy, rest_z])  # back in the red bin
    assert not task.evaluate()["success"].any()


def test_bin_picking_place_condition_matches_success(make_env):
    """The sim place condition with the task's `condition_params` says what success says, seen
    from the blue floor plate (the "blue bin" label)."""
    env = make_env("MWBinPicking-v1")
    task = env.unwrapped
    env.reset(seed=0)
    checker = StageConditions({"source": "sim"})
    stage = Stage("blue bin", held="cube in red bin", params=task.condition_params()["place"])
    start = TruthSnapshot.capture(env)
    x, y = task.blue_bin_xy
    rest_z = task.floor_top + task.cube_half
    for dx, z in (
        (0.0, rest_z),
        (0.045, rest_z),
        (0.055, rest_z),
        (0.0, task.wall_top + 0.03),
        (0.0, task.wall_top - 0.005),
    ):
        place(task.cube, [x + dx, y, z])
        met = checker.met("place", TruthSnapshot.capture(env), start, stage)
        assert met == bool(task.evaluate()["success"][0]), (dx, z)


def test_blue_bin_label_is_its_floor_at_its_centre(make_env):
    task = make_env("MWBinPicking-v1").unwrapped
    floor = task.vocabulary["blue bin"][0].pose.p[0]
    assert torch.allclose(floor[:2], torch.tensor(task.blue_bin_xy), atol=1e-5)
    assert abs(float(floor[2]) - (task.floor_top - task.floor_plate / 2)) < 1e-5
    for seed in range(6):  # the cube spawns inside the red bin, clear of its walls
        task.reset(seed=seed)
        rel = (task.cube.pose.p[0, :2] - torch.tensor(task.red_bin_xy)).abs()
        assert (rel + task.cube_half < task.inner_half).all()


# ------------------------------------------------------------------------------ OS-Lift
def test_obstructed_lift_needs_a_grasp_and_the_walls_cleared(make_env):
    env = make_env("ObstructedLift-v1", control_mode="pd_ee_pose", max_episode_steps=2000)
    task = env.unwrapped
    env.reset(seed=0)
    assert not task.evaluate()["success"].any()
    x, y = task.can_home
    place(task.can, [x, y, task.wall_top + task.can_half_height + 0.02])  # flung out, not held
    info = task.evaluate()
    assert info["can_lifted"].all() and not info["success"].any()
    env.reset(seed=0)
    oracle = Oracle.for_env(env)
    oracle.solve()
    info = task.evaluate()
    assert info["red_can_grasped"].all() and info["success"].all()
    # Held but only up to the walls' top is not out of the box
    can = task.can.pose.p[0]
    assert float(can[2]) - task.can_half_height > task.wall_top


def test_obstructed_lift_walls_stand_above_the_rest_pose(make_env):
    task = make_env("ObstructedLift-v1").unwrapped
    task.reset(seed=0)
    assert task.wall_top > float(task.agent.tcp_pose.p[0, 2]) + 0.05


@pytest.mark.render
@pytest.mark.parametrize("env_id", NEW)
def test_global_views_see_every_label(make_env, env_id):
    env = make_env(
        env_id,
        obs_mode="rgb+depth+segmentation",
        render_backend="cpu",
        sensor_configs=dict(width=96, height=96),
    )
    task = env.unwrapped
    obs, _ = env.reset(seed=2)
    for cam in ("global_left", "global_right"):
        seg = obs["sensor_data"][cam]["segmentation"][0, ..., 0].long()
        for label in task.vocabulary:
            ids = torch.tensor(task.segmentation_ids(label))
            assert torch.isin(seg, ids).sum() >= 5, f"{label} barely in {cam}"


@pytest.mark.slow
def test_obstructed_lift_planned_move_clears_walls_a_straight_one_does_not():
    """The Seq module's planned move (`motion.mode=plan`) to the can's grasp pose touches
    nothing but the can; a straight joint-space line from the same start to the same goal
    runs the arm through the box (the exact collision model and the simulator both say so)."""
    from psl_ms.env import PSLEnv
    from psl_ms.sequencing.motion import TeleportMover
    from psl_ms.sequencing.motion.execute import execute_path

    psl = PSLEnv(
        "ObstructedLift",
        obs="state",
        sim_backend="physx_cpu",
        sequencer={"motion": {"mode": "plan"}},
    )
    task = psl.task
    psl.task_env.reset(seed=0)
    arm = len(task.agent.arm_joint_names)
    q0 = task.agent.robot.get_qpos()[0, :arm].cpu().numpy().copy()
    # The straight line goes to the teleport's IK solution of the same target: the planner's
    # own goal is one of several IK branches (its seeds are random), and from some of them a
    # straight line happens to clear the walls.
    target, _ = psl.sequencer.target("red can", "grasp")
    goal, ok = TeleportMover(task, psl.sequencer.motion).solve_ik(target, torch.tensor([0]))
    assert ok.all()
    q1 = goal[0].cpu().numpy()
    out = psl.sequencer.move_to("red can", "grasp", torch.tensor([0]))
    assert out.reached.all(), out.reason
    assert not out.plans[0].contacts, out.plans[0].contacts

    psl.task_env.reset(seed=0)
    checker = psl.sequencer.mover.planner.checker
    line = np.linspace(q0, q1, max(2, int(np.ceil(np.abs(q1 - q0).max() / 0.02))))
    states = np.concatenate(
        [checker.motion_states(a, b) for a, b in zip(line[:-1], line[1:], strict=True)]
    )
    margin, checker.exact_margin = checker.exact_margin, 0.0
    try:
        assert not checker.exact_valid(states, prefilter=False).all()
    finally:
        checker.exact_margin = margin
    result = execute_path(psl.task_env, line, allowed=list(task.vocabulary["red can"]))
    assert sum(n for name, n in result.contacts.items() if name.endswith("wooden_bin")) > 0


@pytest.mark.parametrize("env, grasp_point", [
    ("ObstructedLift", lambda task: task.can.pose.p[0]),
    ("MWDisassemble", lambda task: task.handle_position()[0]),
])
def test_a_straight_lift_fits_in_one_stage(env, grasp_point):
    """OS-Lift's can must clear 25 cm walls, MW-Disassemble's ring its peg: from the Seq's
    top-down stage start (teleport, sim estimates), a scripted hand on the policy's actions
    (down to the grasp point, close, straight up at the full action) succeeds within 16 of the
    stage's 25 steps, so a policy that fails there fails to learn the lift, not for want of
    steps; and every step of the lift pays more than the one before (OS-Lift's MoPA lift term
    paid 0.35 to 0.36 over the first 14 cm, as much as holding the can still). The wrench's
    first step up pays least: the hand lifts the handle and the ring's lowest point follows
    once the wrench has tipped in the grasp."""
    from psl_ms.env import PSLEnv

    psl = PSLEnv(env, obs="state", sim_backend="physx_cpu", stage_horizon=25)
    task = psl.task
    try:
        for seed in (0, 1):
            psl.reset(seed=seed)
            closing, success, steps, lift_rewards = 0, False, 0, []
            while not success and steps < 25:
                a, lifting = torch.zeros(psl.action_space.shape), False
                to_grasp = grasp_point(task) - task.agent.tcp_pose.p[0]
                if closing == 0 and float(to_grasp.norm()) > 0.01:  # open, down to the grasp
                    a[..., :3], a[..., 6] = (to_grasp / 0.1).clamp(-1, 1), 1.0
                elif closing < 3:
                    closing, a[..., 6] = closing + 1, -1.0
                else:
                    a[..., 2], a[..., 6], lifting = 1.0, -1.0, True
                _, reward, _, _, info = psl.step(a)
                success, steps = bool(info["success"][0]), steps + 1
                if lifting:
                    lift_rewards.append(float(reward[0]))
            assert success and steps <= 16, (env, seed, steps)
            gains = [b - a for a, b in zip(lift_rewards, lift_rewards[1:], strict=False)]
            assert min(gains) > 0.01, (env, seed, lift_rewards)
    finally:
        psl.close()
