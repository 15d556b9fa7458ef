"""Evaluate a training checkpoint: success rate of the mean policy over N episodes.

    python -m psl_ms.eval checkpoint=runs/Lift/psl-state/seed1/checkpoint.pt episodes=20
    python -m psl_ms.eval checkpoint=... video=outputs/eval_videos     # RecordEpisode videos

The run's own config (stored in the checkpoint) rebuilds the env and agent; `key=value`
arguments after `checkpoint=` override it (e.g. `conditions=vision`). Ends with one JSON line:
the success rate, and for PSL the share of episodes in which each plan stage's condition held.
"""

from __future__ import annotations

import json
import sys
from typing import Any

import torch
from omegaconf import OmegaConf

from psl_ms.agents import make_agent
from psl_ms.env import E2EEnv, PSLEnv
from psl_ms.train import agent_config, make_env, run_eval_episodes


def load_policy(checkpoint: str, overrides: list[str] | None = None,
                record_dir: str | None = None) -> tuple[dict, PSLEnv | E2EEnv, Any, int]:
    """A checkpoint's one-env env and its mean policy, rebuilt from the run's own config under
    `overrides` (key=value): (checkpoint state, env, agent in eval mode, frame stack)."""
    state = torch.load(checkpoint, map_location="cpu", weights_only=False)
    cfg = OmegaConf.merge(OmegaConf.create(state["config"]),
                          OmegaConf.from_dotlist(list(overrides or [])), {"num_envs": 1})
    env = make_env(cfg, plan=state["plan"] or None, record_dir=record_dir)
    agent_cfg = agent_config(cfg)
    agent = make_agent(agent_cfg, env.frame_shape, env.action_space.shape)
    agent.load_state_dict(state["agent"])
    agent.train(False)
    return state, env, agent, agent_cfg.get("frame_stack", 1)


def main(argv: list[str] | None = None) -> dict:
    args = dict(a.split("=", 1) for a in (sys.argv[1:] if argv is None else argv))
    if "checkpoint" not in args:
        raise SystemExit(__doc__)
    checkpoint = args.pop("checkpoint")
    episodes = int(args.pop("episodes", 10))
    video = args.pop("video", None)
    state, env, agent, frame_stack = load_policy(
        checkpoint, [f"{k}={v}" for k, v in args.items()], record_dir=video)
    # Seeds apart from training's evaluations (`train.eval_first_seed`): held out.
    rollout = run_eval_episodes(env, agent, frame_stack, state["step"], episodes, 2 * 10**9)
    env.close()
    result = {"env": env.env_id, "episodes": episodes, "trained_episodes": state["episode"],
              "success_rate": rollout["success_rate"], "stages_met": rollout["stages_met"]}
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
