"""Does a run's critic believe more than its replay shows? Q on a checkpoint's replay against the
rewards there.

DrQ-v2 bootstraps through time limits, so a critic's Q reads roughly what the replay's reward
rate would be worth kept up forever, `r / (1 - γ)`. A critic far above that has gone off on its
own: the actor then climbs a value nothing earned. `train.csv`'s critic_q1 and batch_reward show
the same per logged batch; this reads the saved networks on many batches, with the actor's own
action beside the stored one.

    python scripts/probe_critic.py runs/PickPlaceCan/psl-state/seed1/checkpoint.pt

Ends with one JSON line: q_replay (min of the two critics on stored actions), q_policy (on the
actor's mean action), reward_per_step, value_if_forever and their ratio.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from omegaconf import OmegaConf

from psl_ms.agents import make_agent, make_replay
from psl_ms.train import agent_config


@torch.no_grad()
def probe(checkpoint: Path, batches: int, batch_size: int, seed: int) -> dict[str, float]:
    state = torch.load(checkpoint, map_location="cpu", weights_only=False)
    if "replay" not in state:
        raise SystemExit(f"{checkpoint}: saved without its replay (train.checkpoint_replay)")
    cfg = OmegaConf.create(state["config"])
    agent_cfg = agent_config(cfg) | {"device": "cpu"}
    obs = state["replay"]["obs"]
    frame_shape = tuple(obs.shape[2:])
    action_shape = tuple(state["replay"]["action"].shape[2:])
    agent = make_agent(agent_cfg, frame_shape, action_shape)
    agent.load_state_dict(state["agent"])
    agent.train(False)
    replay = make_replay(agent_cfg | {"replay_capacity": obs.shape[0] * obs.shape[1]},
                         frame_shape, action_shape, num_envs=obs.shape[0])
    replay.load_state_dict(state["replay"])

    torch.manual_seed(seed)
    q_replay, q_policy = [], []
    for _ in range(batches):
        o, action, _, _, _ = replay.sample(batch_size)
        h = agent.encoder(o)
        q_replay.append(torch.min(*agent.critic(h, action)).mean())
        mean_action = agent.actor(h, 1.0).mean
        q_policy.append(torch.min(*agent.critic(h, mean_action)).mean())
    # One step's reward over every stored step (a slot holds the step that led to it; an
    # episode's first slot holds none), not the n-step sums the samples carry.
    r = float(replay.reward[replay.episode_step > 0].mean())
    discount = float(agent_cfg.get("discount", 0.99))
    out = {"checkpoint": str(checkpoint), "env": str(cfg.env), "step": int(state["step"]),
           "episode": int(state["episode"]), "hidden_dim": int(agent_cfg["hidden_dim"]),
           "q_replay": float(torch.stack(q_replay).mean()),
           "q_policy": float(torch.stack(q_policy).mean()),
           "reward_per_step": r, "value_if_forever": r / (1 - discount)}
    out["ratio"] = out["q_replay"] / out["value_if_forever"] if r > 0 else float("inf")
    return {k: round(v, 4) if isinstance(v, float) else v for k, v in out.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("checkpoint", type=Path, nargs="+")
    parser.add_argument("--batches", type=int, default=20)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    results = [probe(c, args.batches, args.batch_size, args.seed) for c in args.checkpoint]
    for r in results[:-1]:
        print(json.dumps(r))
    print(json.dumps(results[-1] if len(results) == 1 else {"probes": results}))


if __name__ == "__main__":
    main()
