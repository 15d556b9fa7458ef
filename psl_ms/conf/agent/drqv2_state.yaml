# DrQ-v2 on flat state vectors for fast CPU runs and tests: the same actor, critic and update
# with a two-layer MLP encoder instead of the convs, no augmentation, no frame stack.
defaults:
  - drqv2
  - _self_

name: drqv2_state
encoder: mlp
state_hidden_dim: 256
aug_pad: 0
frame_stack: 1
