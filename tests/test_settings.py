"""Each default is stated once: in the shipped yaml, which the settings dataclasses read."""

import dataclasses

import pytest
from omegaconf import OmegaConf

from psl_ms.planning.backends.local_llm import LocalConfig
from psl_ms.planning.backends.openai_api import OpenAIConfig
from psl_ms.planning.planner import CacheConfig, PlannerConfig
from psl_ms.sequencing.conditions import DEFAULTS
from psl_ms.sequencing.motion.config import MotionConfig
from psl_ms.sequencing.perception import PerceptionConfig
from psl_ms.settings import CONF, defaults_from

SETTINGS = [
    (MotionConfig, "sequencer/default.yaml", "motion"),
    (PerceptionConfig, "sequencer/default.yaml", "perception"),
    (OpenAIConfig, "planner/default.yaml", "openai"),
    (LocalConfig, "planner/default.yaml", "local"),
    (CacheConfig, "planner/default.yaml", "cache"),
]


def node(path: str, key: str) -> dict:
    return OmegaConf.to_container(OmegaConf.load(CONF / path))[key]


@pytest.mark.parametrize(("cls", "path", "key"), SETTINGS, ids=lambda v: getattr(v, "__name__", v))
def test_a_dataclass_built_without_hydra_has_the_yamls_values(cls, path, key):
    built = dataclasses.asdict(cls())
    for name, value in node(path, key).items():
        got = built[name]
        assert (list(got) if isinstance(got, tuple) else got) == value or (
            isinstance(got, tuple) and [list(v) for v in got] == value), name
    assert set(built) == set(node(path, key))


def test_the_planner_and_the_conditions_read_the_yaml():
    planner = OmegaConf.to_container(OmegaConf.load(CONF / "planner/default.yaml"))
    built = PlannerConfig()
    assert built.backend == planner["backend"] and built.conditions == planner["conditions"]
    assert dataclasses.asdict(built.openai) == planner["openai"]
    assert DEFAULTS == node("sequencer/default.yaml", "conditions")


def test_a_default_stated_twice_or_nowhere_fails_at_import(tmp_path):
    (tmp_path / "s.yaml").write_text("a: 1\nb: [1, 2]\n")
    path = str(tmp_path / "s.yaml")

    @defaults_from(path)
    class Good:
        a: int
        b: list[int]

    one, two = Good(), Good()
    assert one.a == 1 and one.b == [1, 2] and one.b is not two.b  # lists are not shared
    with pytest.raises(TypeError, match=r"yaml keys without a field \['b'\]"):
        @defaults_from(path)
        class Short:
            a: int
    with pytest.raises(TypeError, match=r"fields the yaml leaves out \['c'\]"):
        @defaults_from(path)
        class Long:
            a: int
            b: list[int]
            c: float
    with pytest.raises(TypeError, match=r"defaults stated in both \['a'\]"):
        @defaults_from(path)
        class Twice:
            a: int = 1
            b: list[int]
