agent:
  name: drqv2
  encoder: conv
  device: auto
  lr: 0.0001
  batch_size: 256
  feature_dim: 50
  hidden_dim: 1024
  critic_target_tau: 0.01
  update_every_steps: 2
  num_expl_steps: 2000
  stddev_schedule: linear(1.0,0.1,20000)
  stddev_clip: 0.3
  aug_pad: 4
  channels_last: true
  reuse_cpu_memory: true
  torch_threads: null
  frame_stack: 3
  nstep: 3
  discount: 0.99
  replay_capacity: 750000
sequencer:
  motion:
    mode: teleport
    planning_time: 2.0
    simplify_time: 0.02
    stop_on_first_solution: true
    batch_size: 100
    restart_time: 0.25
    lazy_samples: true
    resolution: 0.005
    max_step: 0.02
    margin: 0.01
    exact_margin: 0.0
    voxel_size: 0.02
    sphere_size: 0.05
    velocity_scale: 0.5
    acceleration_scale: 0.5
    exact_goal: true
    ik_seeds: 12
    ik_iterations: 100
    yaw_symmetric: true
    backoff_step: 0.01
    backoff_max: 0.1
    start_lift_max: 0.1
    settle_steps: 30
    joint_tolerance: 0.02
    grasp_offset:
      default: 0.03
      NutAssembly: 0.03
      NutAssemblySquare: 0.03
      NutAssemblyRound: 0.03
      Lift: 0.04
      Door: 0.1
      PickPlaceCan: 0.08
      PickPlaceMilk: 0.08
      PickPlaceCereal: 0.08
      PickPlaceBread: 0.08
      PickPlaceCanBread: 0.08
      PickPlaceCerealMilk: 0.08
    place_offset:
      default: 0.125
      NutAssembly: 0.09
      NutAssemblySquare: 0.09
      NutAssemblyRound: 0.09
    grasp_part:
      default: centre
      NutAssembly: handle
      NutAssemblySquare: handle
      NutAssemblyRound: handle
    handle_slab: 0.025
    handle_inset: 0.018
    device: cpu
  perception:
    cameras:
    - global_left
    - global_right
    workspace:
    - - -0.8
      - 0.8
    - - -0.8
      - 0.8
    - - -0.02
      - 1.2
    voxel_size: 0.005
    outlier_neighbors: 20
    outlier_std_ratio: 2.0
    outlier_scope: label
    min_points: 5
    full_confidence_points: 50
    position_estimator: bbox
    pose_noise_sigma: 0.0
    noise_seed: null
    max_depth: 10.0
    segmentation:
      backend: sim
  conditions:
    source: vision
    grasp:
      min_rise: 0.01
      cage_margin: 0.005
      cage_lateral: 0.03
      cage_palm_depth: 0.04
      min_caged_points: 3
      tight_tol: 0.015
    place:
      xy_tol: 0.03
      xy_box: null
      dz_min: -0.1
      dz_max: 0.05
      require_release: true
    push:
      distance: 0.05
    open:
      threshold: 0.3
    close:
      threshold: 0.1
    turn:
      threshold: 0.5
  stage_params:
    PickPlace:
      place:
        xy_box:
        - 0.1
        - 0.125
        dz_min: -0.0175
        dz_max: 0.0825
    Door:
      grasp:
        min_rise: null
  estimates: sim
planner:
  backend: auto
  conditions:
  - grasp
  - place
  - push
  - open
  - close
  - turn
  cache:
    enabled: true
    dir: ~/.cache/psl_ms/plans
  openai:
    base_url: null
    model: gpt-4
    api_key_env: OPENAI_API_KEY
    timeout_s: 60.0
    max_retries: 3
    backoff_s: 1.0
    temperature: 0.0
    max_tokens: 256
  local:
    gguf: null
    adapter: bundled
    device: cpu
    threads: 1
    max_steps: 6
    distinct_steps: true
    hand: true
    calibration: 0.0
    system: null
    examples: null
    shots: 0
    scene_hint: none
    joint: false
env: PickPlaceCan
seed: 1
method: psl
obs: state
plan: reference
num_envs: 1
sim_backend: auto
stage_horizon: 25
termination: conditions
conditions: sim
image_size: 84
global_size: null
reward_mode: normalized_dense
e2e_horizon: null
train:
  episodes: 5000
  eval_every: 100
  eval_episodes: 20
  checkpoint_every: 100
  checkpoint_replay: true
  video: false
  log_every: 1000
  torch_threads: 1
  success_value: bootstrap
resume: false
out_dir: /root/psl-runs/PickPlaceCan/psl-state/seed1
