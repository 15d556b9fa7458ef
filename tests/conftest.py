import os

os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")

import gymnasium as gym  # noqa: E402
import pytest  # noqa: E402

import psl_ms  # noqa: E402,F401  (registers the tasks)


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
