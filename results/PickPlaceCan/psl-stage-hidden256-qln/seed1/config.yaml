agent:
  name: drqv2_state
  encoder: mlp
  device: auto
  lr: 0.0001
  batch_size: 256
  feature_dim: 50
  hidden_dim: 256
  critic_target_tau: 0.01
  critic_layernorm: true
  update_every_steps: 2
  num_expl_steps: 2000
  stddev_schedule: linear(1.0,0.1,20000)
  stddev_clip: 0.3
  aug_pad: 0
  channels_last: true
  reuse_cpu_memory: true
  frame_stack: 1
  nstep: 3
  discount: 0.99
  replay_capacity: 750000
  state_hidden_dim: 256
sequencer:
  estimates: sim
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
    grasp_offset: null
    place_offset: null
    grasp_part: null
    grasp_approach: 0.06
    level_carry: true
    level_heights:
    - 0.0
    - 0.05
    - 0.1
    level_step: 0.01
    level_max_joint_step: 0.3
    handle_slab: 0.025
    handle_inset: 0.018
    place_turn: 1.5707963267948966
    place_turn_min_lever: 0.02
    tool_gap: 0.02
    tool_lead_depth: 0.03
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
      direction: null
      goal: null
      within: null
      max_rise: null
    open:
      threshold: 0.3
      joint: revolute
      hinge_point: null
      hinge_axis:
      - 0.0
      - 0.0
      - 1.0
      closed_reference: null
      closed_qpos: null
      joint_label: null
    close:
      threshold: 0.1
      joint: revolute
      hinge_point: null
      hinge_axis:
      - 0.0
      - 0.0
      - 1.0
      closed_reference: null
      closed_qpos: null
      joint_label: null
    turn:
      threshold: 0.5
      axis:
      - 0.0
      - 0.0
      - 1.0
      zero_angle: null
      zero_qpos: null
      joint_label: null
      min_anisotropy: 0.5
      min_visible_fraction: 0.35
      pivot: null
  stage_params: {}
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
    timeout_s: 55.0
    max_retries: 3
    backoff_s: 1.0
    deadline_s: 55.0
    temperature: 0.0
    max_tokens: 256
  local:
    gguf: null
    adapter: bundled
    device: cpu
    model_cache: auto
    threads: 1
    max_steps: 6
    clauses: 3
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
obs: stage
local_radius: 0.2
plan: reference
num_envs: 1
sim_backend: auto
stage_horizon: 25
termination: conditions
conditions: sim
image_size: 84
global_size: null
reward_mode: normalized_dense
reward_scale: 1.0
e2e_horizon: null
after_success: continue
train:
  episodes: 5000
  eval_every: 100
  eval_episodes: 20
  eval_scenes: fresh
  checkpoint_every: 100
  checkpoint_replay: true
  video: false
  log_every: 1000
  torch_threads: 1
resume: true
out_dir: /root/psl-runs/PickPlaceCan/psl-stage-hidden256-qln/seed1
