"""The kitchen scene every Kitchen task shares, its elements' done tests and the oracle's moves.

A rebuild of D4RL's Franka kitchen (Relay Policy Learning's `kitchen_multitask_v0`) from
primitives and articulations: a microwave, a slide cabinet, a hinge cabinet, a light switch,
four burner knobs and a kettle on a stove, arranged within the Panda's reach on ManiSkill's
table (the Panda at x = -0.615 facing +x).

D4RL judges an element done when its joint state is within 0.3 of its goal (`BONUS_THRESH`)
and removes it from the episode's to-do list; the reward is the number of elements done. The
goals are D4RL's `OBS_ELEMENT_GOALS`: microwave -0.75 rad; slide cabinet 0.37 m; hinge
cabinet (0, 1.45) rad (left door shut, right door open); light switch -0.69 rad; top burners
-0.92 rad, bottom burners -0.88 rad (the burners' second coordinate, the flame, and the
light's are left out: nothing here lights up).

Scaled to the Panda, each where it must be:
- the kitchen is laid out anew (D4RL's counters and wall cabinets are sized for its Franka
  on a stand, not for a Panda on a table): the stove is on the table 0.55–0.85 m in front
  of the base, the knobs and light switch on a low strip in front of it (0.5 m out: nearer,
  the Panda's top-down reach down low fails), the microwave on its left, and the two wall
  cabinets above the stove's back (bottoms 0.45 m up, so the forearm passes under them while
  the hand works on the stove), their handles 0.66 m ahead, 0.58 m up;
- the knobs and the light switch turn about vertical axes (D4RL's turn about the panel
  normal): a top-down grasp and a turn of the wrist, and one turn axis for every `turn`
  stage, so the cameras measure every knob's turn alike;
- lengths along a slide scale by 0.5: the slide door travels 0.22 m (D4RL's 0.44), its goal
  0.185 m (0.37), its tolerance 0.15 m (0.3), so the door fits a 0.4 m cabinet beside the
  hinge cabinet above a 0.4 m stove;
- the kettle: D4RL's goal is a 7-D pose (position and quaternion) 0.4 m beyond the start and
  its 0.3 tolerance then lets a kettle moved a quarter of the way count. Here the burner
  rows are 0.16 m apart and the kettle counts once it stands on the back-left burner: its
  centre within `kettle_tolerance` (5 cm) of the burner's in xy, resting on the stove.
Angles (the revolute goals, ranges and the 0.3 rad tolerance) are D4RL's, unscaled. So that a
turn fits in one of the paper's 25-step stages, a unit rotation action turns the hand by 0.5 rad
(the bound of the paper's robosuite OSC; ManiSkill's is 0.1, at which a burner's turn alone takes
18 steps) and the knobs are lightly damped, so the fingers' grip carries them at that rate.

Element joint ranges: microwave [-2.094, 0] (D4RL's `microjoint`), slide [0, 0.22], hinge
cabinet left [-1.57, 0] and right [0, 1.57], light switch [-0.7, 0], knobs [-1.57, 0].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import sapien
import torch
from mani_skill.utils.structs import Actor, Articulation, Link
from mani_skill.utils.structs.pose import Pose

from ..base import PSLTaskEnv, render_material, yaw_quaternions
from ..oracle import CLOSED, OPEN, Oracle, axis_rotation, nearest_yaw, top_down

WHITE = (0.9, 0.9, 0.88, 1.0)
STEEL = (0.6, 0.62, 0.65, 1.0)
DARK = (0.15, 0.15, 0.16, 1.0)
WOOD = (0.55, 0.38, 0.22, 1.0)
GLASS = (0.25, 0.3, 0.35, 1.0)
RED = (0.85, 0.08, 0.06, 1.0)
KNOB_GREY = (0.78, 0.78, 0.8, 1.0)
BRASS = (0.85, 0.7, 0.3, 1.0)
KETTLE_BLUE = (0.2, 0.35, 0.75, 1.0)

# SAPIEN joints act along / about their frame's x axis.
_X_TO_Z = [math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0]
_X_TO_Y = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]
_ALONG_Z = [math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0]  # a cylinder's x → z
_ALONG_Y = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]  # a cylinder's x → y

BURNERS = ("top left", "top right", "bottom left", "bottom right")


@dataclass(frozen=True)
class Element:
    """One thing of the kitchen a task may ask for, with its D4RL done test."""

    name: str
    """D4RL's element name (`microwave`, `top left burner`, …; `close microwave` is ours)."""
    label: str
    """The plan label of the part the robot acts on."""
    condition: str
    """The PSL stage condition that ends its stage (open, close, turn, push)."""
    goal: float = 0.0
    tolerance: float = 0.3
    requires: str | None = None
    """An element that must be done first (closing the microwave after opening it)."""


ELEMENTS: dict[str, Element] = {e.name: e for e in (
    Element("microwave", "microwave door handle", "open", -0.75),
    Element("slide cabinet", "rightmost vertical bar", "open", 0.185, 0.15),
    Element("hinge cabinet", "hinge cabinet door handle", "open", 1.45),
    Element("light switch", "knob", "turn", -0.69),
    Element("top left burner", "top left burner with the red tip", "turn", -0.92),
    Element("top right burner", "top right burner", "turn", -0.92),
    Element("bottom left burner", "bottom left burner", "turn", -0.88),
    Element("bottom right burner", "bottom right burner", "turn", -0.88),
    Element("kettle", "kettle", "push"),
    Element("close microwave", "microwave door handle", "close", 0.0, requires="microwave"),
)}

KITCHEN_LABELS: tuple[str, ...] = (
    "microwave door handle", "microwave", "rightmost vertical bar", "slide cabinet",
    "hinge cabinet door handle", "hinge cabinet", "knob", "light switch",
    "top left burner with the red tip", "top right burner", "bottom left burner",
    "bottom right burner", "kettle", "stove",
)


class KitchenEnv(PSLTaskEnv):
    """The shared kitchen (see the module docstring); a task names its `elements`, in order.

    Success: every element of the task done, each counted once done (D4RL removes a done
    element from the to-do list), `close microwave` only after `microwave`, and in an
    `ordered` task each only after the one before it. A joint counts as done where it passed
    within its tolerance during a control step, not only where a step ends: at the hand's
    full speed a knob turns further in one step than its goal band is wide, and a turn
    through the band to the knob's stop was then never done. Sparse reward: the number of
    elements done (D4RL's); dense: that count plus the best reach and joint progress among
    the elements that may count next, over the number of elements (in [0, 1])."""

    suite = "kitchen"
    elements: ClassVar[tuple[str, ...]]
    ordered: ClassVar[bool] = False
    """Whether the elements count only in their listed order. D4RL counts them in any order.
    The paper's chains "require chaining the single-stage tasks in a particular order" (§C),
    and a chain that pays any element lets a stage be paid for another stage's element, one
    that from its own Seq start may be the easier to reach (BENCHMARKS.md)."""
    labels = KITCHEN_LABELS
    hand_turn_per_step = 0.5  # the paper's OSC bound: a knob's or a door's turn fits a stage
    episode_buffers = ("completed",)  # the elements done so far: D4RL drops them off its list

    # ------------------------------------------------------------------ layout (world, m)
    strip_x: ClassVar[tuple[float, float]] = (-0.13, -0.07)
    strip_height: ClassVar[float] = 0.03
    strip_y: ClassVar[tuple[float, float]] = (-0.33, 0.2)
    knob_x: ClassVar[float] = -0.10
    knob_y: ClassVar[dict[str, float]] = {
        "top left": 0.15, "bottom left": 0.05, "bottom right": -0.05, "top right": -0.15}
    knob_hub: ClassVar[tuple[float, float]] = (0.014, 0.006)  # radius, half height
    knob_bar: ClassVar[tuple[float, float, float]] = (0.035, 0.006, 0.0125)  # half sizes: a bar
    # well past the hub, so that its direction still shows with a hand over its middle
    knob_limits: ClassVar[tuple[float, float]] = (-1.57, 0.0)
    knob_friction: ClassVar[float] = 0.02
    knob_damping: ClassVar[float] = 0.05  # N·m·s/rad. At 0.5 the fingers' grip on the bar
    # slips above about 0.7 rad/s, and the turn to the goal would outlast a stage's 25 steps
    stove_x: ClassVar[tuple[float, float]] = (-0.07, 0.23)
    stove_half_y: ClassVar[float] = 0.2
    stove_height: ClassVar[float] = 0.04
    burner_x: ClassVar[dict[str, float]] = {"bottom": 0.01, "top": 0.17}
    burner_y: ClassVar[dict[str, float]] = {"left": 0.1, "right": -0.1}
    burner_radius: ClassVar[float] = 0.055

    light_hinge: ClassVar[tuple[float, float]] = (-0.08, -0.27)
    lever_length: ClassVar[float] = 0.06
    lever_half: ClassVar[tuple[float, float]] = (0.03, 0.006, 0.006)
    lever_z: ClassVar[float] = 0.055
    light_knob: ClassVar[tuple[float, float]] = (0.014, 0.012)  # radius, half height
    light_limits: ClassVar[tuple[float, float]] = (-0.7, 0.0)
    light_friction: ClassVar[float] = 0.02

    microwave_x: ClassVar[tuple[float, float]] = (0.02, 0.32)
    microwave_y: ClassVar[tuple[float, float]] = (0.24, 0.54)
    microwave_height: ClassVar[float] = 0.26
    microwave_door_thickness: ClassVar[float] = 0.02
    microwave_limits: ClassVar[tuple[float, float]] = (-2.094, 0.0)
    microwave_friction: ClassVar[float] = 0.05
    microwave_handle_y: ClassVar[float] = 0.27
    handle_standoff: ClassVar[float] = 0.035  # bar axis in front of the door's face
    handle_radius: ClassVar[float] = 0.009
    microwave_handle_half: ClassVar[float] = 0.06
    microwave_handle_z: ClassVar[float] = 0.13

    cabinet_front: ClassVar[float] = 0.10  # the wall cabinets' front face (x)
    cabinet_depth: ClassVar[float] = 0.25
    cabinet_z: ClassVar[tuple[float, float]] = (0.45, 0.71)
    door_thickness: ClassVar[float] = 0.02
    hinge_cabinet_y: ClassVar[tuple[float, float]] = (0.02, 0.42)
    hinge_limits: ClassVar[dict[str, tuple[float, float]]] = {
        "left": (-1.57, 0.0), "right": (0.0, 1.57)}
    hinge_friction: ClassVar[float] = 0.05
    hinge_handle_inset: ClassVar[float] = 0.045
    """Each handle's axis from its door's free edge. The two doors meet at the cabinet's middle,
    so their handles stand 2 × inset + 6 mm apart, 9.6 cm. The open Panda hand's fingers reach
    6.6 cm out from the TCP along the closing axis: with the bars closer, an open hand on the
    right door's bar (the one D4RL's goal opens) meets the left one and cannot close round it."""
    slide_cabinet_y: ClassVar[tuple[float, float]] = (-0.42, -0.02)
    slide_limits: ClassVar[tuple[float, float]] = (0.0, 0.22)
    slide_friction: ClassVar[float] = 0.5
    slide_handle_inset: ClassVar[float] = 0.02
    cabinet_handle_half: ClassVar[float] = 0.06

    kettle_radius: ClassVar[float] = 0.05
    kettle_half_height: ClassVar[float] = 0.055
    kettle_density: ClassVar[float] = 300.0
    kettle_friction: ClassVar[float] = 0.3
    kettle_jitter: ClassVar[float] = 0.01
    kettle_yaw_jitter: ClassVar[float] = 0.2
    kettle_tolerance: ClassVar[float] = 0.05
    kettle_rest_tolerance: ClassVar[float] = 0.02

    # Behind the robot on both sides, high: between them they see every front face the
    # elements are handled by and the knobs from above, past the arm.
    global_camera_eyes = {"global_left": (-0.5, 0.7, 0.9), "global_right": (-0.5, -0.7, 0.9)}
    global_camera_target = (-0.05, 0.0, 0.2)
    global_camera_fov = 1.1
    global_camera_size = 256

    grasp_offset = 0.1
    """The Sequencer stops a top-down TCP 10 cm above the part's visible centre: clear of
    the kettle's handle and of the bars' top ends, from where the policy reaches it."""
    approach = {"rightmost vertical bar": (1.0, 0.0, 0.0),
                "hinge cabinet door handle": (1.0, 0.0, 0.0)}
    """The wall cabinets' handles are reached from the front, 10 cm short, fingers closing
    across the bar: 10 cm above them, top-down, is out of the Panda's reach."""

    # --------------------------------------------------------------------- metadata
    @classmethod
    def element_specs(cls) -> tuple[Element, ...]:
        return tuple(ELEMENTS[name] for name in cls.elements)

    def condition_params(self) -> dict[str, dict[str, Any]]:
        """Each condition's thresholds for the task's first stage of it (what a task with
        one stage per condition needs); `stage_params` gives every stage its own."""
        out: dict[str, dict[str, Any]] = {}
        for element in reversed(self.element_specs()):
            out[element.condition] = self.element_condition_params(element.name)
        return out

    def stage_params(self, region: str, condition: str) -> dict[str, Any]:
        """The thresholds of the stage acting on `region` with `condition`: those of the
        element it completes."""
        for element in self.element_specs():
            if element.label == region and element.condition == condition:
                return self.element_condition_params(element.name)
        return self.condition_params().get(condition, {})

    def element_condition_params(self, name: str) -> dict[str, Any]:
        """The stage condition that says the same as element `name`'s done test, from its
        geometry: a joint's change from the stage start past |goal| - tolerance (every
        element starts at 0), measured by the cameras as the handle's turn about the hinge,
        the bar's travel along the slide, the knob's turn about the vertical (the light
        switch's lever about its pivot) or the kettle standing on the back burner."""
        e = ELEMENTS[name]
        reach = abs(e.goal) - e.tolerance
        if name == "microwave":
            return {"threshold": reach, "joint": "revolute",
                    "hinge_point": self.microwave_hinge, "hinge_axis": (0.0, 0.0, 1.0),
                    "closed_reference": None, "closed_qpos": None}
        if name == "close microwave":
            return {"threshold": e.tolerance, "joint": "revolute",
                    "hinge_point": self.microwave_hinge, "hinge_axis": (0.0, 0.0, 1.0),
                    "closed_reference": self.closed_handle_centre("microwave door handle"),
                    "closed_qpos": 0.0}
        if name == "hinge cabinet":
            return {"threshold": reach, "joint": "revolute",
                    "hinge_point": self.hinge_cabinet_hinge("right"),
                    "hinge_axis": (0.0, 0.0, 1.0), "closed_reference": None, "closed_qpos": None}
        if name == "slide cabinet":
            return {"threshold": reach, "joint": "prismatic", "hinge_axis": (0.0, 1.0, 0.0),
                    "closed_reference": None, "closed_qpos": None}
        if name == "kettle":  # where it must stand, resting: a push through it is no push
            return {"distance": self.kettle_travel - self.kettle_tolerance,
                    "direction": (1.0, 0.0, 0.0), "goal": self.kettle_goal,
                    "within": self.kettle_tolerance, "max_rise": self.kettle_rest_tolerance}
        pivot = (*self.light_hinge, self.lever_z) if name == "light switch" else None
        return {"threshold": reach, "axis": (0.0, 0.0, 1.0), "zero_angle": None,
                "zero_qpos": None, "pivot": pivot}

    # --------------------------------------------------------------------- geometry
    @property
    def microwave_hinge(self) -> tuple[float, float, float]:
        return (self.microwave_x[0] - self.microwave_door_thickness / 2,
                self.microwave_y[1], self.microwave_handle_z)

    def hinge_cabinet_hinge(self, side: str) -> tuple[float, float, float]:
        y0, y1 = self.hinge_cabinet_y
        return (self.cabinet_front - self.door_thickness / 2, y1 if side == "left" else y0,
                sum(self.cabinet_z) / 2)

    @property
    def kettle_start(self) -> tuple[float, float]:
        return (self.burner_x["bottom"], self.burner_y["left"])

    @property
    def kettle_goal(self) -> tuple[float, float]:
        return (self.burner_x["top"], self.burner_y["left"])

    @property
    def kettle_travel(self) -> float:
        return self.kettle_goal[0] - self.kettle_start[0]

    @property
    def kettle_rest_z(self) -> float:
        return self.stove_height + self.kettle_half_height

    def closed_handle_centre(self, label: str) -> tuple[float, float, float]:
        """Where a handle's bar centre is with its door shut."""
        if label == "microwave door handle":
            return (self.microwave_x[0] - self.microwave_door_thickness - self.handle_standoff,
                    self.microwave_handle_y, self.microwave_handle_z)
        raise KeyError(label)

    # ------------------------------------------------------------------------ build
    def _load_objects(self) -> dict[str, list[Actor | Link]]:
        vocab: dict[str, list[Actor | Link]] = {}
        vocab |= self._build_stove()
        vocab |= self._build_light_switch()
        vocab |= self._build_microwave()
        vocab |= self._build_hinge_cabinet()
        vocab |= self._build_slide_cabinet()
        vocab |= self._build_kettle()
        return {label: vocab[label] for label in self.labels}  # the rest is unnamed scenery

    def _box(self, builder, centre, half, rgba, collision: bool = True):
        pose = sapien.Pose(list(centre))
        if collision:
            builder.add_box_collision(pose, list(half))
        builder.add_box_visual(pose, list(half), material=render_material(rgba))

    def _bar(self, builder, centre, half_length: float, rgba, along=_ALONG_Z):
        pose = sapien.Pose(list(centre), along)
        builder.add_cylinder_collision(pose, self.handle_radius, half_length)
        builder.add_cylinder_visual(pose, self.handle_radius, half_length,
                                    render_material(rgba))

    def _build_stove(self) -> dict[str, list[Actor | Link]]:
        builder = self.scene.create_articulation_builder()
        base = builder.create_link_builder()
        base.set_name("stove")
        x0, x1 = self.stove_x
        h = self.stove_height
        self._box(base, ((x0 + x1) / 2, 0, h / 2), ((x1 - x0) / 2, self.stove_half_y, h / 2),
                  WHITE)
        for bx in self.burner_x.values():
            for by in self.burner_y.values():
                pose = sapien.Pose([bx, by, h + 0.002], _ALONG_Z)
                base.add_cylinder_visual(pose, self.burner_radius, 0.002, render_material(DARK))
        sx0, sx1 = self.strip_x
        sy0, sy1 = self.strip_y
        sh = self.strip_height
        self._box(base, ((sx0 + sx1) / 2, (sy0 + sy1) / 2, sh / 2),
                  ((sx1 - sx0) / 2, (sy1 - sy0) / 2, sh / 2), STEEL)
        self.knob_links: dict[str, Link] = {}
        r, hh = self.knob_hub
        bar = self.knob_bar
        for name in BURNERS:
            link = builder.create_link_builder(base)
            key = name.replace(" ", "_")
            link.set_name(f"{key}_knob")
            link.set_joint_name(f"{key}_knob_joint")
            origin = [self.knob_x, self.knob_y[name], sh]
            link.set_joint_properties(
                "revolute", limits=[list(self.knob_limits)],
                pose_in_parent=sapien.Pose(origin, _X_TO_Z),
                pose_in_child=sapien.Pose([0, 0, 0], _X_TO_Z), damping=self.knob_damping)
            hub = sapien.Pose([0, 0, hh], _ALONG_Z)
            link.add_cylinder_collision(hub, r, hh)
            link.add_cylinder_visual(hub, r, hh, render_material(KNOB_GREY))
            self._box(link, (0, 0, 2 * hh + bar[2]), bar, KNOB_GREY)
            if name == "top left":  # the red tip on the bar's far (+x at rest) end
                tip = (0.008, bar[1] + 0.001, bar[2] + 0.001)
                self._box(link, (bar[0] - tip[0], 0, 2 * hh + bar[2]), tip, RED,
                          collision=False)
        builder.initial_pose = sapien.Pose()
        self.stove: Articulation = builder.build(name="stove", fix_root_link=True)
        for name in BURNERS:
            key = name.replace(" ", "_")
            self.knob_links[name] = self.stove.links_map[f"{key}_knob"]
            joint = self.stove.joints_map[f"{key}_knob_joint"]
            joint.set_friction(self.knob_friction)
        self.knob_joints = {name: self.stove.joints_map[f"{name.replace(' ', '_')}_knob_joint"]
                            for name in BURNERS}
        stove_link = self.stove.links_map["stove"]
        return {
            "top left burner with the red tip": [self.knob_links["top left"]],
            "top right burner": [self.knob_links["top right"]],
            "bottom left burner": [self.knob_links["bottom left"]],
            "bottom right burner": [self.knob_links["bottom right"]],
            "stove": [stove_link],
        }

    def _build_light_switch(self) -> dict[str, list[Actor | Link]]:
        builder = self.scene.create_articulation_builder()
        base = builder.create_link_builder()
        base.set_name("light_switch_base")
        hx, hy = self.light_hinge
        post_h = (self.lever_z - self.strip_height) / 2
        self._box(base, (hx + 0.01, hy, self.strip_height + post_h), (0.012, 0.02, post_h),
                  DARK)
        self._box(base, (hx + 0.03, hy, self.strip_height + 0.05), (0.008, 0.015, 0.02),
                  BRASS, collision=False)  # the lamp
        lever = builder.create_link_builder(base)
        lever.set_name("light_switch_lever")
        lever.set_joint_name("light_switch_joint")
        lever.set_joint_properties(
            "revolute", limits=[list(self.light_limits)],
            pose_in_parent=sapien.Pose([hx, hy, self.lever_z], _X_TO_Z),
            pose_in_child=sapien.Pose([0, 0, 0], _X_TO_Z), damping=0.5)
        lx, ly, lz = self.lever_half
        self._box(lever, (-lx, 0, 0), (lx, ly, lz), DARK)
        kr, kh = self.light_knob
        knob = sapien.Pose([-self.lever_length, 0, kh - lz], _ALONG_Z)
        lever.add_cylinder_collision(knob, kr, kh)
        lever.add_cylinder_visual(knob, kr, kh, render_material(WHITE))
        builder.initial_pose = sapien.Pose()
        self.light_switch: Articulation = builder.build(name="light_switch", fix_root_link=True)
        self.light_joint = self.light_switch.joints_map["light_switch_joint"]
        self.light_joint.set_friction(self.light_friction)
        self.light_lever: Link = self.light_switch.links_map["light_switch_lever"]
        return {"knob": [self.light_lever],
                "light switch": [self.light_switch.links_map["light_switch_base"]]}

    def _build_microwave(self) -> dict[str, list[Actor | Link]]:
        builder = self.scene.create_articulation_builder()
        body = builder.create_link_builder()
        body.set_name("microwave")
        x0, x1 = self.microwave_x
        y0, y1 = self.microwave_y
        h, t = self.microwave_height, 0.015
        cy = (y0 + y1) / 2
        for centre, half in (  # an open box: top, bottom, sides, back
            (((x0 + x1) / 2, cy, h - t), ((x1 - x0) / 2, (y1 - y0) / 2, t)),
            (((x0 + x1) / 2, cy, t), ((x1 - x0) / 2, (y1 - y0) / 2, t)),
            (((x0 + x1) / 2, y0 + t, h / 2), ((x1 - x0) / 2, t, h / 2)),
            (((x0 + x1) / 2, y1 - t, h / 2), ((x1 - x0) / 2, t, h / 2)),
            ((x1 - t, cy, h / 2), (t, (y1 - y0) / 2, h / 2)),
        ):
            self._box(body, centre, half, STEEL)
        door = builder.create_link_builder(body)
        door.set_name("microwave_door")
        door.set_joint_name("microwave_joint")
        hinge = self.microwave_hinge
        door.set_joint_properties(
            "revolute", limits=[list(self.microwave_limits)],
            pose_in_parent=sapien.Pose([hinge[0], hinge[1], h / 2], _X_TO_Z),
            pose_in_child=sapien.Pose([0, 0, 0], _X_TO_Z), damping=1.0)
        width = y1 - y0 - 0.004
        dt = self.microwave_door_thickness
        self._box(door, (0, -width / 2 - 0.002, 0), (dt / 2, width / 2, h / 2 - 0.003), GLASS)
        handle = builder.create_link_builder(door)
        handle.set_name("microwave_handle")
        handle.set_joint_name("microwave_handle_fixed")
        hx = -dt / 2 - self.handle_standoff
        hy = self.microwave_handle_y - y1
        hz = self.microwave_handle_z - h / 2
        handle.set_joint_properties("fixed", limits=[],
                                    pose_in_parent=sapien.Pose([hx, hy, hz]),
                                    pose_in_child=sapien.Pose())
        self._bar(handle, (0, 0, 0), self.microwave_handle_half, STEEL)
        for dz in (-1, 1):  # standoffs to the door
            self._box(handle, (self.handle_standoff / 2, 0, dz * (self.microwave_handle_half
                                                                   - 0.01)),
                      (self.handle_standoff / 2, 0.006, 0.006), STEEL)
        builder.initial_pose = sapien.Pose()
        self.microwave: Articulation = builder.build(name="microwave", fix_root_link=True)
        self.microwave_joint = self.microwave.joints_map["microwave_joint"]
        self.microwave_joint.set_friction(self.microwave_friction)
        self.microwave_handle: Link = self.microwave.links_map["microwave_handle"]
        return {"microwave door handle": [self.microwave_handle],
                "microwave": [self.microwave.links_map["microwave"],
                              self.microwave.links_map["microwave_door"]]}

    def _cabinet_body(self, link, y0: float, y1: float):
        x0 = self.cabinet_front
        x1 = x0 + self.cabinet_depth
        z0, z1 = self.cabinet_z
        t = 0.01
        cy, cz = (y0 + y1) / 2, (z0 + z1) / 2
        for centre, half in (
            (((x0 + x1) / 2, cy, z1 - t), ((x1 - x0) / 2, (y1 - y0) / 2, t)),
            (((x0 + x1) / 2, cy, z0 + t), ((x1 - x0) / 2, (y1 - y0) / 2, t)),
            (((x0 + x1) / 2, y0 + t, cz), ((x1 - x0) / 2, t, (z1 - z0) / 2)),
            (((x0 + x1) / 2, y1 - t, cz), ((x1 - x0) / 2, t, (z1 - z0) / 2)),
            ((x1 - t, cy, cz), (t, (y1 - y0) / 2, (z1 - z0) / 2)),
        ):
            self._box(link, centre, half, WOOD)

    def _build_hinge_cabinet(self) -> dict[str, list[Actor | Link]]:
        builder = self.scene.create_articulation_builder()
        body = builder.create_link_builder()
        body.set_name("hinge_cabinet")
        y0, y1 = self.hinge_cabinet_y
        self._cabinet_body(body, y0, y1)
        z0, z1 = self.cabinet_z
        half_h = (z1 - z0) / 2 - 0.004
        dt = self.door_thickness
        width = (y1 - y0) / 2 - 0.003
        doors = {}
        for side, sign in (("left", -1.0), ("right", 1.0)):
            door = builder.create_link_builder(body)
            door.set_name(f"hinge_cabinet_{side}_door")
            door.set_joint_name(f"hinge_cabinet_{side}_joint")
            hinge = self.hinge_cabinet_hinge(side)
            door.set_joint_properties(
                "revolute", limits=[list(self.hinge_limits[side])],
                pose_in_parent=sapien.Pose(list(hinge), _X_TO_Z),
                pose_in_child=sapien.Pose([0, 0, 0], _X_TO_Z), damping=1.0)
            # the door extends from the hinge towards the cabinet's middle: -y for the left
            self._box(door, (0, sign * (width / 2 + 0.001), 0), (dt / 2, width / 2, half_h),
                      WOOD)
            handle = builder.create_link_builder(door)
            handle.set_name(f"hinge_cabinet_{side}_handle")
            handle.set_joint_name(f"hinge_cabinet_{side}_handle_fixed")
            hy = sign * (width - self.hinge_handle_inset)
            handle.set_joint_properties(
                "fixed", limits=[],
                pose_in_parent=sapien.Pose([-dt / 2 - self.handle_standoff, hy, 0]),
                pose_in_child=sapien.Pose())
            self._bar(handle, (0, 0, 0), self.cabinet_handle_half, BRASS)
            for dz in (-1, 1):
                self._box(handle, (self.handle_standoff / 2, 0,
                                   dz * (self.cabinet_handle_half - 0.01)),
                          (self.handle_standoff / 2, 0.006, 0.006), BRASS)
            doors[side] = door
        builder.initial_pose = sapien.Pose()
        self.hinge_cabinet: Articulation = builder.build(name="hinge_cabinet",
                                                         fix_root_link=True)
        self.hinge_joints = {side: self.hinge_cabinet.joints_map[f"hinge_cabinet_{side}_joint"]
                             for side in ("left", "right")}
        for joint in self.hinge_joints.values():
            joint.set_friction(self.hinge_friction)
        self.hinge_handle: Link = self.hinge_cabinet.links_map["hinge_cabinet_right_handle"]
        links = self.hinge_cabinet.links_map
        return {"hinge cabinet door handle": [self.hinge_handle],
                "hinge cabinet": [links["hinge_cabinet"], links["hinge_cabinet_left_door"],
                                  links["hinge_cabinet_right_door"],
                                  links["hinge_cabinet_left_handle"]]}

    def _build_slide_cabinet(self) -> dict[str, list[Actor | Link]]:
        builder = self.scene.create_articulation_builder()
        body = builder.create_link_builder()
        body.set_name("slide_cabinet")
        y0, y1 = self.slide_cabinet_y
        self._cabinet_body(body, y0, y1)
        z0, z1 = self.cabinet_z
        dt = self.door_thickness
        width = (y1 - y0) / 2
        door = builder.create_link_builder(body)
        door.set_name("slide_door")
        door.set_joint_name("slide_joint")
        # The door starts over the right half and slides left (+y).
        origin = [self.cabinet_front - dt / 2, y0 + width / 2, (z0 + z1) / 2]
        door.set_joint_properties(
            "prismatic", limits=[list(self.slide_limits)],
            pose_in_parent=sapien.Pose(origin, _X_TO_Y),
            pose_in_child=sapien.Pose([0, 0, 0], _X_TO_Y), damping=5.0)
        self._box(door, (0, 0, 0), (dt / 2, width / 2 - 0.002, (z1 - z0) / 2 - 0.004), WOOD)
        handle = builder.create_link_builder(door)
        handle.set_name("slide_handle")
        handle.set_joint_name("slide_handle_fixed")
        handle.set_joint_properties(
            "fixed", limits=[],
            pose_in_parent=sapien.Pose([-dt / 2 - self.handle_standoff,
                                        -width / 2 + self.slide_handle_inset, 0]),
            pose_in_child=sapien.Pose())
        self._bar(handle, (0, 0, 0), self.cabinet_handle_half, BRASS)
        for dz in (-1, 1):
            self._box(handle, (self.handle_standoff / 2, 0,
                               dz * (self.cabinet_handle_half - 0.01)),
                      (self.handle_standoff / 2, 0.006, 0.006), BRASS)
        builder.initial_pose = sapien.Pose()
        self.slide_cabinet: Articulation = builder.build(name="slide_cabinet",
                                                         fix_root_link=True)
        self.slide_joint = self.slide_cabinet.joints_map["slide_joint"]
        self.slide_joint.set_friction(self.slide_friction)
        self.slide_handle: Link = self.slide_cabinet.links_map["slide_handle"]
        links = self.slide_cabinet.links_map
        return {"rightmost vertical bar": [self.slide_handle],
                "slide cabinet": [links["slide_cabinet"], links["slide_door"]]}

    def _build_kettle(self) -> dict[str, list[Actor | Link]]:
        builder = self.scene.create_actor_builder()
        material = sapien.physx.PhysxMaterial(self.kettle_friction, self.kettle_friction, 0.0)
        r, hh = self.kettle_radius, self.kettle_half_height
        body = sapien.Pose([0, 0, 0], _ALONG_Z)
        builder.add_cylinder_collision(body, r, hh, material=material,
                                       density=self.kettle_density)
        builder.add_cylinder_visual(body, r, hh, render_material(KETTLE_BLUE))
        lid = sapien.Pose([0, 0, hh + 0.008], _ALONG_Z)
        builder.add_cylinder_visual(lid, r * 0.6, 0.008, render_material(DARK))
        # the handle: an arch over the lid, along y
        for centre, half in (((0, 0, hh + 0.05), (0.008, 0.035, 0.006)),
                             ((0, 0.03, hh + 0.025), (0.008, 0.006, 0.025)),
                             ((0, -0.03, hh + 0.025), (0.008, 0.006, 0.025))):
            builder.add_box_collision(sapien.Pose(list(centre)), list(half), material=material,
                                      density=self.kettle_density)
            builder.add_box_visual(sapien.Pose(list(centre)), list(half),
                                   render_material(DARK))
        spout = sapien.Pose([r + 0.015, 0, 0.01], [math.cos(0.4), 0, -math.sin(0.4), 0])
        builder.add_cylinder_visual(spout, 0.01, 0.025, render_material(KETTLE_BLUE))
        builder.initial_pose = sapien.Pose([*self.kettle_start, self.kettle_rest_z])
        self.kettle: Actor = builder.build(name="kettle")
        return {"kettle": [self.kettle]}

    # ------------------------------------------------------------------ episodes
    def _initialize_objects(self, env_idx: torch.Tensor):
        b = len(env_idx)
        for art in (self.stove, self.light_switch, self.microwave, self.hinge_cabinet,
                    self.slide_cabinet):
            zeros = torch.zeros((b, art.max_dof))
            art.set_qpos(zeros)
            art.set_qvel(zeros)
        j = self.kettle_jitter
        xyz = torch.zeros((b, 3))
        xyz[:, :2] = torch.tensor(self.kettle_start) + self._uniform(b, (-j, -j), (j, j))
        xyz[:, 2] = self.kettle_rest_z
        yaw = self._uniform(b, -self.kettle_yaw_jitter, self.kettle_yaw_jitter)
        self.kettle.set_pose(Pose.create_from_pq(xyz, yaw_quaternions(yaw)))
        self.kettle.set_linear_velocity(torch.zeros((b, 3)))
        self.kettle.set_angular_velocity(torch.zeros((b, 3)))
        self._reset_episode_buffer("completed", env_idx, len(self.elements), dtype=torch.bool)
        self._forget_step_start(env_idx)  # the last episode's: no step taken in this one yet

    def set_state_dict(self, state: dict, env_idx: torch.Tensor | None = None):
        """A restored state is no step's end: the line from the last step's start to it is
        no motion of the joints (`element_passed`)."""
        super().set_state_dict(state, env_idx)
        self._forget_step_start(slice(None) if env_idx is None else env_idx)

    def _before_control_step(self):
        """Each joint element's state as a control step begins (`element_passed`)."""
        self.step_start = {name: self.joint_state(name).clone()
                           for name in self.elements if name != "kettle"}

    def _forget_step_start(self, env_idx: torch.Tensor | slice):
        for start in getattr(self, "step_start", {}).values():
            start[env_idx] = float("nan")

    # ---------------------------------------------------------------- privileged
    def joint_state(self, name: str) -> torch.Tensor:
        """The element's state as D4RL's observation holds it: (B, k)."""
        if name in ("microwave", "close microwave"):
            return self.microwave_joint.qpos[:, None]
        if name == "slide cabinet":
            return self.slide_joint.qpos[:, None]
        if name == "hinge cabinet":
            return torch.stack([self.hinge_joints["left"].qpos,
                                self.hinge_joints["right"].qpos], dim=-1)
        if name == "light switch":
            return self.light_joint.qpos[:, None]
        if name.endswith("burner"):
            return self.knob_joints[name.removesuffix(" burner")].qpos[:, None]
        raise KeyError(name)

    def goal_state(self, name: str) -> torch.Tensor:
        if name == "hinge cabinet":
            return torch.tensor([0.0, ELEMENTS[name].goal], device=self.device)
        return torch.tensor([ELEMENTS[name].goal], device=self.device)

    def element_distance(self, name: str) -> torch.Tensor:
        """How far (B,) element `name` is from its goal, in the units of its tolerance."""
        if name == "kettle":
            p = self.kettle.pose.p
            goal = torch.tensor(self.kettle_goal, device=self.device)
            return torch.linalg.norm(p[:, :2] - goal, dim=-1)
        return torch.linalg.norm(self.joint_state(name) - self.goal_state(name), dim=-1)

    def element_done_now(self, name: str) -> torch.Tensor:
        """D4RL's done test of one element at this instant (before the to-do bookkeeping)."""
        e = ELEMENTS[name]
        tol = self.kettle_tolerance if name == "kettle" else e.tolerance
        done = self.element_distance(name) < tol
        if name == "kettle":
            p = self.kettle.pose.p
            resting = (p[:, 2] - self.kettle_rest_z).abs() < self.kettle_rest_tolerance
            done = done & resting & ~self.agent.is_grasping(self.kettle)
        return done

    def element_passed(self, name: str) -> torch.Tensor:
        """Whether joint element `name` came within its tolerance of the goal during the last
        control step (B,): the nearest point to the goal on the straight line from its state
        at the step's start to its state now, as a joint pushed one way moves. False before a
        first step, and for the kettle, which D4RL tests at rest."""
        start = getattr(self, "step_start", {}).get(name)
        if start is None:
            return torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        now, goal = self.joint_state(name), self.goal_state(name)
        move = now - start
        t = ((goal - start) * move).sum(-1) / (move * move).sum(-1).clamp(min=1e-12)
        nearest = start + t.clamp(0, 1)[:, None] * move
        return torch.linalg.norm(nearest - goal, dim=-1) < ELEMENTS[name].tolerance

    def element_site(self, name: str) -> torch.Tensor:
        """Where the robot acts on the element (B, 3): the handle, knob or kettle back."""
        if name == "kettle":
            p = self.kettle.pose.p.clone()
            p[:, 0] -= self.kettle_radius
            return p
        if name == "light switch":
            tip = Pose.create_from_pq(torch.tensor([[-self.lever_length, 0.0, 0.0]],
                                                   device=self.device))
            return (self.light_lever.pose * tip).p
        return self.vocabulary[ELEMENTS[name].label][0].pose.p

    # ------------------------------------------------------------------- success
    def evaluate(self):
        out: dict[str, torch.Tensor] = {}
        for k, name in enumerate(self.elements):
            now = self.element_done_now(name)
            # An element that waits for another is judged at this instant: the step that
            # opens the microwave starts in, and so passes, the close's band.
            if ELEMENTS[name].requires is None:
                now = now | self.element_passed(name)
            self.completed[:, k] |= now & self._may_count(k)
            out[f"{name.replace(' ', '_')}_done"] = self.completed[:, k].clone()
        out["elements_done"] = self.completed.sum(-1)
        out["success"] = self.completed.all(-1)
        return out

    def _may_count(self, k: int) -> torch.Tensor:
        """(B,) whether element k may count as done now: what it waits for is done (its
        `requires`; in an `ordered` task, the element before it)."""
        may = torch.ones_like(self.completed[:, k])
        requires = ELEMENTS[self.elements[k]].requires
        if requires is not None:
            may = may & self.completed[:, self.elements.index(requires)]
        if self.ordered and k > 0:
            may = may & self.completed[:, k - 1]
        return may

    def compute_sparse_reward(self, obs, action, info):
        """D4RL's: one per element done."""
        return info["elements_done"].float()

    def compute_dense_reward(self, obs, action, info):
        """Staged: the elements done, plus the shaping of the best undone element that may
        count next, 0.5 for reaching its handle (1 - tanh 10 d) and 0.5 for its progress
        towards the goal. In an `ordered` chain that is the next element. Where any order
        counts (D4RL's tasks) it is the best of the undone ones, as robosuite's multi-object
        rewards take the best object, not the first in the list: an agent that starts beside
        a later element (its own stage, after an earlier one failed) is paid for that one."""
        n = len(self.elements)
        reward = info["elements_done"].float()
        extra = torch.zeros_like(reward)
        for k, name in enumerate(self.elements):
            # closing the microwave is paid only once it was opened, a chain's next element
            # only once the one before it is done
            open_ = ~self.completed[:, k] & self._may_count(k)
            if not bool(open_.any()):
                continue
            d = torch.linalg.norm(self.agent.tcp_pose.p - self.element_site(name), dim=-1)
            shaped = 0.5 * (1 - torch.tanh(10 * d)) + 0.5 * self._progress(name)
            extra = torch.where(open_, torch.maximum(extra, shaped), extra)
        return torch.where(info["success"], torch.full_like(reward, float(n)), reward + extra)

    def _progress(self, name: str) -> torch.Tensor:
        """Fraction (B,) of the way from the start to where the element counts as done."""
        e = ELEMENTS[name]
        if name == "kettle":
            moved = self.kettle.pose.p[:, 0] - self.kettle_start[0]
            return (moved / (self.kettle_travel - self.kettle_tolerance)).clamp(0, 1)
        if name == "close microwave":
            q = self.microwave_joint.qpos.abs()
            return (1 - (q - e.tolerance).clamp(min=0) / abs(ELEMENTS["microwave"].goal)
                    ).clamp(0, 1)
        state = self.joint_state(name)[:, -1]
        return (state.abs() / (abs(e.goal) - e.tolerance)).clamp(0, 1)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info) / len(self.elements)

    def _get_obs_extra(self, info: dict):
        obs = super()._get_obs_extra(info)
        if "state" in self.obs_mode:
            obs["kitchen_qpos"] = torch.cat([
                art.get_qpos() for art in (self.stove, self.light_switch, self.microwave,
                                           self.hinge_cabinet, self.slide_cabinet)], dim=-1)
        return obs


# ------------------------------------------------------------------------------ oracle
def _front_grasp(closing: np.ndarray, approach: np.ndarray) -> np.ndarray:
    return np.stack([np.cross(closing, approach), closing, approach], axis=1)


class KitchenOracle(Oracle):
    """Does the task's elements from privileged poses: grasp a handle, knob or the light's
    lever and move it along its joint's path (the grasp turning with the microwave door; the
    hinge cabinet's bar turns in the grasp), push the kettle from behind and the microwave
    shut with closed fingers; after each, let go, back away and return to one posture
    (`go_home`), as `pd_ee_pose`'s IK is local and the next element's reach depends on
    where the last one left the arm."""

    solves: ClassVar[tuple[type[PSLTaskEnv], ...]] = ()
    standoff: ClassVar[float] = 0.08  # pre-grasp distance in front of a handle
    swing_step: ClassVar[float] = 0.02  # rad per control step along an arc
    slide_step: ClassVar[float] = 0.006  # m per control step along the slide
    overshoot: ClassVar[dict[str, float]] = {
        "microwave": -0.05, "hinge cabinet": 0.0, "light switch": 0.0, "burner": -0.05,
        "slide cabinet": 0.005}
    hinge_wrist: ClassVar[float] = 0.0  # the wrist's turn, as a fraction of the door's
    hinge_overshoot: ClassVar[float] = 0.05
    close_radius: ClassVar[float] = 0.2  # where the fingers push the microwave door shut
    close_depth: ClassVar[float] = 0.04  # TCP below the door's top while pushing
    close_to: ClassVar[float] = 0.05  # rad open the push leaves the door
    push_gap: ClassVar[float] = 0.03  # TCP off the door's mid-plane
    safe_height: ClassVar[float] = 0.24
    clear_x: ClassVar[float] = -0.12
    """x the TCP backs off to before rising to a wall cabinet's height."""
    """TCP height for travel between elements: clear of the kettle's handle (0.2 m)."""

    # ------------------------------------------------------------ helpers
    def p(self, t: torch.Tensor) -> np.ndarray:
        return t[0].cpu().numpy().astype(np.float64)

    def swing(self, pos: np.ndarray, rot: np.ndarray, pivot: np.ndarray, angle: float,
              gripper: float = CLOSED, step: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Carry the TCP about the vertical through `pivot` by `angle`."""
        step = step or self.swing_step
        n = max(1, math.ceil(abs(angle) / step))
        up = np.array([0.0, 0.0, 1.0])
        for i in range(1, n + 1):
            turn = axis_rotation(up, angle * i / n)
            self.step(pivot + turn @ (pos - pivot), turn @ rot, gripper)
        turn = axis_rotation(up, angle)
        end = (pivot + turn @ (pos - pivot), turn @ rot)
        self.grip(*end, gripper, steps=4)
        return end

    def release_back(self, pos: np.ndarray, rot: np.ndarray, back: float = 0.08):
        """Open the fingers and withdraw along the approach axis, then rise."""
        self.grip(pos, rot, OPEN, steps=8)
        away = pos - back * rot[:, 2]
        self.move(away, rot, OPEN, settle=2)

    def top_down_at(self, closing_yaw: float) -> np.ndarray:
        return top_down(nearest_yaw(closing_yaw, self.tcp_closing_yaw(), math.pi))

    def travel(self, target: np.ndarray, rot: np.ndarray, gripper: float,
               height: float | None = None):
        """Up to the travel height, across above `target`, then straight to it."""
        pos, now = self.tcp()
        high = max(height or self.safe_height, float(target[2]))
        if high > self.safe_height + 0.01 and pos[0] > self.clear_x:  # out from under a cabinet
            pos = np.r_[self.clear_x, pos[1:]]
            self.move(pos, now, gripper, settle=0)
        if pos[2] < high - 0.01:
            self.move(np.r_[pos[:2], high], now, gripper, settle=0)
        self.move(np.r_[target[:2], high], rot, gripper, settle=2)
        self.move(target, rot, gripper, settle=4)

    front_closing: ClassVar[float] = 1.0
    """Sign (along world y) of the closing axis of a horizontal grasp."""

    def front_rot(self, sign: float | None = None) -> np.ndarray:
        """Fingers horizontal, pointing +x (into the kitchen), closing across y."""
        sign = self.front_closing if sign is None else sign
        return _front_grasp(np.array([0.0, sign, 0.0]), np.array([1.0, 0.0, 0.0]))

    def grasp_handle(self, site: np.ndarray, sign: float | None = None) -> np.ndarray:
        """Horizontal grasp of a vertical bar, from `standoff` in front of it."""
        rot = self.front_rot(sign)
        pre = site - self.standoff * rot[:, 2]
        self.travel(pre, rot, OPEN)
        self.move(site, rot, OPEN, settle=6)
        self.grip(site, rot, CLOSED)
        return rot

    def go_home(self, back_x: float | None = None):
        """Back towards the robot, then to the pose the episode began in: after a grasp
        from the front, the IK returns along its way out rather than twisting into a top-down
        pose from where the grasp left the arm."""
        pos, rot = self.tcp()
        if back_x is not None and pos[0] > back_x:
            self.move(np.r_[back_x, pos[1:]], rot, OPEN, settle=0)
            pos = np.r_[back_x, pos[1:]]
        home, home_rot = self.home
        self.move(np.r_[pos[:2], self.safe_height], home_rot, OPEN, settle=0)
        self.move(home, home_rot, OPEN, settle=2)

    home_xz: ClassVar[tuple[float, float]] = (-0.2, 0.3)
    """Where `go_home` takes the TCP (x, z; the rest pose's y and rotation): clear of every
    element, open doors included."""

    done_last: ClassVar[tuple[str, ...]] = ("hinge cabinet",)
    """Elements done after the rest whatever the task's order: the hinge door's pull leaves
    the Panda's wrist at its limits, from where the local IK of `pd_ee_pose` does not find
    its way back to a top-down posture (each element counts once done, in any order)."""

    def order(self) -> list[str]:
        names = list(self.task.elements)
        return ([n for n in names if n not in self.done_last]
                + [n for n in names if n in self.done_last])

    def plan_order(self, plan: list[tuple[str, str]]) -> list[tuple[str, str]]:
        rank = {(ELEMENTS[n].label, ELEMENTS[n].condition): i for i, n in enumerate(self.order())}
        return sorted(plan, key=lambda s: rank[tuple(s)])

    def solve(self):
        pos, rot = self.tcp()
        self.home = (np.r_[self.home_xz[0], pos[1], self.home_xz[1]], rot)
        for k, name in enumerate(self.order()):
            if k:  # the IK is local: each element starts from the same posture
                self.go_home(back_x=self.clear_x - 0.08)
            getattr(self, "do_" + ("burner" if name.endswith("burner") else
                                   name.replace(" ", "_")))(name)

    # ------------------------------------------------------------ elements
    def do_microwave(self, name: str):
        task = self.task
        site = self.p(task.microwave_handle.pose.p)
        rot = self.grasp_handle(site)
        pivot = np.asarray(task.microwave_hinge)
        goal = ELEMENTS["microwave"].goal + self.overshoot["microwave"]
        pos, rot = self.swing(site, rot, pivot, goal - float(task.microwave_joint.qpos[0]))
        self.release_back(pos, rot)

    def do_close_microwave(self, name: str):
        """Push the open door shut on its outside face with the closed fingers, pointing
        down, along the arc of a point near its free edge."""
        task = self.task
        hinge = np.asarray(task.microwave_hinge)
        q = float(task.microwave_joint.qpos[0])
        z = task.microwave_height - self.close_depth

        def pusher(angle: float) -> np.ndarray:
            c, s = math.cos(angle), math.sin(angle)
            on_door = hinge[:2] + self.close_radius * np.array([s, -c])
            return np.r_[on_door + self.push_gap * np.array([-c, -s]), z]

        rot = self.top_down_at(q + math.pi / 2)  # the hand's broad side along the door
        out = 0.05 * np.array([-math.cos(q), -math.sin(q), 0.0])
        self.travel(pusher(q) + out, rot, CLOSED, height=task.microwave_height + 0.05)
        self.move(pusher(q), rot, CLOSED, settle=2)
        end = -self.close_to
        n = max(1, math.ceil(abs(end - q) / self.swing_step))
        for i in range(1, n + 1):
            self.step(pusher(q + (end - q) * i / n), rot, CLOSED)
        self.grip(pusher(end), rot, CLOSED, steps=4)
        self.move(pusher(end) + [-0.06, 0, 0], rot, CLOSED, settle=2)

    def do_slide_cabinet(self, name: str):
        task = self.task
        site = self.p(task.slide_handle.pose.p)
        rot = self.grasp_handle(site)
        goal = ELEMENTS["slide cabinet"].goal + self.overshoot["slide cabinet"]
        end = site + np.array([0.0, goal - float(task.slide_joint.qpos[0]), 0.0])
        n = max(1, math.ceil(np.linalg.norm(end - site) / self.slide_step))
        for i in range(1, n + 1):
            self.step(site + (end - site) * i / n, rot, CLOSED)
        self.grip(end, rot, CLOSED, steps=4)
        self.release_back(end, rot)

    def do_hinge_cabinet(self, name: str):
        """Pull the right door round by its handle, the TCP on the handle's arc; the wrist
        turns a fraction of the door's angle and the bar turns in the grasp for the rest
        (the Panda's wrist cannot follow the door the whole 1.45 rad at this height)."""
        task = self.task
        site = self.p(task.hinge_handle.pose.p)
        rot = self.grasp_handle(site)
        pivot = np.asarray(task.hinge_cabinet_hinge("right"))
        q = float(task.hinge_joints["right"].qpos[0])
        goal = ELEMENTS["hinge cabinet"].goal + self.hinge_overshoot
        up = np.array([0.0, 0.0, 1.0])
        n = max(1, math.ceil(abs(goal - q) / self.swing_step))
        for i in range(1, n + 1):
            a = (goal - q) * i / n
            pos = pivot + axis_rotation(up, a) @ (site - pivot)
            self.step(pos, axis_rotation(up, self.hinge_wrist * a) @ rot, CLOSED)
        r = axis_rotation(up, self.hinge_wrist * (goal - q)) @ rot
        self.grip(pos, r, CLOSED, steps=4)
        self.release_back(pos, r, back=0.06)

    def do_light_switch(self, name: str):
        task = self.task
        tip = self.p(task.element_site("light switch"))
        hinge = np.r_[task.light_hinge, tip[2]]
        q = float(task.light_joint.qpos[0])
        rot = self.top_down_at(math.pi / 2 + q)  # closing across the lever
        grasp = tip + np.array([0, 0, task.light_knob[1]])
        self.travel(grasp + [0, 0, 0.06], rot, OPEN)
        self.move(grasp, rot, OPEN, settle=6)
        self.grip(grasp, rot, CLOSED)
        goal = ELEMENTS["light switch"].goal + self.overshoot["light switch"]
        pos, rot = self.swing(grasp, rot, hinge, goal - q)
        self.grip(pos, rot, OPEN, steps=8)
        self.move(pos + [0, 0, 0.08], rot, OPEN, settle=2)

    def do_burner(self, name: str):
        task = self.task
        which = name.removesuffix(" burner")
        link = task.knob_links[which]
        centre = self.p(link.pose.p)
        q = float(task.knob_joints[which].qpos[0])
        rot = self.top_down_at(q + math.pi / 2)  # the bar lies along x at 0: close across
        z = centre[2] + 2 * task.knob_hub[1] + task.knob_bar[2]
        grasp = np.r_[centre[:2], z]
        self.travel(grasp + [0, 0, 0.06], rot, OPEN)
        self.move(grasp, rot, OPEN, settle=6)
        self.grip(grasp, rot, CLOSED)
        goal = ELEMENTS[name].goal + self.overshoot["burner"]
        pos, rot = self.swing(grasp, rot, grasp, goal - q)
        self.grip(pos, rot, OPEN, steps=8)
        self.move(pos + [0, 0, 0.08], rot, OPEN, settle=2)

    def do_kettle(self, name: str):
        task = self.task
        kettle = self.p(task.kettle.pose.p)
        rot = self.top_down_at(math.pi / 2)
        z = task.stove_height + 0.045
        behind = np.r_[kettle[0] - task.kettle_radius - 0.03, kettle[1], z]
        self.travel(behind, rot, CLOSED)
        goal_x = task.kettle_goal[0] - task.kettle_radius - 0.012
        end = np.r_[goal_x, task.kettle_goal[1], z]
        n = max(1, math.ceil(np.linalg.norm(end - behind) / 0.005))
        for i in range(1, n + 1):
            self.step(behind + (end - behind) * i / n, rot, CLOSED)
        self.grip(end, rot, CLOSED, steps=6)
        self.move(end - [0.12, 0, 0], rot, CLOSED, settle=2)  # out from under the cabinet
        self.move(end - [0.12, 0, -0.12], rot, CLOSED, settle=2)
