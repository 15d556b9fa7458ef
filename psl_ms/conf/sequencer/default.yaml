# Sequencing module (paper §3.3, Appendix C).

estimates: sim                 # sim (privileged, fast) | vision (the global RGB-D cameras)

motion:
  mode: teleport               # teleport (IK → set joints; the official code's training default)
                               # | plan (IK → OMPL AIT* on the camera cloud → pd_joint_pos)
  planning_time: 2.0           # s, bound on one AIT* search (official code: 20)
  simplify_time: 0.02          # s, one reduce/shortcut pass after the first solution
  stop_on_first_solution: true # AIT* is anytime; the first solution, simplified, is what we use
  batch_size: 100              # AIT* samples per batch
  restart_time: 0.25           # s, first AIT* try; unsolved, restart with new samples, 2x the time
  lazy_samples: true           # samples are settled by the edge checks that reach them
  resolution: 0.005            # OMPL validity resolution (fraction of the space), as official
  max_step: 0.02               # m any robot point moves between two checked states of a motion
  margin: 0.01                 # m sphere clearance from the cloud (≥ max_step / 2)
  exact_margin: 0.0            # m clearance asked of the exact FCL check on the sim's hulls
  voxel_size: 0.02             # m distance-field cell (spheres near its error band go exact)
  sphere_size: 0.05            # m of link one fitted sphere covers
  velocity_scale: 0.5          # fraction of the Panda's joint velocity limits
  acceleration_scale: 0.5      # fraction of its acceleration limits
  exact_goal: true             # goals only the hulls accept: plan to a backed-off pose, FCL the rest
  ik_seeds: 12
  ik_iterations: 100
  yaw_symmetric: true          # try yaw and yaw + π (parallel gripper)
  backoff_step: 0.01           # m, goal in collision: back off along the approach, then lift
  backoff_max: 0.10
  start_lift_max: 0.10         # m, start in collision: lift the TCP this far at most
  settle_steps: 30             # control steps allowed after the last waypoint
  joint_tolerance: 0.02        # rad, execution reached its goal
  # How the task's objects are approached; null: the task's own (PSLTaskEnv.grasp_offset, ...).
  grasp_offset: null           # m TCP above the point where a grasp closes
  place_offset: null           # m TCP above a place target
  grasp_part: null             # centre (over the estimate) | handle (the narrow end of its points)
  grasp_approach: 0.06         # m, a planned grasp stops this far short (above, top-down), target an obstacle, then goes in
  level_carry: true            # a held object goes up, across, down with the hand upright; AIT*
                               # for what that cannot reach (joint paths tilt the hand: a box swings)
  level_heights: [0.0, 0.05, 0.10]  # m above the higher end, tried in turn
  level_step: 0.01             # m of TCP travel between IK waypoints
  level_max_joint_step: 0.3    # rad; more: IK jumped branch, give up on the level carry
  handle_slab: 0.025           # m, depth of each end's slab compared for a handle
  handle_inset: 0.018          # m in from the handle's tip: fingers clear of the nut's ring
  place_turn: 1.5707963267948966  # rad; a held object turns to the robot's axes + k steps for a place; 0: never
  place_turn_min_lever: 0.02   # m, objects held closer than this to their centre are not turned
  tool_gap: 0.02               # m, a held tool's leading part to the region's back at a push's start
  tool_lead_depth: 0.03        # m behind a held tool's foremost point: its leading part (a face)
  device: cpu

perception:
  cameras: [global_left, global_right]
  workspace: [[-0.8, 0.8], [-0.8, 0.8], [-0.02, 1.2]]  # world x, y, z crop (m): table top kept
  voxel_size: 0.005
  outlier_neighbors: 20
  outlier_std_ratio: 2.0
  outlier_scope: label         # label (each label's points alone) | scene (labels read from one
                               # test over the cloud: drops sparse objects beside dense surfaces)
  min_points: 5                # fewer target points → no estimate (confidence 0, counted)
  full_confidence_points: 50
  position_estimator: bbox     # bbox (centre of the points' 2–98 % box) | mean (the paper's;
                               # leans 1–3 cm towards the cameras: scripts/eval_perception.py)
  pose_noise_sigma: 0.0        # paper Table 4 ablation: N(0, σ) added to each position estimate
  noise_seed: null             # seeds that noise (sim or vision estimates); null: the sim's
                               # draws from torch's global generator, which training seeds
  max_depth: 10.0
  segmentation:
    backend: sim               # sim (ManiSkill ids) | model (text-prompted, local weights)
    # backend=model keys: detector_path (OWL-ViT/OWLv2 dir), sam_path (SAM dir or null),
    # box_threshold, robot_prompt, prompts {label: text}, clean_masks

conditions:                    # defaults; the top-level `conditions=` says sim or vision. A task's
                               # own (`condition_params()`, from its geometry) override them
  grasp: {min_rise: 0.01, cage_margin: 0.005, cage_lateral: 0.03, cage_palm_depth: 0.04,
          min_caged_points: 3, tight_tol: 0.015}
  place: {xy_tol: 0.03, xy_box: null, dz_min: -0.10, dz_max: 0.05, require_release: true}
  push: {distance: 0.05, direction: null, goal: null, within: null, max_rise: null}
  open: {threshold: 0.3, joint: revolute, hinge_point: null, hinge_axis: [0.0, 0.0, 1.0],
         closed_reference: null, closed_qpos: null, joint_label: null}
  close: {threshold: 0.1, joint: revolute, hinge_point: null, hinge_axis: [0.0, 0.0, 1.0],
          closed_reference: null, closed_qpos: null, joint_label: null}
  turn: {threshold: 0.5, axis: [0.0, 0.0, 1.0], zero_angle: null, zero_qpos: null,
         joint_label: null, min_anisotropy: 0.5,
         min_visible_fraction: 0.35, pivot: null}

# This run's stage-condition thresholds over the task's own (`condition_params()`, derived from
# its geometry) and the defaults above: {condition: {param: value}}.
stage_params: {}
