"""Train from `obs=state_offsets` with one object's inputs left out: is it what slows a stage?

    python scripts/train_without.py "bread slice" env=PickPlaceCanBread obs=state_offsets \
        agent=drqv2_state "plan=[[can,grasp],['bin 1',place]]" train.episodes=1000

A policy from the task's whole state sees every object at every stage. CanBread's can grasp,
in CanBread's scene, learned far slower than Can's, with the same Seq start and a servo that
meets it as often; what was left to differ was the bread's ten inputs (its pose in the task's
state, its offset from the TCP). Without them the observation is Can's, input for input. This
trains as `python -m psl_ms.train` would with the given overrides, that label's columns dropped: its
pose wherever the task's state holds it (found by value at the first observation) and its
offset. The run's metadata records this script's command. `obs=stage` is the mode built on
what it found (`psl_ms.env.PSLEnv.stage_state`).

Ends with one JSON line: the label, the columns dropped, and the run's last eval.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from psl_ms import env as psl_env
from psl_ms.train import Workspace

CONF = Path(psl_env.__file__).resolve().parent / "conf"


def dropped_columns(view: psl_env.TaskView, label: str) -> list[int]:
    """The label's 7 pose columns in the task's state and its 3 offset columns after it."""
    task = view.task
    (width,) = task.single_observation_space.shape
    state = task.get_obs().to("cpu")[0]
    pose = task.object_pose(label)
    target = torch.cat([pose.p[0], pose.q[0]]).cpu()
    starts = [i for i in range(width - 6) if torch.allclose(state[i:i + 7], target, atol=1e-6)]
    if len(starts) != 1:
        raise SystemExit(f"{label!r}'s pose is in the task's state {len(starts)} times, not once")
    k = sorted(task.vocabulary).index(label)
    return [*range(starts[0], starts[0] + 7), *range(width + 3 * k, width + 3 * k + 3)]


def main(argv: list[str]) -> None:
    if not argv or "=" in argv[0]:
        raise SystemExit(__doc__.split("\n\n")[1])
    label, overrides = argv[0], argv[1:]
    if "obs=state_offsets" not in overrides:
        raise SystemExit("the columns are state_offsets' ones: pass obs=state_offsets")
    frame_shape, observe = psl_env.TaskView._frame_shape, psl_env.TaskView.observe
    dropped: list[int] = []

    def without_shape(self) -> tuple[int, ...]:
        return (frame_shape(self)[0] - 10,)

    def without(self, task_obs=None) -> torch.Tensor:
        out = observe(self, task_obs)
        if not hasattr(self, "_kept"):
            dropped[:] = dropped_columns(self, label)
            self._kept = torch.tensor([c for c in range(out.shape[-1]) if c not in dropped])
        return out[:, self._kept.to(out.device)]

    psl_env.TaskView._frame_shape, psl_env.TaskView.observe = without_shape, without
    with initialize_config_dir(str(CONF), version_base="1.3"):
        cfg = compose("train", overrides=overrides)
    workspace = Workspace(cfg)
    command = " ".join(["python scripts/train_without.py", json.dumps(label), *overrides])
    workspace._run_info["command"] = command  # what metadata.json says made the run
    result = workspace.train()
    print(json.dumps({"label": label, "dropped_columns": dropped, "command": command,
                      **{k: v for k, v in result.items() if isinstance(v, (int, float))}}))


if __name__ == "__main__":
    main(sys.argv[1:])
