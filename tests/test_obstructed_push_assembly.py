"""OS-Push and OS-Assembly: ManiSkill's conventions (every obs mode and Panda control mode steps,
seeded resets, state round-trips, normalized rewards), the success checks on placed poses, the
stage conditions against success, the leg held from the first observation, the cameras, and
that the obstacles make motion planning matter."""

import numpy as np
import pytest
import torch
from scene_edit import place

from psl_ms.sequencing.conditions import Stage, StageConditions, TruthSnapshot
from psl_ms.tasks.oracle import Oracle

NEW = ["ObstructedPush-v1", "ObstructedAssembly-v1"]


# ------------------------------------------------------------------------------ OS-Push
def test_push_success_on_the_circle_only(make_env):
    env = make_env("ObstructedPush-v1")
    task = env.unwrapped
    env.reset(seed=0)
    info = task.evaluate()
    assert not info["success"].any()
    z = task.floor_top + task.block_half
    x, y = task.circle.pose.p[0, :2].tolist()
    for dx, dy, ok in ((0.0, 0.0, True), (0.012, -0.012, True), (0.025, 0.0, False),
                       (0.0, 0.03, False), (-task.push_distance, 0.0, False)):
        place(task.block, [x + dx, y + dy, z])
        info = task.evaluate()
        assert bool(info["success"][0]) == ok, (dx, dy)
        if ok:
            assert torch.allclose(task.compute_normalized_dense_reward(None, None, info),
                                  torch.ones(1))


def test_push_stage_conditions(make_env):
    """The paper's grasp stage never fires on a push (the oracle pushes without lifting), and
    the push condition with the task's own thresholds says what success says."""
    env = make_env("ObstructedPush-v1", control_mode="pd_ee_pose", max_episode_steps=2000)
    task = env.unwrapped
    checker = StageConditions({"source": "sim"})
    env.reset(seed=1)
    start = TruthSnapshot.capture(env)
    grasp, push = Stage("red block"), Stage("red block", params=task.condition_params()["push"])
    oracle = Oracle.for_env(env)
    met = []
    step = oracle.step

    def watched(*args):
        step(*args)
        met.append(checker.met("grasp", TruthSnapshot.capture(env), start, grasp))

    oracle.step = watched
    oracle.solve()
    assert task.evaluate()["success"].all() and not any(met)
    assert checker.met("push", TruthSnapshot.capture(env), start, push)
    env.reset(seed=1)
    start = TruthSnapshot.capture(env)
    x0, y0 = task.block.pose.p[0, :2].tolist()
    cx, cy = task.circle.pose.p[0, :2].tolist()
    z = task.floor_top + task.block_half
    for fraction in (0.3, 0.7, 1.0):
        place(task.block, [x0 + fraction * (cx - x0), y0 + fraction * (cy - y0), z])
        now = TruthSnapshot.capture(env)
        assert checker.met("push", now, start, push) == bool(task.evaluate()["success"][0])


def test_push_start_is_clear_and_walled_off(make_env):
    task = make_env("ObstructedPush-v1").unwrapped
    task.reset(seed=0)
    tcp = task.agent.tcp_pose.p[0]
    assert float(tcp[1]) > task.inner_half_width + 2 * task.wall_half_thickness + 0.05
    assert float(tcp[2]) < task.ceiling_bottom  # beside the wall, not over it
    for seed in range(4):  # the block spawns inside the bin, clear of its walls
        task.reset(seed=seed)
        p = task.block.pose.p[0]
        assert task.bin_front_x + task.block_half < float(p[0])
        assert abs(float(p[1])) + task.block_half * 1.5 < task.inner_half_width


# -------------------------------------------------------------------------- OS-Assembly
def test_assembly_starts_with_the_leg_held(make_env):
    from psl_ms.env import held_before

    env = make_env("ObstructedAssembly-v1")
    task = env.unwrapped
    for seed in range(3):
        _, info = env.reset(seed=seed)
        assert info["table_leg_grasped"].all() and not info["success"].any()
    assert held_before(task.reference_plan, 0, task.held_at_start) == "table leg"
    for _ in range(10):  # still held a while after, the fingers shut
        action = torch.zeros(env.action_space.shape)
        action[..., -1] = -1
        _, _, _, _, info = env.step(action)
    assert info["table_leg_grasped"].all()


def test_assembly_psl_env_carries_the_leg_from_the_start():
    """PSLEnv's place stage carries the leg the episode starts with (its sim conditions watch
    it), with no grasp stage before it."""
    from psl_ms.env import PSLEnv

    psl = PSLEnv("ObstructedAssembly", obs="state", sim_backend="physx_cpu")
    assert psl.stages[0][1].held == "table leg"
    psl.reset(seed=0)
    assert psl.task.is_grasped("table leg").all()
    obs, reward, success, truncated, info = psl.step(torch.zeros((1, *psl.action_space.shape)))
    assert torch.isfinite(obs).all() and torch.isfinite(reward).all()


def test_assembly_success_with_the_head_in_the_empty_hole(make_env):
    env = make_env("ObstructedAssembly-v1", control_mode="pd_ee_pose", max_episode_steps=2000)
    task = env.unwrapped
    env.reset(seed=0)
    checker = StageConditions({"source": "sim"})
    stage = Stage("empty hole", held="table leg", params=task.condition_params()["place"])
    start = TruthSnapshot.capture(env)
    bottom = task.hole_bottom()[0]
    upright = torch.tensor([0.0, 1.0, 0.0, 0.0])  # local z (head) down
    hl = task.leg_half_length
    for dz, dx, ok in ((0.002, 0.0, True), (0.02, 0.0, True), (0.03, 0.0, False),
                       (task.socket_height + 0.01, 0.0, False), (0.002, 0.03, False)):
        place(task.leg, [float(bottom[0]) + dx, float(bottom[1]), float(bottom[2]) + dz + hl],
              upright)
        info = task.evaluate()
        assert bool(info["success"][0]) == ok, (dz, dx)
        if dz < 0.025 or dz > 0.05:  # the condition's band is wider than success's by design
            met = checker.met("place", TruthSnapshot.capture(env), start, stage)
            assert met == ok, (dz, dx)
    env.reset(seed=0)
    Oracle.for_env(env).solve()
    info = task.evaluate()
    assert info["success"].all() and info["table_leg_grasped"].all()
    assert checker.met("place", TruthSnapshot.capture(env), start, stage)


@pytest.mark.render
@pytest.mark.parametrize("env_id", NEW)
def test_global_views_see_every_label(make_env, env_id):
    env = make_env(env_id, obs_mode="rgb+depth+segmentation", render_backend="cpu",
                   sensor_configs=dict(width=96, height=96))
    """The plan's labels in both views; every other label in one at least (OS-Push's circle,
    beyond the block, is hidden from the left view by the arm beside the bin)."""
    task = env.unwrapped
    obs, _ = env.reset(seed=2)
    seen = {label: 0 for label in task.vocabulary}
    for cam in ("global_left", "global_right"):
        seg = obs["sensor_data"][cam]["segmentation"][0, ..., 0].long()
        for label in task.vocabulary:
            ids = torch.tensor(task.segmentation_ids(label))
            seen[label] += int(torch.isin(seg, ids).sum() >= 5)
    for label, views in seen.items():
        wanted = 2 if label in {region for region, _ in task.reference_plan} else 1
        assert views >= wanted, f"{label} barely in {2 - views} view(s)"


# ------------------------------------------------------------------- motion planning matters
@pytest.mark.slow
# OS-Push is left out: AIT* finds its way into the bin only now and then, even in 20 s
# (BENCHMARKS.md, new suites); a test of it would be a coin toss.
@pytest.mark.parametrize(("name", "region", "condition", "held", "obstacle"), [
    ("ObstructedAssembly", "empty hole", "place", "table leg", "table_top"),
])
def test_planned_move_clears_the_obstacles_a_straight_one_does_not(
        name, region, condition, held, obstacle):
    """The Seq module's planned move (`motion.mode=plan`) to the stage's target touches
    nothing but the target; a straight joint-space line from the same start to the same goal
    runs the arm (or the leg in its hand) through the obstacles: the exact collision model and
    the simulator both say so. A held object's contacts count as the arm's."""
    from psl_ms.env import PSLEnv
    from psl_ms.sequencing.motion import TeleportMover
    from psl_ms.sequencing.motion.execute import execute_path

    # The official PSL code's 20 s bound on one search (ours: 2 s): OS-Push's way in, round the
    # wall and under the ceiling, is a narrow passage for AIT* (see the task's docstring).
    psl = PSLEnv(name, obs="state", sim_backend="physx_cpu",
                 sequencer={"motion": {"mode": "plan", "planning_time": 20.0}})
    task = psl.task
    psl.task_env.reset(seed=0)
    arm = len(task.agent.arm_joint_names)
    q0 = task.agent.robot.get_qpos()[0, :arm].cpu().numpy().copy()
    target, _ = psl.sequencer.target(region, condition, held)
    goal, ok = TeleportMover(task, psl.sequencer.motion).solve_ik(target, torch.tensor([0]))
    assert ok.all()
    q1 = goal[0].cpu().numpy()
    out = psl.sequencer.move_to(region, condition, torch.tensor([0]), held=held)
    assert out.reached.all(), out.reason
    assert not out.plans[0].contacts, out.plans[0].contacts
    if held:
        assert task.is_grasped(held).all()  # carried all the way

    psl.task_env.reset(seed=0)
    checker = psl.sequencer.mover.planner.checker
    line = np.linspace(q0, q1, max(2, int(np.ceil(np.abs(q1 - q0).max() / 0.02))))
    allowed = [] if condition == "place" else list(task.vocabulary[region])
    carried = list(task.vocabulary[held]) if held else []
    if held:
        cloud = psl.sequencer.mover.scene(0, scene_cloud=True)
        checker.attach(psl.sequencer.mover.planner.to_base(cloud.points(held)), q0)
    states = np.concatenate(
        [checker.motion_states(a, b) for a, b in zip(line[:-1], line[1:], strict=True)]
    )
    margin, checker.exact_margin = checker.exact_margin, 0.0
    try:
        assert not checker.exact_valid(states, prefilter=False).all()
    finally:
        checker.exact_margin = margin
        checker.detach()
    result = execute_path(psl.task_env, line, allowed=allowed, carried=carried)
    assert sum(n for key, n in result.contacts.items() if key.endswith(obstacle)) > 0
