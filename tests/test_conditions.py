"""Stage termination conditions, from vision and from simulator truth.

Synthetic point clouds check each condition's geometry exactly; one small ManiSkill scene (a
Panda, a cube, a hinged door with a handle, a knob bar on a revolute joint, a box to push)
checks that vision and truth agree on rendered frames, where no PSL task yet has open/turn/push.
"""

import math

import numpy as np
import pytest
import sapien
import torch

from psl_ms.sequencing.conditions import (
    RobotState,
    Stage,
    StageConditions,
    TruthSnapshot,
    caged_points,
    condition_met,
    fold_half_pi,
    is_caged,
)
from psl_ms.sequencing.perception import Perceiver, Scene, capture_cameras

GRASP = StageConditions().defaults["grasp"]


def box_points(centre, half, step=0.005):
    """Surface-ish samples of an axis-aligned box (a grid over its volume is enough here)."""
    axes = [torch.arange(-h, h + 1e-9, step) for h in half]
    grid = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return grid + torch.tensor(centre)


def pads(centre, gap, closing_yaw=math.pi / 2) -> RobotState:
    """Top-down finger pads `gap` apart around `centre`, closing along `closing_yaw`."""
    closing = torch.tensor([math.cos(closing_yaw), math.sin(closing_yaw), 0.0])
    down = torch.tensor([0.0, 0.0, -1.0])
    across = torch.linalg.cross(closing, down)  # x × y = z with y the opening direction
    rot = torch.stack([across, -closing, down], 1)  # left pad: y points away from the right pad
    centre = torch.tensor(centre)

    def pose(p):
        m = torch.eye(4)
        m[:3, :3], m[:3, 3] = rot, p
        return m

    return RobotState(pose(centre - closing * gap / 2), pose(centre + closing * gap / 2))


def scene(**labelled) -> Scene:
    return Scene.from_points(labelled)


CUBE = box_points((0.0, 0.0, 0.02), (0.02, 0.02, 0.02))


# ----------------------------------------------------------------------------------------------
# Caging


def test_closed_pads_cage_the_object_between_them():
    lifted = CUBE + torch.tensor([0.0, 0.0, 0.03])
    assert is_caged(lifted, pads((0.0, 0.0, 0.05), 0.04), GRASP)[0]
    # Same, closing along x.
    assert is_caged(lifted, pads((0.0, 0.0, 0.05), 0.04, closing_yaw=0.0), GRASP)[0]


def test_open_far_or_empty_pads_do_not_cage():
    assert not is_caged(CUBE, pads((0.0, 0.0, 0.02), 0.08), GRASP)[0]  # open around it
    assert not is_caged(CUBE, pads((0.15, 0.0, 0.02), 0.04), GRASP)[0]  # beside it
    assert not is_caged(CUBE, pads((0.0, 0.0, 0.12), 0.0), GRASP)[0]  # closed on nothing above
    inside, gap = caged_points(CUBE, pads((0.0, 0.0, 0.02), 0.04), 0.005, 0.03, 0.04)
    assert len(inside) > 0 and abs(gap - 0.04) < 1e-6


# ----------------------------------------------------------------------------------------------
# Vision conditions on synthetic scenes


def test_grasp_needs_rise_and_cage():
    start = scene(cube=CUBE)
    raised = scene(cube=CUBE + torch.tensor([0.0, 0.0, 0.03]))
    holding = pads((0.0, 0.0, 0.05), 0.04)
    stage = Stage("cube")
    assert condition_met("grasp", raised, start, stage, holding)
    assert not condition_met("grasp", raised, start, stage, pads((0.2, 0.2, 0.3), 0.0))  # tossed
    assert not condition_met("grasp", start, start, stage, pads((0.0, 0.0, 0.02), 0.04))
    checker = StageConditions()
    result = checker.evaluate("grasp", scene(cube=torch.zeros(0, 3)), start, stage, holding)
    assert not result.met and not result.valid
    assert checker.stats["grasp/vision/invalid"] == 1
    lever = Stage("cube", params={"min_rise": None})  # a held handle turns, it does not rise
    assert condition_met("grasp", start, start, lever, holding)
    assert not condition_met("grasp", start, start, lever, pads((0.2, 0.2, 0.3), 0.0))


def test_place_needs_the_object_in_the_target_region_and_released():
    peg = box_points((0.2, 0.1, 0.06), (0.015, 0.015, 0.06))
    nut = box_points((0.2, 0.11, 0.01), (0.04, 0.04, 0.01))
    stage = Stage("peg", held="nut")
    away = pads((0.2, 0.1, 0.3), 0.08)
    on = scene(nut=nut, peg=peg)
    assert condition_met("place", on, on, stage, away)
    assert not condition_met("place", on, on, stage, pads((0.2, 0.11, 0.01), 0.08 - 0.0))
    beside = scene(nut=nut + torch.tensor([0.1, 0.0, 0.0]), peg=peg)
    assert not condition_met("place", beside, beside, stage, away)
    above = scene(nut=nut + torch.tensor([0.0, 0.0, 0.2]), peg=peg)
    assert not condition_met("place", above, above, stage, away)
    with pytest.raises(ValueError, match="held"):
        condition_met("place", on, on, Stage("peg"), away)
    # A bin compartment: a box region in xy.
    floor = box_points((0.0, 0.3, 0.0), (0.1, 0.12, 0.002))
    item = box_points((0.07, 0.38, 0.04), (0.02, 0.02, 0.04))
    binned = scene(item=item, floor=floor)
    compartment = {"xy_box": (0.1, 0.125), "dz_min": 0.0, "dz_max": 0.1}
    assert condition_met("place", binned, binned, Stage("floor", "item", compartment), away)
    assert not condition_met("place", binned, binned, Stage("floor", "item"), away)  # 3 cm disc


def test_push_measures_displacement_since_the_stage_began():
    start = scene(box=CUBE)
    pushed = scene(box=CUBE + torch.tensor([0.06, 0.0, 0.0]))
    nudged = scene(box=CUBE + torch.tensor([0.03, 0.0, 0.0]))
    assert condition_met("push", pushed, start, "box")
    assert not condition_met("push", nudged, start, "box")
    backwards = Stage("box", params={"direction": (-1.0, 0.0, 0.0)})
    assert not condition_met("push", pushed, start, backwards)


def test_a_push_with_a_goal_must_leave_the_object_on_it_at_its_height():
    """`goal` and `within`: a push through the goal, or beside it, is not met; `max_rise`: nor
    is one that lifted the object off the surface."""
    start = scene(box=CUBE)
    centre = CUBE.mean(0)
    goal = Stage("box", params={"direction": (1.0, 0.0, 0.0), "goal": (centre[0] + 0.1,
                                centre[1]), "within": 0.03, "max_rise": 0.02})
    at = {dx: scene(box=CUBE + torch.tensor([dx, 0.0, 0.0])) for dx in (0.05, 0.09, 0.2)}
    assert condition_met("push", at[0.09], start, goal)
    assert not condition_met("push", at[0.05], start, goal)  # short of it
    assert not condition_met("push", at[0.2], start, goal)  # pushed through
    beside = scene(box=CUBE + torch.tensor([0.1, 0.05, 0.0]))
    lifted = scene(box=CUBE + torch.tensor([0.1, 0.0, 0.05]))
    assert not condition_met("push", beside, start, goal)
    assert not condition_met("push", lifted, start, goal)


def arc_handle(angle, radius=0.2, hinge=(0.1, 0.3, 0.0)):
    return box_points((hinge[0] + radius * math.cos(angle), hinge[1] + radius * math.sin(angle),
                       0.1), (0.01, 0.01, 0.02))


def test_open_and_close_from_handle_angle_about_the_hinge():
    hinge = {"hinge_point": (0.1, 0.3, 0.0), "hinge_axis": (0.0, 0.0, 1.0)}
    start = scene(handle=arc_handle(0.0))
    stage = Stage("handle", params=hinge)
    assert condition_met("open", scene(handle=arc_handle(-0.45)), start, stage)
    assert not condition_met("open", scene(handle=arc_handle(0.15)), start, stage)
    closing = Stage("handle", params={**hinge, "closed_reference": arc_handle(0.0).mean(0)})
    open_scene = scene(handle=arc_handle(0.8))
    assert condition_met("close", scene(handle=arc_handle(0.05)), open_scene, closing)
    assert not condition_met("close", scene(handle=arc_handle(0.5)), open_scene, closing)
    closed = scene(handle=arc_handle(0.05))  # never opened: a close from here completes nothing
    assert not condition_met("close", closed, closed, closing)
    drawer = Stage("handle", params={"joint": "prismatic", "hinge_axis": (1.0, 0.0, 0.0),
                                     "threshold": 0.1})
    slid = scene(handle=arc_handle(0.0) + torch.tensor([0.12, 0.0, 0.0]))
    assert condition_met("open", slid, start, drawer)
    with pytest.raises(ValueError, match="hinge_point"):
        condition_met("open", start, start, "handle")


def bar(angle, centre=(0.0, -0.2, 0.02)):
    t = torch.linspace(-0.03, 0.03, 25)[:, None]
    w = torch.linspace(-0.005, 0.005, 3)[None, :, None]
    d = torch.tensor([math.cos(angle), math.sin(angle), 0.0])
    n = torch.tensor([-math.sin(angle), math.cos(angle), 0.0])
    return (t[:, :, None] * d + w * n).reshape(-1, 3) + torch.tensor(centre)


def test_turn_from_the_knob_principal_axis():
    start = scene(knob=bar(0.3))
    assert condition_met("turn", scene(knob=bar(0.3 + 0.7)), start, "knob")
    assert not condition_met("turn", scene(knob=bar(0.3 + 0.2)), start, "knob")
    # An axis has no sign: a turn of π - 0.2 reads as 0.2.
    assert not condition_met("turn", scene(knob=bar(0.3 + math.pi - 0.2)), start, "knob")
    absolute = Stage("knob", params={"zero_angle": 0.0})
    assert condition_met("turn", scene(knob=bar(0.6)), start, absolute)
    assert abs(fold_half_pi(math.pi - 0.2) - 0.2) < 1e-9


def test_a_turn_is_not_read_from_a_view_that_hides_the_direction():
    """A hand over the knob leaves a stub or the round hub: neither is a turn."""
    start = scene(knob=bar(0.3))
    stub = bar(0.3 + 0.7)[:20]  # a quarter of the bar: the rest occluded
    assert not condition_met("turn", scene(knob=stub), start, "knob")
    hub = box_points((0.0, -0.2, 0.02), (0.015, 0.015, 0.003))  # no preferred direction
    assert not condition_met("turn", scene(knob=hub), start, "knob")


def test_a_lever_turns_about_its_pivot():
    """A lever's turn is the direction from its pivot to what is seen of it, so half of it
    occluded still reads its turn (with the occlusion guard off)."""
    pivot = (0.0, -0.2, 0.02)

    def lever(angle, upto=1.0):
        d = torch.tensor([math.cos(angle), math.sin(angle), 0.0])
        return torch.linspace(0.01, 0.06 * upto, 12)[:, None] * d + torch.tensor(pivot)

    stage = Stage("knob", params={"pivot": pivot, "min_visible_fraction": 0.0})
    start = scene(knob=lever(0.0))
    assert condition_met("turn", scene(knob=lever(-0.6, upto=0.5)), start, stage)
    assert not condition_met("turn", scene(knob=lever(-0.2)), start, stage)
    # A lever has a sign: π - 0.2 is a turn of π - 0.2, not 0.2.
    assert condition_met("turn", scene(knob=lever(math.pi - 0.2)), start, stage)


# ----------------------------------------------------------------------------------------------
# Simulator-truth conditions on hand-made snapshots


def snapshot(positions, grasped=(), joints=None, yaws=None):
    rot = {}
    for k in positions:
        y = (yaws or {}).get(k, 0.0)
        rot[k] = torch.tensor([[math.cos(y), -math.sin(y), 0.0], [math.sin(y), math.cos(y), 0.0],
                               [0.0, 0.0, 1.0]])
    return TruthSnapshot({k: torch.tensor(v) for k, v in positions.items()}, rot,
                         {k: k in grasped for k in positions}, dict(joints or {}))


def test_sim_conditions():
    start = snapshot({"cube": (0.0, 0.0, 0.02)})
    assert condition_met("grasp", snapshot({"cube": (0.0, 0.0, 0.05)}, ["cube"]), start, "cube")
    assert not condition_met("grasp", snapshot({"cube": (0.0, 0.0, 0.05)}), start, "cube")
    assert not condition_met("grasp", snapshot({"cube": (0.0, 0.0, 0.02)}, ["cube"]), start,
                             "cube")
    held_still = snapshot({"cube": (0.0, 0.0, 0.02)}, ["cube"])
    assert condition_met("grasp", held_still, start, Stage("cube", params={"min_rise": None}))
    on = snapshot({"nut": (0.2, 0.1, 0.01), "peg": (0.2, 0.1, 0.03)})
    held = snapshot({"nut": (0.2, 0.1, 0.01), "peg": (0.2, 0.1, 0.03)}, ["nut"])
    assert condition_met("place", on, on, Stage("peg", held="nut"))
    assert not condition_met("place", held, held, Stage("peg", held="nut"))
    assert condition_met("push", snapshot({"box": (0.06, 0.0, 0.0)}),
                         snapshot({"box": (0.0, 0.0, 0.0)}), "box")
    door0 = snapshot({"handle": (0, 0, 0)}, joints={"handle": 0.0})
    assert condition_met("open", snapshot({"handle": (0, 0, 0)}, joints={"handle": 0.4}), door0,
                         "handle")
    assert not condition_met("open", snapshot({"handle": (0, 0, 0)}, joints={"handle": 0.2}),
                             door0, "handle")
    knob0 = snapshot({"knob": (0, 0, 0)}, joints={"knob": 0.1})
    assert condition_met("turn", snapshot({"knob": (0, 0, 0)}, joints={"knob": 0.7}), knob0,
                         "knob")
    free0 = snapshot({"kettle": (0, 0, 0)}, yaws={"kettle": 0.2})
    assert condition_met("turn", snapshot({"kettle": (0, 0, 0)}, yaws={"kettle": 0.9}), free0,
                         "kettle")
    assert not condition_met("turn", snapshot({"kettle": (0, 0, 0)}, yaws={"kettle": 0.4}),
                             free0, "kettle")
    result = StageConditions().evaluate("open", door0, door0, Stage("handle", params={
        "joint_label": "hinge"}))
    assert not result.valid


def test_batched_sim_conditions_match_each_env():
    """met_batch over a (B,)-batched snapshot gives each env's own answer; select and update
    address rows."""
    starts = [snapshot({"cube": (0.0, 0.0, 0.02), "bin": (0.3, 0.0, 0.0)},
                       joints={"cube": 0.0}) for _ in range(3)]
    nows = [snapshot({"cube": (0.0, 0.0, 0.05), "bin": (0.3, 0.0, 0.0)}, ["cube"],
                     joints={"cube": 0.4}),
            snapshot({"cube": (0.0, 0.0, 0.025), "bin": (0.3, 0.0, 0.0)}, ["cube"],
                     joints={"cube": 0.1}),
            snapshot({"cube": (0.3, 0.01, 0.03), "bin": (0.3, 0.0, 0.0)}, joints={"cube": 0.0})]

    def stack(snaps):
        first = snaps[0]
        return TruthSnapshot(
            {k: torch.stack([s.positions[k] for s in snaps]) for k in first.positions},
            {k: torch.stack([s.rotations[k] for s in snaps]) for k in first.rotations},
            {k: torch.tensor([s.grasped[k] for s in snaps]) for k in first.grasped},
            {k: torch.tensor([s.joints[k] for s in snaps]) for k in first.joints})

    now, start = stack(nows), stack(starts)
    checker = StageConditions()
    for name, stage in (("grasp", Stage("cube")), ("place", Stage("bin", held="cube")),
                        ("push", Stage("cube")), ("open", Stage("cube"))):
        batch = checker.met_batch(name, now, start, stage)
        each = [checker.met(name, n, s, stage) for n, s in zip(nows, starts, strict=True)]
        assert batch.tolist() == each, name
    assert checker.met_batch("grasp", now, start, Stage("cube")).tolist() == [True, False, False]
    rows = torch.tensor([2, 0])
    assert checker.met_batch("grasp", now.select(rows), start.select(rows),
                             Stage("cube")).tolist() == [False, True]
    start.update(torch.tensor([0]), now)  # env 0's stage restarts where it is now
    assert checker.met_batch("grasp", now, start, Stage("cube")).tolist() == [False] * 3


def test_config_and_unknown_names():
    checker = StageConditions({"source": "sim", "push": {"distance": 0.2}})
    assert checker.source == "sim" and checker.defaults["push"]["distance"] == 0.2
    start = snapshot({"box": (0.0, 0.0, 0.0)})
    assert not checker.met("push", snapshot({"box": (0.1, 0.0, 0.0)}), start, "box")
    assert checker.stats["push/sim/not_met"] == 1
    with pytest.raises(KeyError, match="unknown condition"):
        checker.met("levitate", start, start, "box")
    with pytest.raises(KeyError, match="unknown push parameter"):
        checker.met("push", start, start, Stage("box", params={"distanse": 0.1}))
    with pytest.raises(KeyError, match="unknown conditions"):
        StageConditions({"wiggle": {}})
    with pytest.raises(KeyError, match="unknown grasp parameters"):
        StageConditions({"grasp": {"min_rice": 0.02}})
    with pytest.raises(ValueError, match="source"):
        StageConditions({"source": "oracle"})


# ----------------------------------------------------------------------------------------------
# A rendered scene: vision and truth agree


DOOR_HINGE = (0.05, 0.30, 0.0)
DOOR_WIDTH = 0.16
KNOB_AT = (0.05, -0.25, 0.03)


def _register_scene():
    from mani_skill.envs.sapien_env import BaseEnv
    from mani_skill.sensors.camera import CameraConfig
    from mani_skill.utils import sapien_utils
    from mani_skill.utils.building import actors
    from mani_skill.utils.registration import REGISTERED_ENVS, register_env
    from mani_skill.utils.scene_builder.table import TableSceneBuilder

    if "PSLConditionScene-v1" in REGISTERED_ENVS:
        return
    up_z = [math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0]  # joint x-axis → world z

    @register_env("PSLConditionScene-v1", max_episode_steps=200)
    class ConditionScene(BaseEnv):
        SUPPORTED_ROBOTS = ["panda"]

        def __init__(self, *args, **kwargs):
            super().__init__(*args, robot_uids="panda", **kwargs)

        @property
        def _default_sensor_configs(self):
            eyes = {"global_left": [0.5, 0.55, 0.6], "global_right": [0.5, -0.55, 0.6]}
            return [CameraConfig(uid, sapien_utils.look_at(eye, [0.0, 0.0, 0.05]), 128, 128,
                                 1.0, 0.01, 10) for uid, eye in eyes.items()]

        def _load_agent(self, options):
            super()._load_agent(options, sapien.Pose(p=[-0.615, 0, 0]))

        def _load_scene(self, options):
            self.table_scene = TableSceneBuilder(self, robot_init_qpos_noise=0.0)
            self.table_scene.build()
            self.cube = actors.build_cube(self.scene, 0.02, [1, 0, 0, 1], "cube",
                                          initial_pose=sapien.Pose([0.0, 0.05, 0.02]))
            self.box = actors.build_box(self.scene, [0.025, 0.025, 0.025], [0, 0, 1, 1], "box",
                                        initial_pose=sapien.Pose([-0.05, -0.12, 0.025]))
            self.door = self._hinged("door", DOOR_HINGE, up_z, door=True)
            self.knob = self._hinged("knob", KNOB_AT, up_z, door=False)

        def _hinged(self, name, at, joint_q, door):
            b = self.scene.create_articulation_builder()
            b.initial_pose = sapien.Pose(at)
            root = b.create_link_builder()
            root.set_name(f"{name}_base")
            root.add_box_visual(half_size=[0.01, 0.01, 0.005])
            moving = b.create_link_builder(root)
            moving.set_name(name)
            moving.set_joint_name(f"{name}_joint")
            moving.set_joint_properties("revolute", [[-3.0, 3.0]], sapien.Pose(q=joint_q),
                                        sapien.Pose(q=joint_q), friction=0.0, damping=10.0)
            if door:
                panel = sapien.Pose([DOOR_WIDTH / 2, 0, 0.06])
                moving.add_box_collision(pose=panel, half_size=[DOOR_WIDTH / 2, 0.005, 0.06])
                moving.add_box_visual(pose=panel, half_size=[DOOR_WIDTH / 2, 0.005, 0.06])
                handle = b.create_link_builder(moving)
                handle.set_name(f"{name}_handle")
                handle.set_joint_properties("fixed", [], sapien.Pose(), sapien.Pose())
                grip = sapien.Pose([DOOR_WIDTH - 0.015, -0.02, 0.07])
                handle.add_box_collision(pose=grip, half_size=[0.01, 0.015, 0.025])
                handle.add_box_visual(pose=grip, half_size=[0.01, 0.015, 0.025])
            else:
                moving.add_box_collision(half_size=[0.035, 0.008, 0.012])
                moving.add_box_visual(half_size=[0.035, 0.008, 0.012])
            art = b.build(name=name, fix_root_link=True)
            return art

        def _initialize_episode(self, env_idx, options):
            self.table_scene.initialize(env_idx)

        def evaluate(self):
            return {}

        def compute_dense_reward(self, obs, action, info):
            return torch.zeros(self.num_envs)

        def compute_normalized_dense_reward(self, obs, action, info):
            return torch.zeros(self.num_envs)

        @property
        def vocabulary(self):
            links = {link.name: link for link in self.door.links + self.knob.links}
            return {"cube": [self.cube], "box": [self.box], "door handle": [links["door_handle"]],
                    "knob": [links["knob"]]}


@pytest.fixture(scope="module")
def condition_env():
    import gymnasium as gym

    _register_scene()
    env = gym.make("PSLConditionScene-v1", obs_mode="state", sim_backend="physx_cpu",
                   render_backend="cpu", control_mode="pd_ee_delta_pos")
    yield env
    env.close()


def look(env, perceiver):
    task = env.unwrapped
    vocab = {label: [int(e.per_scene_id[0]) for e in ents]
             for label, ents in task.vocabulary.items()}
    robot = [int(link.per_scene_id[0]) for link in task.agent.robot.links]
    frames = capture_cameras(env, perceiver.cfg.cameras)
    return (perceiver.observe(frames, vocab, robot, scene_cloud=False),
            TruthSnapshot.capture(env), RobotState.from_agent(task.agent))


def both(name, now, start, stage, robot=None):
    checker = StageConditions()
    return (checker.met(name, now[0], start[0], stage, robot),
            checker.met(name, now[1], start[1], stage, robot))


@pytest.mark.render
def test_rendered_open_turn_push_agree_with_truth(condition_env):
    env, perceiver = condition_env, Perceiver()
    env.reset(seed=0)
    task = env.unwrapped
    start = look(env, perceiver)
    door = Stage("door handle", params={"hinge_point": DOOR_HINGE, "threshold": 0.3})
    knob = Stage("knob", params={"threshold": 0.5})
    box_start = task.box.pose.p.clone()

    def pose_world(door_q, knob_q, box_dx):
        task.door.set_qpos(torch.tensor([[door_q]]))
        task.knob.set_qpos(torch.tensor([[knob_q]]))
        task.box.set_pose(sapien.Pose((box_start[0] + torch.tensor([box_dx, 0, 0])).tolist()))
        return look(env, perceiver)

    small = pose_world(0.12, 0.2, 0.02)
    assert both("open", small, start, door) == (False, False)
    assert both("turn", small, start, knob) == (False, False)
    assert both("push", small, start, "box") == (False, False)
    large = pose_world(-0.6, 0.9, 0.08)
    assert both("open", large, start, door) == (True, True)
    assert both("turn", large, start, knob) == (True, True)
    assert both("push", large, start, "box") == (True, True)


@pytest.mark.render
def test_rendered_grasp_agrees_with_truth(condition_env):
    env, perceiver = condition_env, Perceiver()
    env.reset(seed=0)
    task = env.unwrapped
    cube = task.cube.pose.p[0].numpy()

    def go(target, gripper, steps=40):
        for _ in range(steps):
            error = np.asarray(target) - task.agent.tcp_pose.p[0].numpy()
            if np.abs(error).max() < 0.003:
                break
            env.step(np.r_[np.clip(error / 0.1 * 3, -1, 1), gripper].astype(np.float32))

    start = look(env, perceiver)
    go(cube + [0, 0, 0.08], 1.0)
    go(cube + [0, 0, 0.0], 1.0)
    for _ in range(15):
        env.step(np.array([0, 0, 0, -1.0], dtype=np.float32))
    closed = look(env, perceiver)
    assert both("grasp", closed, start, "cube", closed[2]) == (False, False)  # not risen yet
    assert closed[2].gap < 0.045  # fingers on the 4 cm cube
    go(cube + [0, 0, 0.08], -1.0)
    lifted = look(env, perceiver)
    assert task.cube.pose.p[0, 2] > 0.05
    assert both("grasp", lifted, start, "cube", lifted[2]) == (True, True)
    # Open the hand: the cube drops, and neither check calls it grasped any more.
    for _ in range(10):
        env.step(np.array([0, 0, 0, 1.0], dtype=np.float32))
    dropped = look(env, perceiver)
    assert both("grasp", dropped, start, "cube", dropped[2]) == (False, False)
