"""DrQ-v2 and its replay buffer. Shapes in, actions out: nothing here knows about tasks."""

from __future__ import annotations

import inspect
import types
import typing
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
    "StateEncoder", "TruncatedNormal", "check_agent_config", "make_agent", "make_replay",
    "schedule",
]

_AGENT_ARGS = set(inspect.signature(DrQV2Agent.__init__).parameters) - {
    "self", "obs_shape", "action_shape"}
_REPLAY_TYPES: dict[str, tuple[type, ...]] = {
    "nstep": (int,), "discount": (float,), "frame_stack": (int,), "replay_capacity": (int,),
    "name": (str,)}
_REPLAY_ARGS = set(_REPLAY_TYPES) - {"name"}


def _allowed(annotation: Any) -> tuple[type, ...]:
    """The plain types an annotation admits (``str | float`` -> (str, float))."""
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        return tuple(t for a in typing.get_args(annotation) for t in _allowed(a))
    return (annotation,) if isinstance(annotation, type) else ()


def _signature_types() -> dict[str, tuple[type, ...]]:
    """Each agent setting's admitted types, from DrQV2Agent's annotations (else the type of
    its default)."""
    hints = typing.get_type_hints(DrQV2Agent.__init__)
    params = inspect.signature(DrQV2Agent.__init__).parameters
    out = {}
    for name in _AGENT_ARGS:
        if name in hints:
            out[name] = _allowed(hints[name])
        elif params[name].default not in (inspect.Parameter.empty, None):
            out[name] = (type(params[name].default),)
    return out


_TYPES = {**_signature_types(), **_REPLAY_TYPES}

_BOUNDS: dict[str, tuple[Any, str]] = {  # checked once the type is right
    "lr": (lambda v: v > 0, "> 0"), "critic_target_tau": (lambda v: 0 < v <= 1, "in (0, 1]"),
    "discount": (lambda v: 0 <= v <= 1, "in [0, 1]"), "stddev_clip": (lambda v: v >= 0, ">= 0"),
    **{k: (lambda v: v >= 1, ">= 1") for k in (
        "batch_size", "feature_dim", "hidden_dim", "state_hidden_dim", "update_every_steps",
        "nstep", "frame_stack", "replay_capacity")},
    **{k: (lambda v: v >= 0, ">= 0") for k in ("num_expl_steps", "aug_pad")},
}
_CHOICES = {"encoder": ("conv", "mlp")}


def _type_name(allowed: tuple[type, ...]) -> str:
    names = [getattr(t, "__name__", str(t)) for t in allowed]
    return " or ".join("null" if n == "NoneType" else n for n in names)


def _fits(value: Any, allowed: tuple[type, ...]) -> bool:
    """`value` is one of `allowed`: an int passes for a float, a bool passes only for a bool."""
    for t in allowed:
        if t is type(None) and value is None:
            return True
        if isinstance(value, bool):
            if t is bool:
                return True
            continue
        if t is float and isinstance(value, int | float):
            return True
        if t is not type(None) and isinstance(value, t):
            return True
    return False


def _fail(key: str, expected: str, value: Any) -> ValueError:
    return ValueError(f"agent.{key} must be {expected}, got {value!r} ({type(value).__name__})")


def check_agent_config(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The ``agent`` config as a plain dict, every setting checked before anything is built.

    Raises ValueError naming the key, what it must be and the value given, for an unknown key,
    a value of the wrong type (checked against DrQV2Agent's annotations and the replay's
    settings; an int is fine for a float), a number out of range, an unknown encoder or a
    stddev_schedule that does not parse. Cheap: call it before building the env."""
    cfg = dict(cfg)
    unknown = set(cfg) - _AGENT_ARGS - _REPLAY_ARGS - {"name"}
    if unknown:
        raise ValueError(f"unknown agent settings: {sorted(unknown)}; known: "
                         f"{sorted(_AGENT_ARGS | _REPLAY_ARGS | {'name'})}")
    for key, value in cfg.items():
        allowed = _TYPES.get(key, ())
        if allowed and not _fits(value, allowed):
            name = _type_name(allowed)
            raise _fail(key, f"{'an' if name[0] in 'aeiou' else 'a'} {name}", value)
        if key in _BOUNDS and isinstance(value, int | float) and not isinstance(value, bool):
            within, reads = _BOUNDS[key]
            if not within(value):
                raise _fail(key, reads, value)
        if key in _CHOICES and value not in _CHOICES[key]:
            raise _fail(key, " or ".join(map(repr, _CHOICES[key])), value)
    if "stddev_schedule" in cfg:
        try:
            schedule(cfg["stddev_schedule"], 0)
        except (ValueError, TypeError, ZeroDivisionError) as e:
            raise _fail("stddev_schedule", "a number, 'linear(init,final,duration)' or "
                        "'step_linear(init,final1,duration1,final2,duration2)'",
                        cfg["stddev_schedule"]) from e
    return cfg


_checked = check_agent_config


def make_agent(cfg: Mapping[str, Any], frame_shape: Sequence[int],
               action_shape: Sequence[int]) -> DrQV2Agent:
    """The agent an ``agent`` config group describes, for single frames of ``frame_shape``
    stacked ``frame_stack`` times along the first dim."""
    cfg = check_agent_config(cfg)
    obs_shape = (frame_shape[0] * cfg.get("frame_stack", 1), *frame_shape[1:])
    return DrQV2Agent(obs_shape, action_shape, **{k: v for k, v in cfg.items()
                                                   if k in _AGENT_ARGS})


def make_replay(cfg: Mapping[str, Any], frame_shape: Sequence[int],
                action_shape: Sequence[int], num_envs: int = 1) -> ReplayBuffer:
    """The replay buffer for the same config: uint8 frames for the conv encoder, float states
    for the MLP one, on the agent's device."""
    cfg = check_agent_config(cfg)
    if "replay_capacity" not in cfg:
        raise ValueError("agent.replay_capacity is required for the replay buffer (an int)")
    pixels = cfg.get("encoder", "conv") == "conv"
    return ReplayBuffer(frame_shape, action_shape, capacity=cfg["replay_capacity"],
                        num_envs=num_envs, frame_stack=cfg.get("frame_stack", 1),
                        nstep=cfg.get("nstep", 1), discount=cfg.get("discount", 0.99),
                        obs_dtype=torch.uint8 if pixels else torch.float32,
                        device=resolve_device(cfg.get("device", "cpu")))
