# python -m psl_ms.plan env=NutAssembly
# python -m psl_ms.plan task="put the cube in the bin" objects="[cube, bin]"
# python -m psl_ms.plan task="put the mug on the shelf, then close the cabinet" objects="mug, shelf, cabinet"
#   (task= and objects= are free text: psl_ms/plan.py quotes them for Hydra, commas and all)
defaults:
  - planner: default
  - _self_
  - override hydra/job_logging: stdout

env: null        # a benchmark task, any of its names (tasks/names.py); gives description + labels
task: null       # free-text task description (overrides the env's)
objects: null    # scene labels the plan may name (overrides the env's)

hydra:
  output_subdir: null
  run:
    dir: .
