"""Agent updates per second, ours beside the reference DrQ-v2, on the same batch in one run.

The reference (github.com/facebookresearch/drqv2) is imported from a local clone given by
``--ref`` for this measurement only. Both agents start from the same weights, so the script
also checks that one seed gives both the same losses. Pixels: 84x84 frames stacked x3 (9
channels), batch 256. State: the same update with the MLP encoder, where the reference agent is
run with that encoder put in place of its conv one, at each `--state-hidden` width (DrQ-v2's
1024, which `obs=state` runs keep, and 256).

    python scripts/bench_agent.py --ref /tmp/drqv2_ref

Rounds alternate reference and ours so that load from other processes hits both alike; rates
are given per second of wall time and per second of process CPU time. Ends with one JSON line.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import statistics
import sys
import time
import types
from typing import Any

import torch

from psl_ms.agents import DrQV2Agent, ReplayBuffer, StateEncoder
from psl_ms.agents.drqv2 import reuse_freed_memory

STD_SCHEDULE = "linear(1.0,0.1,500000)"
ACTION_DIM = 7


def import_reference(path: str) -> types.ModuleType | None:
    """The reference's drqv2 module, stubbing hydra/omegaconf if they are missing (its agent
    class does not use them)."""
    if not os.path.isfile(os.path.join(path, "drqv2.py")):
        return None
    for name in ("hydra", "omegaconf"):
        try:
            __import__(name)
        except ModuleNotFoundError:
            stub = types.ModuleType(name)
            stub.OmegaConf = object  # type: ignore[attr-defined]
            sys.modules[name] = stub
    sys.path.insert(0, path)
    import drqv2  # type: ignore[import-not-found]

    return drqv2


def reference_agent(drqv2: types.ModuleType, obs_shape: tuple[int, ...],
                    encoder: torch.nn.Module | None = None, hidden_dim: int = 1024) -> Any:
    """The reference agent with the issue's settings; ``encoder`` replaces its conv one."""
    args = (obs_shape, (ACTION_DIM,), "cpu", 1e-4, 50, hidden_dim, 0.01, 2000, 2, STD_SCHEDULE,
            0.3, True)
    if encoder is None:
        return drqv2.DrQV2Agent(*args)
    conv = drqv2.Encoder
    drqv2.Encoder = lambda _shape: copy.deepcopy(encoder)
    try:
        agent = drqv2.DrQV2Agent(*args)
    finally:
        drqv2.Encoder = conv
    agent.aug = torch.nn.Identity()
    return agent


def copy_weights(src: Any, dst: DrQV2Agent) -> None:
    for name in ("encoder", "actor", "critic", "critic_target"):
        getattr(dst, name).load_state_dict(getattr(src, name).state_dict())


def sample_batch(frame_shape: tuple[int, ...], dtype: torch.dtype, frame_stack: int,
                 batch_size: int) -> tuple[torch.Tensor, ...]:
    """A batch from our replay buffer over random episodes, the same for both agents."""
    buf = ReplayBuffer(frame_shape, (ACTION_DIM,), 4096, num_envs=4, frame_stack=frame_stack,
                       nstep=3, discount=0.99, obs_dtype=dtype)

    def frames() -> torch.Tensor:
        if dtype == torch.uint8:
            return torch.randint(0, 256, (4, *frame_shape), dtype=torch.uint8)
        return torch.randn(4, *frame_shape)

    for _ in range(2):
        buf.start(frames())
        for t in range(100):
            buf.add(torch.rand(4, ACTION_DIM) * 2 - 1, torch.rand(4), frames(),
                    torch.zeros(4, dtype=torch.bool), torch.full((4,), t == 99))
    times = []
    for _ in range(11):
        start = time.perf_counter()
        batch = buf.sample(batch_size)
        times.append(1000 * (time.perf_counter() - start))
    return batch, statistics.median(times[1:])


def compare(ref: Any, ours: DrQV2Agent, batch: tuple[torch.Tensor, ...], updates: int,
            sgd: bool = False) -> dict[str, Any]:
    """Relative gaps in the losses over a few updates from the same weights and seeds, and the
    gap between the two critic weight trajectories relative to how far the reference's moved.

    Adam's first steps are about +-lr whatever the gradient's size, so float rounding in a
    near-zero gradient flips a weight by 2 lr: gaps after the first critic loss show that
    amplification, not different arithmetic. ``sgd=True`` swaps both agents' optimisers for SGD
    (on copies), which shows the arithmetic itself."""
    ref, ours = copy.deepcopy(ref), copy.deepcopy(ours)
    copy_weights(ref, ours)
    if sgd:
        for agent in (ref, ours):
            for name in ("encoder", "actor", "critic"):
                params = getattr(agent, name).parameters()
                setattr(agent, f"{name}_opt", torch.optim.SGD(params, lr=1e-4))
    start = torch.cat([p.detach().flatten().clone() for p in ref.critic.parameters()])
    gaps: dict[str, list[float]] = {k: [] for k in ("critic_loss", "actor_loss",
                                                    "critic_target_q")}
    for i in range(updates):
        torch.manual_seed(100 + i)
        m_ref = ref.update(iter([batch]), 0)
        torch.manual_seed(100 + i)
        m_ours = ours.update(batch, 0)
        for key, values in gaps.items():
            values.append(abs(m_ref[key] - m_ours[key]) / max(abs(m_ref[key]), 1e-8))
    ref_w = torch.cat([p.detach().flatten() for p in ref.critic.parameters()])
    ours_w = torch.cat([p.detach().flatten() for p in ours.critic.parameters()])
    moved = (ref_w - start).norm().clamp(min=1e-12)
    return {**{f"{k}_rel_err": [float(f"{g:.2e}") for g in v] for k, v in gaps.items()},
            "critic_step_rel_err": float(f"{((ours_w - ref_w).norm() / moved).item():.2e}")}


def rate(update: Any, n: int) -> tuple[float, float]:
    """Updates per second of wall time and per second of this process's CPU time (the latter
    is steadier when other processes share the cores)."""
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(n):
        update()
    return n / (time.perf_counter() - wall), n / (time.process_time() - cpu)


def race(ref: Any, ours: DrQV2Agent, batch: tuple[torch.Tensor, ...], rounds: int, n: int
         ) -> dict[str, Any]:
    """Alternating rounds: the reference as it runs by default, ours (which has glibc keep
    freed memory, see ``reuse_freed_memory``), and the reference again with that allocator
    setting too, which isolates what the agent code itself gains."""
    runs: dict[str, Any] = {"ours": lambda: ours.update(batch, 0)}
    if ref is not None:
        runs["ref"] = runs["ref_same_malloc"] = lambda: ref.update(iter([batch]), 0)
    wall: dict[str, list[float]] = {k: [] for k in runs}
    cpu: dict[str, list[float]] = {k: [] for k in runs}
    for i in range(rounds + 1):  # round 0 warms up allocator and oneDNN primitives
        for name in ("ref", "ours", "ref_same_malloc"):
            if name not in runs:
                continue
            reuse_freed_memory(name != "ref")
            w, c = rate(runs[name], n)
            if i > 0:
                wall[name].append(w)
                cpu[name].append(c)
    reuse_freed_memory(True)
    out: dict[str, Any] = {}
    for name in runs:
        out[f"{name}_updates_per_s"] = round(statistics.median(wall[name]), 3)
        out[f"{name}_updates_per_cpu_s"] = round(statistics.median(cpu[name]), 3)
    if ref is not None:
        for base, key in (("ref", "speedup"), ("ref_same_malloc", "speedup_same_malloc")):
            out[key] = round(statistics.median(
                o / r for o, r in zip(wall["ours"], wall[base], strict=True)), 3)
            out[key + "_cpu"] = round(statistics.median(
                o / r for o, r in zip(cpu["ours"], cpu[base], strict=True)), 3)
    out["ours_rounds"] = [round(w, 3) for w in wall["ours"]]
    return out


def bench(drqv2: types.ModuleType | None, pixels: bool, args: argparse.Namespace,
          hidden_dim: int = 1024) -> dict[str, Any]:
    torch.manual_seed(0)
    if pixels:
        frame_shape, dtype, stack = (3, 84, 84), torch.uint8, 3
        obs_shape = (9, 84, 84)
        ours = DrQV2Agent(obs_shape, (ACTION_DIM,), batch_size=args.batch)
        ref = reference_agent(drqv2, obs_shape) if drqv2 else None
        n = args.pixel_updates
    else:
        frame_shape, dtype, stack = (args.state_dim,), torch.float32, 1
        obs_shape = frame_shape
        ours = DrQV2Agent(obs_shape, (ACTION_DIM,), encoder="mlp", batch_size=args.batch,
                          hidden_dim=hidden_dim)
        encoder = StateEncoder(obs_shape)
        ref = reference_agent(drqv2, obs_shape, encoder, hidden_dim) if drqv2 else None
        n = args.state_updates
    batch, sample_ms = sample_batch(frame_shape, dtype, stack, args.batch)
    out: dict[str, Any] = {"obs_shape": list(obs_shape), "batch": args.batch,
                           "hidden_dim": hidden_dim, "replay_sample_ms": round(sample_ms, 2)}
    if ref is not None:
        out["numerics_adam"] = compare(ref, ours, batch, args.check_updates)
        out["numerics_sgd"] = compare(ref, ours, batch, args.check_updates, sgd=True)
        copy_weights(ref, ours)
    out.update(race(ref, ours, batch, args.rounds, n))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ref", default="/tmp/drqv2_ref", help="clone of facebookresearch/drqv2")
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--pixel-updates", type=int, default=2, help="updates per round")
    parser.add_argument("--state-updates", type=int, default=20, help="updates per round")
    parser.add_argument("--state-dim", type=int, default=64)
    parser.add_argument("--state-hidden", type=int, nargs="+", default=[1024, 256],
                        help="actor/critic widths for the state rounds")
    parser.add_argument("--no-pixels", action="store_true", help="state rounds only")
    parser.add_argument("--check-updates", type=int, default=3)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: default)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    drqv2 = import_reference(args.ref)
    if drqv2 is None:
        print(f"no reference at {args.ref}: measuring ours only", file=sys.stderr)
    result = {"torch": torch.__version__, "threads": torch.get_num_threads(),
              "load_avg_1min": round(os.getloadavg()[0], 2)}
    benches = [] if args.no_pixels else [("pixels", True, 1024)]
    benches += [("state" if h == 1024 else f"state_hidden{h}", False, h)
                for h in args.state_hidden]
    for name, pixels, hidden in benches:
        result[name] = bench(drqv2, pixels, args, hidden)
        print(f"{name}: {result[name]}", file=sys.stderr)
    result["load_avg_1min_end"] = round(os.getloadavg()[0], 2)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
