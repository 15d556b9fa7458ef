# python -m psl_ms.train env=NutAssembly  — Plan-Seq-Learn on a ManiSkill task.
# Groups mirror the modules: agent (Learn), sequencer (Seq), planner (Plan).
defaults:
  - agent: drqv2
  - sequencer: default
  - planner: default
  - _self_
  - override hydra/launcher: joblib   # -m seed=1,2,3 runs locally; see README for SLURM

env: NutAssembly
seed: 1
method: psl              # psl | e2e (DrQ-v2 on a global view, no plan, no sequencing)
obs: wrist               # wrist | global | both | state | state_offsets | local | stage
                         # (state: privileged, the MLP encoder; state_offsets: with each label's
                         # offset from the TCP; local: the part of it near the hand, as the
                         # wrist sees; stage: the robot, the stage's region and what it carries)
local_radius: 0.2        # obs=local: objects this far (m) from the TCP are out of view
plan: reference          # reference (the task's Appendix F plan) | llm (the Planning module)
                         # | a given one: plan='[[can,grasp],[bin 1,place]]'
num_envs: 1              # >1 needs the GPU sim (sim_backend=physx_cuda)
sim_backend: auto        # physx_cuda where a GPU is, else physx_cpu
stage_horizon: 25        # policy steps per stage before a timeout
termination: conditions  # conditions | timeout (the paper's ablation)
conditions: sim          # sim (simulator truth, fast) | vision (from the global cameras)
image_size: 84
global_size: null        # global RGB-D cameras' pixels (perception); null: the task's own
                         # (its global_camera_size). The policy's global view is resized to image_size
reward_mode: normalized_dense  # | dense | sparse. Normalized, a task with n items or
                         # elements pays each 1/n; the official code trained robosuite's
                         # multi-object tasks on their unnormalized scale, which is `dense`
reward_scale: 1.0        # the learner's reward is the env's times this (replay only; returns
                         # and evals stay on the env's scale): a one-item task at 0.5 pays
                         # a stage what a two-item task's normalized reward does
e2e_horizon: null        # E2E episode length; null: the task's max_episode_steps
# What a success does to a training episode. continue (the official code's ignore_done): the
# episode runs to its horizon and a success held keeps its reward coming, so placing is worth
# more than hovering beside it. Or it ends the episode, and the success step is worth:
# bootstrap (the critic's estimate) | absorbing (its reward forever, r / (1 - discount); it
# saturated the actor in state runs) | terminal (nothing more: hovering pays). BENCHMARKS.md.
after_success: continue

train:
  episodes: 10000        # the paper's budget
  eval_every: 200        # episodes
  eval_episodes: 10
  eval_scenes: fresh     # fresh: each eval draws its own scenes (seeds 10**9 + i * eval_episodes + k
                         # at the i-th eval), as DrQ-v2's and ManiSkill's eval envs do; fixed: the
                         # same eval_episodes scenes at every eval, so one hard scene caps them all
  checkpoint_every: 100  # episodes
  checkpoint_replay: true
  video: false           # eval videos through ManiSkill's RecordEpisode
  log_every: 1000        # env steps between TensorBoard/CSV rows of losses
  torch_threads: 0       # torch's threads for this process; 0: torch's default (all cores);
                         # 1 beats 2 for small ops when other jobs load a 2-core box

# Stages are reached, as in the official code's training default, with simulator estimates and
# teleports (conf/sequencer/default.yaml). The paper's full Seq module:
# sequencer.estimates=vision sequencer.motion.mode=plan conditions=vision.

resume: false
out_dir: runs/${env}/${method}-${obs}/seed${seed}

hydra:
  run:
    dir: ${out_dir}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
  job:
    chdir: false
  callbacks:
    check_task:          # an unknown env= ends here, in one line, before a run folder exists
      _target_: psl_ms.train.CheckTask
