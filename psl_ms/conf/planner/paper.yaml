# planner=paper: the default planner config, answered by the paper backend only.
defaults:
  - default
  - _self_

backend: paper
