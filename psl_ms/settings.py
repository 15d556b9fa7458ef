"""Settings: each default is stated once, in the yaml under `psl_ms/conf/`; the dataclasses check.

The yaml is what a user reads (and what Hydra composes for `python -m psl_ms.train`); a module's
dataclass declares each setting's type and why it exists, and takes its default from the yaml
(:func:`defaults_from`), so code that builds a config without Hydra (a test, a script, a
notebook) gets the same values the command line does. A yaml key without a field, or a field
the yaml leaves out, is an error at import.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

CONF = Path(__file__).resolve().parent / "conf"


@functools.cache
def _load(path: str) -> dict[str, Any]:
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.load(CONF / path), resolve=True)


def shipped(path: str, node: str = "") -> dict[str, Any]:
    """A copy of the shipped yaml `conf/<path>`, or of its dotted `node` (e.g. `motion`)."""
    value: Any = _load(path)
    for key in filter(None, node.split(".")):
        value = value[key]
    return copy.deepcopy(value)


def defaults_from(path: str, node: str = "") -> Callable[[type], type]:
    """Make the decorated class a dataclass whose defaults are the yaml's values at `node`.

    Fields are declared with their type only. A field may keep a default of its own only when
    it is another settings dataclass (a nested group, e.g. the planner's `openai:`), which reads
    its own node."""

    def build(cls: type) -> type:
        values = shipped(path, node)
        own = cls.__dict__.get("__annotations__", {})
        nested = {name for name, v in cls.__dict__.items() if isinstance(v, dataclasses.Field)
                  and dataclasses.is_dataclass(v.default_factory)}
        where = f"{path}{':' + node if node else ''}"
        unknown = sorted(set(values) - set(own))
        missing = sorted(n for n in own if n not in values and n not in nested)
        twice = sorted(n for n in values if n in cls.__dict__ and n not in nested)
        if unknown or missing or twice:
            raise TypeError(f"{cls.__name__} against {where}: yaml keys without a field "
                            f"{unknown}, fields the yaml leaves out {missing}, defaults stated "
                            f"in both {twice}")
        for name, value in values.items():
            if name in nested:
                continue
            if isinstance(value, list | dict):
                value = dataclasses.field(default_factory=functools.partial(copy.deepcopy, value))
            setattr(cls, name, value)
        return dataclasses.dataclass(cls)

    return build


def config_kwargs(cls: type, cfg: Any, what: str) -> dict[str, Any]:
    """`cfg` (None, a mapping or an OmegaConf node) as keyword arguments of dataclass `cls`;
    unknown keys are errors, named with `what`."""
    if cfg is None:
        return {}
    if not isinstance(cfg, Mapping):
        from omegaconf import OmegaConf

        cfg = OmegaConf.to_container(cfg, resolve=True)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(cfg) - names
    if unknown:
        raise KeyError(f"unknown {what} keys {sorted(unknown)}; known: {sorted(names)}")
    return dict(cfg)
