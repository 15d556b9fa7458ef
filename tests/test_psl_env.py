"""The PSL episode: sequencing to each stage, stage conditions and timeouts, the E2E baseline."""

import numpy as np
import pytest
import torch

from psl_ms.env import OFFSET_UNIT, E2EEnv, PSLEnv, runs_alike

FAST = dict(obs="state", conditions="sim")


def tcp(env):
    return env.task.agent.tcp_pose.p[0]


def act(delta_z: float = 0.0, grip: float = 1.0) -> torch.Tensor:
    return torch.tensor([0, 0, delta_z, 0, 0, 0, grip], dtype=torch.float32)


@pytest.fixture(scope="module")
def lift():
    env = PSLEnv("Lift", **FAST)
    yield env
    env.close()


def test_reset_sequences_to_the_first_stage(lift):
    obs, info = lift.reset(seed=0)
    cube = lift.task.object_pose("red cube").p[0]
    assert obs.shape == (1, *lift.frame_shape) and obs.dtype == torch.float32
    assert torch.allclose(tcp(lift)[:2], cube[:2], atol=0.01)
    assert tcp(lift)[2] - cube[2] == pytest.approx(0.04, abs=0.01)
    assert info["sequence_failed"] == 0 and info["mp_time"] >= 0


def test_stage_times_out_after_the_horizon(lift):
    lift.reset(seed=1)
    for k in range(lift.stage_horizon):
        _, reward, terminated, truncated, info = lift.step(act())
        assert torch.isfinite(reward).all()
        if k < lift.stage_horizon - 1:
            assert not (terminated | truncated).any()
    assert info["stage_timeout"].all() and not info["condition_met"].any()
    assert truncated.all()  # the plan's only stage ran out: the episode ends unsolved


GRASP_AND_LIFT = [act(-0.2)] * 3 + [act(0.0, -1.0)] * 6 + [act(0.15, -1.0)] * 6


def run_until_condition(env) -> tuple[int | None, torch.Tensor]:
    for k, a in enumerate(GRASP_AND_LIFT):
        _, _, _, truncated, info = env.step(a)
        if info["condition_met"].any():
            return k, truncated
    return None, truncated


def test_last_stage_condition_keeps_the_policy_in_control(lift):
    lift.reset(seed=2)
    met_at, truncated = run_until_condition(lift)
    assert met_at is not None and met_at < lift.stage_horizon
    # Nowhere to sequence to after the only stage: act on until success or the timeout.
    assert int(lift.stage[0]) == 0 and not truncated.any()


def test_success_ends_the_episode_unless_terminations_are_ignored(lift):
    """By default the step that succeeds terminates; with `ignore_terminations` (the official
    code's `ignore_done`, the training default) the policy acts on to the last stage's
    timeout, and `success_once` keeps what happened on the way."""
    hold = GRASP_AND_LIFT + [act(0.0, -1.0)] * lift.stage_horizon
    lift.reset(seed=2)
    for a in hold:
        _, _, terminated, truncated, info = lift.step(a)
        if terminated.any() or truncated.any():
            break
    assert terminated.all() and info["success"].all() and lift.stage_steps[0] < lift.stage_horizon
    ends = PSLEnv("Lift", ignore_terminations=True, **FAST)
    try:
        ends.reset(seed=2)
        for k, a in enumerate(hold[:ends.stage_horizon]):
            _, _, terminated, truncated, info = ends.step(a)
            assert not terminated.any()
            assert bool(truncated[0]) == (k == ends.stage_horizon - 1)
        assert info["success_once"].all()
        ends.reset(seed=3)
        assert not ends.success_once.any()
    finally:
        ends.close()


def test_condition_advances_to_the_next_stage_before_the_timeout():
    env = PSLEnv("Lift", plan=[("red cube", "grasp"), ("red cube", "grasp")], **FAST)
    try:
        env.reset(seed=2)
        met_at, _ = run_until_condition(env)
        assert met_at is not None and met_at < env.stage_horizon
        assert int(env.stage[0]) == 1 and int(env.stage_steps[0]) == 0
    finally:
        env.close()


def test_plans_differing_only_in_the_last_condition_run_alike(lift):
    """The figure eval_planner reports beside exact match: checked here on the env itself."""
    assert lift.plan == (("red cube", "grasp"),)
    pushed = PSLEnv("Lift", plan=[("red cube", "push")], **FAST)
    try:
        assert runs_alike(lift.plan, pushed.plan)
        runs = []
        for env in (lift, pushed):
            obs, _ = env.reset(seed=4)
            trace, met = [obs], []
            for a in GRASP_AND_LIFT + [act(0.1, -1.0)] * 4:
                obs, reward, terminated, truncated, info = env.step(a)
                trace += [obs, reward, terminated, truncated, env.stage.clone(), tcp(env)]
                met.append(bool(info["condition_met"].any()))
            runs.append((trace, met))
        (grasped, met_grasp), (pushing, met_push) = runs
        assert met_grasp != met_push  # the last condition was judged differently ...
        for x, y in zip(grasped, pushing, strict=True):  # ... and changed nothing
            assert torch.equal(torch.as_tensor(x), torch.as_tensor(y))
    finally:
        pushed.close()


@pytest.mark.parametrize(("a", "b", "alike"), [
    ([("door handle", "grasp")], [("door handle", "open")], True),
    ([("can", "grasp"), ("bin 1", "place")], [("can", "grasp"), ("bin 1", "place")], True),
    ([("can", "grasp"), ("bin 1", "place")], [("can", "grasp"), ("bin 1", "push")], False),
    ([("can", "grasp"), ("bin 1", "place")], [("can", "push"), ("bin 1", "place")], False),
    ([("can", "grasp"), ("bin 1", "place")], [("can", "grasp"), ("bin 2", "place")], False),
    ([("cube", "grasp")], [("cube", "grasp"), ("bin", "place")], False),
    ([("milk", "grasp"), ("bin 2", "place"), ("cereal", "grasp"), ("bin 3", "place")],
     [("cereal", "grasp"), ("bin 3", "place"), ("milk", "grasp"), ("bin 2", "place")], False),
    ([], [], True),
    ([], [("cube", "grasp")], False),
])
def test_runs_alike(a, b, alike):
    assert runs_alike(a, b) is alike and runs_alike(b, a) is alike


def nut_in_hand(make_env, env_id: str, key: str, seed: int, **kwargs):
    """A nut task whose nut `key` the oracle has picked by its handle (a privileged scripted
    grasp, closing across the nut's yaw) and lifted: (task, the nut's actor, the oracle)."""
    import math

    from psl_ms.tasks.base import quaternion_yaw
    from psl_ms.tasks.oracle import Oracle

    env = make_env(env_id, control_mode="pd_ee_pose", **kwargs)
    env.reset(seed=seed)
    task = env.unwrapped
    nut = task.nut_actors[key]
    oracle = Oracle.for_env(env)
    oracle.pick(task.handle_position(key)[0].numpy(),
                float(quaternion_yaw(nut.pose.q)[0]) + math.pi / 2, lift_z=0.08)
    return task, nut, oracle


def test_teleport_to_a_place_stage_carries_the_grasped_nut(make_env):
    from psl_ms.sequencing.sequencer import Sequencer

    task, nut, oracle = nut_in_hand(make_env, "NutAssemblyRound-v1", "silver_nut", seed=0)
    assert task.agent.is_grasping(nut).all()
    lever = (nut.pose.p - task.agent.tcp_pose.p)[0]
    assert lever[:2].norm() > 0.04  # held by the handle, 6 cm from the nut's centre

    outcome = Sequencer(task, {"motion": {"mode": "teleport"}}).move_to(
        "silver peg", "place", torch.tensor([0]), held="silver nut")
    assert outcome.reached.all()
    peg = task.peg_position("silver_nut")[0]
    # The nut's centre, not the TCP, comes over the peg; the nut swung (the handle toward the
    # robot, within reach) but stayed where it is in the hand.
    assert torch.linalg.norm(nut.pose.p[0, :2] - peg[:2]) < 0.01
    now = (nut.pose.p - task.agent.tcp_pose.p)[0]
    assert abs(float(now.norm() - lever.norm())) < 0.01
    assert float(task.agent.tcp_pose.p[0, 0]) < float(peg[0])  # on the robot's side
    oracle.grip(task.agent.tcp_pose.p[0].numpy(), oracle.tcp()[1], -1.0, steps=3)
    assert task.agent.is_grasping(nut).all()  # still in the hand after the jump


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_square_nut_arrives_square_to_its_peg_and_drops_on_it(make_env, seed):
    """A place turns the held nut square to the robot's axes (whole quarter turns), as the
    official code places at the reset orientation: whatever the nut's spawn yaw, it comes square
    to the peg, whose hole clears it by 0.15 mm at 45°, and falls onto it when the hand opens."""
    import math

    from psl_ms.sequencing.sequencer import Sequencer
    from psl_ms.tasks.base import quaternion_yaw

    task, nut, oracle = nut_in_hand(make_env, "NutAssemblySquare-v1", "gold_nut", seed)
    assert task.agent.is_grasping(nut).all()

    outcome = Sequencer(task, {"motion": {"mode": "teleport"}}).move_to(
        "gold peg", "place", torch.tensor([0]), held="gold nut")
    assert outcome.reached.all()
    off_square = float(quaternion_yaw(nut.pose.q)[0]) % (math.pi / 2)
    assert min(off_square, math.pi / 2 - off_square) < math.radians(3)
    peg = task.peg_position("gold_nut")[0]
    assert torch.linalg.norm(nut.pose.p[0, :2] - peg[:2]) < 0.005
    oracle.grip(task.agent.tcp_pose.p[0].numpy(), oracle.tcp()[1], 1.0, steps=20)
    # Down the peg, not resting on its top nor fallen beside it (the hole clears it by 6.75 mm).
    assert float(nut.pose.p[0, 2]) < task.peg_top - 0.02
    assert torch.linalg.norm(nut.pose.p[0, :2] - peg[:2]) < 0.007


def test_with_vision_a_held_nut_turns_square_by_the_hand(make_env):
    """The global cameras see little of a nut in the hand (its yaw from them was 36° off on this
    seed), so with vision estimates the place reads the nut's yaw off the hand that grasped it."""
    import math

    from psl_ms.sequencing.sequencer import Sequencer
    from psl_ms.tasks.base import quaternion_yaw

    task, nut, _ = nut_in_hand(make_env, "NutAssemblySquare-v1", "gold_nut", seed=1,
                               render_backend="cpu",
                               sensor_configs={c: dict(width=128, height=128)
                                               for c in ("global_left", "global_right")})
    outcome = Sequencer(task, {"estimates": "vision", "motion": {"mode": "teleport"}}).move_to(
        "gold peg", "place", torch.tensor([0]), held="gold nut")
    assert outcome.reached.all()
    off_square = float(quaternion_yaw(nut.pose.q)[0]) % (math.pi / 2)
    assert min(off_square, math.pi / 2 - off_square) < math.radians(6)


@pytest.mark.parametrize("estimates", ["sim", "vision"])
def test_nut_grasps_close_over_the_handle(make_env, estimates):
    from psl_ms.sequencing.sequencer import Sequencer

    kwargs = {} if estimates == "sim" else dict(
        render_backend="cpu", sensor_configs={c: dict(width=128, height=128)
                                              for c in ("global_left", "global_right")})
    env = make_env("NutAssemblyRound-v1", **kwargs)
    env.reset(seed=3)
    task = env.unwrapped
    handle = task.handle_position("silver_nut")[0]
    centre = task.nut_actors["silver_nut"].pose.p[0]
    handles = Sequencer(task, {"estimates": estimates, "motion": {
        "mode": "teleport", "grasp_part": "handle"}})
    target, est = handles.target("silver nut", "grasp")
    assert torch.linalg.norm(target.p[0, :2] - handle[:2]) < 0.012
    assert torch.linalg.norm(est.position[0, :2] - centre[:2]) < 0.015
    centres = Sequencer(task, {"estimates": estimates, "motion": {
        "mode": "teleport", "grasp_part": "centre"}})
    assert torch.linalg.norm(centres.target("silver nut", "grasp")[0].p[0, :2] - handle[:2]) > 0.03


def test_fixed_timeout_ablation_ignores_conditions():
    env = PSLEnv("Lift", termination="timeout", **FAST)
    try:
        env.reset(seed=2)
        for _ in range(5):
            _, _, _, _, info = env.step(act(-0.1, -1.0))
        assert "condition_met" not in info and not info["stage_timeout"].any()
        for _ in range(20):
            _, _, _, _, info = env.step(act(-0.1, -1.0))
        assert info["stage_timeout"].all() and int(env.stage[0]) == 1
    finally:
        env.close()


def test_e2e_has_no_stages_and_the_task_horizon():
    env = E2EEnv("Lift", obs="state", horizon=7)
    try:
        env.reset(seed=0)
        for _ in range(7):
            _, _, terminated, truncated, info = env.step(act())
        assert truncated.all() and "condition_met" not in info
    finally:
        env.close()
    env = E2EEnv("Lift", obs="state")
    try:
        assert env.horizon == 100  # the task's registered max_episode_steps
    finally:
        env.close()


def test_bad_options_are_rejected():
    with pytest.raises(ValueError, match="obs must be"):
        PSLEnv("Lift", obs="depth")
    with pytest.raises(ValueError, match="PSL tasks"):
        PSLEnv("NoSuchTask")


@pytest.mark.render
def test_wrist_observation_is_an_84px_uint8_frame():
    env = PSLEnv("Lift", obs="wrist", conditions="sim")
    try:
        obs, _ = env.reset(seed=0)
        assert obs.shape == (1, 3, 84, 84) and obs.dtype == torch.uint8
        assert obs.float().std() > 1  # an image, not a blank
    finally:
        env.close()


def test_local_observation_shows_what_is_near_the_hand_and_nothing_else():
    """`obs=local`: grasping the gold nut looks the same whether the silver nut lies on the
    table or sits on its peg across it, as it does through the wrist camera. Lengths are in
    `OFFSET_UNIT`s."""
    from mani_skill.utils.structs.pose import Pose

    env = PSLEnv("NutAssembly", plan=[("gold nut", "grasp")], obs="local", conditions="sim")
    try:
        obs, _ = env.reset(seed=0)
        task = env.task
        assert obs.shape == (1, *env.frame_shape) == (1, 7 + 8 * 4)
        hand = tcp(env)
        assert obs[0, 0] == pytest.approx(float(hand[2]) / OFFSET_UNIT)
        fingers = task.agent.robot.get_qpos()[0, -2:] / OFFSET_UNIT
        assert torch.allclose(obs[0, 5:7], fingers, atol=1e-5)
        labels = sorted(task.vocabulary)  # gold nut, gold peg, silver nut, silver peg
        per = obs[0, 7:].view(len(labels), 8)
        gold = per[labels.index("gold nut")]
        assert gold[0] == 1
        offset = (task.grasp_site("gold nut")[0] - hand) / OFFSET_UNIT
        assert torch.allclose(gold[1:4], offset, atol=1e-4)
        assert torch.allclose(gold[4:], task.object_pose("gold nut").q[0], atol=1e-6)
        far = torch.linalg.norm(task.object_pose("silver nut").p[0] - hand)
        assert far > env.local_radius
        assert (per[labels.index("silver nut")] == 0).all()

        silver = task.nut_actors["silver_nut"]
        lying = silver.pose.p.clone()
        peg = task.peg_position("silver_nut")
        silver.set_pose(Pose.create_from_pq(peg + torch.tensor([0.0, 0.0, 0.02]), silver.pose.q))
        assert torch.linalg.norm(silver.pose.p - lying) > 0.1  # what `obs=state` would show
        assert torch.equal(env.observe(), obs)
    finally:
        env.close()


def test_stage_observation_frames_the_stage_region_and_what_it_carries():
    """`obs=stage`: the robot, the stage's region and what the stage carries, no other object.
    CanBread's can grasp looks the same wherever the bread lies (its ten inputs in
    `state_offsets` stalled that stage); its place shows the bin and the can it carries."""
    from mani_skill.utils.structs.pose import Pose

    env = PSLEnv("PickPlaceCanBread", obs="stage", conditions="sim", stage_horizon=2)
    try:
        obs, _ = env.reset(seed=0)
        task = env.task
        dof = task.agent.robot.get_qpos().shape[-1]
        assert obs.shape == (1, *env.frame_shape) == (1, 2 * dof + 7 + 7 + 8)
        robot, region, carried = obs[0, :2 * dof + 7], obs[0, -15:-8], obs[0, -8:]
        assert torch.allclose(robot[:dof], task.agent.robot.get_qpos()[0])
        assert torch.allclose(robot[2 * dof:2 * dof + 3], tcp(env))
        can = (env.grasp_point("can")[0] - tcp(env)) / OFFSET_UNIT
        assert torch.allclose(region[:3], can, atol=1e-5)
        assert torch.allclose(region[3:], task.object_pose("can").q[0], atol=1e-6)
        assert (carried == 0).all()

        bread = task.object_pose("bread slice")
        moved = Pose.create_from_pq(bread.p + torch.tensor([0.0, 0.1, 0.0]), bread.q)
        task.item_actors["bread_slice"].set_pose(moved)
        assert torch.equal(env.observe(), obs)  # `state_offsets` would change in 10 inputs

        for _ in range(2):  # the grasp times out: on to the place, which carries the can
            obs, *_ = env.step(act())
        assert int(env.stage[0]) == 1 and env.plan[1] == ("bin 1", "place")
        region, carried = obs[0, -15:-8], obs[0, -8:]
        bin1 = (env.grasp_point("bin 1")[0] - tcp(env)) / OFFSET_UNIT
        assert torch.allclose(region[:3], bin1, atol=1e-5)
        can = (env.grasp_point("can")[0] - tcp(env)) / OFFSET_UNIT
        assert carried[0] == 1 and torch.allclose(carried[1:4], can, atol=1e-5)
    finally:
        env.close()
    with pytest.raises(ValueError, match="E2E has none"):
        E2EEnv("PickPlaceCanBread", obs="stage")


def test_state_offsets_add_each_labels_offset_from_the_hand_to_the_state():
    """`obs=state_offsets`: the task's own state, then, per label (sorted), its grasp point
    less the TCP, in units of `OFFSET_UNIT`. From a Seq start aimed by noisy poses (Table 4)
    the can's offset is the error the policy must correct, which `obs=state` shows only as two
    world positions."""
    env = PSLEnv("PickPlaceCan", obs="state_offsets", conditions="sim",
                 sequencer={"perception": {"pose_noise_sigma": 0.025, "noise_seed": 0}})
    try:
        obs, _ = env.reset(seed=3)
        task = env.task
        labels = sorted(task.vocabulary)
        (width,) = task.single_observation_space.shape
        assert obs.shape == (1, *env.frame_shape) == (1, width + 3 * len(labels))
        assert torch.equal(obs[:, :width], task.get_obs({}))
        offsets = obs[0, width:].view(len(labels), 3)
        for label, offset in zip(labels, offsets, strict=True):
            assert torch.allclose(offset * OFFSET_UNIT, env.grasp_point(label)[0] - tcp(env),
                                  atol=1e-6)
        can = offsets[labels.index("can")] * OFFSET_UNIT
        # a teleport to 8 cm over a noisy estimate: not over the can
        assert torch.linalg.norm(can - torch.tensor([0.0, 0.0, -task.grasp_offset])) > 0.01
        assert torch.equal(env.observe(), obs)
    finally:
        env.close()


def test_sim_estimates_noise_repeats_under_its_seed():
    """`perception.noise_seed` seeds the sim estimator's noise as it does the Perceiver's,
    whatever else drew from torch's global generator before."""
    from psl_ms.sequencing.sequencer import SimEstimator

    env = PSLEnv("PickPlaceCan", plan=[("can", "grasp")], **FAST)
    try:
        env.reset(seed=0)
        exact = SimEstimator(env.task).estimate("can").position
        shifts = []
        for seed in (7, 7, 8):
            torch.rand(5)
            shifts.append(SimEstimator(env.task, 0.025, seed).estimate("can").position - exact)
        assert torch.equal(shifts[0], shifts[1]) and not torch.equal(shifts[0], shifts[2])
        assert 0 < float(shifts[0].norm()) < 0.2
    finally:
        env.close()


@pytest.mark.parametrize("overrides", [None, {"place": {"xy_box": [0.01, 0.01]}}])
def test_task_condition_params_judge_a_place_in_its_compartment(overrides):
    """The compartment's extent comes from the task's own geometry (robosuite's `not_in_bin`,
    the same numbers the config used to repeat); a run's `stage_params` override it."""
    from mani_skill.utils.structs.pose import Pose

    env = PSLEnv("PickPlaceCan", sequencer={"stage_params": overrides}, **FAST)
    try:
        place = env.task.condition_params()["place"]
        assert place["xy_box"] == pytest.approx([0.1, 0.125])
        assert (place["dz_min"], place["dz_max"]) == pytest.approx((-0.0175, 0.0825))
        env.reset(seed=0)
        env.stage[:] = 1  # the plan's place stage: ("bin 1", "place"), holding the can
        can = env.task.vocabulary["can"][0]
        for label, inside in (("bin 1", True), ("bin 2", False)):
            spot = env.task.vocabulary[label][0].pose.p.clone()
            spot[:, :2] += 0.05  # inside the compartment, off its centre
            spot[:, 2] += 0.045
            can.set_pose(Pose.create_from_pq(spot))
            met = bool(env.conditions.met(env.stage, env.stages)[0])
            assert met is (inside and overrides is None), label
    finally:
        env.close()


def test_the_plan_is_fixed_at_construction_and_checked_against_the_scene():
    env = PSLEnv("NutAssemblySquare", plan=[("gold nut", "grasp"), ("silver peg", "place")],
                 **FAST)
    try:
        assert env.plan == (("gold nut", "grasp"), ("silver peg", "place"))
        with pytest.raises(AttributeError):
            env.plan = [("gold nut", "grasp")]
        # A region outside the reference plan is sequenced to and judged: the KeyError of a
        # plan assigned after construction is gone.
        env.reset(seed=0)
        env.stage[:] = 1
        env._sequence(torch.tensor([0]))
        assert not env.conditions.met(env.stage, env.stages).any()
    finally:
        env.close()
    with pytest.raises(ValueError, match="does not have"):
        PSLEnv("Lift", plan=[("blue cube", "grasp")], **FAST)


def test_batched_ik_path_reaches_the_target(make_env):
    """The GPU sim's IK path (ManiSkill's batched Levenberg–Marquardt), run here on the CPU:
    teleport reaches the grasp target, and an unreachable one is refused, not returned."""
    from mani_skill.utils.structs.pose import Pose

    from psl_ms.sequencing.sequencer import Sequencer

    env = make_env("Lift-v1")
    env.reset(seed=1)
    task = env.unwrapped
    seq = Sequencer(task, {"motion": {"mode": "teleport"}})
    mover = seq.mover  # the TeleportMover
    mover.kinematics.use_gpu_ik = True
    mover.kinematics._setup_gpu()  # pytorch_kinematics chain, on the CPU here
    idx = torch.tensor([0])
    target, _ = seq.target("red cube", "grasp")
    reached, reasons = mover.teleport(target, idx)
    assert reached.all() and reasons == [""]
    assert torch.linalg.norm(task.agent.tcp_pose.p - target.p) < 0.006
    far = Pose.create_from_pq(target.p + torch.tensor([2.0, 0.0, 0.0]), target.q)
    assert not mover.solve_ik(far, idx)[1].any()


def test_a_tools_leading_part_and_where_a_push_starts():
    """A T of points (a handle along y, a head across it at x 0.10-0.14): along +x the
    leading part is the head's face, at the face's centre, not the T's foremost corner or the
    head's middle; a box's push starts `gap` behind its back, in line with its centre."""
    from psl_ms.sequencing.sequencer import behind, leading_point

    handle = np.stack(np.meshgrid(np.linspace(0.0, 0.02, 3), np.linspace(0.0, 0.3, 16),
                                  [0.0, 0.02]), -1).reshape(-1, 3)
    head = np.stack(np.meshgrid(np.linspace(0.10, 0.14, 5), np.linspace(0.24, 0.30, 7),
                                [0.0, 0.02]), -1).reshape(-1, 3)
    tool = np.concatenate([handle, head])
    d = np.array([1.0, 0.0, 0.0])
    assert np.allclose(leading_point(tool, d, 0.03), [0.14, 0.27, 0.01])
    box = np.array([[x, y, z] for x in (0.3, 0.4) for y in (-0.1, 0.1) for z in (0.0, 0.2)])
    assert np.allclose(behind(box, d, 0.02), [0.28, 0.0, 0.1])
    assert np.allclose(behind(box, -d, 0.02), [0.42, 0.0, 0.1])


def test_canbread_without_the_breads_inputs_is_cans_observation(script):
    """`scripts/train_without.py "bread slice"`: CanBread's `state_offsets` less the bread's
    pose and offset is PickPlaceCan's, input for input, at the can stage's start (the two
    tasks' stage starts are the same scene but for the bread)."""
    without = script("train_without")
    views = [PSLEnv(name, obs="state_offsets", conditions="sim", plan=[("can", "grasp")])
             for name in ("PickPlaceCan", "PickPlaceCanBread")]
    try:
        can, bread = (v.reset(seed=100_000)[0][0] for v in views)
        columns = without.dropped_columns(views[1], "bread slice")
        assert len(columns) == 10 and bread.shape[0] - can.shape[0] == 10
        kept = [c for c in range(bread.shape[0]) if c not in columns]
        assert torch.allclose(bread[kept], can, atol=1e-6)
    finally:
        for v in views:
            v.close()
