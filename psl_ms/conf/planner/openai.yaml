# planner=openai: the default planner config, answered by the openai backend only.
defaults:
  - default
  - _self_

backend: openai
