"""The steps of scripts/gpu_check.sh, one per process, each ending with one JSON line.

    python scripts/gpu_steps.py sim --num-envs 1024          # GPU sim, state obs, steps/s
    python scripts/gpu_steps.py render --num-envs 128        # GPU rendering of the wrist camera
    python scripts/gpu_steps.py train --num-envs 64 -- train.episodes=512 ...   # batched PSL
    python scripts/gpu_steps.py agent --steps 50            # DrQ-v2 pixel updates/s, no sim

`--device cpu` runs the same code on the CPU sim and renderer (the stand-in test uses it).
Run it from outside the repo root (the installed psl_ms, not ./psl_ms, must be imported).
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")


def backends(device: str) -> dict[str, str]:
    if device == "cuda":
        return {"sim_backend": "physx_cuda", "render_backend": "gpu"}
    return {"sim_backend": "physx_cpu", "render_backend": "cpu"}


def sync(device: str) -> None:
    if device == "cuda":
        import torch

        torch.cuda.synchronize()


def random_actions(env, device: str):
    import torch

    return torch.rand(env.action_space.shape, device=device) * 2 - 1


def timed_steps(env, steps: int, device: str) -> float:
    """Seconds for `steps` batched steps after one warm-up step."""
    env.step(random_actions(env, device))
    sync(device)
    start = time.perf_counter()
    for _ in range(steps):
        env.step(random_actions(env, device))
    sync(device)
    return time.perf_counter() - start


def make(env_id: str, num_envs: int, device: str, **kwargs):
    import gymnasium as gym

    import psl_ms  # noqa: F401  (registers the tasks)

    t0 = time.perf_counter()
    env = gym.make(env_id, num_envs=num_envs, sim_backend=backends(device)["sim_backend"],
                   **kwargs)
    env.reset(seed=0)
    return env, time.perf_counter() - t0


def gpu_name(device: str) -> str:
    import torch

    return torch.cuda.get_device_name(0) if device == "cuda" else "cpu"


def sim(args) -> dict:
    from psl_ms.tasks import resolve

    env_id = resolve(args.env)
    env, make_s = make(env_id, args.num_envs, args.device, obs_mode="state",
                       render_backend="none")
    seconds = timed_steps(env, args.steps, args.device)
    env.close()
    return {"env": env_id, "num_envs": args.num_envs, "steps": args.steps,
            "make_s": round(make_s, 2), "steps_per_s": round(args.steps / seconds, 2),
            "env_steps_per_s": round(args.steps * args.num_envs / seconds)}


def render(args) -> dict:
    import numpy as np

    from psl_ms.tasks import resolve

    env_id = resolve(args.env)
    size = args.size
    env, make_s = make(env_id, args.num_envs, args.device, obs_mode="rgb+depth+segmentation",
                       render_backend=backends(args.device)["render_backend"],
                       sensor_configs=dict(hand_camera=dict(width=size, height=size)))
    seconds = timed_steps(env, args.steps, args.device)
    obs = env.unwrapped.get_obs()
    rgb = obs["sensor_data"]["hand_camera"]["rgb"].cpu().numpy()  # (N, H, W, 3) uint8
    env.close()
    # A frame that is one colour, or the same in every env, means nothing was drawn.
    figures = {"env": env_id, "num_envs": args.num_envs, "steps": args.steps, "size": size,
               "make_s": round(make_s, 2), "steps_per_s": round(args.steps / seconds, 2),
               "env_frames_per_s": round(args.steps * args.num_envs / seconds),
               "rgb_std": round(float(rgb.std()), 2),
               "envs_differ": bool(len(rgb) < 2 or (rgb[0] != rgb[-1]).any())}
    if args.save:
        import cv2

        tiles = rgb[: min(8, len(rgb))]
        cv2.imwrite(args.save, np.concatenate(list(tiles), axis=1)[..., ::-1])
        figures["image"] = os.path.basename(args.save)
    if figures["rgb_std"] < 1.0:
        raise RuntimeError(f"the wrist camera drew a blank frame: {figures}")
    return figures


def train(args) -> dict:
    """`python -m psl_ms.train` with the given overrides, timed; figures from its output."""
    out_dir = Path(args.out_dir)
    cmd = [sys.executable, "-m", "psl_ms.train", f"env={args.env}", "obs=state",
           f"num_envs={args.num_envs}", f"sim_backend={backends(args.device)['sim_backend']}",
           f"out_dir={out_dir}", *args.overrides]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    log = proc.stdout + proc.stderr
    if args.log:
        Path(args.log).write_text(" ".join(cmd) + "\n" + log)
    if proc.returncode != 0:
        raise RuntimeError(f"training exited {proc.returncode}:\n{log[-3000:]}")
    result = None
    for line in reversed(proc.stdout.splitlines()):
        if line.startswith("{") and "success_rate" in line:
            result = ast.literal_eval(line)
            break
    if result is None:
        raise RuntimeError(f"training printed no result:\n{log[-3000:]}")
    return {"env": args.env, "num_envs": args.num_envs, "episodes": result.get("episode"),
            "env_steps": result.get("step"), "wall_s": round(wall, 1),
            "env_steps_per_s": round(result.get("step", 0) / wall, 1),
            "eval_success_rate": result.get("success_rate"),
            "eval_return": round(float(result.get("return", float("nan"))), 3)}


def agent(args) -> dict:
    """DrQ-v2 updates per second at the paper's pixel settings (84×84 frames stacked ×3, batch
    256, hidden 1024): the Learn module alone, with no simulator (no GPU PhysX needed)."""
    import torch

    from psl_ms.agents import DrQV2Agent

    obs_shape, batch = (9, 84, 84), 256
    net = DrQV2Agent(obs_shape, (7,), device=args.device, batch_size=batch)
    frames = torch.randint(0, 256, (batch, *obs_shape), dtype=torch.uint8, device=args.device)
    sample = (frames, torch.zeros(batch, 7, device=args.device),
              torch.zeros(batch, device=args.device), torch.ones(batch, device=args.device),
              frames)
    net.update(sample, 0)  # warm-up: kernels, allocator
    sync(args.device)
    start = time.perf_counter()
    for _ in range(args.steps):
        net.update(sample, 0)
    sync(args.device)
    return {"updates": args.steps, "batch": batch,
            "updates_per_s": round(args.steps / (time.perf_counter() - start), 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("step", choices=("sim", "render", "train", "agent"))
    ap.add_argument("--env", default="Lift")
    ap.add_argument("--num-envs", type=int, default=1)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--size", type=int, default=84, help="wrist camera pixels (render)")
    ap.add_argument("--device", choices=("cuda", "cpu"), default="cuda")
    ap.add_argument("--save", help="render: write the first envs' wrist frames to this PNG")
    ap.add_argument("--out-dir", default="/tmp/psl_gpu_check_train", help="train: out_dir")
    ap.add_argument("--log", help="train: write the training output here")
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    args = ap.parse_args(argv[:cut])
    args.overrides = argv[cut + 1:]  # train: Hydra overrides, after `--`
    if args.device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise SystemExit(f"{args.step}: torch sees no CUDA device")
    name = args.step if args.step != "sim" else f"sim-{args.num_envs}"
    figures = {"step": name, "device": gpu_name(args.device)}
    t0 = time.perf_counter()
    figures |= {"sim": sim, "render": render, "train": train, "agent": agent}[args.step](args)
    figures["step_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(figures), flush=True)


if __name__ == "__main__":
    main()
