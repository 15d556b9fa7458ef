"""Every PSL task builds, steps, seeds deterministically and judges success correctly."""

import pytest
import torch
from mani_skill.utils.structs.pose import Pose

from psl_ms.tasks import resolve
from psl_ms.tasks.names import TASKS, registered_ids, spec

BUILT = registered_ids()
NUT_TASKS = [i for i in BUILT if i.startswith("NutAssembly")]


def object_positions(env) -> torch.Tensor:
    task = env.unwrapped
    return torch.cat([task.object_pose(label).p for label in sorted(task.vocabulary)])


def test_foundation_tasks_are_registered():
    for env_id in ("Lift-v1", "NutAssembly-v1", "NutAssemblySquare-v1", "NutAssemblyRound-v1"):
        assert env_id in BUILT


@pytest.mark.parametrize("env_id", BUILT)
def test_builds_steps_and_seeds(make_env, env_id):
    env = make_env(env_id)
    task = env.unwrapped
    assert set(task.vocabulary) == set(spec(env_id).labels)
    assert task.description == spec(env_id).description
    obs, info = env.reset(seed=1)
    assert not info["success"].any()
    first = object_positions(env), task.get_state()
    env.reset(seed=2)
    other = task.get_state()  # a kitchen randomizes only the robot and its kettle
    env.reset(seed=1)
    again = object_positions(env), task.get_state()
    assert torch.allclose(first[0], again[0], atol=1e-6)
    assert torch.allclose(first[1], again[1], atol=1e-6)
    assert not torch.allclose(first[1], other, atol=1e-4)
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert torch.isfinite(reward).all() and torch.isfinite(obs).all()
    normalized = task.compute_normalized_dense_reward(obs, None, info)
    assert ((0 <= normalized) & (normalized <= 1)).all()


# Each obs mode and each Panda control mode once per task, three builds: (obs, control) pairs.
MODES = [("rgb+depth+segmentation", "pd_ee_delta_pose"), ("state_dict", "pd_ee_pose"),
         ("state", "pd_joint_pos")]


@pytest.mark.render
@pytest.mark.parametrize("env_id", BUILT)
def test_each_obs_mode_and_panda_control_mode_steps(make_env, env_id):
    for obs_mode, control_mode in MODES:
        pixels = obs_mode.startswith("rgb")
        kwargs = dict(render_backend="cpu", sensor_configs=dict(width=32, height=32)) \
            if pixels else {}
        env = make_env(env_id, obs_mode=obs_mode, control_mode=control_mode, **kwargs)
        task = env.unwrapped
        env.reset(seed=0)
        for _ in range(2):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert torch.isfinite(reward).all(), (obs_mode, control_mode)
            normalized = task.compute_normalized_dense_reward(obs, None, info)
            assert ((0 <= normalized) & (normalized <= 1)).all(), control_mode
            assert "success" in info
        if pixels:
            cams = obs["sensor_data"]
            assert {"global_left", "global_right", "hand_camera"} <= set(cams)
            for cam in cams.values():
                assert cam["rgb"].shape[1:] == (32, 32, 3)
                assert cam["depth"].shape[1:] == (32, 32, 1)
                assert cam["segmentation"].shape[1:] == (32, 32, 1)
        elif obs_mode == "state":
            assert torch.isfinite(obs).all()
        env.close()


@pytest.mark.parametrize("env_id", BUILT)
def test_state_dict_round_trips(make_env, env_id):
    env = make_env(env_id)
    task = env.unwrapped
    env.reset(seed=3)
    for _ in range(3):
        env.step(env.action_space.sample())
    saved = task.get_state_dict()
    poses = {label: task.object_pose(label).raw_pose.clone() for label in task.vocabulary}
    qpos = task.agent.robot.get_qpos().clone()
    for _ in range(5):
        env.step(env.action_space.sample())
    task.set_state_dict(saved)
    for label, pose in poses.items():
        assert torch.allclose(task.object_pose(label).raw_pose, pose, atol=1e-6), label
    assert torch.allclose(task.agent.robot.get_qpos(), qpos, atol=1e-6)
    again = task.get_state_dict()
    for key in ("actors", "articulations"):
        for name, value in saved[key].items():
            assert torch.allclose(again[key][name], value, atol=1e-6), name
    assert set(saved.get("task", {})) == set(task.episode_buffers)
    for name, value in saved.get("task", {}).items():  # a latch or a running sum of the task's
        assert torch.equal(again["task"][name], value), name


@pytest.mark.parametrize("env_id", NUT_TASKS)
def test_nut_on_peg_is_success_and_beside_is_not(make_env, env_id):
    env = make_env(env_id)
    task = env.unwrapped
    env.reset(seed=0)
    for geo in task.nuts:  # centre each nut on its peg, resting on the table
        peg = task.peg_position(geo.key).clone()
        peg[:, 2] = geo.thickness / 2
        task.nut_actors[geo.key].set_pose(Pose.create_from_pq(peg))
    info = task.evaluate()
    assert info["success"].all()
    geo = task.nuts[0]
    beside = task.peg_position(geo.key).clone()
    beside[:, 1] += 0.12
    beside[:, 2] = geo.thickness / 2
    task.nut_actors[geo.key].set_pose(Pose.create_from_pq(beside))
    info = task.evaluate()
    assert not info["success"].any()
    assert not info[f"{geo.key}_on_peg"].any()
    # Hovering above the peg top is not "on the peg" either.
    above = task.peg_position(geo.key).clone()
    above[:, 2] = task.peg_top + 0.02
    task.nut_actors[geo.key].set_pose(Pose.create_from_pq(above))
    assert not task.evaluate()[f"{geo.key}_on_peg"].any()


@pytest.mark.parametrize("env_id", ["PickPlaceCan-v1", "NutAssemblyRound-v1"])
def test_a_released_object_counts_once_the_tcp_is_past_robosuites_reach(make_env, env_id):
    """robosuite counts an item in its bin, or a nut on its peg, once `r_reach < 0.6` for
    `r_reach = 1 - tanh(10 d)`, d the grip site's distance to the object: beyond 4.24 cm."""
    env = make_env(env_id)
    task = env.unwrapped
    env.reset(seed=0)
    actor = next(iter({**getattr(task, "item_actors", {}),
                       **getattr(task, "nut_actors", {})}.values()))
    for d in (0.040, 0.045):  # beside the hand, no step: no contact, so nothing is grasped
        actor.set_pose(Pose.create_from_pq(task.agent.tcp_pose.p + torch.tensor([0.0, 0.0, d])))
        r_reach = 1 - torch.tanh(10 * torch.linalg.norm(task.agent.tcp_pose.p - actor.pose.p,
                                                        dim=-1))
        assert torch.equal(task.gripper_away(actor), r_reach < 0.6)
        assert bool(task.gripper_away(actor).all()) is (d > 0.0424)
        # A grasp the caller has already queried is taken as given.
        held = torch.ones_like(r_reach, dtype=torch.bool)
        assert not task.gripper_away(actor, held).any()
        assert torch.equal(task.gripper_away(actor, ~held), r_reach < 0.6)


def test_lift_success_needs_height_and_a_grasp(make_env):
    from psl_ms.tasks.oracle import Oracle

    env = make_env("Lift-v1", control_mode="pd_ee_pose")
    task = env.unwrapped
    env.reset(seed=0)
    assert not task.evaluate()["success"].any()
    raised = task.cube.pose.p.clone()
    raised[:, 2] = 0.1
    task.cube.set_pose(Pose.create_from_pq(raised))  # in the air, not held: a flick
    info = task.evaluate()
    assert info["lifted"].all() and not info["success"].any()
    env.reset(seed=0)
    Oracle.for_env(env).solve()  # grasp and lift
    assert task.evaluate()["success"].all()


def test_unknown_env_lists_psl_tasks():
    with pytest.raises(ValueError, match="NutAssembly") as err:
        resolve("NutAssmbly")
    assert "Lift" in str(err.value)


def test_names_resolve_to_one_id():
    for name in ("NutAssembly", "RS-NutAssembly", "NutAssembly-v1", "nutassembly"):
        assert resolve(name) == "NutAssembly-v1"
    assert resolve("RS-NutRound") == "NutAssemblyRound-v1"
    assert resolve("NutSquare") == "NutAssemblySquare-v1"
    ids = [t.env_id for t in TASKS]
    assert len(ids) == len(set(ids))


@pytest.mark.render
def test_cameras_see_every_label(make_env):
    env = make_env("NutAssembly-v1", obs_mode="rgb+depth+segmentation",
                   render_backend="cpu", sensor_configs=dict(width=96, height=96))
    task = env.unwrapped
    obs, _ = env.reset(seed=3)
    cams = obs["sensor_data"]
    assert {"global_left", "global_right", "hand_camera"} <= set(cams)
    for cam in cams.values():
        assert cam["rgb"].shape[-1] == 3 and cam["depth"].shape[-1] == 1
        assert cam["segmentation"].shape[-1] == 1
    for cam in ("global_left", "global_right"):
        assert "intrinsic_cv" in obs["sensor_param"][cam]
        assert (cams[cam]["depth"] > 0).float().mean() > 0.5
    seen = torch.cat([cams[c]["segmentation"].flatten() for c in ("global_left", "global_right")])
    for label in task.vocabulary:
        ids = torch.tensor(task.segmentation_ids(label), dtype=seen.dtype)
        assert torch.isin(seen, ids).any(), f"{label} is in neither global view"
    robot = torch.tensor(task.robot_segmentation_ids(), dtype=seen.dtype)
    assert torch.isin(seen, robot).any()


@pytest.mark.parametrize("env_id", BUILT)
def test_state_observation_does_not_read_info(make_env, env_id):
    """`obs_reads_info = False` lets PSL re-read observations without `evaluate`: hold it true."""
    env = make_env(env_id, render_backend="none")
    env.reset(seed=0)
    task = env.unwrapped
    assert not task.obs_reads_info
    assert torch.equal(task.get_obs(), task.get_obs({}))


@pytest.mark.parametrize("env_id", BUILT)
def test_a_task_class_says_what_psl_needs_to_know(env_id):
    """Description, plan, labels, approach, condition thresholds and oracle live on the task
    (no table elsewhere looks its name up)."""
    from psl_ms.sequencing.conditions import DEFAULTS
    from psl_ms.tasks.names import registered

    cls = registered()[env_id]
    assert cls.description and cls.reference_plan and cls.paper_name
    assert {region for region, _ in cls.reference_plan} <= set(cls.labels)
    assert {c for _, c in cls.reference_plan} <= set(DEFAULTS)
    assert cls.grasp_part in ("centre", "handle")
    assert all(len(a) == 3 and a[2] == 0 and any(a[:2]) for a in cls.approach.values())
    assert 0 < cls.grasp_offset < 0.3 and 0 < cls.place_offset < 0.3
    assert cls.oracle is not None, f"{env_id} has no oracle"
    short = env_id.removesuffix("-v1")
    for name in (env_id, short, cls.paper_name, *cls.aliases):
        assert resolve(name) == env_id, name


@pytest.mark.parametrize("entry", TASKS, ids=lambda e: e.paper_name)
def test_the_papers_benchmark_is_read_off_the_task_classes(entry):
    """The planner's benchmark has the paper's 23 tasks, each found by its paper name and
    registry id, with the class's own description, plan and Appendix F reply."""
    from psl_ms.tasks.names import registered

    assert len(TASKS) == 23
    cls = registered()[entry.env_id]
    assert spec(entry.paper_name) == spec(entry.env_id) == entry
    assert entry.reply == cls.paper_reply and entry.plan == cls.reference_plan
    assert resolve(entry.paper_name) == resolve(entry.short_name) == entry.env_id
