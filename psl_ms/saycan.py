"""The paper's SayCan re-implementation (Appendix D): the plan, the Sequencing module to each
stage, then hand-engineered primitives instead of a learned policy.

- grasp: lower the open gripper until it is blocked (it touched the object or the table),
  close, lift;
- place: lower the held object until it is blocked, open, lift.

"Blocked" is proprioceptive: the TCP stops following a downward command, judged from the third
step of each lowering on (`pd_ee_delta_pose` from rest covers only about 2 mm of the first 1 cm
command, which reads as blocked). Lifts go on until the TCP has risen `lift`, not for a fixed
number of commands (the controller covers about 40 % of each). Affordances are 1, as in the
paper's motion-planned skills.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import torch

from psl_ms.sequencing.sequencer import Sequencer
from psl_ms.tasks import resolve

OPEN, CLOSED = 1.0, -1.0


class SayCan:
    """Runs plans on one env of a PSL task with scripted primitives."""

    lower_step: float = 0.01  # m commanded per control step while lowering
    blocked_below: float = 0.002  # m: less progress than this means contact
    max_lower_steps: int = 30
    start_steps: int = 2  # steps of a lowering before "blocked" is judged (it starts from rest)
    grip_steps: int = 8
    lift: float = 0.1  # m the TCP rises after a grasp or a place
    lift_step: float = 0.02
    max_lift_steps: int = 20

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

    def act(self, dz: float = 0.0, gripper: float | None = None) -> None:
        self.gripper = self.gripper if gripper is None else gripper
        action = torch.zeros(7)
        action[2] = dz / 0.1  # pd_ee_delta_pose: 0.1 m per unit action
        action[6] = self.gripper
        self.env.step(action)
        self.steps += 1

    def tcp_z(self) -> float:
        return float(self.task.agent.tcp_pose.p[0, 2])

    def lower_until_blocked(self) -> None:
        for k in range(self.max_lower_steps):
            before = self.tcp_z()
            self.act(-self.lower_step)
            if k >= self.start_steps and before - self.tcp_z() < self.blocked_below:
                return

    def grip(self, gripper: float) -> None:
        for _ in range(self.grip_steps):
            self.act(0.0, gripper)

    def raise_tcp(self) -> None:
        start = self.tcp_z()
        for _ in range(self.max_lift_steps):
            if self.tcp_z() - start >= self.lift:
                return
            self.act(self.lift_step)

    def run(self, plan: Sequence[tuple[str, str]], seed: int) -> dict[str, Any]:
        self.env.reset(seed=seed)
        held = self.task.held_at_start  # an object the episode starts with in the hand
        self.gripper, self.steps = (OPEN if held is None else CLOSED), 0
        env0 = torch.tensor([0])
        failures, mp_time, reasons = 0, 0.0, []
        for region, condition in plan:
            outcome = self.sequencer.move_to(region, condition, env0,
                                             held=held if condition == "place" else None)
            mp_time += outcome.seconds
            failures += int((~outcome.reached).sum())
            reasons += [f"{condition} {region}: {r}" for r in outcome.reason if r]
            self.lower_until_blocked()
            if condition == "grasp":
                self.grip(CLOSED)
                held = region
            else:
                self.grip(OPEN)
                held = None
            self.raise_tcp()
        info = self.task.evaluate()
        return {"success": bool(info["success"][0]), "steps": self.steps, "mp_time": mp_time,
                "sequence_failed": failures, "failures": reasons}

    def close(self) -> None:
        self.env.close()
