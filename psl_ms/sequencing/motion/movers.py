"""The one motion interface: `move(targets, env_idx, held) -> MoveOutcome`.

Two implementations, chosen by `MotionConfig.mode`:

- `TeleportMover` (`teleport`): IK with the task's own kinematics (ManiSkill's Pinocchio on the
  CPU sim, its batched pytorch-kinematics solver on the GPU sim), then set the joints; every env
  at once. A grasped object is moved with the hand, keeping its pose relative to the TCP.
- `PlannedMover` (`plan`): IK (`PandaIK`), OMPL AIT* against the global cameras' point cloud
  (`Mover`), then the path run through `pd_joint_pos` with the gripper's drive target kept; one
  env at a time. A grasped object's points ride along in the collision model.

Both take TCP targets (world frame, batched `Pose`) from the Sequencer, which keeps estimating
and turning estimates into targets.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import torch
from mani_skill.utils.structs.pose import Pose, to_sapien_pose

from psl_ms.sequencing.motion.config import MotionConfig
from psl_ms.sequencing.motion.poses import tcp_z_axis

if TYPE_CHECKING:  # the planning stack (FCL hulls, OMPL) loads only for a planned mover
    from psl_ms.sequencing.motion.mover import PlanResult


@dataclass
class MoveOutcome:
    """What one move did, per env of `env_idx`: reached (B,), why not (`reason`, "" where
    reached), the fallbacks taken, seconds spent, and, planned, each env's `PlanResult`."""

    reached: torch.Tensor
    seconds: float
    mode: str
    fallback: list[str] = field(default_factory=list)
    reason: list[str] = field(default_factory=list)
    plans: list[PlanResult | None] = field(default_factory=list)


class TeleportMover:
    """IK, then set the joints (batched)."""

    mode = "teleport"

    IK_STEPS = 30
    """Levenberg–Marquardt steps of the batched IK (ManiSkill's GPU path takes one per call)."""
    IK_TOLERANCE = (0.005, 0.05)
    """m and rad: a batched IK solution counts as reaching its target within these."""
    SPARE_SEEDS = 8

    def __init__(self, task, cfg: MotionConfig | None = None):
        self.task = task
        self.cfg = MotionConfig.from_cfg(cfg)
        self.kinematics = task.agent.controller.controllers["arm"].kinematics
        self.arm_joints = len(task.agent.arm_joint_names)
        self.limits = task.agent.robot.get_qlimits()[0, : self.arm_joints].to(task.device)
        self.rest_qpos = task.agent.robot.get_qpos()[:1, : self.arm_joints].clone()
        # Fixed seeds spread over the joint ranges, tried where the current joints and the rest
        # pose both fail: the local IK does not find a reach far from both (a wall cabinet's
        # handle from the front).
        lo, hi = self.limits[:, 0].cpu(), self.limits[:, 1].cpu()
        spread = torch.rand((self.SPARE_SEEDS, self.arm_joints),
                            generator=torch.Generator().manual_seed(0))
        self.spare_seeds = (lo + spread * (hi - lo)).to(task.device)

    def move(self, targets: Pose, env_idx: torch.Tensor, held: str | None = None,
             **_) -> MoveOutcome:
        """Set the arm joints of envs `env_idx` to the IK solution of their targets; a grasped
        `held` object moves with the hand."""
        start = time.perf_counter()
        ok, reasons = self.teleport(targets, env_idx, held)
        return MoveOutcome(ok, time.perf_counter() - start, self.mode, reason=reasons)

    # -------------------------------------------------------------------- IK
    def solve_ik(self, target: Pose, env_idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Arm joint targets (n, 7) for the envs' TCP targets and whether each is valid (inside
        the joint limits, pose reached). SAPIEN's Pinocchio returns out-of-limit solutions about
        a third of the time: those are retried from the rest pose and the spare seeds, then
        rejected."""
        if self.kinematics.use_gpu_ik:
            return self._solve_ik_batched(target, env_idx)
        task = self.task
        base = task.agent.robot.pose
        qpos = task.agent.robot.get_qpos()[:, : self.arm_joints]
        out = qpos[env_idx].clone()
        ok = torch.zeros(len(env_idx), dtype=torch.bool, device=task.device)
        for row, i in enumerate(env_idx.tolist()):
            goal = _relative(base, target, i)
            for seed in (qpos[i : i + 1], self.rest_qpos.to(task.device),
                         *self.spare_seeds.split(1)):
                q = self._ik_one(goal, seed)
                if q is not None and bool(self._in_limits(q)):
                    out[row], ok[row] = q, True
                    break
        return out, ok

    def _ik_one(self, goal: Pose, seed: torch.Tensor) -> torch.Tensor | None:
        full = torch.zeros((1, self.task.agent.robot.max_dof), device=self.task.device)
        full[:, : self.arm_joints] = seed
        q = self.kinematics.compute_ik(goal, full)
        return None if q is None else q[0, : self.arm_joints].to(self.task.device)

    def _in_limits(self, q: torch.Tensor) -> torch.Tensor:
        """Inside the joint limits, per row of q (..., 7)."""
        return ((q >= self.limits[:, 0] - 1e-4) & (q <= self.limits[:, 1] + 1e-4)).all(-1)

    def _solve_ik_batched(self, target: Pose, env_idx: torch.Tensor
                          ) -> tuple[torch.Tensor, torch.Tensor]:
        """`solve_ik` for ManiSkill's GPU kinematics: every env at once, from the current joints,
        the rest pose, then the spare seeds; a solution must reach its target (forward
        kinematics) within `IK_TOLERANCE` and stay inside the limits."""
        task, kin, arm = self.task, self.kinematics, self.arm_joints
        robot = task.agent.robot
        goal = (Pose.create(robot.pose.raw_pose[env_idx]).inv()
                * Pose.create(target.raw_pose[env_idx]))
        current = robot.get_qpos()[env_idx].clone()
        out, ok = current[:, :arm].clone(), torch.zeros(len(env_idx), dtype=torch.bool,
                                                       device=current.device)
        n = len(env_idx)
        for seed in (current[:, :arm], self.rest_qpos.to(current).expand(n, -1),
                     *(s.to(current).expand(n, -1) for s in self.spare_seeds.split(1))):
            if ok.all():
                break
            q = current.clone()
            q[:, :arm] = seed
            for _ in range(self.IK_STEPS):
                q[:, :arm] = kin.compute_ik(goal, q)
            reached = kin.pk_chain.forward_kinematics(
                q[:, kin.active_ancestor_joint_idxs]).get_matrix()
            pos_err = (reached[:, :3, 3] - goal.p).norm(dim=-1)
            rot = reached[:, :3, :3].transpose(1, 2) @ goal.to_transformation_matrix()[:, :3, :3]
            cos = ((rot.diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2).clamp(-1, 1)
            good = (pos_err < self.IK_TOLERANCE[0]) & (torch.acos(cos) < self.IK_TOLERANCE[1])
            good &= self._in_limits(q[:, :arm]) & ~ok
            out[good], ok = q[good, :arm], ok | good
        return out.to(task.device), ok.to(task.device)

    # -------------------------------------------------------------- teleport
    def teleport(self, target: Pose, env_idx: torch.Tensor,
                 held: str | None = None) -> tuple[torch.Tensor, list[str]]:
        """Set the arm joints to the IK solution (a held object moves with the hand); whether
        each env got there and, where not, why."""
        task = self.task
        arm_q, ok = self.solve_ik(target, env_idx)
        reasons = ["" if good else "ik_failed" for good in ok.tolist()]
        idx = env_idx[ok]
        if len(idx) == 0:
            return ok, reasons
        robot = task.agent.robot
        carry = None
        if held is not None:
            obj = task.vocabulary[held][0]
            grasped = task.agent.is_grasping(obj)[idx]
            relative = task.agent.tcp_pose.inv() * obj.pose
            carry = (obj, grasped, relative)
        qpos = robot.get_qpos().clone()
        qpos[idx, : self.arm_joints] = arm_q[ok]
        if carry is None or not carry[1].any():
            qpos[idx, self.arm_joints:] = 0.04  # arrive with the gripper open
        robot.set_qpos(qpos)
        robot.set_qvel(torch.zeros_like(qpos))
        task.agent.controller.reset()
        _sync(task)
        if carry is not None:
            obj, grasped, relative = carry
            moved = task.agent.tcp_pose * relative
            pose = obj.pose.raw_pose.clone()
            keep = idx[grasped]
            pose[keep] = moved.raw_pose[keep]
            obj.set_pose(Pose.create(pose))
            obj.set_linear_velocity(torch.zeros((task.num_envs, 3), device=task.device))
            obj.set_angular_velocity(torch.zeros((task.num_envs, 3), device=task.device))
            _sync(task)
        return ok, reasons


class PlannedMover:
    """OMPL AIT* against the scene cloud from the cameras, executed by the joint controller; a
    held object's points ride along as a hull. One env at a time (the task must have one)."""

    mode = "plan"

    def __init__(self, task, cfg: MotionConfig | None, scene: Callable):
        """`scene(i, scene_cloud=True)`: the perception `Scene` of env i (the labels' points
        and the cloud of everything but the robot)."""
        from psl_ms.sequencing.motion.mover import Mover

        self.task, self.cfg, self.scene = task, MotionConfig.from_cfg(cfg), scene
        self.planner = Mover(self.cfg)
        self.arm_joints = len(task.agent.arm_joint_names)

    def move(self, targets: Pose, env_idx: torch.Tensor, held: str | None = None,
             region: str | None = None, condition: str = "grasp") -> MoveOutcome:
        """`region`: the label the move goes to: for grasps not an obstacle, the arm may touch
        it; a place's region (a peg) stays an obstacle."""
        start = time.perf_counter()
        task = self.task
        reached = torch.zeros(len(env_idx), dtype=torch.bool, device=task.device)
        outcome = MoveOutcome(reached, 0.0, self.mode)
        for row, i in enumerate(env_idx.tolist()):
            if task.num_envs != 1:
                outcome.reason.append("plan mode runs one env per task instance")
                outcome.plans.append(None)
                continue
            scene = self.scene(i, scene_cloud=True)
            carried = held if held and bool(task.agent.is_grasping(
                task.vocabulary[held][0])[i]) else None
            target = targets.raw_pose[i].cpu().numpy()
            free = [region] if region is not None and condition != "place" else []
            result = None
            if free and self.cfg.grasp_approach > 0:  # short of the target (above it for a
                above = target.copy()                  # top-down TCP), the target an obstacle
                above[:3] -= self.cfg.grasp_approach * tcp_z_axis(target[3:])
                result = self._plan_and_run(i, scene, above, [], carried, [])
            first = result if result is not None and result.success else None
            allowed = list(task.vocabulary[region]) if region is not None else []
            result = self._plan_and_run(i, scene, target, free, carried, allowed)
            if first is not None:  # one record for both legs
                result.mp_time += first.mp_time
                result.exec_time += first.exec_time
                result.steps += first.steps
                for name, n in first.contacts.items():
                    result.contacts[name] = result.contacts.get(name, 0) + n
                result.fallback = ",".join(f for f in (first.fallback, result.fallback) if f
                                           ) or None
            reached[row] = result.success
            outcome.reason.append(result.failure or "")
            outcome.plans.append(result)
            if result.fallback:
                outcome.fallback.append(result.fallback)
        outcome.seconds = time.perf_counter() - start
        return outcome

    def _plan_and_run(self, i: int, scene, target, free: list[str], carried: str | None,
                      allowed: list):
        """Plan env i's TCP to `target` (world 7-vector) against the scene cloud less `free`
        labels and the carried object (whose points ride in the hand), then execute."""
        task = self.task
        q = task.agent.robot.get_qpos()[i, : self.arm_joints].cpu().numpy()
        self.planner.release()
        cloud = scene.cloud_without(*free, *([carried] if carried else []))
        self.planner.set_scene(cloud, base=task.agent.robot.pose.raw_pose[i].cpu().numpy(), q=q)
        held = list(task.vocabulary[carried]) if carried else []
        if carried:
            self.planner.hold(scene.points(carried), q)
        # The held object's own contacts with the scene count as the arm's. A target out of
        # the cloud is reached along its approach only (`Mover.select_goal`).
        return self.planner.move_to_pose(task, target, allowed=allowed, open_hand=not carried,
                                         carried=held, off_axis=not free)


def _relative(base: Pose, target: Pose, i: int) -> Pose:
    """Target i in the robot's root frame (what the CPU IK solver expects), in SAPIEN's own
    pose algebra: for one env, ManiSkill's batched `Pose.inv` and `*` cost more than the IK."""
    return Pose.create(to_sapien_pose(base.raw_pose[i]).inv() * to_sapien_pose(target.raw_pose[i]))


def _sync(task) -> None:
    """Push state set from Python to the GPU sim and refresh its kinematics (no-op on CPU)."""
    if task.gpu_sim_enabled:
        task.scene._gpu_apply_all()
        task.scene.px.gpu_update_articulation_kinematics()
        task.scene._gpu_fetch_all()
