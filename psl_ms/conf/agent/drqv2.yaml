# DrQ-v2 (Yarats et al. 2021) on 84x84 frames, as in PSL: the reference's settings with action
# repeat 1 and a 750K replay. Keys are DrQV2Agent's arguments plus the replay's (last block).
name: drqv2
encoder: conv
device: auto            # the GPU when there is one
lr: 1.0e-4
batch_size: 256
feature_dim: 50
hidden_dim: 1024        # obs=state keeps it; agent=drqv2_state is the CPU recipe for state runs
critic_target_tau: 0.01
critic_layernorm: false # LayerNorm in the Q heads (RLPD's); false is DrQ-v2's critic
update_every_steps: 2
num_expl_steps: 2000
stddev_schedule: linear(1.0,0.1,500000)
stddev_clip: 0.3
aug_pad: 4              # random shift of up to 4 pixels
channels_last: true     # conv layout; numerics unchanged
reuse_cpu_memory: true  # glibc keeps freed blocks: no page faults per update on CPU
# replay
frame_stack: 3
nstep: 3
discount: 0.99
replay_capacity: 750000 # transitions; 84x84x3 frames take 21 KB each (16 GB full), used as it fills
