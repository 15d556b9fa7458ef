"""The Kitchen suite (tasks/kitchen): ManiSkill's conventions for every id, each element's
done test on set joint states and poses, the sim stage conditions with the tasks' own
thresholds agreeing with it, the to-do bookkeeping, and PSLEnv run through K-MS-10's ten
stages."""

import pytest
import torch
from mani_skill.utils.structs.pose import Pose

from psl_ms.sequencing.conditions import Stage, StageConditions, TruthSnapshot
from psl_ms.tasks.kitchen.scene import ELEMENTS
from psl_ms.tasks.names import TASKS, registered, spec
from psl_ms.tasks.oracle import Oracle

SINGLES = ["KitchenMicrowave-v1", "KitchenSlide-v1", "KitchenLight-v1", "KitchenBurner-v1",
           "KitchenKettle-v1"]
CHAINS = ["KitchenMS3-v1", "KitchenMS4-v1", "KitchenMS5-v1", "KitchenMS7-v1",
          "KitchenMS10-v1"]


def joint_of(task, name: str):
    if name in ("microwave", "close microwave"):
        return task.microwave_joint
    if name == "slide cabinet":
        return task.slide_joint
    if name == "hinge cabinet":
        return task.hinge_joints["right"]
    if name == "light switch":
        return task.light_joint
    return task.knob_joints[name.removesuffix(" burner")]


def set_joint(joint, value: float) -> None:
    art = joint.articulation
    q = art.get_qpos().clone()
    q[:, joint.active_index] = value
    art.set_qpos(q)
    art.set_qvel(torch.zeros_like(q))


def place_kettle(task, x: float, y: float, dz: float = 0.0) -> None:
    p = torch.tensor([[x, y, task.kettle_rest_z + dz]])
    task.kettle.set_pose(Pose.create_from_pq(p, torch.tensor([[1.0, 0, 0, 0]])))


# ------------------------------------------------------------------------- registry
@pytest.mark.parametrize("env_id", SINGLES)
def test_singles_carry_the_papers_entry(env_id):
    cls = registered()[env_id]
    assert cls.suite == "kitchen"
    entry = spec(cls.paper_name)
    assert entry.env_id == env_id and entry.reply == cls.paper_reply
    assert entry.plan == cls.reference_plan
    assert {region for region, _ in cls.reference_plan} <= set(cls.labels)


def test_chains_stay_out_of_the_planner_benchmark():
    names = {t.paper_name for t in TASKS}
    assert {"K-Microwave", "K-Slide", "K-Light", "K-Burner", "K-Kettle"} <= names
    assert len(TASKS) == 23 and not names & {"K-MS-3", "K-MS-5", "K-MS-10"}
    for env_id in CHAINS:
        cls = registered()[env_id]
        plan = [ELEMENTS[e] for e in cls.elements]
        assert cls.reference_plan == tuple((e.label, e.condition) for e in plan)


@pytest.mark.slow
def test_the_embedded_planner_plans_the_ten_stage_chain():
    """Ten clauses are past what the 135M model plans whole; it plans them clause by clause."""
    from psl_ms.planning import BackendUnavailable, make_planner

    cls = registered()["KitchenMS10-v1"]
    planner = make_planner({"backend": "local", "cache": {"enabled": False}})
    try:
        planner.backends()
    except BackendUnavailable as e:
        pytest.skip(str(e))
    assert planner.plan(cls.description, cls.labels).as_tuples() == cls.reference_plan


def test_names_resolve():
    from psl_ms.tasks import resolve

    assert resolve("K-Microwave") == resolve("Kitchen-Microwave") == "KitchenMicrowave-v1"
    assert resolve("K-MS-10") == resolve("KitchenMS10") == "KitchenMS10-v1"


# ---------------------------------------------------------------------- conventions
@pytest.mark.render
def test_cameras_step_and_the_global_views_see_every_plan_label(make_env):
    env = make_env("KitchenMS10-v1", obs_mode="rgb+depth+segmentation", render_backend="cpu",
                   sensor_configs=dict(width=96, height=96))
    task = env.unwrapped
    env.reset(seed=1)
    obs, reward, *_ = env.step(env.action_space.sample())
    assert torch.isfinite(reward).all()
    cams = obs["sensor_data"]
    assert {"global_left", "global_right", "hand_camera"} <= set(cams)
    for cam in cams.values():
        assert cam["rgb"].shape[1:] == (96, 96, 3)
        assert cam["depth"].shape[1:] == (96, 96, 1)
        assert cam["segmentation"].shape[1:] == (96, 96, 1)
    seen = {}
    for cam in ("global_left", "global_right"):
        seg = cams[cam]["segmentation"][0, ..., 0].long()
        for label in {region for region, _ in task.reference_plan}:
            ids = torch.tensor(task.segmentation_ids(label))
            seen[label] = seen.get(label, 0) + int(torch.isin(seg, ids).sum())
    assert all(n >= 5 for n in seen.values()), seen


# ------------------------------------------------------------------ success checks
def test_each_element_done_within_its_tolerance(make_env):
    env = make_env("KitchenMS10-v1")
    task = env.unwrapped
    env.reset(seed=0)
    for name in task.elements:
        if name in ("kettle", "close microwave"):
            continue
        e, joint = ELEMENTS[name], joint_of(task, name)
        for value, done in ((0.0, False), (e.goal, True),
                            (e.goal + 0.9 * e.tolerance * (-1 if e.goal > 0 else 1), True),
                            (e.goal - 1.1 * e.tolerance * (-1 if e.goal > 0 else 1), False)):
            set_joint(joint, value)
            assert bool(task.element_done_now(name)[0]) == done, (name, value)
        set_joint(joint, 0.0)
    set_joint(task.hinge_joints["right"], 1.45)
    set_joint(task.hinge_joints["left"], -0.35)  # the left door open too: not D4RL's goal
    assert not task.element_done_now("hinge cabinet").any()
    set_joint(task.hinge_joints["left"], 0.0)
    gx, gy = task.kettle_goal
    for dx, dz, done in ((0.0, 0.0, True), (0.04, 0.0, True), (-0.06, 0.0, False),
                         (0.0, 0.05, False)):
        place_kettle(task, gx + dx, gy, dz)
        assert bool(task.element_done_now("kettle")[0]) == done, (dx, dz)


def set_done(task, name: str) -> None:
    """Element `name` at its goal (the kettle on the back burner)."""
    if name == "kettle":
        place_kettle(task, *task.kettle_goal)
    else:
        set_joint(joint_of(task, name), ELEMENTS[name].goal)


def test_elements_count_once_done_in_the_chains_order_and_close_needs_open(make_env):
    """MS-10 with every element but the microwave at its goal: none counts, the microwave
    being first. Opened, the rest count; shut again, the close counts too and stays counted."""
    env = make_env("KitchenMS10-v1")
    task = env.unwrapped
    env.reset(seed=0)
    info = task.evaluate()
    assert not info["close_microwave_done"].any() and int(info["elements_done"][0]) == 0
    for name in task.elements:
        if name not in ("microwave", "close microwave"):
            set_done(task, name)
    info = task.evaluate()
    assert int(info["elements_done"][0]) == 0 and not info["close_microwave_done"].any()
    set_joint(task.microwave_joint, -0.75)
    info = task.evaluate()
    assert int(info["elements_done"][0]) == 9 and not info["close_microwave_done"].any()
    set_joint(task.microwave_joint, 0.0)
    info = task.evaluate()
    assert info["microwave_done"].all() and info["close_microwave_done"].all()
    assert info["success"].all()
    assert float(task.compute_sparse_reward(None, None, info)[0]) == 10.0
    env.reset(seed=0)
    assert not task.completed.any()
    ms3 = make_env("KitchenMS3-v1").unwrapped
    ms3.reset(seed=0)
    for name in ms3.elements:  # all at once: each counts the instant the one before it does
        set_done(ms3, name)
    info = ms3.evaluate()
    assert info["success"].all()
    r = ms3.compute_normalized_dense_reward(None, None, info)
    assert torch.allclose(r, torch.ones(1))


def test_a_chain_pays_only_its_next_element(make_env):
    """From the microwave's stage K-MS-5's policy could push the kettle and turn the burner,
    which a chain paying any element pays for: in the chain's order neither the kettle's count
    nor its progress pays while the microwave is shut."""
    env = make_env("KitchenMS5-v1")
    task = env.unwrapped
    env.reset(seed=0)
    idle = float(task.compute_dense_reward(None, None, task.evaluate())[0])
    x, y = task.kettle_start
    place_kettle(task, x + 0.5 * (task.kettle_travel - task.kettle_tolerance), y)
    half = float(task.compute_dense_reward(None, None, task.evaluate())[0])
    set_done(task, "kettle")
    set_done(task, "top left burner")
    info = task.evaluate()
    assert int(info["elements_done"][0]) == 0
    assert float(task.compute_dense_reward(None, None, info)[0]) == pytest.approx(idle, abs=1e-4)
    assert half == pytest.approx(idle, abs=1e-4)
    set_joint(task.microwave_joint, -0.75)
    info = task.evaluate()
    assert info["microwave_done"].all() and info["kettle_done"].all()
    assert int(info["elements_done"][0]) == 2  # the light is next; the burner waits for it


def test_any_order_pays_the_best_undone_element_not_the_first(make_env):
    """K-MS-4 counts as D4RL does, in any order. PSL moves on when a stage times out: with
    the microwave still shut, the kettle's stage is paid for the kettle."""
    env = make_env("KitchenMS4-v1")
    task = env.unwrapped
    env.reset(seed=0)
    info = task.evaluate()
    idle = float(task.compute_dense_reward(None, None, info)[0])
    assert int(info["elements_done"][0]) == 0 and idle < 0.1
    x, y = task.kettle_start
    place_kettle(task, x + 0.5 * (task.kettle_travel - task.kettle_tolerance), y)
    info = task.evaluate()
    assert not info["microwave_done"].any() and not info["kettle_done"].any()
    assert float(task.compute_dense_reward(None, None, info)[0]) >= 0.25
    set_done(task, "kettle")
    assert int(task.evaluate()["elements_done"][0]) == 1


def test_a_joint_turned_through_its_goal_band_within_one_step_is_done(make_env):
    """A hand at full speed turned the burner's knob from -0.47 to -1.25 rad in one control
    step, past the whole band of -0.92 ± 0.3, then to its stop: done, as the knob passed its
    goal on the way. A step short of the band is not done, nor is a step that ends an episode
    before the reset (the reset's jump is no turn), nor a closing the same step opened."""
    env = make_env("KitchenBurner-v1")
    task = env.unwrapped
    knob = task.knob_joints["top left"]

    def step_from(start: float, end: float) -> bool:
        set_joint(knob, start)
        task._before_control_step()  # what env.step runs before its physics steps
        set_joint(knob, end)
        return bool(task.evaluate()["success"][0])

    env.reset(seed=0)
    assert not step_from(-0.1, -0.55)
    assert not task.element_done_now("top left burner").any()
    assert step_from(-0.47, -1.25) and not task.element_done_now("top left burner").any()
    set_joint(knob, -1.57)
    assert task.evaluate()["success"].all()  # done stays done at the stop
    env.reset(seed=0)
    set_joint(knob, -1.57)  # the last step started at -0.47; this episode has taken none
    assert not task.evaluate()["success"].any()

    env = make_env("KitchenMS10-v1")
    task = env.unwrapped
    env.reset(seed=0)
    set_joint(task.microwave_joint, -0.2)
    task._before_control_step()
    set_joint(task.microwave_joint, -0.8)
    info = task.evaluate()
    assert info["microwave_done"].all() and not info["close_microwave_done"].any()


def test_a_restored_state_is_not_a_turn_through_the_goal_band(make_env):
    """ManiSkill's replay tools restore states between steps: a knob restored past its band
    after a step that started at 0 did not pass through the band."""
    env = make_env("KitchenBurner-v1")
    task = env.unwrapped
    knob = task.knob_joints["top left"]
    env.reset(seed=0)
    set_joint(knob, -1.5)
    past_the_band = task.get_state_dict()
    env.reset(seed=0)
    env.step(torch.zeros(env.action_space.shape))
    task.set_state_dict(past_the_band)
    assert not task.element_passed("top left burner").any()
    assert not task.evaluate()["success"].any()


def test_sim_conditions_say_what_the_done_tests_say(make_env):
    """Each element's stage condition, with its task's `stage_params`, from the closed start;
    closing the microwave from where its open left it, and from the closed start never (its
    done test counts only after the open)."""
    env = make_env("KitchenMS10-v1")
    task = env.unwrapped
    env.reset(seed=0)
    checker = StageConditions({"source": "sim"})
    start = TruthSnapshot.capture(env)
    for name in task.elements:
        e = ELEMENTS[name]
        stage = Stage(e.label, params=task.stage_params(e.label, e.condition))
        if name == "kettle":  # short, on, past and beside the back burner; lifted off it
            x0, y0 = task.kettle_start
            for dx, dy, dz in ((0.05, 0, 0), (0.10, 0, 0), (0.12, 0, 0), (0.16, 0, 0),
                               (0.19, 0, 0), (0.24, 0, 0), (0.30, 0, 0), (0.16, 0.06, 0),
                               (0.16, 0, 0.04)):
                place_kettle(task, x0 + dx, y0 + dy, dz)
                met = checker.met("push", TruthSnapshot.capture(env), start, stage)
                assert met == bool(task.element_done_now(name)[0]), (dx, dy, dz)
            place_kettle(task, x0, y0)
            continue
        joint = joint_of(task, name)
        # up to the goal (an open condition has no upper bound), off the boundaries
        values = [f * e.goal for f in (0.0, 0.3, 0.55, 0.7, 0.9, 1.0)] \
            if name != "close microwave" else [-0.75 + 0.14 * k for k in range(6)]
        opened = start
        if name == "close microwave":
            set_joint(joint, ELEMENTS["microwave"].goal)
            opened = TruthSnapshot.capture(env)
        for value in values:
            set_joint(joint, value)
            now = TruthSnapshot.capture(env)
            met = checker.met(e.condition, now, opened, stage)
            assert met == bool(task.element_done_now(name)[0]), (name, value)
            if name == "close microwave":
                assert not checker.met(e.condition, now, start, stage), value
        set_joint(joint, 0.0)


def test_an_oracle_solves_its_task(make_env):
    env = make_env("KitchenLight-v1", control_mode="pd_ee_pose", max_episode_steps=2000)
    assert Oracle.for_env(env).run(seed=0)["success"]


def test_the_oracle_says_the_order_it_does_the_plans_stages_in(make_env):
    """MS-10's oracle leaves the hinge cabinet for last; whoever follows it stage by stage
    (eval_perception's agreement) reads the plan in that order."""
    env = make_env("KitchenMS10-v1", control_mode="pd_ee_pose")
    task = env.unwrapped
    plan = list(task.reference_plan)
    order = Oracle.for_env(env).plan_order(plan)
    hinge = (ELEMENTS["hinge cabinet"].label, ELEMENTS["hinge cabinet"].condition)
    assert sorted(order) == sorted(plan) and tuple(order[-1]) == hinge
    assert [s for s in order if tuple(s) != hinge] == [s for s in plan if tuple(s) != hinge]
    ms3 = make_env("KitchenMS3-v1", control_mode="pd_ee_pose")  # no hinge: the plan's order
    assert Oracle.for_env(ms3).plan_order(ms3.unwrapped.reference_plan) == list(
        ms3.unwrapped.reference_plan)


def test_the_seq_module_reaches_every_stage_of_ms10(make_env):
    """Teleported to each of MS-10's stage targets in turn (simulator estimates): every one is
    within the arm's reach, the wall cabinets' handles from the front (TCP pointing into the
    cabinet, `grasp_offset` short of the bar), the rest top-down."""
    from psl_ms.sequencing.sequencer import Sequencer

    env = make_env("KitchenMS10-v1", obs_mode="none", control_mode="pd_ee_delta_pose")
    task = env.unwrapped
    env.reset(seed=0)
    seq = Sequencer(task, {"estimates": "sim", "motion": {"mode": "teleport"}})
    for region, condition in task.reference_plan:
        out = seq.move_to(region, condition, torch.tensor([0]))
        assert bool(out.reached[0]), (region, out.reason)
        rot = Pose.create(task.agent.tcp_pose.raw_pose).to_transformation_matrix()[0, :3, :3]
        pointing, tcp = rot[:, 2], task.agent.tcp_pose.p[0]
        target = seq.estimate(region).position[0]
        if region in task.approach:
            assert torch.allclose(pointing, torch.tensor([1.0, 0.0, 0.0]), atol=0.02)
            assert abs(float(target[0] - tcp[0]) - task.grasp_offset) < 0.01
        else:
            assert float(pointing[2]) < -0.99


# ------------------------------------------------------------------------ PSL episode
def test_a_burner_turn_fits_in_one_stage():
    """From the Seq's stage start (teleport, sim estimates), a scripted hand on the policy's
    actions (lower over the hub, close, turn at the full rotation action) turns the burner to
    its goal's tolerance within a stage's 25 steps. With ManiSkill's 0.1 rad per unit action
    and a knob damped at 0.5 the same hand reaches -0.55 of the -0.62 rad needed."""
    from psl_ms.env import PSLEnv

    psl = PSLEnv("KitchenBurner", obs="state", sim_backend="physx_cpu", stage_horizon=25)
    task = psl.task
    hub = task.knob_links["top left"].pose.p[0, :2]
    grip_z = task.strip_height + 2 * task.knob_hub[1] + task.knob_bar[2]  # the bar's middle
    try:
        for seed in (0, 1):
            psl.reset(seed=seed)
            closing, met, steps = 0, False, 0
            while not met and steps < 25:
                a = torch.zeros(psl.action_space.shape)
                tcp = task.agent.tcp_pose.p[0]
                if closing == 0 and float(tcp[2]) > grip_z + 0.01:  # open, down over the hub
                    a[..., :2] = ((hub - tcp[:2]) / 0.1).clamp(-1, 1)
                    a[..., 2], a[..., 6] = max(-0.5, (grip_z - float(tcp[2])) / 0.1), 1.0
                elif closing < 3:
                    closing, a[..., 6] = closing + 1, -1.0
                else:  # clockwise seen from above: ManiSkill's rotation scale is negative
                    a[..., 5], a[..., 6] = 1.0, -1.0
                _, _, _, _, info = psl.step(a)
                met, steps = bool(info["condition_met"][0]), steps + 1
            assert met, (seed, float(task.knob_joints["top left"].qpos[0]))
            assert int(info["stage"][0]) == 0 and steps < 20
    finally:
        psl.close()


def test_a_microwave_opening_fits_in_one_stage():
    """The first stage of K-MS-5, -7 and -10. From the Seq's top-down stage start (teleport,
    sim estimates), a scripted hand on the policy's actions opens the door past its goal's
    tolerance within 25 steps. The hand goes down open until the microwave's top stops it, at
    the bar's upper end, then closes there and pulls along the door's arc about the hinge."""
    import math

    from psl_ms.env import PSLEnv

    psl = PSLEnv("KitchenMicrowave", obs="state", sim_backend="physx_cpu", stage_horizon=25)
    task = psl.task
    hinge = torch.tensor(task.microwave_hinge[:2])
    try:
        for seed in (0, 1):
            psl.reset(seed=seed)
            closing, met, steps, last_z = 0, False, 0, math.inf
            while not met and steps < 25:
                a = torch.zeros(psl.action_space.shape)
                tcp, bar = task.agent.tcp_pose.p[0], task.microwave_handle.pose.p[0]
                lowering = closing == 0 and float(tcp[2] - bar[2]) > 0.01
                if lowering and last_z - float(tcp[2]) > 0.003:  # open, down onto the bar
                    a[..., :3] = ((bar - tcp) / 0.1).clamp(-1, 1)
                    a[..., 6] = 1.0
                elif closing < 3:
                    closing, a[..., 6] = closing + 1, -1.0
                else:  # clockwise about the hinge seen from above: the door opens to -0.75
                    r = bar[:2] - hinge
                    a[..., :2] = torch.stack([r[1], -r[0]]) / torch.linalg.norm(r)
                    a[..., 6] = -1.0
                last_z = float(tcp[2])
                _, _, _, _, info = psl.step(a)
                met, steps = bool(info["condition_met"][0]), steps + 1
            assert met, (seed, float(task.microwave_joint.qpos[0]))
            assert int(info["stage"][0]) == 0 and steps < 20
    finally:
        psl.close()


def test_psl_env_runs_ms10s_ten_stages_in_order():
    """PSLEnv (teleport sequencing, sim conditions) with scripted actions: the robot holds
    still while each stage's element is driven to its goal; each condition fires in its
    stage, in the plan's order, and the last stage ends in success."""
    from psl_ms.env import PSLEnv

    psl = PSLEnv("KitchenMS10", obs="state", sim_backend="physx_cpu", stage_horizon=25)
    task = psl.task
    psl.reset(seed=0)
    hold = torch.zeros(psl.action_space.shape)
    fired = []
    for k, name in enumerate(task.elements):
        assert int(psl.stage[0]) == k
        for i in range(1, 7):
            if name == "kettle":
                (x0, y0), (x1, _) = task.kettle_start, task.kettle_goal
                place_kettle(task, x0 + (x1 - x0) * i / 6, y0)
            elif name == "close microwave":
                set_joint(task.microwave_joint, ELEMENTS["microwave"].goal * (1 - i / 6))
            else:
                set_joint(joint_of(task, name), ELEMENTS[name].goal * i / 6)
            _, _, success, _, info = psl.step(hold)
            if bool(info["condition_met"][0]) and (not fired or fired[-1] != k):
                fired.append(int(info["stage"][0]))
            if bool(success[0]) or (fired and fired[-1] == k and k < 9):
                break
        assert fired and fired[-1] == k, (name, fired)
    assert fired == list(range(10))
    assert bool(success[0]) and bool(task.evaluate()["success"][0])
    psl.close()


def test_a_hinge_door_opening_fits_in_one_stage():
    """The last stage of K-MS-7 (and the seventh of K-MS-10). From the Seq's stage start, in
    front of the right door's bar, a scripted hand on the policy's actions goes in with the
    fingers wide open (a saturated policy's gripper, and SayCan's), closes round the bar and
    pulls along the door's arc: the door opens past its goal's tolerance within 25 steps. The
    left door's bar is beside it, and must leave the open fingers room."""
    from psl_ms.env import PSLEnv

    psl = PSLEnv("KitchenMS7", plan=[("hinge cabinet door handle", "open")], obs="state",
                 sim_backend="physx_cpu", stage_horizon=25)
    task = psl.task
    hinge = torch.tensor(task.hinge_cabinet_hinge("right")[:2])
    try:
        for seed in (0, 1):
            psl.reset(seed=seed)
            bar = task.hinge_handle.pose.p[0]
            radius = torch.linalg.norm(bar[:2] - hinge)
            closing, met, steps = 0, False, 0
            while not met and steps < 25:
                a = torch.zeros(psl.action_space.shape)
                tcp = task.agent.tcp_pose.p[0]
                if closing == 0 and torch.linalg.norm(bar - tcp) > 0.006 and steps < 6:
                    a[..., :3] = ((bar - tcp) / 0.1 * 1.5).clamp(-1, 1)  # in, wide open
                    a[..., 6] = 1.0
                elif closing < 3:
                    closing, a[..., 6] = closing + 1, -1.0
                else:  # anticlockwise about the hinge seen from above, keeping the radius
                    r = tcp[:2] - hinge
                    tangent = torch.stack([-r[1], r[0]]) / torch.linalg.norm(r)
                    inward = (radius - torch.linalg.norm(r)) * r / torch.linalg.norm(r)
                    a[..., :2] = (0.5 * tangent + inward / 0.1).clamp(-1, 1)
                    a[..., 6] = -1.0
                _, _, _, _, info = psl.step(a)
                met, steps = bool(info["condition_met"][0]), steps + 1
            assert met, (seed, float(task.hinge_joints["right"].qpos[0]))
            assert float(task.hinge_joints["left"].qpos[0]) > -0.05  # the left door stays shut
    finally:
        psl.close()
