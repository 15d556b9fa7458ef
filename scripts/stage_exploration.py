"""How often untrained exploration completes a PSL task's first stage: a predictor of learning.

DrQ-v2 acts uniformly at random for its first `num_expl_steps`, then samples noise of an
annealed std (`agent.stddev_schedule`) around its actor's mean, clipped to the action box.
Before the critic has anything to go on, a stage is learned from the episodes in which that
noise alone met its condition. This script runs exactly that policy (uniform, or zero mean with
std σ, clipped) for one stage of `stage_horizon` steps from where the Sequencing module leaves
the arm, and counts the episodes in which the first stage's condition fired.

    python scripts/stage_exploration.py --env PickPlaceBread PickPlaceCan PickPlaceCereal
    python scripts/stage_exploration.py --env PickPlaceCan --pose-sigma 0 0.025 0.1  # Table 4

`--pose-sigma` adds Gaussian noise of that std (m) to each pose estimate the Seq module aims
by (Table 4's ablation): the stage then starts that far off, and the exploration has that much
further to go. `--std servo` is the other bound: a scripted hand on privileged state (over the
region's grasp point, down to it or until blocked, close, lift) from the same starts, for a
top-down grasp stage. Where it meets the stage and the learner does not, the gap is the learner's.

Ends with one JSON line: per env, pose σ and exploration std, the fraction of the episodes
whose first stage's condition held within the stage.
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from psl_ms.env import PSLEnv
from psl_ms.tasks.base import CLOSED, GRIPPER, OPEN


class Servo:
    """A top-down grasp on privileged state, one env: centre the TCP over the region's grasp
    point, go down to it or until blocked (as SayCan's primitive does: a tall box stops the
    fingers above its centre), close for `close_steps`, then lift. Actions are unit deltas
    scaled by the arm controller's translation bound and a gain: the hand covers some 40 % of
    a command within its step."""

    gain, centred, blocked, close_steps = 2.0, 0.008, 0.003, 3
    """Action gain; a TCP within 2 × `centred` (m, across) of the grasp point is over it, and
    within `centred` above it there; a step down by at least half the bound's command that
    moves the TCP less than `blocked` (m) is blocked."""

    def __init__(self, env: PSLEnv):
        region, condition = env.plan[0]
        if condition != "grasp" or region in env.task.approach:
            raise SystemExit(f"--std servo takes a top-down grasp stage, not {env.plan[0]}")
        self.env, self.region = env, region
        self.bound = float(env.task.agent.controller.controllers["arm"].config.pos_upper)
        self.reset()

    def reset(self) -> None:
        self.closing, self.descending_from = 0, None  # TCP height when a firm step down began

    def action(self) -> torch.Tensor:
        tcp = self.env.task.agent.tcp_pose.p[0]
        error = self.env.grasp_point(self.region)[0] - tcp
        action = torch.zeros(self.env.action_space.shape[-1:])
        over = error[:2].norm() < 2 * self.centred
        arrived = over and error[2] > -self.centred
        blocked = (self.descending_from is not None
                   and self.descending_from - float(tcp[2]) < self.blocked)
        if self.closing == 0 and not arrived and not blocked:
            move = error if over else error * torch.tensor([1.0, 1.0, 0.0])
            action[:3] = (move / self.bound * self.gain).clamp(-1, 1)
            self.descending_from = float(tcp[2]) if over and action[2] <= -0.5 else None
            action[GRIPPER] = OPEN
            return action.view(1, -1)
        self.closing += 1
        action[GRIPPER] = CLOSED
        if self.closing > self.close_steps:
            action[2] = 1.0
        return action.view(1, -1)


def first_stage_rate(env: PSLEnv, std: str, episodes: int, seed: int) -> float:
    """Fraction of `episodes` in which noise of `std` ("uniform" or a float), or the scripted
    `Servo` ("servo"), met the first stage's condition."""
    generator = torch.Generator().manual_seed(seed)
    shape = (env.num_envs, *env.action_space.shape[-1:])
    servo = Servo(env) if std == "servo" else None
    met = 0
    for episode in range(episodes):
        torch.manual_seed(seed + episode)  # the Seq's pose noise draws from torch's global RNG
        env.reset(seed=seed + episode)
        if servo is not None:
            servo.reset()
        for _ in range(env.stage_horizon):
            if servo is not None:
                action = servo.action()
            elif std == "uniform":
                action = torch.rand(shape, generator=generator) * 2 - 1
            else:
                action = (torch.randn(shape, generator=generator) * float(std)).clamp(-1, 1)
            _, _, terminated, _, info = env.step(action)
            if bool(info["condition_met"][0]) or bool(terminated[0]):
                met += bool(info["condition_met"][0])
                break
    return met / episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", nargs="+", default=["PickPlaceBread", "PickPlaceCan"])
    parser.add_argument("--std", nargs="+", default=["uniform", "1.0", "0.5", "0.2"],
                        help="exploration noise: uniform (DrQ-v2's first steps) or a std "
                             "(1.0 its schedule's start, 0.1 its floor); or servo, a scripted "
                             "top-down grasp on privileged state")
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--pose-sigma", nargs="+", type=float, default=[0.0],
                        help="N(0, σ) m on the Seq module's pose estimates "
                             "(sequencer.perception.pose_noise_sigma)")
    args = parser.parse_args()

    results, start = {}, time.perf_counter()
    for name in args.env:
        for sigma in args.pose_sigma:
            env = PSLEnv(name, obs="state", sequencer={"perception": {"pose_noise_sigma": sigma}})
            entry = results.setdefault(env.env_id, {"stage": list(env.plan[0]), "rates": {}})
            rates = entry["rates"].setdefault(f"{sigma:g}", {})
            for std in args.std:
                rates[std] = first_stage_rate(env, std, args.episodes, args.seed)
                print(f"{env.env_id:28s} {env.plan[0]}  pose σ {sigma:g}  std {std:>7s}: "
                      f"first stage met in {rates[std]:.3f} of {args.episodes}", flush=True)
            env.close()
    print(json.dumps({"episodes": args.episodes, "seed": args.seed, "results": results,
                      "seconds": round(time.perf_counter() - start, 1)}))


if __name__ == "__main__":
    main()
