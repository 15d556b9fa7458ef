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

`--pixels`: the real training loop (`psl_ms.train.Workspace.train`) at the paper's settings,
wrist camera and DrQ-v2 updates included, for ours and for the reference agent
(github.com/facebookresearch/drqv2, a local clone given by `--ref`) swapped into the same loop
with the same replay, in one process (the reference once with glibc's defaults, once with the
memory setting ours makes, which isolates the agent code):

    python scripts/bench_train.py --pixels --env NutAssemblyRound --steps 10 --rounds 3

Each loop acts until updates begin (`--expl-steps` random steps, the batch filled), then the
three run `--rounds` alternating chunks of `--steps` steps with updates, timed: steps/s (the
speed-up is the median of the rounds' ratios), and the seconds per step in the env
(simulation, wrist render, the PSL wrapper), acting, replay writes, replay sampling and the
rest of the update. Ends with one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import psl_ms  # noqa: F401
from psl_ms.env import PSLEnv
from psl_ms.tasks import resolve

CONF = Path(__file__).resolve().parents[1] / "psl_ms" / "conf"


class Tally:
    """Seconds and calls of named methods of some objects, wrapped in place."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, obj: Any, method: str, name: str) -> None:
        call = getattr(obj, method)

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return call(*args, **kwargs)
            finally:
                self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start
                self.calls[name] = self.calls.get(name, 0) + 1

        setattr(obj, method, timed)

    def reset(self) -> None:
        self.seconds.clear()
        self.calls.clear()


class Runner:
    """One env stepped with random actions in chunks; resets where an episode ends (the raw
    task every 25 steps, a PSL stage's horizon)."""

    def __init__(self, env, psl: bool):
        self.env, self.psl, self.i = env, psl, 0
        self.seconds = 0.0  # total time in chunks
        self.inner = None
        if psl:  # the task env's own step and reset, inside the wrapper's
            self.inner = Tally()
            self.inner.wrap(env.task_env, "step", "task_env")
            self.inner.wrap(env.task_env, "reset", "task_env")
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


class ReferenceInLoop:
    """The reference agent behind our agent's interface: batched acting, updates on batches
    drawn from our replay (the reference samples its own the same way)."""

    def __init__(self, ref: Any, batch_size: int):
        self.ref, self.batch_size = ref, batch_size
        self.num_expl_steps, self.update_every_steps = ref.num_expl_steps, ref.update_every_steps
        self.device = torch.device("cpu")

    def act(self, obs: torch.Tensor, step: int, eval_mode: bool) -> torch.Tensor:
        with torch.no_grad():
            return torch.as_tensor(np.stack([self.ref.act(o, step, eval_mode) for o in obs]))

    def update(self, replay: Any, step: int) -> dict[str, float]:
        if step % self.update_every_steps != 0:
            return {}
        return self.ref.update(iter([replay.sample(self.batch_size)]), step)


class _Timed(Exception):
    """Raised out of the training loop once the timed steps are done."""


class LoopRun:
    """One `Workspace` at the paper's pixel settings with our agent, or the reference's where
    given, timed in chunks of its own `train` loop; `reuse`: glibc keeps freed memory (ours
    sets it when built; process-wide, so it is set again before each chunk)."""

    def __init__(self, args: argparse.Namespace, out_dir: Path, reference: Any, reuse: bool):
        from hydra import compose, initialize_config_dir

        from psl_ms.train import Workspace

        overrides = [f"env={args.env}", "obs=wrist", f"out_dir={out_dir}",
                     "train.torch_threads=1", f"agent.num_expl_steps={args.expl_steps}",
                     "train.eval_every=1000000", "train.checkpoint_every=1000000",
                     "train.episodes=1000000", "train.log_every=1000000"]
        with initialize_config_dir(str(CONF), version_base="1.3"):
            cfg = compose("train", overrides=overrides)
        self.ws = ws = Workspace(cfg)
        if reference is not None:
            a = cfg.agent
            ref = reference.DrQV2Agent(
                (9, cfg.image_size, cfg.image_size), ws.env.action_space.shape, "cpu", a.lr,
                a.feature_dim, a.hidden_dim, a.critic_target_tau, a.num_expl_steps,
                a.update_every_steps, a.stddev_schedule, a.stddev_clip, True)
            ws.agent = ReferenceInLoop(ref, a.batch_size)
        self.reuse, self.tally, self.seconds, self.steps = reuse, Tally(), 0.0, 0
        for obj, method, name in ((ws.env, "step", "env_step"), (ws.agent, "act", "act"),
                                  (ws.agent, "update", "update"), (ws.replay, "add", "replay_add"),
                                  (ws.replay, "sample", "replay_sample")):
            self.tally.wrap(obj, method, name)
        self.clock: dict[str, float] = {}
        self.want = 0
        inner = ws.agent.update

        def update(replay, step):  # the clock runs from an update on, for `want` steps
            metrics = inner(replay, step)
            if "start" not in self.clock and metrics:
                self.clock.update(start=time.perf_counter(), step=ws.step)
            if "start" in self.clock and ws.step - self.clock["step"] >= self.want:
                self.clock["end"] = time.perf_counter()
                raise _Timed
            return metrics

        ws.agent.update = update

    def chunk(self, steps: int) -> float:
        """Run the loop until `steps` more steps with updates are done (the first chunk acts
        until updates begin first, untimed); returns their steps/s."""
        from psl_ms.agents.drqv2 import reuse_freed_memory

        reuse_freed_memory(self.reuse)
        self.clock.clear()
        self.want = steps
        try:
            self.ws.train()
        except _Timed:
            pass
        elapsed = self.clock["end"] - self.clock["start"]
        self.seconds += elapsed
        self.steps += steps
        return steps / elapsed

    def result(self, rates: list[float]) -> dict[str, Any]:
        self.ws.env.close()
        per_step = {k: round(v / self.steps, 4) for k, v in self.tally.seconds.items()}
        per_step["update_compute"] = round(per_step.get("update", 0.0)
                                           - per_step.get("replay_sample", 0.0), 4)
        return {"steps_per_s": round(self.steps / self.seconds, 3),
                "round_steps_per_s": [round(r, 3) for r in rates],
                "seconds_per_step": per_step, "updates": self.tally.calls.get("replay_sample", 0)}


def loop_main(args: argparse.Namespace) -> None:
    import tempfile

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_agent import import_reference

    torch.set_num_threads(1)
    drqv2 = import_reference(args.ref)
    if drqv2 is None:
        print(f"no reference at {args.ref}: measuring ours only", file=sys.stderr)
    out: dict[str, Any] = {"env": resolve(args.env), "steps": args.steps * args.rounds,
                           "rounds": args.rounds, "threads": torch.get_num_threads(),
                           "load_avg_1min": round(os.getloadavg()[0], 2)}
    # The reference as it runs by default, and again with the glibc setting ours makes
    # (`reuse_freed_memory`): what the agent code alone gains. Rounds alternate the three, so
    # that load from other processes falls on all alike.
    runs = {"ours": (None, True)}
    if drqv2:
        runs.update(ref=(drqv2, False), ref_same_malloc=(drqv2, True))
    with tempfile.TemporaryDirectory() as tmp:
        loops = {name: LoopRun(args, Path(tmp) / name, reference, reuse)
                 for name, (reference, reuse) in runs.items()}
        for loop in loops.values():  # act until updates begin, then one untimed chunk
            loop.chunk(2)
            loop.tally.reset()
            loop.seconds, loop.steps = 0.0, 0
        rates: dict[str, list[float]] = {name: [] for name in loops}
        for _ in range(args.rounds):
            for name, loop in loops.items():
                rates[name].append(loop.chunk(args.steps))
        for name, loop in loops.items():
            out[name] = loop.result(rates[name])
            print(f"{name}: {out[name]}", file=sys.stderr)
    if drqv2:
        for base, key in (("ref", "speedup"), ("ref_same_malloc", "speedup_same_malloc")):
            out[key] = round(statistics.median(
                o / r for o, r in zip(rates["ours"], rates[base], strict=True)), 3)
    out["load_avg_1min_end"] = round(os.getloadavg()[0], 2)
    print(json.dumps(out))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Lift")
    parser.add_argument("--steps", type=int, default=100,
                        help="steps per chunk; with --pixels, timed steps with updates")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--pixels", action="store_true",
                        help="the real pixel training loop, ours against the reference agent")
    parser.add_argument("--ref", default="/tmp/drqv2_ref", help="clone of facebookresearch/drqv2")
    parser.add_argument("--expl-steps", type=int, default=300,
                        help="with --pixels: random steps before updates begin")
    args = parser.parse_args()
    if args.pixels:
        loop_main(args)
        return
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
            r.inner.reset()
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
        "own_overhead": round(
            1 - runners["psl"].inner.seconds["task_env"] / runners["psl"].seconds, 3),
        "own_overhead_timeout_only": round(
            1 - runners["timeout_only"].inner.seconds["task_env"]
            / runners["timeout_only"].seconds, 3),
        "round_sps": {k: [round(min(v), 1), round(max(v), 1)] for k, v in rates.items()},
    }))


if __name__ == "__main__":
    main()
