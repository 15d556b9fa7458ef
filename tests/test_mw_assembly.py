"""MW-Assembly and MW-Disassemble: ManiSkill's conventions (every obs mode and Panda control mode
steps, seeded resets, state round-trips, normalized rewards), the success checks on placed
poses, the place condition with the task's own thresholds agreeing with success, and the
cameras."""

import math

import pytest
import torch
from mani_skill.utils.geometry.rotation_conversions import quaternion_multiply
from mani_skill.utils.structs.pose import Pose

from psl_ms.sequencing.conditions import Stage, StageConditions, TruthSnapshot
from psl_ms.tasks.base import yaw_quaternions
from psl_ms.tasks.names import registered, spec
from psl_ms.tasks.oracle import Oracle

TASKS = ["MWAssembly-v1", "MWDisassemble-v1"]
SMALL_CAMERAS = dict(width=64, height=64)


def put_wrench(task, ring_xyz) -> None:
    """The wrench lying flat (its own yaw) with its ring's centre at `ring_xyz`, at rest."""
    xyz = torch.as_tensor(ring_xyz, dtype=torch.float32).reshape(1, 3)
    q = yaw_quaternions(torch.tensor([task.wrench_yaw]))
    task.wrench.set_pose(Pose.create_from_pq(xyz, q))
    task.wrench.set_linear_velocity(torch.zeros((1, 3)))
    task.wrench.set_angular_velocity(torch.zeros((1, 3)))


@pytest.mark.parametrize("env_id", TASKS)
def test_registered_with_the_papers_entry(env_id):
    cls = registered()[env_id]
    assert cls.suite == "metaworld" and cls.grasp_part == "handle"
    entry = spec(cls.paper_name)
    assert entry.env_id == env_id and entry.reply == cls.paper_reply
    assert spec(env_id).plan == cls.reference_plan
    assert cls.oracle is not None


@pytest.mark.render
@pytest.mark.parametrize("env_id", TASKS)
def test_rgbd_obs_mode_steps_and_global_views_see_every_label(make_env, env_id):
    """One rendering env per task (its start-up is most of the cost): rgb+depth+segmentation
    steps, and both global views see each label at reset, for two seeds."""
    env = make_env(env_id, obs_mode="rgb+depth+segmentation", render_backend="cpu",
                   sensor_configs=SMALL_CAMERAS)
    task = env.unwrapped
    for seed in (0, 3):
        obs, _ = env.reset(seed=seed)
        for cam in ("global_left", "global_right"):
            seg = obs["sensor_data"][cam]["segmentation"][0, ..., 0].long()
            for label in task.vocabulary:
                ids = torch.tensor(task.segmentation_ids(label))
                assert torch.isin(seg, ids).sum() >= 5, f"{label} barely in {cam}"
    for _ in range(2):
        obs, reward, *_ = env.step(env.action_space.sample())
        assert torch.isfinite(reward).all()
    cams = obs["sensor_data"]
    assert {"global_left", "global_right", "hand_camera"} <= set(cams)
    for cam in cams.values():
        assert cam["rgb"].shape[1:] == (64, 64, 3)
        assert cam["depth"].shape[1:] == (64, 64, 1)
        assert cam["segmentation"].shape[1:] == (64, 64, 1)

@pytest.mark.parametrize("env_id", TASKS)
def test_seeded_resets_are_deterministic_and_in_range(make_env, env_id):
    task = make_env(env_id).unwrapped
    seen = []
    for seed in (4, 5, 4):
        task.reset(seed=seed)
        seen.append((task.peg_position().clone(), task.ring_centre().clone(),
                     task.agent.robot.get_qpos().clone()))
        peg = task.peg_position()[0]
        # Meta-World's range, moved `layout_shift` toward the base (x forward, y left here)
        forward = float(peg[0]) + 0.615 + task.layout_shift
        lo, hi = (0.75, 0.85) if env_id == "MWAssembly-v1" else (0.6, 0.75)
        assert lo - 1e-6 <= forward <= hi + 1e-6
        assert abs(float(task.wrench.pose.p[0, 2]) - task.rest_z) < 1e-6
    for a, b in zip(seen[0], seen[2], strict=True):
        assert torch.equal(a, b)
    assert not torch.equal(seen[0][0], seen[1][0])  # the peg moves with the seed

def test_grasp_site_is_the_handle_box_centre(make_env):
    task = make_env("MWAssembly-v1").unwrapped
    task.reset(seed=0)
    ring, handle = task.ring_centre()[0], task.grasp_site("green wrench")[0]
    assert abs(float(torch.linalg.norm(handle - ring)) - task.handle_centre) < 1e-5
    assert float(handle[1]) < float(ring[1])  # to the robot's right, as in Meta-World
    assert task.grasp_site("maroon peg") is None


# ---------------------------------------------------------------------------- MW-Assembly
def test_assembly_success_only_with_the_ring_down_over_the_peg(make_env):
    env = make_env("MWAssembly-v1")
    task = env.unwrapped
    env.reset(seed=0)
    info = task.evaluate()
    assert not info["success"].any() and not info["ring_on_peg"].any()
    x, y, _ = task.peg_position()[0].tolist()
    put_wrench(task, [x + 0.008, y, task.rest_z])  # ring down over the peg, let go
    info = task.evaluate()
    assert info["success"].all() and info["ring_on_peg"].all()
    assert torch.allclose(task.compute_normalized_dense_reward(None, None, info), torch.ones(1))
    put_wrench(task, [x + 0.019, y, task.peg_top - 0.002])  # Meta-World's bounds, just inside
    assert task.evaluate()["success"].all()
    put_wrench(task, [x + 0.021, y, task.rest_z])  # beyond Meta-World's 2 cm
    assert not task.evaluate()["success"].any()
    put_wrench(task, [x, y, task.peg_top + 0.001])  # over the axis, not below the top
    info = task.evaluate()
    assert not info["success"].any() and info["ring_aligned"].all()
    put_wrench(task, [x, y + 0.1, task.rest_z])  # beside the peg
    assert not task.evaluate()["success"].any()


def test_assembly_reward_pulls_the_ring_down_the_peg(make_env):
    """Over the peg's axis the reward beats hovering's best (0.7) from any height and grows as
    the ring comes down, so no height on the way from the Seq's carry to the table pays less
    than the one above it."""
    env = make_env("MWAssembly-v1")
    task = env.unwrapped
    env.reset(seed=0)
    x, y, _ = task.peg_position()[0].tolist()
    rewards = []
    for z in torch.linspace(task.peg_top + 0.08, task.peg_top + 0.001, 12).tolist():
        put_wrench(task, [x + 0.005, y, z])
        info = task.evaluate()
        assert info["ring_aligned"].all() and not info["success"].any()
        rewards.append(float(task.compute_normalized_dense_reward(None, None, info)[0]))
    assert rewards[0] > 0.7 and all(b > a for a, b in zip(rewards, rewards[1:], strict=False))
    put_wrench(task, [x + 0.005, y, task.rest_z])
    info = task.evaluate()
    assert float(task.compute_normalized_dense_reward(None, None, info)[0]) == 1.0


def test_assembly_place_condition_matches_success(make_env):
    """The sim place condition with the task's `condition_params` says what success says, on
    every pose a rigid wrench can take below the peg's top (the peg through its hole or beside
    it) and above it."""
    env = make_env("MWAssembly-v1")
    task = env.unwrapped
    env.reset(seed=0)
    checker = StageConditions({"source": "sim"})
    stage = Stage("maroon peg", held="green wrench", params=task.condition_params()["place"])
    start = TruthSnapshot.capture(env)
    x, y, _ = task.peg_position()[0].tolist()
    clear = task.ring_outer_radius + task.peg_radius + 0.002  # ring beside the peg
    poses = [(0.0, 0.0, task.rest_z), (0.008, 0.0, task.rest_z), (0.0, -0.008, 0.06),
             (0.0, 0.0, task.peg_top + 0.005), (0.0, 0.0, task.peg_top + 0.05)]
    poses += [(clear * math.cos(a), clear * math.sin(a), task.rest_z)
              for a in (0.5, 1.5, 2.5, 3.14)]  # handle side (-y) excluded: it would overlap
    for dx, dy, z in poses:
        put_wrench(task, [x + dx, y + dy, z])
        met = checker.met("place", TruthSnapshot.capture(env), start, stage)
        assert met == bool(task.evaluate()["success"][0]), (dx, dy, z)


@pytest.mark.slow
def test_assembly_oracle_ends_with_both_success_and_the_place_condition(make_env):
    env = make_env("MWAssembly-v1", control_mode="pd_ee_pose", max_episode_steps=2000)
    task = env.unwrapped
    out = Oracle.for_env(env).run(seed=1)
    assert out["success"]
    checker = StageConditions({"source": "sim"})
    stage = Stage("maroon peg", held="green wrench", params=task.condition_params()["place"])
    snap = TruthSnapshot.capture(env)
    assert checker.met("place", snap, snap, stage)


# ------------------------------------------------------------------------- MW-Disassemble
def test_disassemble_starts_on_the_peg_and_needs_a_grasp_and_the_ring_clear(make_env):
    env = make_env("MWDisassemble-v1", control_mode="pd_ee_pose", max_episode_steps=2000)
    task = env.unwrapped
    env.reset(seed=2)
    assert float(task.ring_to_peg()[0]) < 1e-5  # the ring around the peg
    info = task.evaluate()
    assert not info["success"].any() and not info["ring_clear_of_peg"].any()
    x, y, _ = task.peg_position()[0].tolist()
    put_wrench(task, [x, y, task.peg_top + task.ring_tube_radius + 0.01])  # flung up, not held
    info = task.evaluate()
    assert info["ring_clear_of_peg"].all() and not info["success"].any()

    env.reset(seed=2)
    start = TruthSnapshot.capture(env)
    Oracle.for_env(env).solve()
    info = task.evaluate()
    assert info["wrench_grasped"].all() and info["success"].all()
    assert torch.allclose(task.compute_normalized_dense_reward(None, None, info), torch.ones(1))
    # The plan's one stage (grasp) has held by then, with the generic thresholds
    checker = StageConditions({"source": "sim"})
    stage = Stage("green wrench", params=task.condition_params().get("grasp", {}))
    assert checker.met("grasp", TruthSnapshot.capture(env), start, stage)


def test_a_ring_tipped_about_its_far_rim_is_not_raised(make_env):
    """The ring's height is its lowest point: tipped 20° about the rim opposite the handle,
    its centre rises 1.6 cm and its lowest point stays on the table; held 5 mm clear of the
    peg's top by its centre's measure, and tipped so about its centre, it still hooks it."""
    env = make_env("MWDisassemble-v1")
    task = env.unwrapped
    env.reset(seed=0)
    ring = task.ring_centre()[0].clone()
    handle_way = task.handle_position()[0, :2] - ring[:2]
    handle_way = handle_way / handle_way.norm()
    assert torch.allclose(task.ring_bottom(), torch.zeros(1), atol=1e-4)
    across = torch.tensor([handle_way[1], -handle_way[0], 0.0])  # turning about it lifts the handle
    turn = Pose.create_from_pq(q=torch.cat([torch.tensor([math.cos(math.radians(10))]),
                                            math.sin(math.radians(10)) * across])[None])

    def tip(centre_z: float, pivot_out: float) -> None:
        """Lay the wrench level at `centre_z`, then tip it 20° about the horizontal line
        across the handle `pivot_out` from the ring's centre, away from the handle."""
        pivot = torch.cat([ring[:2] - pivot_out * handle_way, torch.tensor([centre_z])])
        put_wrench(task, [*ring[:2].tolist(), centre_z])
        about = Pose.create_from_pq(pivot[None]) * turn * Pose.create_from_pq(-pivot[None])
        task.wrench.set_pose(about * task.wrench.pose)

    tip(task.rest_z, pivot_out=task.ring_radius)
    assert task.handle_position()[0, 2] > ring[2] + 0.03
    rise = float(task.ring_centre()[0, 2] - ring[2])
    assert abs(rise - task.ring_radius * math.sin(math.radians(20))) < 1e-3
    assert abs(float(task.ring_bottom()[0])) < 1e-3
    held_z = task.peg_top + task.ring_tube_radius + 0.005
    tip(held_z, pivot_out=0.0)
    assert not bool(task.evaluate()["ring_clear_of_peg"][0])
    put_wrench(task, [*ring[:2].tolist(), held_z])
    assert bool(task.evaluate()["ring_clear_of_peg"][0])


def test_disassemble_pays_a_tipped_wrench_less_than_a_level_one(make_env):
    """The raise is scaled by Meta-World's `_reward_quat`: 1 for the wrench as placed, 1 -
    2 sin(θ/4) / 0.4 turned by θ about any axis (either sign of its quaternion), so a ring
    tipped 2 cm up the peg is not paid as a ring lifted 2 cm."""
    env = make_env("MWDisassemble-v1")
    task = env.unwrapped
    env.reset(seed=0)
    assert torch.allclose(task.lying_as_placed(), torch.ones(1))
    level = task.wrench.pose
    for axis in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)):
        turn = torch.tensor([[math.cos(0.15), *(math.sin(0.15) * a for a in axis)]])
        for sign in (1.0, -1.0):
            task.wrench.set_pose(Pose.create_from_pq(level.p, sign * quaternion_multiply(
                turn, level.q)))
            expected = 1 - 2 * math.sin(0.3 / 4) / 0.4
            assert abs(float(task.lying_as_placed()[0]) - expected) < 1e-4, (axis, sign)
    task.wrench.set_pose(Pose.create_from_pq(level.p, quaternion_multiply(
        torch.tensor([[math.cos(0.5), math.sin(0.5), 0.0, 0.0]]), level.q)))
    assert float(task.lying_as_placed()[0]) == 0.0  # 1 rad: past Meta-World's 0.4
