"""The paper's SayCan re-implementation (Appendix D): the plan, the Sequencing module to each
stage, then hand-engineered primitives instead of a learned policy.

Appendix D describes two, and they are the paper's:
- grasp: lower the open gripper until it is blocked (it touched the object or the table),
  close, lift;
- place: lower the held object until it is blocked, open, lift.

The paper's SayCan also solves K-MS-3 (Table 2), whose stages push the kettle and turn two
knobs; §4 names "heuristic action primitives" without describing them. These are psl-ms's, each
open-loop from the Seq module's pose and the stage's task-owned parameters (`stage_params`), as
a hand-engineered skill would be:
- push: rise, turn the open hand's broad side to the push (its two fingertips either side of
  the object's centre: one fingertip alone slides a round object sideways), go behind the
  object (its extent against the push direction, from its points), lower until blocked, rise a
  little, push along the direction past the condition's distance, back to where it began;
- turn: grasp, then turn the hand about the vertical (about the task's pivot, where the part
  swings about one) past the condition's threshold. Which way is not given: clockwise seen
  from above first, the other way when the part does not follow (a joint limit blocks it);
- open: grasp the handle (lowering until blocked; from the front, going in as far as the Seq
  module stopped short: a vertical bar passes between the fingers to the palm, behind the
  pads), then carry it along the joint: about the hinge (revolute) or along the slide
  (prismatic), either way as for turn.
- push with a held object (the paper's Meta-World skill "hit nail with hammer"): the held
  object's leading part along the push (from its points) brought to the pushed object's back,
  at its centre's height and offset, then pushed as above, the hand carrying it.
`close` has no primitive (the door's travel from its current opening is not estimated): such a
stage is left undone and reported under `no_skill`.

"Blocked" is proprioceptive: the TCP stops following a command, judged from the third step of a
motion on (`pd_ee_delta_pose` from rest covers only about 2 mm of the first 1 cm command, which
reads as blocked). Motions go on until the TCP has moved the wanted distance or angle, not for a
fixed number of commands (the controller covers about 40 % of each). Affordances are 1, as in
the paper's motion-planned skills.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from psl_ms.sequencing.motion.poses import tcp_z_axis
from psl_ms.sequencing.sequencer import Sequencer, VisionEstimator, behind, leading_point
from psl_ms.tasks import resolve
from psl_ms.tasks.base import CLOSED, GRIPPER, OPEN, quaternion_yaw


class SayCan:
    """Runs plans on one env of a PSL task with scripted primitives."""

    lower_step: float = 0.01  # m commanded per control step while lowering
    blocked_below: float = 0.002  # m: less progress than this means contact
    max_lower_steps: int = 30
    start_steps: int = 2  # steps of a motion before "blocked" is judged (it starts from rest)
    grip_steps: int = 8
    lift: float = 0.1  # m the TCP rises after a grasp or a place
    lift_step: float = 0.02
    max_lift_steps: int = 20
    move_step: float = 0.01  # m commanded per control step of a push or a slide
    push_clear: float = 0.05  # m risen before going behind the object
    push_gap: float = 0.03  # m between the object's back and the TCP before a push
    push_height: float = 0.02  # m risen from where lowering behind the object was blocked
    push_margin: float = 0.04  # m pushed past the condition's distance
    push_leg: float = 0.02  # m of a push with a held object between corrections of its height
    turn_step: float = 0.05  # rad commanded per control step of a turn
    turn_margin: float = 0.15  # rad turned past the condition's threshold
    turn_blocked_below: float = 0.01  # rad: less progress than this per step means blocked
    max_turn_steps: int = 200  # the controller turns about 40 % of each command
    skills: tuple[str, ...] = ("push", "turn", "open")  # beyond grasp and place
    hand_bulk: str = "camera_link"  # the hand's link that sticks out past the fingers

    def __init__(self, env: str, sequencer: Mapping[str, Any], global_size: int | None = None):
        cameras = ("global_left", "global_right")  # the task's two global RGB-D views
        cams = {} if global_size is None else {
            c: dict(width=global_size, height=global_size) for c in cameras}
        self.env = gym.make(resolve(env), obs_mode="none", control_mode="pd_ee_delta_pose",
                            sim_backend="physx_cpu", render_backend="cpu",
                            sensor_configs=cams, max_episode_steps=None)
        self.task = self.env.unwrapped
        self.sequencer = Sequencer(self.task, sequencer)
        self.gripper = OPEN
        self.steps = 0
        self.in_hand: tuple[str | None, np.ndarray | None] = (None, None)
        """The object this SayCan grasped and its points in the hand's frame, taken then."""
        arm = self.task.agent.controller.controllers["arm"].config
        # ManiSkill maps a unit action to pos_upper metres and, by its own convention, to
        # rot_lower (negative) radians.
        self.pos_scale, self.rot_scale = float(arm.pos_upper), float(arm.rot_lower)

    # ------------------------------------------------------------------ the hand
    def act(self, delta: Sequence[float] = (0.0, 0.0, 0.0), yaw: float = 0.0,
            gripper: float | None = None) -> None:
        """One control step: move the TCP by `delta` (m) and turn it by `yaw` (rad) about the
        vertical, both as commands the controller follows in part."""
        self.gripper = self.gripper if gripper is None else gripper
        action = torch.zeros(7)
        action[:3] = torch.as_tensor(delta, dtype=torch.float32) / self.pos_scale
        action[5] = yaw / self.rot_scale
        action[GRIPPER] = self.gripper
        self.env.step(action)
        self.steps += 1

    def tcp(self) -> np.ndarray:
        return self.task.agent.tcp_pose.p[0].cpu().numpy().astype(np.float64)

    def tcp_z(self) -> float:
        return float(self.tcp()[2])

    def tcp_yaw(self, axis: int = 0) -> float:
        """Heading of the TCP's x axis (`axis=2`: its z axis): for a top-down hand (a
        horizontal one), how far it has turned about the vertical."""
        if axis == 2:
            pointing = self.tcp_pointing()
            return math.atan2(pointing[1], pointing[0])
        return float(quaternion_yaw(self.task.agent.tcp_pose.q[0]))

    def tcp_pointing(self) -> np.ndarray:
        """The world direction the TCP points along (its z axis)."""
        return tcp_z_axis(self.task.agent.tcp_pose.q[0].cpu().numpy())

    def lower_until_blocked(self, patience: int = 1, max_steps: int | None = None) -> None:
        """Lower until `patience` steps in a row make less than `blocked_below` progress (the
        pick and place primitives stop at the first: the paper's figures were taken so; a
        lowering right after another motion waits for a second, as the arm's response dips
        while it turns from one direction to the other)."""
        slow = 0
        for k in range(max_steps or self.max_lower_steps):
            before = self.tcp_z()
            self.act((0.0, 0.0, -self.lower_step))
            slow = slow + 1 if before - self.tcp_z() < self.blocked_below else 0
            if k >= self.start_steps and slow >= patience:
                return

    def grip(self, gripper: float) -> None:
        for _ in range(self.grip_steps):
            self.act(gripper=gripper)

    def raise_tcp(self, lift: float | None = None) -> None:
        start, lift = self.tcp_z(), self.lift if lift is None else lift
        for _ in range(self.max_lift_steps):
            if self.tcp_z() - start >= lift:
                return
            self.act((0.0, 0.0, self.lift_step))

    def move_by(self, delta: np.ndarray) -> float:
        """Move the TCP by `delta` (m, world) until it has, or until it is blocked; returns
        the distance covered along `delta`."""
        length = float(np.linalg.norm(delta))
        if length < 1e-6:
            return 0.0
        unit, start = delta / length, self.tcp()
        covered, slow = 0.0, 0
        for k in range(math.ceil(length / self.move_step) * 4 + 10):
            step = min(self.move_step, length - covered)
            before = covered
            self.act(unit * step)
            covered = float((self.tcp() - start) @ unit)
            slow = slow + 1 if covered - before < self.blocked_below / 2 else 0
            if covered >= length - 1e-3 or (k >= self.start_steps and slow >= 2):
                break
        return covered

    def turn_by(self, angle: float, pivot: np.ndarray | None = None,
                step: float | None = None) -> float:
        """Turn the TCP about the vertical by `angle` (rad; about `pivot`'s vertical if given,
        carrying the TCP round it) until it has, or until it is blocked; returns the angle
        turned in `angle`'s direction."""
        # The heading of whichever TCP axis lies nearer the horizontal: x for a top-down hand,
        # z (its pointing) for a horizontal one.
        axis = 2 if abs(self.tcp_pointing()[2]) < 0.7 else 0
        sign, last, turned, slow = math.copysign(1.0, angle), self.tcp_yaw(axis), 0.0, 0
        step = step or self.turn_step
        for k in range(self.max_turn_steps):
            d = sign * min(step, abs(angle) - turned)
            delta = np.zeros(3)
            if pivot is not None:
                arm = self.tcp()[:2] - pivot[:2]
                c, s = math.cos(d), math.sin(d)
                delta[:2] = np.array([c * arm[0] - s * arm[1], s * arm[0] + c * arm[1]]) - arm
            before = turned
            self.act(delta, d)
            yaw = self.tcp_yaw(axis)
            turned += sign * _wrap(yaw - last)  # unwrapped: a turn may pass through ±π
            last = yaw
            slow = slow + 1 if turned - before < self.turn_blocked_below else 0
            if turned >= abs(angle) - 1e-3 or (k >= self.start_steps and slow >= 2):
                break
        return turned

    # --------------------------------------------------------------- primitives
    def open_hand(self) -> None:
        """Open the fingers before a grasp of any kind (a push leaves them closed)."""
        if self.gripper != OPEN:
            self.grip(OPEN)

    def grasp(self, region: str) -> None:
        self.open_hand()
        self.lower_until_blocked()
        self.grip(CLOSED)
        self.raise_tcp()
        # What the hand holds, in its frame, seen where it was picked up (in view of both
        # cameras, and settled in the grip): by the nail they see a held hammer's face in part
        self.in_hand = (region, self._to_hand(self.sequencer.points(region)))

    def place(self, region: str) -> None:
        self.lower_until_blocked()
        self.grip(OPEN)
        self.raise_tcp()

    def _push_params(self, region: str) -> tuple[dict[str, Any], np.ndarray] | None:
        """The stage's push parameters and its horizontal unit direction (3-vector); None
        where the task gives no direction."""
        d = self.sequencer.push_direction(region)
        return None if d is None else (self.task.stage_params(region, "push"), d)

    def push(self, region: str) -> bool:
        if (params := self._push_params(region)) is None:
            return False
        p, d = params[0], params[1][:2]
        self.open_hand()  # the two fingertips either side of the push: a two-point contact
        self.raise_tcp(self.push_clear)
        self._face(d)
        back = (self.sequencer.points(region)[:, :2] - self.tcp()[:2]) @ -d
        self.move_by(np.r_[-(max(0.0, float(back.max())) + self.push_gap) * d, 0.0])
        self.lower_until_blocked(patience=2, max_steps=4 * self.max_lower_steps)
        self.raise_tcp(self.push_height)
        pushed = self.move_by(np.r_[(p["distance"] + self.push_margin + self.push_gap) * d, 0.0])
        self.move_by(np.r_[-pushed * d, 0.0])  # back where the push began: out from under things
        self.raise_tcp()
        return True

    def push_with(self, tool: str, region: str) -> bool:
        """Push `region` with the held `tool`, leading with its part foremost along the push
        (a hammer's striking face): up till the tool clears the object (from wherever the Seq
        module left it: the tool behind it, or beside or on it), behind it, down to its height,
        push. Each leg aims from where the hand has got to: the arm sags under a held tool's
        weight."""
        if (params := self._push_params(region)) is None:
            return False
        p, d = params
        target = self.sequencer.points(region)
        clear = target[:, 2].max() + self.push_gap - self._held_points(tool)[:, 2].min()
        self.move_by(np.r_[0.0, 0.0, max(clear, 0.0)])  # the tool's bottom over the object
        start = behind(target, d, self.push_gap)

        def lead() -> np.ndarray:  # on the tool's front, at the centre of its leading part
            return leading_point(self._held_points(tool), d, self.sequencer.motion.tool_lead_depth)

        self.move_by(np.r_[(start - lead())[:2], 0.0])
        self.move_by(np.r_[0.0, 0.0, (start - lead())[2]])
        goal, pushed = p["distance"] + self.push_margin + self.push_gap, 0.0
        while pushed < goal - 1e-3:  # in legs, each regaining the height the arm sagged by
            leg = min(self.push_leg, goal - pushed)
            covered = self.move_by(leg * d + np.r_[0.0, 0.0, (start - lead())[2]])
            pushed += covered
            if covered < leg / 2:  # blocked: the nail is home
                break
        self.move_by(-pushed * d)
        return True

    def turn(self, region: str) -> bool:
        p = self.task.stage_params(region, "turn")
        pivot = None if p.get("pivot") is None else np.asarray(p["pivot"], dtype=np.float64)
        self.open_hand()
        self.lower_until_blocked(patience=2)
        self.grip(CLOSED)
        self._turn_either_way(p["threshold"] + self.turn_margin, pivot)
        self.grip(OPEN)
        self.raise_tcp()
        return True

    def open(self, region: str) -> bool:
        p = self.task.stage_params(region, "open")
        self.open_hand()
        pointing = self.tcp_pointing()
        if abs(pointing[2]) < 0.7:  # from the front: a bar passes between the fingers, in
            self.move_by(self.sequencer.offset("open") * pointing)  # to where it stopped short
        else:
            self.lower_until_blocked(patience=2)
        self.grip(CLOSED)
        if p.get("joint") == "prismatic":
            axis = np.asarray(p["hinge_axis"], dtype=np.float64)
            _either_way(lambda t: self.move_by(t * axis), p["threshold"] + self.push_margin)
        else:
            hinge = p.get("hinge_point")
            self._turn_either_way(p["threshold"] + self.turn_margin,
                                  None if hinge is None else np.asarray(hinge, dtype=np.float64))
        self.grip(OPEN)
        self.raise_tcp()
        return True

    def _face(self, direction: np.ndarray) -> None:
        """Turn the hand, up in the air, so the fingers' broad side faces `direction` and what
        the hand carries off its axis (the wrist camera of `panda_wristcam`) trails: a camera
        that leads meets the object first. Round the other way where the wrist's limit stops
        the first."""
        yaw = self.tcp_yaw()
        want = math.atan2(direction[1], direction[0])  # the TCP's x axis along the push
        bulk = self.task.agent.robot.links_map.get(self.hand_bulk)
        if bulk is not None:  # on the TCP's +x side: x against the push
            arm = bulk.pose.p[0].cpu().numpy()[:2] - self.tcp()[:2]
            if arm @ np.array([math.cos(yaw), math.sin(yaw)]) > 0:
                want += math.pi
        delta = _wrap(want - yaw)
        free = -self.rot_scale  # the controller's largest turn per step: nothing is held
        if abs(delta) > self.turn_blocked_below and \
                self.turn_by(delta, step=free) < abs(delta) - 0.1:
            delta = _wrap(want - self.tcp_yaw())
            self.turn_by(delta - math.copysign(2 * math.pi, delta), step=free)

    def _turn_either_way(self, angle: float, pivot: np.ndarray | None) -> None:
        """Clockwise (seen from above) first, then as `_either_way`."""
        _either_way(lambda a: self.turn_by(a, pivot), angle)

    def _hand_pose(self) -> np.ndarray:
        """The TCP's pose, world from hand (4 × 4)."""
        return self.task.agent.tcp_pose.sp.to_transformation_matrix()

    def _to_hand(self, points: np.ndarray) -> np.ndarray:
        world_to_hand = np.linalg.inv(self._hand_pose())
        return points @ world_to_hand[:3, :3].T + world_to_hand[:3, 3]

    def _held_points(self, label: str) -> np.ndarray:
        """A held object's points: with vision estimates, where the hand has carried them
        since the grasp (as seen now if this SayCan did not grasp it: an episode that starts
        with it in hand); the simulator's are exact wherever it is."""
        region, in_hand = self.in_hand
        if region != label or not isinstance(self.sequencer.estimator, VisionEstimator):
            return self.sequencer.points(label)
        hand = self._hand_pose()
        return in_hand @ hand[:3, :3].T + hand[:3, 3]

    # ------------------------------------------------------------------ episodes
    def run(self, plan: Sequence[tuple[str, str]], seed: int) -> dict[str, Any]:
        self.env.reset(seed=seed)
        held = self.task.held_at_start  # an object the episode starts with in the hand
        self.gripper, self.steps, self.in_hand = (OPEN if held is None else CLOSED), 0, (None, None)
        env0 = torch.tensor([0])
        failures, mp_time, reasons, skipped, fallbacks = 0, 0.0, [], [], []
        for region, condition in plan:
            outcome = self.sequencer.move_to(region, condition, env0, held=held)
            mp_time += outcome.seconds
            failures += int((~outcome.reached).sum())
            reasons += [f"{condition} {region}: {r}" for r in outcome.reason if r]
            fallbacks += outcome.fallback  # the movers record only the fallbacks taken
            if condition == "grasp":
                self.grasp(region)
                held = region
            elif condition == "place":
                self.place(region)
                held = None
            elif condition == "push" and held is not None:
                if not self.push_with(held, region):
                    skipped.append(f"{condition} {region}")
            elif (condition not in self.skills or held is not None
                  or not getattr(self, condition)(region)):
                skipped.append(f"{condition} {region}")
        info = self.task.evaluate()
        holds = sorted(k for k, v in info.items()  # how far a chain got: its stage booleans
                       if k != "success" and v.dtype == torch.bool and bool(v[0]))
        return {"success": bool(info["success"][0]), "steps": self.steps, "mp_time": mp_time,
                "sequence_failed": failures, "failures": reasons, "no_skill": skipped,
                "fallbacks": fallbacks, "holds": holds}

    def close(self) -> None:
        self.env.close()


def _either_way(move, amount: float) -> None:
    """`move(-amount)`, then `move(amount)` where the part stopped the hand before half of it
    (a joint limit, and what the arm gives against it); `move` returns how far it got."""
    if move(-amount) < amount / 2:
        move(amount)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi
