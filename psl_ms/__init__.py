"""psl-ms: Plan-Seq-Learn on ManiSkill 3.

Importing the package registers every PSL task in ManiSkill's registry, so
`gymnasium.make("NutAssembly-v1")` works after `import psl_ms`.
"""

import importlib.util
from pathlib import Path


def _check_checkout() -> None:
    """Refuse a source checkout whose `tasks/` or `agents/` are not the ones being imported.

    `tasks/` and `agents/` install as `psl_ms.tasks` and `psl_ms.agents` through pyproject's
    package-dir, which an editable install records as absolute paths. Run from a second checkout
    (a git worktree, a copy) against the first one's install, `psl_ms` comes from the working
    directory while its tasks and agents come silently from the first checkout: the run trains
    on the other code and records this checkout's commit.
    """
    root = Path(__file__).resolve().parent.parent
    if not (root / "pyproject.toml").is_file():
        return  # an installed wheel: the layout is the wheel's own
    for name in ("tasks", "agents"):
        spec = importlib.util.find_spec(f"psl_ms.{name}")
        origin = Path(spec.origin).resolve().parent if spec and spec.origin else None
        if (root / name).is_dir() and origin != root / name:
            raise ImportError(
                f"psl_ms is imported from {root} but psl_ms.{name} from {origin}: the editable "
                f"install belongs to another checkout. Install this one into its own "
                f"environment (`pip install -e {root}`), or run from the installed checkout."
            )


_check_checkout()

from psl_ms import tasks  # noqa: E402, F401  (registers the tasks)

__version__ = "0.1.0"
