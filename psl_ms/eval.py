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

import torch
from omegaconf import OmegaConf

from psl_ms.agents import make_agent
from psl_ms.train import agent_config, make_env, run_eval_episodes


def main(argv: list[str] | None = None) -> dict:
    args = dict(a.split("=", 1) for a in (sys.argv[1:] if argv is None else argv))
    if "checkpoint" not in args:
        raise SystemExit(__doc__)
    state = torch.load(args.pop("checkpoint"), map_location="cpu", weights_only=False)
    episodes = int(args.pop("episodes", 10))
    video = args.pop("video", None)
    cfg = OmegaConf.merge(OmegaConf.create(state["config"]), OmegaConf.from_dotlist(
        [f"{k}={v}" for k, v in args.items()]), {"num_envs": 1})
    env = make_env(cfg, plan=state["plan"] or None, record_dir=video)
    agent_cfg = agent_config(cfg)
    agent = make_agent(agent_cfg, env.frame_shape, env.action_space.shape)
    agent.load_state_dict(state["agent"])
    agent.train(False)
    # Seeds apart from training's evaluation episodes (10**9 + k), so these are held out.
    rollout = run_eval_episodes(env, agent, agent_cfg.get("frame_stack", 1), state["step"],
                                episodes, 2 * 10**9)
    env.close()
    result = {"env": env.env_id, "episodes": episodes, "trained_episodes": state["episode"],
              "success_rate": rollout["success_rate"], "stages_met": rollout["stages_met"]}
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
