# Sequencing module (paper §3.3, Appendix C).

motion:
  mode: plan                   # plan (IK → OMPL AIT* → pd_joint_pos) | teleport (IK → set joints)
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
  grasp_offset: {default: 0.03, NutAssembly: 0.03, NutAssemblySquare: 0.03,
                 NutAssemblyRound: 0.03, Lift: 0.04, Door: 0.1, PickPlaceCan: 0.08,
                 PickPlaceMilk: 0.08, PickPlaceCereal: 0.08, PickPlaceBread: 0.08,
                 PickPlaceCanBread: 0.08, PickPlaceCerealMilk: 0.08}  # m TCP above estimate
  # m above a place target: the official 0.125, except over the pegs, which sit at the edge of
  # the Panda's top-down reach from ManiSkill's (lower) base: 0.09 keeps the nut 1.5 cm clear.
  place_offset: {default: 0.125, NutAssembly: 0.09, NutAssemblySquare: 0.09,
                 NutAssemblyRound: 0.09}
  # Where a grasp closes: centre (over the estimate) or handle (the narrow end of the object's
  # points, or the task's grasp site with sim estimates): robosuite's nuts are held by handles.
  grasp_part: {default: centre, NutAssembly: handle, NutAssemblySquare: handle,
               NutAssemblyRound: handle}
  handle_slab: 0.025           # m, depth of each end's slab compared for a handle
  handle_inset: 0.018          # m in from the handle's tip: fingers clear of the nut's ring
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
  noise_seed: null
  max_depth: 10.0
  segmentation:
    backend: sim               # sim (ManiSkill ids) | model (text-prompted, local weights)
    # backend=model keys: detector_path (OWL-ViT/OWLv2 dir), sam_path (SAM dir or null),
    # box_threshold, robot_prompt, prompts {label: text}, clean_masks

conditions:
  source: vision               # vision (from the global cameras) | sim (simulator truth)
  grasp: {min_rise: 0.01, cage_margin: 0.005, cage_lateral: 0.03, cage_palm_depth: 0.04,
          min_caged_points: 3, tight_tol: 0.015}
  place: {xy_tol: 0.03, xy_box: null, dz_min: -0.10, dz_max: 0.05, require_release: true}
  push: {distance: 0.05}
  open: {threshold: 0.3}
  close: {threshold: 0.1}
  turn: {threshold: 0.5}

# Per-task stage-condition thresholds, from each task's success check: {task prefix: {condition:
# params}}, the longest matching prefix of the short name wins.
stage_params:
  PickPlace:
    # inside the compartment: robosuite's centre between the floor's mid-plane and 10 cm
    # above it, measured from the compartment's floor plate (its top 5 mm, z 0.0375)
    place: {xy_box: [0.1, 0.125], dz_min: -0.0175, dz_max: 0.0825}
  Door:
    grasp: {min_rise: null}    # the latch handle turns when held; it never rises
