"""Build a PSL task, reset a few seeds and write what each camera sees.

    python -m psl_ms.demo env=NutAssembly seeds=3 out=outputs/demo

Writes `<out>/<env>_seed<k>_<camera>.png` for the two global views and the wrist camera, and
prints the task description, its reference plan and the scene's labels.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import gymnasium as gym

from psl_ms.tasks import resolve


def parse_overrides(argv: list[str], defaults: dict[str, str]) -> dict[str, str]:
    args = dict(defaults)
    for item in argv:
        key, sep, value = item.partition("=")
        if not sep or key not in args:
            raise SystemExit(f"usage: python -m psl_ms.demo {' '.join(f'{k}=…' for k in args)}")
        args[key] = value
    return args


def main(argv: list[str] | None = None) -> list[Path]:
    args = parse_overrides(sys.argv[1:] if argv is None else argv,
                           {"env": "NutAssembly", "seeds": "3", "out": "outputs/demo"})
    env_id = resolve(args["env"])
    out = Path(args["out"])
    out.mkdir(parents=True, exist_ok=True)
    env = gym.make(env_id, obs_mode="rgb", render_backend="cpu", sim_backend="physx_cpu")
    task = env.unwrapped
    print(f"{env_id}: {task.description!r}\nreference plan: {task.reference_plan}\n"
          f"labels: {sorted(task.vocabulary)}")
    written = []
    for seed in range(int(args["seeds"])):
        obs, _ = env.reset(seed=seed)
        for cam, data in obs["sensor_data"].items():
            path = out / f"{env_id.removesuffix('-v1')}_seed{seed}_{cam}.png"
            cv2.imwrite(str(path), cv2.cvtColor(data["rgb"][0].cpu().numpy(), cv2.COLOR_RGB2BGR))
            written.append(path)
    env.close()
    print(f"wrote {len(written)} images to {out}/")
    return written


if __name__ == "__main__":
    main()
