"""Door and the PickPlace family: success checks, the latch, the oracles and the global views."""

import numpy as np
import pytest
import torch
from mani_skill.utils.structs.pose import Pose

from psl_ms.tasks.names import spec
from psl_ms.tasks.oracle import Oracle
from psl_ms.tasks.robosuite.pick_place import COMPARTMENT_LABELS

PICK_PLACE = ["PickPlaceCan-v1", "PickPlaceMilk-v1", "PickPlaceCereal-v1", "PickPlaceBread-v1",
              "PickPlaceCanBread-v1", "PickPlaceCerealMilk-v1"]


def rest_on_floor(task, item, xy: torch.Tensor):
    """Stand an item upright on the bin floor at world xy."""
    xyz = torch.zeros((task.num_envs, 3))
    xyz[:, :2] = xy
    xyz[:, 2] = task.floor_top + item.half_size[2]
    task.item_actors[item.key].set_pose(Pose.create_from_pq(xyz))


def test_names_resolve_for_the_new_tasks():
    from psl_ms.tasks import resolve

    for name in ("Can", "RS-Can", "PickPlaceCan", "PickPlaceCan-v1"):
        assert resolve(name) == "PickPlaceCan-v1"
    assert resolve("RS-CerealMilk") == "PickPlaceCerealMilk-v1"
    assert resolve("RS-Door") == "Door-v1"


@pytest.mark.parametrize("env_id", PICK_PLACE)
def test_items_in_their_quadrants_succeed_and_elsewhere_fail(make_env, env_id):
    env = make_env(env_id)
    task = env.unwrapped
    env.reset(seed=0)
    plan = spec(env_id).plan  # the paper's plan sends each item to the quadrant it succeeds in
    placements = {plan[i][0]: plan[i + 1][0] for i in range(0, len(plan), 2)}
    assert placements == {item.label: item.bin_label for item in task.items}
    for item in task.items:
        rest_on_floor(task, item, task.compartment_center(item.compartment))
    info = task.evaluate()
    assert info["success"].all()
    for item in task.items:
        assert info[f"{item.key}_in_bin"].all() and not info[f"{item.key}_grasped"].any()
    assert torch.allclose(task.compute_normalized_dense_reward(None, None, info),
                          torch.ones(task.num_envs))

    item = task.items[0]
    for compartment in COMPARTMENT_LABELS:
        if compartment != item.compartment:
            rest_on_floor(task, item, task.compartment_center(compartment))
            info = task.evaluate()
            assert not info["success"].any() and not info[f"{item.key}_in_bin"].any()
    # Above its quadrant but more than 10 cm over the bin is not in it.
    xyz = torch.zeros((task.num_envs, 3))
    xyz[:, :2] = task.compartment_center(item.compartment)
    xyz[:, 2] = task.bin_z + task.placed_height + 0.02
    task.item_actors[item.key].set_pose(Pose.create_from_pq(xyz))
    assert not task.evaluate()[f"{item.key}_in_bin"].any()


def test_quadrants_follow_robosuite_ids(make_env):
    task = make_env("PickPlaceCanBread-v1").unwrapped
    x, y = task.target_bin_xy
    centre = {c: task.compartment_center(c).tolist() for c in COMPARTMENT_LABELS}
    # robosuite: ids 0 (milk), 2 (cereal) toward the robot; ids 0, 1 (bread) toward the source bin
    assert centre[0][0] < x and centre[2][0] < x and centre[1][0] > x and centre[3][0] > x
    assert centre[0][1] < y and centre[1][1] < y and centre[2][1] > y and centre[3][1] > y
    assert COMPARTMENT_LABELS == {3: "bin 1", 0: "bin 2", 2: "bin 3", 1: "bin 4"}
    # each quadrant's floor actor (what segmentation and perception see) sits under its centre
    for compartment, label in COMPARTMENT_LABELS.items():
        floor = task.vocabulary[label][0].pose.p[0, :2]
        assert torch.linalg.norm(floor - task.compartment_center(compartment)) < 0.005


def test_pick_place_items_spawn_apart_inside_the_source_bin(make_env):
    env = make_env("PickPlaceCerealMilk-v1")
    task = env.unwrapped
    half = torch.tensor(task.floor_half[:2]) - task.wall_half_thickness
    for seed in range(8):
        env.reset(seed=seed)
        xy = {}
        for item in task.items:
            p = task.item_actors[item.key].pose.p[0]
            xy[item.key] = p[:2]
            rel = (p[:2] - torch.tensor(task.source_bin_xy)).abs()
            assert (rel + item.footprint_radius < half).all()
            assert abs(p[2] - task.floor_top - item.half_size[2]) < 1e-4
        cereal, milk = task.items
        gap = torch.linalg.norm(xy["cereal"] - xy["milk"])
        assert gap > cereal.footprint_radius + milk.footprint_radius


def test_door_success_needs_the_hinge_not_the_handle(make_env):
    env = make_env("Door-v1")
    task = env.unwrapped
    env.reset(seed=0)
    task.door.set_qpos(torch.tensor([[0.0, 1.2]]))  # hinge, latch
    assert not task.evaluate()["success"].any()
    task.door.set_qpos(torch.tensor([[0.35, 0.0]]))
    info = task.evaluate()
    assert info["success"].all()
    assert task.compute_dense_reward(None, None, info).item() == 1.0


def test_door_latch_holds_until_the_handle_turns(make_env):
    env = make_env("Door-v1")
    task = env.unwrapped
    idle = np.zeros(env.action_space.shape, dtype=np.float32)

    def pull(latch_torque: float) -> float:
        env.reset(seed=0)
        for i in range(40):  # turn the handle first, then pull the door
            task.door.set_qf(torch.tensor([[3.0 if i >= 15 else 0.0, latch_torque]]))
            env.step(idle)
        return task.hinge_qpos.item()

    assert pull(0.0) < 0.05
    assert pull(0.4) < 0.05  # a lever turned ~0.4 rad still catches
    assert pull(1.2) > task.open_threshold


def test_a_door_opening_fits_in_one_stage():
    """RS-Door's one stage. From the Seq's stage start (teleport, sim estimates: in front of
    the lever, fingers over and under it), a scripted hand on the policy's actions opens the
    door within 25 steps: in to the lever's grasp point, close, swing the grasp round the
    lever's pivot with the wrist rolling along until the latch is free, then pull round the
    hinge; every step of the pull pays more than the one before (robosuite's reward pays
    nothing for the door's swing)."""
    from mani_skill.utils.geometry.rotation_conversions import quaternion_to_matrix

    from psl_ms.env import PSLEnv

    psl = PSLEnv("Door", obs="state", sim_backend="physx_cpu", stage_horizon=25)
    task = psl.task
    try:
        for seed in (0, 1):
            psl.reset(seed=seed)
            rot = quaternion_to_matrix(task.agent.tcp_pose.q)[0]
            assert float(rot[2, 1]) < -0.99 and abs(float(rot[2, 2])) < 0.01  # closing down
            normal = quaternion_to_matrix(task.frame_link.pose.q)[0][:, 1]
            phase, count, steps, success, pull_rewards = "in", 0, 0, False, []
            while not success and steps < 25:
                a = torch.zeros(psl.action_space.shape)
                a[..., 6] = -1.0
                tcp, grasp = task.agent.tcp_pose.p[0], task.handle_grasp_position()[0]
                if phase == "in" and float(torch.linalg.norm(grasp - tcp)) > 0.01 and count < 4:
                    a[..., :3], a[..., 6] = ((grasp - tcp) / 0.1).clamp(-1, 1), 1.0
                    count += 1
                elif phase in ("in", "close") and count < 7:
                    phase, count = "close", max(count, 4) + 1
                elif abs(float(task.handle_qpos[0])) < 0.9 and count < 19:  # turn the lever
                    phase, count = "turn", count + 1
                    arm = tcp - task.handle_link.pose.p[0]
                    a[..., :3] = torch.linalg.cross(-normal, arm) / 0.11
                    a[..., 3:6] = -normal
                else:  # round the hinge, towards the handle side
                    phase = "pull"
                    r = (tcp - task.hinge_axis_point()[0])[:2]
                    t = torch.stack([-r[1], r[0]]) / torch.linalg.norm(r)
                    a[..., :2] = 0.5 * (t if float(t @ normal[:2]) > 0 else -t)
                _, reward, _, _, info = psl.step(a)
                success, steps = bool(info["success"][0]), steps + 1
                if phase == "pull":
                    pull_rewards.append(float(reward[0]))
            assert success, (seed, float(task.handle_qpos[0]), float(task.hinge_qpos[0]))
            assert steps < 22, steps
            gains = [b - a for a, b in zip(pull_rewards, pull_rewards[1:], strict=False)]
            assert min(gains) > 0.03, (seed, pull_rewards)
    finally:
        psl.close()


@pytest.mark.parametrize("env_id", ["Door-v1", "PickPlaceCan-v1"])
def test_oracle_solves(make_env, env_id):
    env = make_env(env_id, control_mode="pd_ee_pose", max_episode_steps=2000)
    out = Oracle.for_env(env).run(seed=7)
    assert out["success"], out


def _world_points(obs, cam: str) -> torch.Tensor:
    """Back-project a camera's depth image to world points, (H, W, 3)."""
    depth = obs["sensor_data"][cam]["depth"][0, ..., 0].float() / 1000.0
    intrinsic = obs["sensor_param"][cam]["intrinsic_cv"][0]
    cam2world = torch.linalg.inv(torch.cat([obs["sensor_param"][cam]["extrinsic_cv"][0],
                                            torch.tensor([[0.0, 0, 0, 1]])]))
    v, u = torch.meshgrid(torch.arange(depth.shape[0]), torch.arange(depth.shape[1]),
                          indexing="ij")
    x = (u + 0.5 - intrinsic[0, 2]) / intrinsic[0, 0] * depth
    y = (v + 0.5 - intrinsic[1, 2]) / intrinsic[1, 1] * depth
    points = torch.stack([x, y, depth, torch.ones_like(depth)], dim=-1)
    return (points @ cam2world.T)[..., :3]


@pytest.mark.render
def test_global_views_see_every_label_and_the_quadrants(make_env):
    env = make_env("PickPlaceCanBread-v1", obs_mode="rgb+depth+segmentation",
                   render_backend="cpu", sensor_configs=dict(width=96, height=96))
    task = env.unwrapped
    obs, _ = env.reset(seed=3)
    cams = ("global_left", "global_right")
    for label in task.vocabulary:
        ids = torch.tensor(task.segmentation_ids(label))
        seen = [torch.isin(obs["sensor_data"][c]["segmentation"][0, ..., 0].long(), ids)
                for c in cams]
        assert any(s.any() for s in seen), f"{label} is in neither global view"
        if label.startswith("bin "):  # a quadrant's points locate it (its floor's visible part)
            points = torch.cat([_world_points(obs, c)[s] for c, s in zip(cams, seen, strict=True)])
            floor = task.vocabulary[label][0].pose.p[0]
            assert (points[:, 2] - task.floor_top).abs().median() < 0.005
            assert torch.linalg.norm(points[:, :2].mean(0) - floor[:2]) < 0.05, label
