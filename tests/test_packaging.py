"""The installed layout: every package directory is listed, and nothing shadows common names."""

import shutil
import subprocess
import sys
from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_directory_is_listed():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    mapping = {Path(v): k for k, v in config["package-dir"].items()}
    found = set()
    for top, name in mapping.items():
        for init in (ROOT / top).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / top).parts
            found.add(".".join((name, *rel)))
    assert found == listed


def test_no_generic_top_level_imports():
    import psl_ms  # noqa: F401

    assert "tasks" not in sys.modules and "agents" not in sys.modules


def test_a_second_checkout_on_the_first_ones_install_is_refused(tmp_path):
    """A worktree run against main's editable install would train on main's tasks silently."""
    (tmp_path / "psl_ms").mkdir()
    (tmp_path / "tasks").mkdir()
    (tmp_path / "pyproject.toml").touch()
    shutil.copy(ROOT / "psl_ms" / "__init__.py", tmp_path / "psl_ms" / "__init__.py")
    run = subprocess.run(
        [sys.executable, "-c", "import psl_ms"], cwd=tmp_path, capture_output=True, text=True
    )
    assert run.returncode != 0
    assert f"psl_ms.tasks from {ROOT / 'tasks'}" in run.stderr
