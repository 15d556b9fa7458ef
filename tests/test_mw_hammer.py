"""MW-Hammer (MWHammer-v1): ManiSkill's conventions (every obs mode and Panda control mode
steps, seeded resets repeat, state round-trips, rewards in [0, 1]), the nail joint's success
and push condition on set joint positions, the nail staying where it is pushed, the oracle, and
the cameras' view of the labels."""

import numpy as np
import pytest
import torch
from mani_skill.utils.structs.pose import Pose

from psl_ms.sequencing.conditions import Stage, StageConditions, TruthSnapshot
from psl_ms.tasks.names import registered, spec
from psl_ms.tasks.oracle import Oracle

ENV = "MWHammer-v1"
SMALL_CAMERAS = dict(width=64, height=64)


def set_nail(task, q: float) -> None:
    task.box.set_qpos(torch.tensor([[q]]))
    task.box.set_qvel(torch.zeros((1, 1)))


def test_registered_with_the_papers_entry():
    from psl_ms.tasks import resolve

    cls = registered()[ENV]
    assert cls.suite == "metaworld"
    entry = spec("MW-Hammer")
    assert entry.env_id == ENV and entry.reply == cls.paper_reply
    assert entry.plan == (("red hammer", "grasp"), ("nail", "push"))
    assert entry.description == "use the red hammer to push in the nail."
    for name in ("MW-Hammer", "MWHammer", "Hammer", ENV):
        assert resolve(name) == ENV

def test_seeded_resets_repeat_and_stay_in_metaworlds_range(make_env):
    task = make_env(ENV).unwrapped
    poses = []
    for seed in (4, 5, 4):
        task.reset(seed=seed)
        poses.append(task.hammer.pose.raw_pose.clone())
        assert float(task.nail_qpos[0]) == 0.0
        # Meta-World's x in [-0.1, 0.1], y in [0.4, 0.5] (its frame) is ours -y, x - 0.615
        x, y = (float(v) for v in task.hammer.pose.p[0, :2])
        assert -0.215 - 1e-4 <= x <= -0.115 + 1e-4 and -0.1 - 1e-4 <= y <= 0.1 + 1e-4
    assert torch.equal(poses[0], poses[2]) and not torch.equal(poses[0], poses[1])

def test_resting_hammer_and_pushed_nail_stay_put(make_env):
    """The hammer spawns at rest on the table; the nail's damping and friction hold it where it
    was pushed (nothing springs it back)."""
    env = make_env(ENV, control_mode="pd_joint_delta_pos")
    task = env.unwrapped
    env.reset(seed=1)
    hammer = task.hammer.pose.raw_pose.clone()
    set_nail(task, 0.05)
    for _ in range(15):
        env.step(torch.zeros(8))
    assert (task.hammer.pose.raw_pose - hammer).abs().max() < 1e-3
    assert abs(float(task.nail_qpos[0]) - 0.05) < 1e-4
    task.box.set_qvel(torch.tensor([[0.5]]))  # a knock: it slides a little, then stops
    for _ in range(10):
        env.step(torch.zeros(8))
    q = float(task.nail_qpos[0])
    for _ in range(10):
        env.step(torch.zeros(8))
    assert 0.05 < q <= task.nail_travel + 1e-4 and abs(float(task.nail_qpos[0]) - q) < 1e-5


def nail_pushed_from_now(env):
    """The nail stage's sim push condition (the task's `condition_params`), from the state now:
    a call says whether it holds."""
    checker = StageConditions({"source": "sim"})
    stage = Stage("nail", params=env.unwrapped.condition_params()["push"])
    start = TruthSnapshot.capture(env)
    return lambda: checker.met("push", TruthSnapshot.capture(env), start, stage)


def put_hammer_on_nail(task, aside: float = 0.0) -> None:
    """Teleport the hammer (its orientation kept) so that its striking face sits on the back of
    the nail head, its centre `aside` m off the nail's axis sideways."""
    pose = task.hammer.pose
    shift = task.nail_back() - task.hammer_face()
    shift[:, 1] += aside
    task.hammer.set_pose(Pose.create_from_pq(pose.p + shift, pose.q))


def test_success_and_push_condition_follow_the_nails_travel_under_the_hammer(make_env):
    """With the hammer's face on the nail as it goes in, Meta-World's success (qpos > 0.09) and
    the sim push condition with the task's `condition_params`, from the nail's start, say the
    same at every depth."""
    env = make_env(ENV)
    task = env.unwrapped
    env.reset(seed=0)
    pushed = nail_pushed_from_now(env)
    for q in (0.0, 0.03, 0.085, 0.089, 0.0905, 0.095, 0.1):
        set_nail(task, q)
        put_hammer_on_nail(task)
        info = task.evaluate()
        assert pushed() == bool(info["success"][0]) == (q > task.success_travel), q
        assert abs(float(info["hammer_drive"][0]) - q) < 1e-6
        r = task.compute_normalized_dense_reward(None, None, info)
        assert ((0 <= r) & (r <= 1)).all()
    assert torch.allclose(task.compute_normalized_dense_reward(None, None, task.evaluate()),
                          torch.ones(1))
    # A reset forgets the drive
    env.reset(seed=0)
    assert not task.evaluate()["success"].any()


def strike_home(task, aside: float = 0.0) -> dict:
    """Three strikes that send the nail from 0 to 9.4 cm, each 3 cm on ahead of the face, which
    catches up (`aside` m off the nail's axis) before the next. The last evaluate's info."""
    for q in (0.0, 0.032, 0.064):
        set_nail(task, q)
        put_hammer_on_nail(task, aside)  # the face catches up
        task.evaluate()
        set_nail(task, q + 0.03)  # the strike sends the nail on
        info = task.evaluate()
    return info


def test_strikes_that_send_the_nail_on_ahead_of_the_face_count(make_env):
    """A fast push strikes: within a step the nail slides on 2-3 cm ahead of the face, which
    catches up at the next. Each strike's travel is the hammer's, not only what the nail
    moved with the face on it at both ends of a step."""
    env = make_env(ENV)
    task = env.unwrapped
    env.reset(seed=0)
    info = strike_home(task)
    assert abs(float(info["hammer_drive"][0]) - 0.094) < 1e-6
    assert info["success"].all()


def test_the_faces_rim_drives_the_nail_and_a_face_beside_it_does_not(make_env):
    """The face is a disc wider than the nail head: off the nail's axis by less than the two
    radii, its rim is on the head's back and drives it (a policy's strikes land so, 3-6 cm
    aside); clear of the head, the nail's travel is not the hammer's."""
    env = make_env(ENV)
    task = env.unwrapped
    reach = task.nail_head_radius + task.head_parts[1][1]
    for aside, driven in ((0.05, True), (reach + 0.01, False)):
        env.reset(seed=0)
        info = strike_home(task, aside)
        assert bool(info["success"][0]) == driven, aside
        assert abs(float(info["hammer_drive"][0]) - (0.094 if driven else 0.0)) < 1e-6, aside


def test_a_nail_pushed_home_without_the_hammer_is_not_driven(make_env):
    """The shortcut a policy found on Meta-World's joint-only success: the fingers push the nail
    in while the hammer still lies on the table. The push condition holds (it sees the nail's
    travel alone), the task's success does not, not even once the hammer is brought to the
    nail afterwards; its reward stays below the drive's."""
    env = make_env(ENV)
    task = env.unwrapped
    env.reset(seed=0)
    pushed = nail_pushed_from_now(env)
    set_nail(task, 0.095)
    info = task.evaluate()
    assert pushed()
    assert not info["success"].any() and float(info["hammer_drive"][0]) == 0.0
    put_hammer_on_nail(task)
    info = task.evaluate()
    assert not info["success"].any()
    assert float(task.compute_normalized_dense_reward(None, None, info)[0]) < 0.6
    # The drive survives a state round trip, as the joint does
    env.reset(seed=0)
    set_nail(task, 0.05)
    put_hammer_on_nail(task)
    task.evaluate()
    state = task.get_state_dict()
    env.reset(seed=1)
    task.set_state_dict(state)
    assert abs(float(task.evaluate()["hammer_drive"][0]) - 0.05) < 1e-6


def test_oracle_drives_the_nail_and_the_push_condition_fires(make_env):
    env = make_env(ENV, control_mode="pd_ee_pose", max_episode_steps=2000)
    task = env.unwrapped
    env.reset(seed=0)
    pushed = nail_pushed_from_now(env)
    oracle = Oracle.for_env(env)
    oracle.solve()
    info = task.evaluate()
    assert info["success"].all() and info["red_hammer_grasped"].all()
    assert pushed()
    assert oracle.steps <= 200  # inside the registered episode


@pytest.mark.render
def test_cameras_see_the_labels_and_the_nails_estimate_moves_with_it(make_env):
    """Both global views see the hammer and the nail head; the head's vision estimate moves
    as far as the joint does (the label is the head alone, the shaft slides out of sight)."""
    from psl_ms.sequencing.perception import Perceiver

    env = make_env(ENV, obs_mode="rgb+depth+segmentation", render_backend="cpu")
    task = env.unwrapped
    obs, _ = env.reset(seed=2)
    for cam in ("global_left", "global_right"):
        seg = obs["sensor_data"][cam]["segmentation"][0, ..., 0].long()
        for label in task.vocabulary:
            ids = torch.tensor(task.segmentation_ids(label))
            assert torch.isin(seg, ids).sum() >= 20, f"{label} barely in {cam}"
    perceiver = Perceiver()
    before = perceiver.look(task, ["nail"]).estimate("nail", noise=False).position
    set_nail(task, 0.095)
    task.scene.update_render()
    after = perceiver.look(task, ["nail"]).estimate("nail", noise=False).position
    moved = (after - before).cpu().numpy()
    assert np.allclose(moved, [0.095, 0.0, 0.0], atol=0.005), moved


def grasp_the_hammer(psl, trace: list | None = None) -> dict:
    """From PSLEnv's stage start, on the policy's actions: open, to the handle's middle, close,
    lift until the grasp condition moves the episode to the nail's stage. Appends to `trace`
    after each step whether the hammer is grasped, its yaw and its face from the TCP. Returns
    the last step's info."""
    from psl_ms.tasks.base import quaternion_yaw

    task = psl.task
    closing = 0
    for _ in range(25):
        a = torch.zeros(psl.action_space.shape)
        d = task.hammer.pose.p[0] - task.agent.tcp_pose.p[0]
        if closing == 0 and d.norm() > 0.006:
            a[..., :3], a[..., 6] = (d / 0.1).clamp(-1, 1), 1.0
        elif closing < 4:
            closing, a[..., 6] = closing + 1, -1.0
        else:
            a[..., 2], a[..., 6] = 0.5, -1.0
        _, _, _, _, info = psl.step(a)
        if trace is not None:
            trace.append((bool(task.agent.is_grasping(task.hammer)[0]),
                          float(quaternion_yaw(task.hammer.pose.q)[0]),
                          task.hammer_face()[0] - task.agent.tcp_pose.p[0]))
        if int(info["stage"][0]) == 1:
            break
    return info


@pytest.fixture(scope="module")
def psl():
    from psl_ms.env import PSLEnv

    env = PSLEnv(ENV, obs="state", sim_backend="physx_cpu", stage_horizon=25)
    yield env
    env.close()


def test_the_seq_brings_the_held_hammer_to_the_nail_as_it_is_held(psl):
    """PSLEnv (teleport, sim conditions), a scripted grasp of the handle: the Seq's move to the
    nail carries the hammer without turning it in the hand or about it. Turned to the nail's
    grasp yaw, as a grasp would be, the hammer swung some 90° and slipped out of the grasp."""
    for seed in (0, 1):
        psl.reset(seed=seed)
        trace = []
        info = grasp_the_hammer(psl, trace)
        grasped, yaws, offsets = zip(*trace, strict=True)
        assert int(info["stage"][0]) == 1, seed
        first = grasped.index(True)
        assert all(grasped[first:]), (seed, grasped)
        turn = np.abs(np.diff(np.unwrap(yaws[first:])))
        assert turn.max() < 0.05, (seed, yaws)
        moved = torch.stack(offsets[first:]).diff(dim=0).norm(dim=-1)  # face from the TCP
        assert float(moved.max()) < 0.015, (seed, moved)


@pytest.mark.parametrize("estimates", ["sim", "vision"])
def test_the_seq_brings_the_held_hammers_face_just_behind_the_nail(estimates):
    """The nail stage starts with the hammer's striking face lined up behind the nail head,
    `tool_gap` off its back, not with the TCP over the nail (the face 16 cm to the side, which
    a policy's exploration did not cross). Vision finds the face from the cameras' view of the
    held hammer."""
    from psl_ms.env import PSLEnv

    env = PSLEnv(ENV, obs="state", sim_backend="physx_cpu", stage_horizon=25,
                 sequencer={"estimates": estimates})
    gap = env.sequencer.motion.tool_gap
    try:
        for seed in (0, 1):
            env.reset(seed=seed)
            assert int(grasp_the_hammer(env)["stage"][0]) == 1, seed
            assert bool(env.task.agent.is_grasping(env.task.hammer)[0]), seed
            off = (env.task.nail_back() - env.task.hammer_face())[0]
            assert gap <= float(off[0]) < gap + 0.01, (seed, off)
            assert float(off[1:].norm()) < 0.008, (seed, off)
    finally:
        env.close()


def test_a_drive_with_the_held_hammer_fits_in_one_stage(psl):
    """From the nail stage's start, a scripted hand on the policy's actions (the face to just
    behind the nail head, then forward at 0.06 m a step, no finer than a policy) drives the
    nail home within the stage's 25 steps, and the task counts it the hammer's."""
    task = psl.task
    for seed in (0, 1):
        psl.reset(seed=seed)
        assert int(grasp_the_hammer(psl)["stage"][0]) == 1, seed
        for _ in range(25):
            a = torch.zeros(psl.action_space.shape)
            a[..., 6] = -1.0
            to = task.nail_back()[0] - task.hammer_face()[0]
            aim = to - torch.tensor([0.02, 0.0, 0.0])
            if aim[1:].norm() > 0.01 or aim[0] < -0.01:  # line the face up behind the head
                a[..., :3] = (aim / 0.1).clamp(-1, 1)
            else:
                a[..., 0], a[..., 1:3] = 0.6, (to[1:] / 0.1).clamp(-1, 1)
            _, _, _, truncated, info = psl.step(a)
            if bool(info["success"][0]) or bool(truncated[0]):
                break
        assert bool(info["success"][0]), (seed, float(task.hammer_drive[0]),
                                          float(task.nail_qpos[0]))
