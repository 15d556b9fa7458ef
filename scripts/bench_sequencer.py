"""Benchmark our planner (OMPL AIT* on the sphere model) against mplib, ManiSkill's planner.

Both get the same start/goal queries and the same scene point cloud in one run: sampled from the
simulator's collision shapes (`--cloud sim`, complete) or seen by the two global RGB-D cameras
through the perception pipeline (`--cloud camera`, what the Seq module plans against; the sides
the cameras miss are missing), world frame, robot left out. Scenes: ManiSkill's
PickCube table with a wall between start and goal and a block beside it, plus, when they are
registered, this project's task scenes (`--tasks`). Every query's start and goal are free in the
exact model (FCL on the simulator's hulls, with `--clearance`). Each successful path is then run
in the simulator through `pd_joint_pos`, counting contacts of the arm with any other actor.

Obstructed scenes (`--obstructed`, the Obstructed Suite's tasks): each query is the task's own
first Seq move, from the arm's start at reset to the Sequencer's target of the reference plan's
first stage (simulator estimates): for a grasp, its planned leg, to `motion.grasp_approach`
above the target with the target an obstacle (the short descent after it is not planned); for
OS-Assembly's place, the leg in the hand from the start rides with it (ours holds its points,
mplib an attached box). Both planners get the same goal: the one our goal selection picks for
the target (IK seeds near the start, free in the cloud), else the teleport's IK. Also
reported per query: whether the straight joint-space line between start and goal is in
collision (the exact model), i.e. whether the obstacles matter. Paths run from a fresh reset;
contacts of a held object count as the arm's.

Held-object queries (`--held-tasks`, `--held-queries`): on a PSL task, grasp the first item of
the reference plan (teleport to the grasp, then SayCan's primitives: lower, close, lift), then
move it to the place target twice from the same state (a fresh, identical episode each): by the
teleport (the object set with the hand) and by the Seq module's planned mover (AIT* on the
camera cloud with the object's points in the hand, run through `pd_joint_pos`). Compared: the
held object's pose after the move against the teleport's, how it moved in the hand during the
path, whether it is still grasped, and, after SayCan's place (lower, open, lift), whether it
ended in its target and how far from where the teleport's place left it.

    python scripts/bench_sequencer.py                 # 20 wall scenes x 5 queries + task scenes
    python scripts/bench_sequencer.py --scenes 4 --queries 3 --no-exec   # quick look
    python scripts/bench_sequencer.py --cloud camera  # against the cameras' partial cloud
    python scripts/bench_sequencer.py --scenes 0 --tasks none --held-queries 5   # carry only
    python scripts/bench_sequencer.py --scenes 0 --tasks none --held-queries 0 \
        --obstructed-scenes 3                        # the Obstructed Suite's moves only

Ends with one JSON line of the figures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")

import gymnasium as gym  # noqa: E402
import mani_skill.envs  # noqa: E402,F401
import numpy as np  # noqa: E402
import sapien  # noqa: E402
import torch  # noqa: E402
from mani_skill.envs.tasks.tabletop.pick_cube import PickCubeEnv  # noqa: E402
from mani_skill.utils.building import actors  # noqa: E402
from mani_skill.utils.registration import register_env  # noqa: E402
from mani_skill.utils.structs.pose import Pose  # noqa: E402
from scipy.spatial import ConvexHull  # noqa: E402

from psl_ms.sequencing.motion.config import MotionConfig  # noqa: E402
from psl_ms.sequencing.motion.execute import base_pose, execute_path  # noqa: E402
from psl_ms.sequencing.motion.mover import Mover  # noqa: E402
from psl_ms.sequencing.motion.planner import parameterize  # noqa: E402
from psl_ms.sequencing.motion.poses import top_down_pose  # noqa: E402
from psl_ms.sequencing.motion.simcloud import sim_scene_points  # noqa: E402
from psl_ms.sequencing.perception import Perceiver, capture_cameras  # noqa: E402
from psl_ms.tasks.base import PSLTaskEnv  # noqa: E402

WALL_HALF = (0.2, 0.01, 0.15)
BLOCK_HALF = (0.04, 0.04, 0.1)


@register_env("PSLBenchWalls-v1", max_episode_steps=100)
class WallsEnv(PickCubeEnv):
    """PickCube's table and cube, plus a wall and a block the bench places per scene."""

    SUPPORTED_ROBOTS = ["panda_wristcam", "panda"]

    # The project's two global RGB-D cameras, for `--cloud camera`.
    _default_sensor_configs = PSLTaskEnv._default_sensor_configs
    global_camera_eyes = PSLTaskEnv.global_camera_eyes
    global_camera_target = PSLTaskEnv.global_camera_target
    global_camera_size = PSLTaskEnv.global_camera_size
    global_camera_fov = PSLTaskEnv.global_camera_fov

    def _load_scene(self, options: dict):
        super()._load_scene(options)
        self.wall = actors.build_box(self.scene, WALL_HALF, [0.6, 0.6, 0.7, 1], "wall",
                                     body_type="kinematic", initial_pose=sapien.Pose(p=[0, 0, 1]))
        self.block = actors.build_box(self.scene, BLOCK_HALF, [0.4, 0.5, 0.7, 1], "block",
                                      body_type="kinematic", initial_pose=sapien.Pose(p=[0, 1, 1]))


def yaw_pose(x, y, z, yaw) -> sapien.Pose:
    return sapien.Pose(p=[x, y, z], q=[np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])


def arrange_walls(env, rng) -> dict:
    """Wall across the workspace (start side y < wall < goal side), block on the goal side."""
    base = env.unwrapped
    wx, wy, yaw = rng.uniform(-0.15, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(-0.3, 0.3)
    height = rng.uniform(0.15, 0.3)
    base.wall.set_pose(yaw_pose(wx, wy, height - WALL_HALF[2], yaw))
    bx, by, bh = rng.uniform(-0.2, 0.15), wy + rng.uniform(0.15, 0.3), rng.uniform(0.08, 0.2)
    base.block.set_pose(yaw_pose(bx, by, bh - BLOCK_HALF[2], rng.uniform(-np.pi, np.pi)))
    half = base.cube_half_size
    base.cube.set_pose(sapien.Pose(p=[rng.uniform(-0.2, 0.1), wy - rng.uniform(0.12, 0.25), half]))
    return dict(wall_y=wy, wall_yaw=yaw)


def sample_queries(mover: Mover, rng, count: int, sides: dict | None, clearance: float,
                   tries: int = 400) -> list[tuple[np.ndarray, np.ndarray]]:
    """Start/goal pairs of top-down TCP poses, free in the exact model with `clearance`."""
    checker, ik, inv = mover.checker, mover.ik, np.linalg.inv(mover.base)
    margin = checker.exact_margin
    checker.exact_margin = clearance

    def free_config(lo, hi, start_q) -> np.ndarray | None:
        for _ in range(20):
            p = rng.uniform(lo, hi)
            target = inv @ top_down_pose(p, rng.uniform(-np.pi / 2, np.pi / 2))
            for q in ik.solve(target, start_q, count=4):
                if checker.exact_valid(q)[0]:
                    return q
        return None

    rest = np.array([0.0, np.pi / 8, 0.0, -np.pi * 5 / 8, 0.0, np.pi * 3 / 4, np.pi / 4])
    queries = []
    for _ in range(tries):
        if len(queries) == count:
            break
        if sides is not None:  # walls: opposite sides
            wy = sides["wall_y"]
            lo_a, hi_a = [-0.25, wy - 0.3, 0.04], [0.15, wy - 0.08, 0.3]
            lo_b, hi_b = [-0.25, wy + 0.08, 0.04], [0.15, wy + 0.3, 0.3]
        else:
            lo_a = lo_b = [-0.25, -0.35, 0.04]
            hi_a = hi_b = [0.2, 0.35, 0.3]
        a = free_config(lo_a, hi_a, rest)
        b = free_config(lo_b, hi_b, rest) if a is not None else None
        if a is None or b is None:
            continue
        if np.linalg.norm(mover.tcp_pose(a)[:3, 3] - mover.tcp_pose(b)[:3, 3]) < 0.2:
            continue
        queries.append((a, b))
    checker.exact_margin = margin
    return queries


class MplibPeer:
    """mplib's planner as ManiSkill's motion-planning solutions set it up (RRTConnect)."""

    def __init__(self, env, planning_time: float, velocity, acceleration, radius: float):
        import mplib

        base = env.unwrapped
        robot = base.agent.robot
        urdf = base.agent.urdf_path
        self.planner = mplib.Planner(
            urdf=urdf, srdf=urdf.replace(".urdf", ".srdf"),
            user_link_names=[link.get_name() for link in robot.get_links()],
            user_joint_names=[j.get_name() for j in robot.get_active_joints()],
            move_group="panda_hand_tcp", joint_vel_limits=velocity,
            joint_acc_limits=acceleration)
        raw = robot.pose.raw_pose[0].cpu().numpy()
        self.planner.set_base_pose(raw)
        self.planning_time = planning_time
        self.radius = radius
        self.dt = float(base.control_timestep)

    def set_scene(self, points: np.ndarray) -> float:
        start = time.perf_counter()
        self.planner.update_point_cloud(points, radius=self.radius)
        self.use_attach = False
        return time.perf_counter() - start

    def attach(self, task, actor) -> None:
        """Attach the held actor's world-axis bounding box to the TCP, where it is now."""
        body = actor._objs[0].find_component_by_type(sapien.physx.PhysxRigidBaseComponent)
        lo, hi = (np.array(v) for v in body.compute_global_aabb_tight())
        tcp = task.agent.tcp_pose
        centre = sapien.Pose(p=((lo + hi) / 2).tolist(), q=tcp.q[0].tolist())
        local = sapien.Pose(tcp.p[0].tolist(), tcp.q[0].tolist()).inv() * centre
        rot = local.to_transformation_matrix()[:3, :3]
        size = np.abs(rot.T) @ (hi - lo)  # the box's extent in the TCP frame
        self.planner.update_attached_box(size.tolist(), [*local.p, *local.q])
        self.use_attach = True

    def plan(self, q_start: np.ndarray, q_goal: np.ndarray, finger: float = 0.04):
        full = lambda q: np.concatenate([q, [finger, finger]])  # noqa: E731
        start = time.perf_counter()
        result = self.planner.plan_qpos_to_qpos(
            [full(q_goal)], full(q_start), time_step=self.dt, use_point_cloud=True,
            use_attach=getattr(self, "use_attach", False), planning_time=self.planning_time)
        elapsed = time.perf_counter() - start
        ok = result["status"] == "Success"
        return ok, elapsed, (result["position"][:, :7] if ok else None), result["status"]


def without_base(mover: Mover, cloud: np.ndarray, clearance: float = 0.03) -> np.ndarray:
    """The cloud less the table under the robot's fixed base link: neither planner can move it,
    and mplib rejects every start whose base touches a point."""
    hull = mover.model.shapes["panda_link0"][0]
    pts = mover.to_base(cloud)
    eq = ConvexHull(hull.vertices).equations
    near = (pts @ eq[:, :3].T + eq[:, 3] <= clearance).all(1)
    return cloud[~near]


def camera_cloud(env, perceiver: Perceiver, leave_out=()) -> np.ndarray:
    """The scene as the two global RGB-D cameras see it (robot removed, cleaned, voxelised):
    what the Seq module plans against; the sides the cameras do not see are missing.
    `leave_out`: actors whose pixels go with the robot's (a grasp target, a held object)."""
    task = env.unwrapped
    views = capture_cameras(task, list(perceiver.cfg.cameras))
    robot = sorted(int(link.per_scene_id[0]) for link in task.agent.robot.links)
    robot += sorted(int(a.per_scene_id[0]) for a in leave_out)
    return perceiver.observe(views, {}, robot).scene_cloud.cpu().numpy()


def set_arm(env, q: np.ndarray) -> None:
    base = env.unwrapped
    robot = base.agent.robot
    qpos = robot.get_qpos().clone()
    qpos[0, :7] = torch.as_tensor(q, dtype=qpos.dtype)
    qpos[0, 7:] = 0.04
    robot.set_qpos(qpos)
    robot.set_qvel(torch.zeros_like(qpos))
    targets = qpos.clone()
    robot.set_joint_drive_targets(targets, robot.active_joints,
                                  torch.arange(qpos.shape[1]))
    base.scene.step()  # settle contacts at the start; the arm is free there


def exact_path_ok(mover: Mover, path: np.ndarray, stride: int = 3) -> bool:
    """FCL on every link and pair (no sphere prefilter) along the path, no margin."""
    states = np.concatenate([mover.checker.motion_states(a, b)
                             for a, b in zip(path[:-1], path[1:], strict=True)])
    states = np.concatenate([states[::stride], states[-1:]])
    margin = mover.checker.exact_margin
    mover.checker.exact_margin = 0.0
    ok = bool(mover.checker.exact_valid(states, prefilter=False).all())
    mover.checker.exact_margin = margin
    return ok


def _angle_deg(q_a: torch.Tensor, q_b: torch.Tensor) -> float:
    """Angle (deg) between two wxyz rotations."""
    dot = float((q_a * q_b).sum().abs().clamp(max=1.0))
    return math.degrees(2 * math.acos(dot))


def _tilt_deg(q: torch.Tensor) -> float:
    """Angle (deg) between an object's z axis and the world's."""
    w, x, y, z = q.tolist()
    return math.degrees(math.acos(max(-1.0, min(1.0, 1 - 2 * (x * x + y * y)))))


def held_query(baseline, sequencers: dict, seed: int) -> dict:
    """One held-object query: the same grasp, then the place move by each sequencer (fresh,
    identical episodes), then SayCan's place primitive."""
    task = baseline.task
    (item, _), (region, _) = task.reference_plan[:2]
    obj = task.vocabulary[item][0]
    env0 = torch.tensor([0])
    row: dict = dict(env=task.spec_id(), seed=seed, item=item, region=region)
    poses = {}
    for name, seq in sequencers.items():
        baseline.env.reset(seed=seed)
        baseline.gripper, baseline.steps = 1.0, 0
        baseline.sequencer.move_to(item, "grasp", env0)  # the teleport's grasp, both
        baseline.lower_until_blocked()
        baseline.grip(-1.0)
        baseline.raise_tcp()
        before = task.agent.tcp_pose.inv() * obj.pose
        grasped = bool(task.agent.is_grasping(obj)[0])
        start_obj = obj.pose.raw_pose[0].clone()
        out = seq.move_to(region, "place", env0, held=item)
        after = task.agent.tcp_pose.inv() * obj.pose
        plan = out.plans[0] if out.plans else None
        poses[name] = dict(obj=obj.pose.raw_pose[0].clone(), tcp=task.agent.tcp_pose.p[0].clone(),
                           start=start_obj)
        row.update({f"{name}_grasped_before": grasped,
                    f"{name}_reached": bool(out.reached[0]),
                    f"{name}_failure": out.reason[0] or None,
                    f"{name}_grasped_after": bool(task.agent.is_grasping(obj)[0]),
                    f"{name}_slip_m": float((after.p - before.p).norm()),
                    f"{name}_turn_in_hand_deg": _angle_deg(after.q[0], before.q[0]),
                    f"{name}_tilt_deg": _tilt_deg(obj.pose.q[0]),
                    f"{name}_s": out.seconds})
        if plan is not None:
            row.update({f"{name}_exec_steps": plan.steps,
                        f"{name}_contacts": int(sum(plan.contacts.values())),
                        f"{name}_fallback": plan.fallback})
        baseline.lower_until_blocked()
        baseline.grip(1.0)
        baseline.raise_tcp()
        poses[name]["placed"] = obj.pose.p[0].clone()
        row[f"{name}_placed"] = bool(task.evaluate()["success"][0])
    tele, plan = poses["teleport"], poses["plan"]
    row.update(start_diff_m=float((tele["start"][:3] - plan["start"][:3]).norm()),
               tcp_error_m=float((plan["tcp"] - tele["tcp"]).norm()),
               held_error_m=float((plan["obj"][:3] - tele["obj"][:3]).norm()),
               held_turn_error_deg=_angle_deg(plan["obj"][3:], tele["obj"][3:]),
               placed_error_m=float((plan["placed"] - tele["placed"]).norm()))
    return row


def held_summary(rows: list[dict]) -> dict:
    def med(key):
        return float(np.median([r[key] for r in rows])) if rows else None

    def top(key):
        return float(np.max([r[key] for r in rows])) if rows else None

    return dict(queries=len(rows), envs=sorted({r["env"] for r in rows}),
                plan_reached=int(sum(r["plan_reached"] for r in rows)),
                plan_grasped_after=int(sum(r["plan_grasped_after"] for r in rows)),
                teleport_grasped_after=int(sum(r["teleport_grasped_after"] for r in rows)),
                plan_placed=int(sum(r["plan_placed"] for r in rows)),
                teleport_placed=int(sum(r["teleport_placed"] for r in rows)),
                median_held_error_m=med("held_error_m"), max_held_error_m=top("held_error_m"),
                max_held_turn_error_deg=top("held_turn_error_deg"),
                median_tcp_error_m=med("tcp_error_m"),
                max_plan_slip_m=top("plan_slip_m"),
                max_plan_turn_in_hand_deg=top("plan_turn_in_hand_deg"),
                median_placed_error_m=med("placed_error_m"),
                max_placed_error_m=top("placed_error_m"),
                max_start_diff_m=top("start_diff_m"))


def run_held_queries(tasks: list[str], count: int, seed: int, planning_time: float) -> list:
    """`count` held-object queries on each of `tasks` (seeds `seed`, `seed + 1`, …)."""
    from psl_ms.saycan import SayCan
    from psl_ms.sequencing.sequencer import Sequencer

    rows = []
    for env_id in tasks:
        cfg = {"estimates": "sim", "motion": {"mode": "teleport", "planning_time": planning_time}}
        baseline = SayCan(env_id.removesuffix("-v1"), cfg)
        planned = Sequencer(baseline.task, {**cfg, "motion": {**cfg["motion"], "mode": "plan"}})
        for k in range(count):
            row = held_query(baseline, {"teleport": baseline.sequencer, "plan": planned},
                             seed + k)
            rows.append(row)
            print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v)
                              for k, v in row.items()}), flush=True)
        baseline.close()
    return rows


OBSTRUCTED = "ObstructedLift-v1,ObstructedPush-v1,ObstructedAssembly-v1"


def run_query(env, env_id: str, scene: int, mover: Mover, peer, query: dict, cfg, vel, acc,
              args, seed: int) -> dict:
    """Plan one obstructed query with both planners, check the paths exactly, run each from a
    fresh reset (the held object back in the hand) and count contacts."""
    q_start, q_goal = query["q_start"], query["q_goal"]
    row = dict(env=env_id, scene=scene, obstructed=True, region=query["region"],
               held=bool(query["carried"]), straight_collides=query["straight_collides"])
    t0 = time.perf_counter()
    dense0 = mover.checker.dense_checks
    out = mover.plan_joints(q_start, q_goal)
    row.update(ours_ok=out.success, ours_s=time.perf_counter() - t0,
               ours_dense=mover.checker.dense_checks - dense0, ours_scene_s=query["scene_s"],
               ours_checks=out.checks, ours_check_s=out.checks / max(out.checks_per_s, 1e-9),
               ours_status=out.planner_status, ours_failure=out.failure,
               ours_fallback=out.fallback)
    paths = {}
    if out.success:
        row["ours_exact_ok"] = exact_path_ok(mover, out.path)
        dt = float(env.unwrapped.control_timestep)
        paths["ours"] = parameterize(out.path, vel, acc, dt).positions[1:]
    if peer is not None:
        ok, secs, positions, status = peer.plan(q_start, q_goal)
        row.update(mplib_ok=ok, mplib_s=secs, mplib_status=status,
                   mplib_scene_s=query["peer_scene_s"])
        if ok:
            row["mplib_exact_ok"] = exact_path_ok(mover, positions)
            paths["mplib"] = positions
    if not args.no_exec:
        for name, positions in paths.items():
            env.reset(seed=seed)
            task = env.unwrapped
            carried = query["carried"]  # the same actors: a reset does not rebuild the scene
            run = execute_path(env, positions, cfg.settle_steps, cfg.joint_tolerance,
                               allowed=query["allowed"] + carried, carried=carried)
            row.update({f"{name}_contacts": sum(run.contacts.values()),
                        f"{name}_contact_actors": sorted(run.contacts),
                        f"{name}_reached": run.success})
            if carried:
                row[f"{name}_still_held"] = bool(task.agent.is_grasping(carried[0])[0])
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v)
                      for k, v in row.items()}), flush=True)
    return row


def obstructed_summary(rows: list[dict]) -> dict:
    """Per obstructed task: queries, straight lines in collision, and for each planner the
    successes, median time and executed contacts (sub-steps, paths with any)."""
    out = {}
    for env_id in sorted({r["env"] for r in rows if r.get("obstructed")}):
        mine = [r for r in rows if r.get("obstructed") and r["env"] == env_id]
        entry = dict(queries=len(mine),
                     straight_collides=int(sum(r["straight_collides"] for r in mine)))
        for name in ("ours", "mplib"):
            done = [r for r in mine if f"{name}_ok" in r]
            if not done:
                continue
            ran = [r for r in done if f"{name}_contacts" in r]
            entry[name] = dict(
                success=int(sum(r[f"{name}_ok"] for r in done)),
                median_s=float(np.median([r[f"{name}_s"] for r in done])),
                exec_paths=len(ran),
                exec_contact_substeps=int(sum(r[f"{name}_contacts"] for r in ran)),
                exec_paths_with_contacts=int(sum(r[f"{name}_contacts"] > 0 for r in ran)),
                exec_reached=int(sum(r[f"{name}_reached"] for r in ran)),
                exact_invalid_paths=int(sum(not r.get(f"{name}_exact_ok", True)
                                            for r in done if r[f"{name}_ok"])))
            held = [r for r in ran if f"{name}_still_held" in r]
            if held:
                entry[name]["still_held"] = int(sum(r[f"{name}_still_held"] for r in held))
        out[env_id] = entry
    return out


def obstructed_query(env, mover: Mover, peer, seed: int, spacing: float,
                     cloud_kind: str, perceiver, approach: float) -> dict | None:
    """The task's first Seq move after `env.reset(seed)`: start, goal (a grasp's `approach`
    above its target), the cloud less the held object (attached to the hand instead),
    straight-line check. Leaves the planners set up for it; returns the query, or None where
    the IK finds no goal."""
    from psl_ms.sequencing.motion import TeleportMover
    from psl_ms.sequencing.sequencer import Sequencer

    task = env.unwrapped
    env.reset(seed=seed)
    region, condition = task.reference_plan[0]
    held = task.held_at_start if condition == "place" else None
    seq = Sequencer(task, {"estimates": "sim", "motion": {"mode": "teleport"}})
    target, _ = seq.target(region, condition, held)
    if condition != "place":
        raw = target.raw_pose.clone()
        raw[:, 2] += approach
        target = Pose.create(raw)
    goal, ok = TeleportMover(task, seq.motion).solve_ik(target, torch.tensor([0]))
    if not bool(ok[0]):
        return None
    q_start = task.agent.robot.get_qpos()[0, :7].cpu().numpy().astype(np.float64)
    q_goal = goal[0].cpu().numpy().astype(np.float64)
    target_world = target.to_transformation_matrix()[0].cpu().numpy().astype(np.float64)
    free: list = []  # the grasp's approach leg keeps its target an obstacle
    carried = list(task.vocabulary[held]) if held else []
    mover.base = base_pose(env)
    mover.release()
    if cloud_kind == "sim":
        cloud = sim_scene_points(env, exclude=free + carried, spacing=spacing, seed=seed)
    else:
        cloud = camera_cloud(env, perceiver, leave_out=free + carried)
    cloud = without_base(mover, cloud)
    scene_s = mover.set_scene(cloud, q=q_start)
    peer_scene_s = peer.set_scene(cloud) if peer is not None else None
    if held:
        mine = {id(a) for a in carried}
        mover.hold(sim_scene_points(env, spacing=spacing, seed=seed,
                                    exclude=[a for a in task.scene.actors.values()
                                             if id(a) not in mine]), q_start)
        if peer is not None:
            peer.attach(task, carried[0])
    chosen = mover.select_goal(np.linalg.inv(mover.base) @ target_world, q_start)
    if not chosen.failure and chosen.approach is None:
        q_goal = np.asarray(chosen.q, dtype=np.float64)
    line = np.linspace(q_start, q_goal, max(2, int(np.ceil(np.abs(q_goal - q_start).max()
                                                            / 0.02))))
    return dict(q_start=q_start, q_goal=q_goal, allowed=free, carried=carried,
                scene_s=scene_s, peer_scene_s=peer_scene_s, region=region,
                straight_collides=not exact_path_ok(mover, line, stride=1))


def summary(times, success, extra) -> dict:
    t = np.array(times)
    return dict(success_rate=float(np.mean(success)) if success else 0.0,
                median_s=float(np.median(t)) if len(t) else None,
                p95_s=float(np.percentile(t, 95)) if len(t) else None,
                mean_s=float(t.mean()) if len(t) else None, **extra)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=20, help="wall scenes")
    ap.add_argument("--queries", type=int, default=5, help="queries per scene")
    ap.add_argument("--tasks", default="NutAssemblyRound-v1,PickPlaceCan-v1",
                    help="project task scenes to add (skipped if not registered)")
    ap.add_argument("--task-scenes", type=int, default=2)
    ap.add_argument("--planning-time", type=float, default=None,
                    help="budget per query for both planners (default: motion.planning_time)")
    ap.add_argument("--clearance", type=float, default=0.01, help="exact clearance of queries")
    ap.add_argument("--spacing", type=float, default=0.0075, help="cloud point spacing (m)")
    ap.add_argument("--cloud", choices=("sim", "camera"), default="sim",
                    help="sim: sampled from the collision shapes (complete); camera: the two "
                    "global RGB-D views through the perception pipeline (partial)")
    ap.add_argument("--no-exec", action="store_true", help="skip execution in the simulator")
    ap.add_argument("--no-mplib", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--obstructed", default=OBSTRUCTED,
                    help="Obstructed Suite tasks whose first Seq move is a query (none: skip)")
    ap.add_argument("--obstructed-scenes", type=int, default=2,
                    help="episodes (seeds) of each obstructed task")
    ap.add_argument("--held-tasks", default="PickPlaceCan-v1",
                    help="PSL tasks for held-object queries (none: skip)")
    ap.add_argument("--held-queries", type=int, default=3, help="held-object queries per task")
    ap.add_argument("--held-seed", type=int, default=1000, help="episode seed of the first")
    args = ap.parse_args()
    torch.set_num_threads(1)

    cfg = MotionConfig()
    budget = args.planning_time or cfg.planning_time
    cfg.planning_time = budget
    envs = [("PSLBenchWalls-v1", args.scenes)] if args.scenes else []
    held_tasks = []
    try:
        from mani_skill.utils.registration import REGISTERED_ENVS

        import psl_ms.tasks  # noqa: F401  (registers the project's tasks)

        envs += [(t, args.task_scenes) for t in args.tasks.split(",") if t in REGISTERED_ENVS]
        if args.obstructed_scenes > 0:
            envs += [(t, -args.obstructed_scenes) for t in args.obstructed.split(",")
                     if t in REGISTERED_ENVS]
        held_tasks = [t for t in args.held_tasks.split(",") if t in REGISTERED_ENVS]
    except ImportError:
        pass

    perceiver = Perceiver() if args.cloud == "camera" else None
    load_start = os.getloadavg()[0]
    rng = np.random.default_rng(args.seed)
    mover = None
    rows = []
    scene_times, peer_scene_times = [], []
    for env_id, n_scenes in envs:
        cams = {} if args.cloud == "sim" else dict(
            render_backend="cpu", sensor_configs={c: dict(width=128, height=128)
                                                  for c in ("global_left", "global_right")})
        env = gym.make(env_id, robot_uids="panda_wristcam", obs_mode="state", render_mode=None,
                       sim_backend="physx_cpu", **cams)
        if mover is None:
            mover = Mover(cfg, urdf_path=env.unwrapped.agent.urdf_path, seed=args.seed)
        vel = mover.model.velocity_limits * cfg.velocity_scale
        acc = mover.model.acceleration_limits * cfg.acceleration_scale
        peer = None if args.no_mplib else MplibPeer(env, budget, vel, acc, args.spacing)
        if n_scenes < 0:  # an Obstructed Suite task: its own Seq moves
            for scene in range(-n_scenes):
                seed = args.seed * 1000 + scene
                query = obstructed_query(env, mover, peer, seed, args.spacing, args.cloud,
                                         perceiver, cfg.grasp_approach)
                if query is None:
                    continue
                scene_times.append(query["scene_s"])
                if peer is not None:
                    peer_scene_times.append(query["peer_scene_s"])
                rows.append(run_query(env, env_id, scene, mover, peer, query, cfg, vel, acc,
                                      args, seed))
            mover.release()
            env.close()
            continue
        for scene in range(n_scenes):
            env.reset(seed=args.seed * 1000 + scene)
            sides = arrange_walls(env, rng) if env_id == "PSLBenchWalls-v1" else None
            env.unwrapped.scene.step()
            mover.base = base_pose(env)
            cloud = (sim_scene_points(env, spacing=args.spacing, seed=scene)
                     if args.cloud == "sim" else camera_cloud(env, perceiver))
            cloud = without_base(mover, cloud)
            scene_times.append(mover.set_scene(cloud))
            if peer is not None:
                peer_scene_times.append(peer.set_scene(cloud))
            for q_start, q_goal in sample_queries(mover, rng, args.queries, sides, args.clearance):
                row = dict(env=env_id, scene=scene)
                t0 = time.perf_counter()
                dense0 = mover.checker.dense_checks
                out = mover.plan_joints(q_start, q_goal)
                traj = None
                if out.success:
                    traj = parameterize(out.path, vel, acc, float(env.unwrapped.control_timestep))
                row.update(ours_ok=out.success, ours_s=time.perf_counter() - t0,
                           ours_dense=mover.checker.dense_checks - dense0,
                           ours_scene_s=scene_times[-1],
                           ours_checks=out.checks, ours_check_s=out.checks / max(out.checks_per_s,
                                                                                  1e-9),
                           ours_status=out.planner_status, ours_failure=out.failure,
                           ours_fallback=out.fallback)
                if out.success:
                    row["ours_exact_ok"] = exact_path_ok(mover, out.path)
                if peer is not None:
                    ok, secs, positions, status = peer.plan(q_start, q_goal)
                    row.update(mplib_ok=ok, mplib_s=secs, mplib_status=status,
                               mplib_scene_s=peer_scene_times[-1])
                    if ok:
                        row["mplib_exact_ok"] = exact_path_ok(mover, positions)
                if not args.no_exec:
                    if traj is not None:
                        set_arm(env, q_start)
                        run = execute_path(env, traj.positions[1:], cfg.settle_steps,
                                           cfg.joint_tolerance)
                        row.update(ours_contacts=sum(run.contacts.values()),
                                   ours_contact_actors=sorted(run.contacts),
                                   ours_reached=run.success)
                    if peer is not None and row.get("mplib_ok"):
                        set_arm(env, q_start)
                        run = execute_path(env, positions, cfg.settle_steps, cfg.joint_tolerance)
                        row.update(mplib_contacts=sum(run.contacts.values()),
                                   mplib_contact_actors=sorted(run.contacts),
                                   mplib_reached=run.success)
                rows.append(row)
                print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v)
                                  for k, v in row.items()}), flush=True)
        env.close()

    def side(name: str) -> dict:
        done = [r for r in rows if f"{name}_ok" in r]
        ok = [r for r in done if r[f"{name}_ok"]]
        extra = dict(queries=len(done))
        if not args.no_exec:
            ran = [r for r in ok if f"{name}_contacts" in r]
            extra.update(exec_paths=len(ran),
                         exec_contact_substeps=int(sum(r[f"{name}_contacts"] for r in ran)),
                         exec_paths_with_contacts=int(sum(r[f"{name}_contacts"] > 0 for r in ran)),
                         exec_reached=int(sum(r[f"{name}_reached"] for r in ran)))
        extra["exact_invalid_paths"] = int(sum(not r.get(f"{name}_exact_ok", True) for r in ok))
        # what a move costs when every move brings a new cloud: scene model + plan
        with_scene = [r[f"{name}_s"] + r[f"{name}_scene_s"] for r in done]
        extra["median_with_scene_s"] = float(np.median(with_scene)) if with_scene else None
        return summary([r[f"{name}_s"] for r in done], [r[f"{name}_ok"] for r in done], extra)

    held_rows = (run_held_queries(held_tasks, args.held_queries, args.held_seed, budget)
                 if args.held_queries > 0 else [])

    ours = side("ours")
    checks = sum(r["ours_checks"] for r in rows)
    check_s = sum(r["ours_check_s"] for r in rows)
    dense = sum(r["ours_dense"] for r in rows)
    ours.update(checks_per_s=checks / check_s if check_s else None,
                dense_equivalent_checks_per_s=dense / check_s if check_s else None,
                scene_build_median_s=float(np.median(scene_times)) if scene_times else None,
                fallbacks={k: sum(r["ours_fallback"] == k for r in rows)
                           for k in {r["ours_fallback"] for r in rows if r["ours_fallback"]}},
                failures={k: sum(r["ours_failure"] == k for r in rows)
                          for k in {r["ours_failure"] for r in rows if r["ours_failure"]}})
    result = dict(bench="sequencer", cloud=args.cloud, queries=len(rows), planning_time_s=budget,
                  envs=[e for e, _ in envs], cpus=os.cpu_count(),
                  load_average_start=load_start, load_average_end=os.getloadavg()[0], ours=ours,
                  held=held_summary(held_rows), obstructed=obstructed_summary(rows))
    if not args.no_mplib:
        peer_side = side("mplib")
        peer_side.update(checks_per_s=None,
                         scene_build_median_s=float(np.median(peer_scene_times))
                         if peer_scene_times else None)
        result["mplib"] = peer_side
        if ours["median_s"] and peer_side["median_s"]:
            result["speedup_median"] = peer_side["median_s"] / ours["median_s"]
            result["speedup_p95"] = peer_side["p95_s"] / ours["p95_s"]
            result["speedup_median_with_scene"] = (peer_side["median_with_scene_s"]
                                                   / ours["median_with_scene_s"])
    print(json.dumps(result))


if __name__ == "__main__":
    main()
