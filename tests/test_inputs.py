"""Free text on the plan CLI: the user's words reach the planner as written, commas included,
and Hydra's own syntax in them (quotes, brackets, `${`) is not interpreted."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from psl_ms.plan import _task, hydra_quoted, quote_free_text

CONF = Path(__file__).resolve().parents[1] / "psl_ms" / "conf"

TEXTS = [
    "put the mug on the shelf, then close the cabinet",
    "it's the mug, not the cup",
    'say "hi", then wave',
    "a, b, c",
    "[not, a list]",
    "key=value, other=thing",
    "x ${y} z",
    "ends with a backslash \\",
    "a \\' b, and \\\\' c",
    "a \\${b}, c",
    "tab\there, new\nline",
]


@pytest.mark.parametrize("text", TEXTS)
def test_hydra_quoted_reads_back_exactly(text: str) -> None:
    override = OverridesParser.create().parse_override(f"task={hydra_quoted(text)}")
    assert not override.is_sweep_override()
    assert OmegaConf.create({"task": override.value()}).task == text


def _plan_cfg(*args: str):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("plan", overrides=quote_free_text(list(args)))


def test_comma_in_task_is_one_description() -> None:
    text = "put the mug on the shelf, then close the cabinet"
    cfg = _plan_cfg(f"task={text}", "objects=[mug, shelf, cabinet]")
    assert _task(cfg) == (text, ["mug", "shelf", "cabinet"], None)
    cfg = _plan_cfg(f"task={text}", "objects=mug, shelf, cabinet")  # no brackets: split
    assert _task(cfg)[1] == ["mug", "shelf", "cabinet"]


def test_already_quoted_and_other_overrides_are_left_alone() -> None:
    args = ['task="put it there, now"', "task='a, b'", "objects=[cube, bin]", "task=null",
            "planner.openai.base_url=http://127.0.0.1:1/v1", "env=NutAssembly", "+task=x, y"]
    out = quote_free_text(args)
    assert out[:6] == args[:6] and out[6] == "+task='x, y'"
    cfg = _plan_cfg('task="put it there, now"', "objects=[cube, bin]")
    assert cfg.task == "put it there, now" and list(cfg.objects) == ["cube", "bin"]


def test_without_quoting_hydra_would_sweep() -> None:
    """What quote_free_text guards against: unquoted, Hydra reads the comma as a sweep."""
    override = OverridesParser.create().parse_override("task=put the mug, then close it")
    assert override.is_sweep_override()
