import importlib.util
import os
import sys
from pathlib import Path

os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")

import gymnasium as gym  # noqa: E402
import pytest  # noqa: E402

import psl_ms  # noqa: E402,F401  (registers the tasks)


@pytest.fixture(scope="session", autouse=True)
def render_device_kept():
    """SAPIEN frees its render device, and with it the shaders lavapipe compiled (about 17 s
    here), when the last scene that renders is freed: every rendering test after another's
    teardown paid that again. One RenderSystem held for the session keeps the device. Only on
    the CPU renderer: a GPU machine renders on its CUDA device, which this would preempt."""
    import torch

    if torch.cuda.is_available():
        yield None
        return
    import sapien

    try:
        kept = sapien.render.RenderSystem(sapien.Device("cpu"))
    except RuntimeError:  # no renderer on this machine: the render tests skip or fail alone
        kept = None
    yield kept


@pytest.fixture
def make_env():
    """gym.make with CPU physics and rendering off unless asked; closes what it made."""
    made = []

    def make(env_id: str, **kwargs):
        kwargs.setdefault("obs_mode", "state")
        kwargs.setdefault("sim_backend", "physx_cpu")
        env = gym.make(env_id, **kwargs)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


@pytest.fixture(scope="session")
def script():
    """Loads a module of scripts/ (not a package) from its file: `script("stage_trace")`."""
    root = Path(__file__).resolve().parents[1] / "scripts"

    def load(name: str):
        spec = importlib.util.spec_from_file_location(name, root / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses look their module up
        spec.loader.exec_module(module)
        return module
    return load
