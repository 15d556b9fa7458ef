"""Motion planning: collision model, IK, AIT*, time parameterisation, execution in ManiSkill."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from psl_ms.sequencing.motion.collision import CollisionChecker
from psl_ms.sequencing.motion.config import MotionConfig
from psl_ms.sequencing.motion.ik import REST_QPOS, PandaIK
from psl_ms.sequencing.motion.mover import Mover
from psl_ms.sequencing.motion.planner import JointPlanner, parameterize
from psl_ms.sequencing.motion.poses import top_down_pose, top_down_quaternion
from psl_ms.sequencing.motion.robot_model import ARM_JOINTS, FINGER_JOINTS, PandaModel
from psl_ms.sequencing.motion.scene import PointCloudScene

REST_CLOSING = -np.pi / 2  # closing yaw of ManiSkill's rest TCP orientation


def grid(x, y, z, step=0.005) -> np.ndarray:
    """Points filling an axis-aligned box (ranges may be flat), base frame."""
    axes = [np.arange(lo, hi + step / 2, step) if hi > lo else np.array([lo])
            for lo, hi in (x, y, z)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


TABLE = grid((0.0, 0.9), (-0.6, 0.6), (0.0, 0.0), 0.0075)
WALL = grid((0.3, 0.7), (-0.01, 0.01), (0.0, 0.35), 0.0075)


@pytest.fixture(scope="module")
def model() -> PandaModel:
    return PandaModel()


@pytest.fixture(scope="module")
def mover(model) -> Mover:
    return Mover(MotionConfig(planning_time=5.0), model=model, seed=3)


def wall_problem(mover: Mover):
    mover.set_scene(np.concatenate([TABLE, WALL]))
    a = mover.select_goal(top_down_pose([0.5, -0.2, 0.12], REST_CLOSING), REST_QPOS)
    b = mover.select_goal(top_down_pose([0.5, 0.2, 0.12], REST_CLOSING), REST_QPOS)
    assert a.failure is None and b.failure is None and a.fallback is None and b.fallback is None
    return a.q, b.q


def dense(checker: CollisionChecker, path: np.ndarray) -> np.ndarray:
    return np.concatenate([checker.motion_states(a, b) for a, b in zip(path[:-1], path[1:],
                                                                         strict=True)])


def test_ompl_imports_without_second_library():
    """The wheel's own loader makes the interpreter abort at exit; ours must exit cleanly."""
    code = ("from psl_ms.sequencing.motion.planner import load_ompl; b, g = load_ompl(); "
            "assert hasattr(g, 'AITstar')")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120)
    assert run.returncode == 0, run.stderr.decode()[-2000:]


def test_forward_kinematics_matches_pinocchio(model):
    ik = PandaIK(model)
    rng = np.random.default_rng(0)
    q = rng.uniform(model.lower, model.upper, (4, 7))
    ours_np = model.link_pose(q, "panda_hand_tcp", 0.02)
    ours_torch = model.link_poses(q, 0.02)[:, model.link_index["panda_hand_tcp"]].numpy()
    for k in range(4):
        ik.pinocchio.compute_forward_kinematics(np.concatenate([q[k], [0.02, 0.02]]))
        truth = ik.pinocchio.get_link_pose(ik.tcp).to_transformation_matrix()
        assert np.abs(ours_np[k] - truth).max() < 1e-6
        assert np.abs(ours_torch[k] - truth).max() < 1e-4
    assert len(ARM_JOINTS) + len(FINGER_JOINTS) == 9


def test_spheres_are_conservative_against_fcl(model):
    """Every configuration the exact hulls reject, the sphere model rejects too."""
    box = grid((0.35, 0.5), (-0.1, 0.1), (0.0, 0.3), 0.0075)
    checker = CollisionChecker(model, PointCloudScene(np.concatenate([TABLE, box]), 0.01, 0.1),
                               margin=0.0)
    rng = np.random.default_rng(1)
    q = REST_QPOS + rng.normal(0.0, 0.6, (150, 7))
    q = np.clip(q, model.lower, model.upper)
    sphere_ok = checker.valid(q)
    exact_ok = checker.exact_valid(q, prefilter=False)  # FCL on every link and pair
    assert not np.any(sphere_ok & ~exact_ok)
    assert np.array_equal(checker.exact_valid(q), exact_ok)  # the sphere prefilter loses nothing
    assert exact_ok.sum() > 10 and (~exact_ok).sum() > 10  # both kinds were sampled
    assert (sphere_ok == exact_ok).mean() > 0.7  # and the spheres are not absurdly loose


def test_path_around_wall_is_free_in_both_models(mover):
    qa, qb = wall_problem(mover)
    checker = mover.checker
    assert not checker.motion_valid(qa, qb), "the wall must block the straight motion"
    result = mover.planner.plan(qa, qb)
    assert result.success and result.status == "solved", result
    states = dense(checker, result.path)
    assert checker.valid(states).all()
    assert checker.exact_valid(states[::2], prefilter=False).all()
    assert np.allclose(result.path[0], qa) and np.allclose(result.path[-1], qb)
    assert result.checks > 0 and result.check_time > 0


def test_motion_check_matches_dense_state_checks(model):
    """Certified stretches (slack) and state-by-state checks must give the same verdicts."""
    clutter = np.concatenate([TABLE, WALL, grid((0.2, 0.3), (0.2, 0.3), (0.0, 0.25), 0.0075)])
    checker = CollisionChecker(model, PointCloudScene(clutter, 0.015, 0.12), margin=0.01)
    rng = np.random.default_rng(4)
    verdicts = []
    for _ in range(60):
        a, b = np.clip(REST_QPOS + rng.normal(0, 0.5, (2, 7)), model.lower, model.upper)
        if not checker.valid_one(a):
            continue
        dense_ok = bool(checker.valid(checker.motion_states(a, b)[1:]).all())
        assert checker.motion_valid(a, b) == dense_ok
        verdicts.append(dense_ok)
    assert len(set(verdicts)) == 2  # both free and blocked motions were seen


def test_planner_timeout_is_reported(mover):
    qa, qb = wall_problem(mover)
    quick = JointPlanner(mover.checker, planning_time=0.002, simplify_time=0.0)
    result = quick.plan(qa, qb)
    assert not result.success and result.status == "timeout"
    assert result.plan_time < 1.0


def test_goal_in_collision_backs_off_or_fails(mover):
    block = grid((0.45, 0.6), (0.15, 0.3), (0.0, 0.15), 0.0075)
    mover.set_scene(np.concatenate([TABLE, block]))
    assert mover.checker.valid_one(REST_QPOS)
    target = top_down_pose([0.52, 0.22, 0.1], REST_CLOSING)  # inside the block
    out, goal = mover.plan(REST_QPOS, target)
    if out.success:
        assert out.fallback in ("backoff", "lift")
        assert goal.target[2, 3] > 0.15  # the TCP ends above the block
        assert mover.checker.valid_one(goal.q)
    else:
        assert out.failure == "goal_in_collision"


def test_out_of_reach_target_fails_clearly(mover):
    mover.set_scene(TABLE)
    out, _ = mover.plan(REST_QPOS, top_down_pose([2.0, 0.0, 0.2], REST_CLOSING))
    assert not out.success and out.failure == "unreachable"
    bad, _ = mover.plan(REST_QPOS, np.full((4, 4), np.nan))
    assert not bad.success and bad.failure == "invalid_input"


def test_start_in_collision_lifts_or_fails(mover):
    mover.set_scene(TABLE)
    low = mover.ik.solve(top_down_pose([0.5, 0.0, 0.015], REST_CLOSING), REST_QPOS)[0]
    assert not mover.checker.valid_one(low)
    out, _ = mover.plan(low, top_down_pose([0.5, 0.25, 0.2], REST_CLOSING))
    assert (out.success and out.fallback in ("start_lift", "exact_depart")
            or out.failure == "start_in_collision"), out


def test_ik_solutions_respect_limits_and_reach_target(model):
    ik = PandaIK(model, seeds=8, seed=0)
    rng = np.random.default_rng(2)
    solved = 0
    for _ in range(10):
        p = rng.uniform([0.3, -0.3, 0.05], [0.7, 0.3, 0.4])
        target = top_down_pose(p, rng.uniform(-3, 3) + REST_CLOSING)
        for q in ik.solve(target, REST_QPOS):
            solved += 1
            assert np.all(q >= model.lower) and np.all(q <= model.upper)
            assert np.abs(model.link_pose(q)[0] - target).max() < 1e-3
    assert solved >= 10


def test_time_parameterization_respects_limits(model):
    path = np.stack([REST_QPOS, REST_QPOS + [1.0, -0.5, 0.3, 0.4, -1.0, 0.2, 1.5],
                     REST_QPOS + [0.2, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]])
    vmax, amax = model.velocity_limits * 0.5, model.acceleration_limits * 0.5
    dt = 0.002
    traj = parameterize(path, vmax, amax, dt)
    assert np.allclose(traj.positions[0], path[0]) and np.allclose(traj.positions[-1], path[-1])
    vel = np.diff(traj.positions, axis=0) / np.diff(traj.times)[:, None]
    assert np.all(np.abs(vel) <= vmax * 1.01)
    assert np.all(np.abs(traj.velocities) <= vmax * 1.0001)
    acc = np.diff(traj.velocities, axis=0) / np.diff(traj.times)[:, None]
    assert np.all(np.abs(acc) <= amax * 1.01)
    # every sample lies on one of the straight segments
    seg = [(a, b) for a, b in zip(path[:-1], path[1:], strict=True)]
    dist = [min(_segment_distance(p, a, b) for a, b in seg) for p in traj.positions]
    assert max(dist) < 1e-9


def _segment_distance(p, a, b) -> float:
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(a + t * (b - a) - p))


def test_held_object_is_checked(model):
    checker = CollisionChecker(model, PointCloudScene(np.zeros((0, 3))), margin=0.005)
    tcp = model.link_pose(REST_QPOS)[0][:3, 3]
    held = grid((tcp[0] - 0.02, tcp[0] + 0.02), (tcp[1] - 0.02, tcp[1] + 0.02),
                (tcp[2] - 0.12, tcp[2]), 0.005)  # a 12 cm bar hanging below the TCP
    checker.attach(held, REST_QPOS)
    # a thin plate crossing the bar 8 cm below the TCP, well clear of the fingers
    z = tcp[2] - 0.08
    plate = grid((tcp[0] - 0.1, tcp[0] + 0.1), (tcp[1] - 0.1, tcp[1] + 0.1), (z, z), 0.005)
    checker.set_scene(PointCloudScene(plate, 0.01, 0.1))
    assert not checker.valid_one(REST_QPOS)
    assert "scene:held" in checker.exact_collisions(REST_QPOS, prefilter=False)
    assert "scene:held" in checker.exact_collisions(REST_QPOS)
    checker.detach()
    assert checker.valid_one(REST_QPOS)
    assert checker.exact_collisions(REST_QPOS, prefilter=False) == []
    # moving the bar with the hand: the hull rides along in the hand frame
    checker.attach(held, REST_QPOS)
    raised = REST_QPOS + [0, -0.4, 0, 0.5, 0, 0.3, 0]
    assert model.link_pose(raised)[0][2, 3] > tcp[2] + 0.1
    assert checker.valid_one(raised)


def test_a_held_object_the_cameras_do_not_see_rides_as_nothing(mover):
    """A bread slice hidden between the fingers has no points: the plan goes on without it."""
    assert not mover.hold(np.zeros((0, 3)), REST_QPOS)
    assert mover.checker.attached is None
    assert mover.hold(grid((0.3, 0.32), (0.0, 0.02), (0.3, 0.32)), REST_QPOS)
    assert mover.checker.attached is not None
    mover.release()


def _carry(mover: Mover, wall_top: float):
    """Hold an 8 cm box under the TCP at one side of a wall; aim for the other side."""
    wall = grid((0.3, 0.7), (-0.01, 0.01), (0.0, wall_top), 0.0075)
    mover.release()
    mover.set_scene(np.concatenate([TABLE, wall]))
    q_start = mover.select_goal(top_down_pose([0.5, -0.2, 0.3], REST_CLOSING), REST_QPOS).q
    tcp = mover.tcp_pose(q_start)[:3, 3]
    box = grid((tcp[0] - 0.02, tcp[0] + 0.02), (tcp[1] - 0.02, tcp[1] + 0.02),
               (tcp[2] - 0.1, tcp[2] - 0.02), 0.005)
    assert mover.hold(box, q_start)
    target = top_down_pose([0.45, 0.2, 0.2], REST_CLOSING + 0.5)
    return q_start, target


def test_a_held_object_is_carried_level_over_a_low_wall(mover):
    q_start, target = _carry(mover, wall_top=0.15)
    out, _ = mover.plan(q_start, target)
    mover.release()
    assert out.success and out.planner_status == "level"
    tilts = [np.degrees(np.arccos(-mover.tcp_pose(q)[2, 2])) for q in out.path]
    assert max(tilts) < 1.0  # the hand stays upright all the way
    end = mover.tcp_pose(out.path[-1])
    assert np.linalg.norm(end[:3, 3] - target[:3, 3]) < 1e-3
    assert np.abs(end[:3, :3] - target[:3, :3]).max() < 1e-2


def test_a_carry_the_level_way_cannot_make_is_planned(mover):
    q_start, target = _carry(mover, wall_top=0.6)  # above every level height tried
    assert mover.level_path(q_start, target) is None
    out, _ = mover.plan(q_start, target)
    mover.release()
    assert out.success and out.planner_status in ("solved", "direct")


def test_config_rejects_unknown_keys():
    from psl_ms.tasks.base import PSLTaskEnv
    from psl_ms.tasks.robosuite.door import DoorEnv

    with pytest.raises(KeyError):
        MotionConfig.from_cfg({"planing_time": 1.0})
    cfg = MotionConfig.from_cfg({"grasp_offset": 0.04})
    assert cfg.offset("grasp", DoorEnv) == 0.04 and cfg.offset("place", DoorEnv) == 0.125
    from omegaconf import OmegaConf

    path = os.path.join(os.path.dirname(__file__), "..", "psl_ms", "conf", "sequencer",
                        "default.yaml")
    shipped = MotionConfig.from_cfg(OmegaConf.load(path).motion)
    assert shipped.mode == MotionConfig().mode == "teleport"
    assert shipped.offset("grasp", DoorEnv) == DoorEnv.grasp_offset
    assert shipped.offset("grasp") == PSLTaskEnv.grasp_offset


def test_one_top_down_pose_builder():
    """The matrix and the quaternion builders are one rotation, and the tasks' oracle copy
    (tasks/ does not import psl_ms) agrees with it."""
    import torch
    from mani_skill.utils.geometry.rotation_conversions import quaternion_to_matrix

    from psl_ms.tasks.oracle import top_down

    yaws = np.linspace(-3.0, 3.0, 13)
    rot = quaternion_to_matrix(top_down_quaternion(torch.tensor(yaws))).numpy()
    for yaw, r in zip(yaws, rot, strict=True):
        pose = top_down_pose([0.1, 0.2, 0.3], yaw)
        assert np.abs(pose[:3, :3] - r).max() < 1e-9
        assert np.abs(pose[:3, :3] - top_down(yaw)).max() < 1e-12
        assert np.allclose(pose[:3, 1], [np.cos(yaw), np.sin(yaw), 0.0])  # fingers close here
    assert np.allclose(top_down_quaternion(yaws), top_down_quaternion(torch.tensor(yaws)).numpy())


@pytest.fixture(scope="module")
def pick_cube():
    os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401

    env = gym.make("PickCube-v1", robot_uids="panda_wristcam", obs_mode="state",
                   render_mode=None, sim_backend="physx_cpu", control_mode="pd_ee_delta_pose")
    env.reset(seed=0)
    yield env
    env.close()


def test_execution_in_maniskill_reaches_goal_without_contacts(pick_cube, model):
    from psl_ms.sequencing.motion.execute import robot_state
    from psl_ms.sequencing.motion.simcloud import sim_scene_points

    env = pick_cube
    cube = env.unwrapped.cube
    mover = Mover(MotionConfig(planning_time=3.0), model=model, seed=0)
    cloud = sim_scene_points(env, exclude=[cube])
    above = cube.pose.p[0].numpy() + [0.12, 0.18, 0.12 + 0.03]
    out = mover.move_to_pose(env, top_down_pose(above, 0.4 + REST_CLOSING), cloud=cloud)
    assert out.success, out
    assert out.contacts == {}
    assert np.abs(robot_state(env)[0] - out.goal).max() < mover.cfg.joint_tolerance
    # grasp height over the cube: the cube is the target (allowed), the table must stay untouched
    grasp = cube.pose.p[0].numpy() + [0.0, 0.0, 0.03]
    out = mover.move_to_pose(env, top_down_pose(grasp, REST_CLOSING), cloud=cloud,
                             allowed=[cube])
    assert out.success, out
    assert "table-workspace" not in " ".join(out.contacts)
    assert out.mp_time > 0 and out.info()["mp_success"]


def test_teleport_and_empty_cloud(pick_cube, model):
    import torch
    from mani_skill.utils.structs.pose import Pose

    from psl_ms.sequencing.motion.movers import TeleportMover

    env = pick_cube
    mover = Mover(MotionConfig(mode="plan"), model=model, seed=0)
    empty = mover.move_to_pose(env, top_down_pose([0.0, 0.0, 0.1], REST_CLOSING),
                               cloud=np.zeros((0, 3)))
    assert not empty.success and empty.failure == "empty_cloud"
    tele = TeleportMover(env.unwrapped)
    goal = [0.05, -0.1, 0.08]
    target = Pose.create_from_pq(torch.tensor([goal]),
                                 top_down_quaternion(torch.tensor([0.3 + REST_CLOSING])))
    out = tele.move(target, torch.tensor([0]))
    assert out.reached.all() and out.mode == "teleport" and out.reason == [""]
    tcp = env.unwrapped.agent.tcp.pose.p[0].numpy()
    assert np.abs(tcp - goal).max() < 2e-3
    far = Pose.create_from_pq(torch.tensor([[2.0, 0.0, 0.2]]), target.q)
    out = tele.move(far, torch.tensor([0]))
    assert not out.reached.any() and out.reason == ["ik_failed"]


def test_a_reach_under_a_shelf_moves_towards_the_base(mover):
    """A top-down goal whose wrist meets a shelf above it, which lifting only makes worse, is
    moved horizontally towards the robot until the wrist is out from under it."""
    shelf = grid((0.56, 0.8), (-0.25, 0.25), (0.42, 0.46), 0.0075)
    mover.set_scene(np.concatenate([TABLE, shelf]))
    start = mover.ik.solve(top_down_pose([0.3, 0.0, 0.2], REST_CLOSING), REST_QPOS)[0]
    out, goal = mover.plan(start, top_down_pose([0.6, 0.0, 0.15], REST_CLOSING))
    assert out.success and out.fallback == "toward_base", out
    assert 0.5 <= goal.target[0, 3] < 0.6 and abs(goal.target[1, 3]) < 1e-6
    assert goal.target[2, 3] == pytest.approx(0.15) and mover.checker.valid_one(goal.q)


def test_a_wrist_just_under_a_shelf_reaches_the_target_and_backs_out(mover):
    """Where only the spheres' margin meets the shelf, the target itself is the goal: reached
    by a last stretch from towards the base that FCL checks, not by a shifted target (whose IK
    branch the moves after it would inherit). Planning on from there, the start backs out the
    way it came, as no lift is free."""
    shelf = grid((0.56, 0.8), (-0.25, 0.25), (0.45, 0.49), 0.0075)
    mover.set_scene(np.concatenate([TABLE, shelf]))
    start = mover.ik.solve(top_down_pose([0.3, 0.0, 0.2], REST_CLOSING), REST_QPOS)[0]
    target = top_down_pose([0.6, 0.0, 0.15], REST_CLOSING)
    out, goal = mover.plan(start, target)
    assert out.success and out.fallback == "exact_toward_base", out
    exact = goal.approach
    assert not mover.checker.valid_one(exact) and mover.checker.exact_valid(exact)[0]
    np.testing.assert_allclose(mover.tcp_pose(out.path[-1]), target, atol=2e-3)
    assert mover.tcp_pose(goal.q)[0, 3] < 0.6 - 1e-3  # the stretch comes in from the base side
    back, how = mover.escape_start(exact)
    assert how == "exact_retreat" and mover.checker.valid_one(back)
    assert mover.tcp_pose(back)[0, 3] < 0.6 - 1e-3
    # A target out of the cloud (a grasp's last leg) keeps its last stretch on its approach:
    # from a start elsewhere the target shifts, and from one on the approach the stretch goes
    # straight down from it, the arm on the branch it came on.
    assert mover.select_goal(target, start, off_axis=False).fallback == "toward_base"
    lower = target.copy()
    lower[2, 3] -= 0.01  # still within the margin below the shelf
    out, down = mover.plan(exact, lower, off_axis=False)
    assert out.success and out.fallback == "exact_direct" and len(out.path) == 2, out
    np.testing.assert_allclose(mover.tcp_pose(out.path[-1]), lower, atol=2e-3)
    assert np.abs(out.path[-1] - exact).max() < 0.5
