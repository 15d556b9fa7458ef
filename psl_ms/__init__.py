"""psl-ms: Plan-Seq-Learn on ManiSkill 3.

Importing the package registers every PSL task in ManiSkill's registry, so
`gymnasium.make("NutAssembly-v1")` works after `import psl_ms`.
"""

from psl_ms import tasks  # noqa: F401  (registers the tasks)

__version__ = "0.1.0"
