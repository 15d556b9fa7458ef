"""Config nodes to dataclass arguments, shared by the sequencing modules' settings."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from typing import Any


def config_kwargs(cls: type, cfg: Any, what: str) -> dict[str, Any]:
    """`cfg` (None, a mapping or an OmegaConf node) as keyword arguments of dataclass `cls`;
    unknown keys are errors, named with `what`."""
    if cfg is None:
        return {}
    if not isinstance(cfg, Mapping):
        from omegaconf import OmegaConf

        cfg = OmegaConf.to_container(cfg, resolve=True)
    names = {f.name for f in fields(cls)}
    unknown = set(cfg) - names
    if unknown:
        raise KeyError(f"unknown {what} keys {sorted(unknown)}; known: {sorted(names)}")
    return dict(cfg)
