"""Env-steps/s of the PSL episode wrapper against the raw ManiSkill task (wrapper overhead).

    python scripts/bench_train.py --env Lift --steps 100 --rounds 5

All run random actions with state observations on the CPU sim in the same process, in
interleaved chunks (rates over all rounds); the PSL side teleports between stages and checks the
stage condition from simulator truth every step (or, `timeout_only`, never). Ends with one JSON
line; the goal is an overhead of at most 10 %.

Two measures. `overhead`: 1 − PSL steps/s ÷ raw steps/s. It also counts what the stages change
in the sim: PSL's arm starts every episode at the cube, where finger contacts make ManiSkill's
own step slower than the raw task's arm in free space. `own_overhead`: the share of the PSL
loop's time spent outside the task env's `step`/`reset` (the wrapper's bookkeeping, conditions,
sequencing and its IK), timed inside the same run: the wrapper's cost alone.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import torch

import psl_ms  # noqa: F401
from psl_ms.env import PSLEnv
from psl_ms.tasks import resolve


class Timed:
    """Accumulates the seconds spent in an env's step and reset."""

    def __init__(self, env):
        self.seconds = 0.0
        env.step, env.reset = self._timed(env.step), self._timed(env.reset)

    def _timed(self, call):
        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return call(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - start

        return timed


class Runner:
    """One env stepped with random actions in chunks; resets where an episode ends (the raw
    task every 25 steps, a PSL stage's horizon)."""

    def __init__(self, env, psl: bool):
        self.env, self.psl, self.i = env, psl, 0
        self.seconds = 0.0  # total time in chunks
        self.inner = Timed(env.task_env) if psl else None
        env.reset(seed=0)

    def chunk(self, steps: int) -> float:
        """Steps/s over the next `steps` steps."""
        space = self.env.action_space
        start = time.perf_counter()
        for _ in range(steps):
            self.i += 1
            action = space.sample()
            if self.psl:
                _, _, terminated, truncated, _ = self.env.step(torch.as_tensor(action))
                done = bool((terminated | truncated).any())
            else:
                self.env.step(action)
                done = self.i % 25 == 0
            if done:
                self.env.reset(seed=self.i)
        elapsed = time.perf_counter() - start
        self.seconds += elapsed
        return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Lift")
    parser.add_argument("--steps", type=int, default=100, help="steps per chunk")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    env_id = resolve(args.env)
    torch.set_num_threads(1)
    runners = {
        "raw": Runner(gym.make(env_id, obs_mode="state", sim_backend="physx_cpu",
                               render_backend="none", control_mode="pd_ee_delta_pose",
                               reward_mode="normalized_dense"), psl=False),
        "psl": Runner(PSLEnv(env_id, obs="state", conditions="sim", termination="conditions",
                             sequencer={"motion": {"mode": "teleport"}}), psl=True),
        "timeout_only": Runner(PSLEnv(env_id, obs="state", conditions="sim",
                                      termination="timeout",
                                      sequencer={"motion": {"mode": "teleport"}}), psl=True),
    }
    for r in runners.values():
        r.chunk(25)  # warm-up
        r.seconds = 0.0
        if r.inner is not None:
            r.inner.seconds = 0.0
    rates = {k: [] for k in runners}
    for _ in range(args.rounds):  # interleaved: a busy machine slows all three alike
        for k, r in runners.items():
            rates[k].append(r.chunk(args.steps))
    for r in runners.values():
        r.env.close()
    # Rates over all rounds (total steps / total time); the spread is the rounds' min–max.
    total = {k: len(v) / sum(1 / r for r in v) for k, v in rates.items()}
    print(json.dumps({
        "env": env_id, "steps": args.steps * args.rounds, "rounds": args.rounds,
        "raw_sps": round(total["raw"], 1), "psl_sps": round(total["psl"], 1),
        "psl_timeout_only_sps": round(total["timeout_only"], 1),
        "overhead": round(1 - total["psl"] / total["raw"], 3),
        "overhead_timeout_only": round(1 - total["timeout_only"] / total["raw"], 3),
        "own_overhead": round(1 - runners["psl"].inner.seconds / runners["psl"].seconds, 3),
        "own_overhead_timeout_only": round(
            1 - runners["timeout_only"].inner.seconds / runners["timeout_only"].seconds, 3),
        "round_sps": {k: [round(min(v), 1), round(max(v), 1)] for k, v in rates.items()},
    }))


if __name__ == "__main__":
    main()
