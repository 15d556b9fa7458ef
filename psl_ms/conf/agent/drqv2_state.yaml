# DrQ-v2 on flat state vectors, sized for CPU runs (`obs=state agent=drqv2_state`): the same
# update with a two-layer MLP encoder instead of the convs, no augmentation, no frame stack, a
# 256-wide actor and critic, LayerNorm in the Q heads and a shorter exploration schedule.
# At 256 an update is 8x cheaper on one core than at DrQ-v2's 1024, but that critic alone
# climbed without bound on PickPlaceCan while no reward came; with the LayerNorm it stayed put
# until the grasps came, and reached 0.8 sooner than the 1024 critic had (BENCHMARKS.md, "A CPU
# recipe for state runs").
defaults:
  - drqv2
  - _self_

name: drqv2_state
encoder: mlp
state_hidden_dim: 256
hidden_dim: 256
critic_layernorm: true
stddev_schedule: linear(1.0,0.1,20000)  # exploration noise down in 20K steps, not 500K
# DrQ-v2's (and the paper's) linear(1.0,0.1,500000) keeps sampling an open hand long enough
# for the critic to learn what a release is worth: MW-Assembly's place needs it
# (BENCHMARKS.md, "MW-Assembly's place is one release away").
aug_pad: 0
frame_stack: 1
