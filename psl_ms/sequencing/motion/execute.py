"""Running a planned joint path in ManiSkill.

A path runs through the robot's `pd_joint_pos` controller, one waypoint per control step, with
the gripper held where it was; the env's own control mode is restored afterwards. These are not
policy steps, so the env's step counter is left alone. During execution, every physics sub-step's
contacts are read, so a touch between the arm and anything it should not touch is counted,
whether or not the path looked free in the model.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import torch

from psl_ms.sequencing.motion.poses import pose_to_matrix

JOINT_MODE = "pd_joint_pos"


@dataclass
class ExecResult:
    success: bool
    steps: int = 0
    joint_error: float = float("nan")
    contacts: dict[str, int] = field(default_factory=dict)
    """Sub-steps in which an arm link touched each other actor (allowed actors left out)."""
    exec_time: float = 0.0
    failure: str | None = None


def robot_state(env) -> tuple[np.ndarray, float]:
    """(7,) arm joints and the finger opening (m) of env 0."""
    qpos = env.unwrapped.agent.robot.get_qpos()[0].detach().cpu().numpy().astype(np.float64)
    return qpos[:7], float(qpos[7:9].mean()) if len(qpos) >= 9 else 0.04


def base_pose(env) -> np.ndarray:
    """(4, 4) robot base pose in the world, env 0."""
    return pose_to_matrix(env.unwrapped.agent.robot.pose)


class ContactMonitor:
    """Counts physics sub-steps in which a robot link presses on some other actor (CPU sim);
    `carried` actors (an object in the hand) count as the robot's."""

    def __init__(self, env, allowed=(), carried=()):
        base = env.unwrapped
        self.scene = base.scene
        self.robot_ids = {int(link._objs[0].entity.per_scene_id) for link in base.agent.robot.links}
        for a in carried:
            for obj in getattr(a, "_objs", [a]):
                self.robot_ids.add(int(getattr(obj, "entity", obj).per_scene_id))
        self.allowed = set()
        for a in allowed:
            for obj in getattr(a, "_objs", [a]):
                entity = getattr(obj, "entity", obj)
                self.allowed.add(int(entity.per_scene_id))
        self.counts: Counter[str] = Counter()
        self.enabled = not base.gpu_sim_enabled

    def sample(self) -> None:
        if not self.enabled:
            return
        for contact in self.scene.px.get_contacts():
            a, b = contact.bodies[0].entity, contact.bodies[1].entity
            ia, ib = int(a.per_scene_id), int(b.per_scene_id)
            if (ia in self.robot_ids) == (ib in self.robot_ids):
                continue  # not robot-vs-other (self-contacts are the controller's business)
            other = b if ia in self.robot_ids else a
            if int(other.per_scene_id) in self.allowed:
                continue
            if any(p.separation < 0 or np.linalg.norm(p.impulse) > 0 for p in contact.points):
                self.counts[other.name] += 1


def _gripper_action(base, open_hand: bool = False) -> float:
    """The `pd_joint_pos` gripper action that keeps the fingers' current drive target, or opens
    them (`open_hand`: a hand that carries nothing arrives open, as the teleport's does; right
    after a reset no drive target is set yet, and keeping it would close the hand)."""
    controller = base.agent.controller.controllers["gripper"]
    lo, hi = controller.config.lower, controller.config.upper
    target = hi if open_hand else float(base.agent.robot.get_drive_targets()[0, -1])
    if not controller.config.normalize_action:
        return target
    return float(np.clip(2 * (target - lo) / (hi - lo) - 1, -1, 1))


def _control_step(base, action: torch.Tensor, monitor: ContactMonitor | None) -> None:
    """One control step of the current controller, like BaseEnv's, sampling contacts per
    sub-step."""
    base.agent.set_action(action)
    if base.gpu_sim_enabled:
        base.scene.px.gpu_apply_articulation_target_position()
    base._before_control_step()
    for _ in range(base._sim_steps_per_control):
        base.agent.before_simulation_step()
        base._before_simulation_step()
        base.scene.step()
        base._after_simulation_step()
        if monitor is not None:
            monitor.sample()
    base._after_control_step()
    if base.gpu_sim_enabled:
        base.scene._gpu_fetch_all()


def execute_path(env, positions: np.ndarray, settle_steps: int = 30,
                 tolerance: float = 0.02, allowed=(), count_contacts: bool = True,
                 open_hand: bool = False, carried=()) -> ExecResult:
    """Track (T, 7) joint waypoints, one per control step, then settle on the last one; the
    gripper keeps its drive target, or opens (`open_hand`). `carried`: actors in the hand whose
    contacts count as the arm's."""
    base = env.unwrapped
    start = time.perf_counter()
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 7)
    if len(positions) == 0 or not np.isfinite(positions).all():
        return ExecResult(False, failure="bad_path")
    if base.num_envs != 1:
        return ExecResult(False, failure="batched_env")
    previous = base.agent.control_mode
    monitor = ContactMonitor(env, allowed, carried) if count_contacts else None
    steps = 0
    try:
        if previous != JOINT_MODE:
            base.agent.set_control_mode(JOINT_MODE)
            base.agent.controller.reset()
        grip = _gripper_action(base, open_hand)
        goal = positions[-1]
        extra = [goal] * int(settle_steps)
        for q in [*positions, *extra]:
            action = torch.tensor(np.concatenate([q, [grip]])[None], dtype=torch.float32,
                                  device=base.device)
            _control_step(base, action, monitor)
            steps += 1
            if steps >= len(positions) and np.abs(robot_state(env)[0] - goal).max() < tolerance:
                break
    finally:
        if base.agent.control_mode != previous:
            base.agent.set_control_mode(previous)
            base.agent.controller.reset()
    error = float(np.abs(robot_state(env)[0] - positions[-1]).max())
    contacts = dict(monitor.counts) if monitor is not None else {}
    ok = error < tolerance
    return ExecResult(ok, steps, error, contacts, time.perf_counter() - start,
                      None if ok else "tracking")

