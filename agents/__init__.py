"""DrQ-v2 and its replay buffer. Shapes in, actions out: nothing here knows about tasks."""

from __future__ import annotations

import inspect
from collections.abc import Mapping, Sequence
from typing import Any

import torch

from .drqv2 import (
    Actor,
    Critic,
    DrQV2Agent,
    Encoder,
    RandomShiftsAug,
    StateEncoder,
    TruncatedNormal,
    resolve_device,
    schedule,
)
from .replay import FrameStack, ReplayBuffer

__all__ = [
    "Actor", "Critic", "DrQV2Agent", "Encoder", "FrameStack", "RandomShiftsAug", "ReplayBuffer",
    "StateEncoder", "TruncatedNormal", "make_agent", "make_replay", "schedule",
]

_AGENT_ARGS = set(inspect.signature(DrQV2Agent.__init__).parameters) - {
    "self", "obs_shape", "action_shape"}
_REPLAY_ARGS = {"nstep", "discount", "frame_stack", "replay_capacity"}


def _checked(cfg: Mapping[str, Any]) -> dict[str, Any]:
    cfg = dict(cfg)
    unknown = set(cfg) - _AGENT_ARGS - _REPLAY_ARGS - {"name"}
    if unknown:
        raise ValueError(f"unknown agent settings: {sorted(unknown)}")
    return cfg


def make_agent(cfg: Mapping[str, Any], frame_shape: Sequence[int],
               action_shape: Sequence[int]) -> DrQV2Agent:
    """The agent an ``agent`` config group describes, for single frames of ``frame_shape``
    stacked ``frame_stack`` times along the first dim."""
    cfg = _checked(cfg)
    obs_shape = (frame_shape[0] * cfg.get("frame_stack", 1), *frame_shape[1:])
    return DrQV2Agent(obs_shape, action_shape, **{k: v for k, v in cfg.items()
                                                   if k in _AGENT_ARGS})


def make_replay(cfg: Mapping[str, Any], frame_shape: Sequence[int],
                action_shape: Sequence[int], num_envs: int = 1) -> ReplayBuffer:
    """The replay buffer for the same config: uint8 frames for the conv encoder, float states
    for the MLP one, on the agent's device."""
    cfg = _checked(cfg)
    pixels = cfg.get("encoder", "conv") == "conv"
    return ReplayBuffer(frame_shape, action_shape, capacity=cfg["replay_capacity"],
                        num_envs=num_envs, frame_stack=cfg.get("frame_stack", 1),
                        nstep=cfg.get("nstep", 1), discount=cfg.get("discount", 0.99),
                        obs_dtype=torch.uint8 if pixels else torch.float32,
                        device=resolve_device(cfg.get("device", "cpu")))
