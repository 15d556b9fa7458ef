# planner=local: the default planner config, answered by the local backend only.
defaults:
  - default
  - _self_

backend: local
