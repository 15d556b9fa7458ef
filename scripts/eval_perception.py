"""Pose-estimate accuracy of the perception pipeline, and vision-vs-truth stage conditions.

    python scripts/eval_perception.py --env NutAssembly --episodes 50 --agreement-episodes 10

Accuracy: per task and label, over `--episodes` seeds, the distance between the estimate from
the two global cameras and the simulator's truth. Which truth: the mean of visible surface points
is not the object's centre (it leans towards the cameras and up, by about a quarter of the
object's size), so the reference is the centre of the object's geometry, clipped to the
table top: the centre of the world-axis bounding box of its collision shapes, its floor raised
to the table (a peg sunk into the table counts from the table top up). Both estimators are
scored against it in the same run: `bbox` (the default: the centre of the points' 2–98 % box,
which is what that truth is for a fully outlined object) and `mean` (the paper's), in 3-D and in
xy alone (`_xy`: where a grasp or place aims; heights get per-task offsets). Also reported:
against the body-frame origin (`_vs_origin`), and against the same estimator applied to the
exactly rendered visible surface of the label (`_vs_visible`: renderer positions and true
segmentation, no voxels or outlier removal), which isolates the pipeline's own error from the
bias of seeing only one side. Nothing is corrected with known object sizes.

Agreement (with `--agreement-episodes`, tasks that have a scripted oracle): the oracle solves the
task while, after every control step, the current stage's condition is computed from the cameras
and from simulator truth, the stages taken in the order the oracle does them
(`Oracle.plan_order`); a stage ends once both have triggered, or `--max-lag` steps (the paper's
25-step stage budget) after the first did. Reports the fraction of steps where both agree, per
condition, how often each triggered, and how many steps apart (vision − truth).

Ends with one JSON line.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import psl_ms  # noqa: F401  (registers the tasks)
from psl_ms.env import held_before
from psl_ms.sequencing.conditions import (
    RobotState,
    Stage,
    StageConditions,
    TruthSnapshot,
)
from psl_ms.sequencing.perception import Perceiver, Scene, capture_cameras
from psl_ms.tasks import resolve
from psl_ms.tasks.names import registered_ids, spec


def shape_corners(shape: Any) -> np.ndarray:
    """A collision shape's points that bound it, in its component's frame. Written out here
    because ManiSkill's trimesh helper builds cylinders/capsules along z; PhysX's lie along x."""
    from sapien import physx

    if isinstance(shape, physx.PhysxCollisionShapeBox):
        half = np.asarray(shape.half_size)
    elif isinstance(shape, (physx.PhysxCollisionShapeCylinder, physx.PhysxCollisionShapeCapsule)):
        cap = shape.radius if isinstance(shape, physx.PhysxCollisionShapeCapsule) else 0.0
        half = np.array([shape.half_length + cap, shape.radius, shape.radius])
    elif isinstance(shape, physx.PhysxCollisionShapeSphere):
        half = np.full(3, shape.radius)
    elif isinstance(shape, (physx.PhysxCollisionShapeConvexMesh,
                            physx.PhysxCollisionShapeTriangleMesh)):
        pts = np.asarray(shape.vertices) * np.asarray(shape.scale)
        half = None
    else:  # planes are unbounded: not an object
        return np.zeros((0, 3))
    if half is not None:
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        pts = signs * half
    m = shape.get_local_pose().to_transformation_matrix()
    return pts @ m[:3, :3].T + m[:3, 3]


def geometry_centre(entities: Sequence[Any], env_idx: int, floor: float) -> np.ndarray:
    """Centre of the world-axis bounding box of some actors'/links' collision shapes above
    `floor` (the table top: what any camera could see of them); their mean pose origin if they
    have no collision shapes."""
    from sapien import physx

    world = []
    for entity in entities:
        obj = entity._objs[min(env_idx, len(entity._objs) - 1)]
        components = [obj] if isinstance(obj, physx.PhysxRigidBaseComponent) else [
            c for c in obj.components if isinstance(c, physx.PhysxRigidBaseComponent)]
        for c in components:
            pose = c.entity_pose.to_transformation_matrix()
            for shape in c.get_collision_shapes():
                world.append(shape_corners(shape) @ pose[:3, :3].T + pose[:3, 3])
    pts = np.concatenate(world) if world else np.zeros((0, 3))
    if not len(pts):
        return np.mean([e.pose.p[env_idx].cpu().numpy() for e in entities], axis=0)
    lo, hi = pts.min(0), pts.max(0)
    lo[2] = max(lo[2], floor)
    return (lo + hi) / 2


def visible_points(frames: dict, vocab: dict[str, list[int]], cameras: Sequence[str]
                   ) -> dict[str, torch.Tensor]:
    """Each label's exactly rendered surface points (renderer positions, true segmentation)."""
    out: dict[str, list[torch.Tensor]] = {label: [] for label in vocab}
    for cam in cameras:
        data, param = frames["sensor_data"][cam], frames["sensor_param"][cam]
        pos = data["position"][0].float().reshape(-1, 3) / 1000  # OpenGL camera frame, mm
        world = pos @ param["cam2world_gl"][0, :3, :3].T + param["cam2world_gl"][0, :3, 3]
        seg = data["segmentation"][0].reshape(-1).long()
        for label, ids in vocab.items():
            out[label].append(world[torch.isin(seg, torch.as_tensor(ids, dtype=torch.long))])
    return {label: torch.cat(pts) for label, pts in out.items()}


def label_ids(task) -> tuple[dict[str, list[int]], list[int]]:
    return ({label: task.segmentation_ids(label) for label in task.vocabulary},
            task.robot_segmentation_ids())


def accuracy(env_id: str, episodes: int, seed: int, perceivers: dict[str, Perceiver],
             floor: float) -> dict:
    env = gym.make(env_id, obs_mode="state", sim_backend="physx_cpu", render_backend="cpu")
    task = env.unwrapped
    cameras = next(iter(perceivers.values())).cfg.cameras
    errors: dict[str, dict[str, list[float]]] = {}
    invalid: dict[str, int] = {}
    seconds = []
    for i in range(episodes):
        env.reset(seed=seed + i)
        vocab, robot = label_ids(task)
        frames = capture_cameras(env, cameras, ("depth", "segmentation", "position"))
        visible = visible_points(frames, vocab, cameras)
        for name, perceiver in perceivers.items():
            t0 = time.perf_counter()
            scene = perceiver.observe(frames, vocab, robot)
            estimates = {label: scene.estimate(label, noise=False) for label in vocab}
            seconds.append(time.perf_counter() - t0)
            for label, est in estimates.items():
                per = errors.setdefault(label, {})
                if not est.valid:
                    invalid[label] = invalid.get(label, 0) + 1
                    continue
                pos = est.position.cpu().numpy()
                truths = {"": geometry_centre(task.vocabulary[label], 0, floor),
                          "_vs_origin": task.object_pose(label).p[0].cpu().numpy()}
                if len(visible[label]):
                    exact = Scene.from_points({label: visible[label]}, perceiver.cfg)
                    truths["_vs_visible"] = exact.estimate(label, noise=False).position.numpy()
                for suffix, truth in truths.items():
                    per.setdefault(name + suffix, []).append(float(np.linalg.norm(pos - truth)))
                # Where a grasp or place aims: xy (heights get per-task offsets).
                per.setdefault(name + "_xy", []).append(
                    float(np.linalg.norm(pos[:2] - truths[""][:2])))
    env.close()
    out = {}
    for label, per in errors.items():
        out[label] = {k: {"median": round(statistics.median(v), 4), "max": round(max(v), 4)}
                      for k, v in per.items() if v}
        out[label]["invalid"] = invalid.get(label, 0)
    return {"labels": out, "perceive_s": round(statistics.median(seconds), 4)}


def agreement(env_id: str, episodes: int, seed: int, perceiver: Perceiver, check_every: int,
              max_lag: int, overrides: dict) -> dict | None:
    from psl_ms.tasks.oracle import Oracle

    env = gym.make(env_id, obs_mode="state", control_mode="pd_ee_pose", sim_backend="physx_cpu",
                   render_backend="cpu", max_episode_steps=10_000)
    task = env.unwrapped
    if task.oracle is None:
        env.close()
        return None
    checker = StageConditions(overrides)
    counts: dict[str, dict[str, int]] = {}
    events: dict[str, dict[str, Any]] = {}
    state: dict[str, Any] = {}

    def look():
        vocab, robot = label_ids(task)
        frames = capture_cameras(env, perceiver.cfg.cameras)
        return (perceiver.observe(frames, vocab, robot, scene_cloud=False),
                TruthSnapshot.capture(env), RobotState.from_agent(task.agent))

    def begin_stage(k: int):
        state.update(stage=k, start=look(), step=0, first={"vision": None, "sim": None})

    def end_stage(name: str):
        first = state["first"]
        e = events.setdefault(name, {"stages": 0, "sim": 0, "vision": 0, "both": 0, "lags": []})
        e["stages"] += 1
        e["sim"] += first["sim"] is not None
        e["vision"] += first["vision"] is not None
        if first["sim"] is not None and first["vision"] is not None:
            e["both"] += 1
            e["lags"].append(first["vision"] - first["sim"])
        begin_stage(state["stage"] + 1)

    def check():
        plan = state["plan"]
        k = state["stage"]
        if k >= len(plan):
            return
        label, name = plan[k]
        held = held_before(plan, k, task.held_at_start)
        # The task's own thresholds (`stage_params()`), as PSLEnv uses.
        stage = Stage(label, held=held if name == "place" else None,
                      params=task.stage_params(label, name))
        state["step"] += 1
        first = state["first"]
        sim_met = checker.met(name, TruthSnapshot.capture(env), state["start"][1], stage)
        if sim_met and first["sim"] is None:
            first["sim"] = state["step"]
        if state["step"] % check_every == 0:
            now = look()
            vis_met = checker.met(name, now[0], state["start"][0], stage, now[2])
            c = counts.setdefault(name, {"steps": 0, "agree": 0, "sim_met": 0, "vision_met": 0})
            c["steps"] += 1
            c["agree"] += vis_met == sim_met
            c["sim_met"] += sim_met
            c["vision_met"] += vis_met
            if vis_met and first["vision"] is None:
                first["vision"] = state["step"]
        # Next stage once both have triggered, or `max_lag` steps after the first one did.
        triggered = [t for t in first.values() if t is not None]
        if len(triggered) == 2 or (triggered and state["step"] - min(triggered) >= max_lag):
            end_stage(name)

    inner_step, inner_reset = env.step, env.reset

    def step(action):
        out = inner_step(action)
        check()
        return out

    def reset(**kwargs):
        out = inner_reset(**kwargs)
        state["plan"] = oracle.plan_order(task.reference_plan)  # as the oracle goes
        begin_stage(0)
        return out

    # The oracle drives env.reset / env.step: look after each of its steps.
    env.step, env.reset = step, reset
    oracle = Oracle.for_env(env)
    successes = 0
    for i in range(episodes):
        successes += oracle.run(seed=seed + i)["success"]
    env.close()
    total = {k: sum(c[k] for c in counts.values()) for k in ("steps", "agree")}
    return {
        "per_condition": {n: {**c, "rate": round(c["agree"] / max(c["steps"], 1), 4),
                              "triggers": events.get(n)} for n, c in counts.items()},
        "rate": round(total["agree"] / max(total["steps"], 1), 4),
        "oracle_success": successes / episodes,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="all", help="task name(s), comma-separated, or all")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--agreement-episodes", type=int, default=0)
    parser.add_argument("--check-every", type=int, default=1,
                        help="vision checks every k steps in the agreement rollouts")
    parser.add_argument("--max-lag", type=int, default=25,
                        help="steps a stage waits for the other source after one triggered")
    parser.add_argument("--conditions", default="{}",
                        help='JSON overrides of the conditions config, e.g. '
                             '\'{"place": {"xy_box": [0.1, 0.125]}}\'')
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--table-z", type=float, default=0.0,
                        help="table top height: geometry below it is hidden from the cameras")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (1 is fastest on a small shared CPU)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    env_ids = registered_ids() if args.env == "all" else [resolve(n) for n in args.env.split(",")]
    perceivers = {name: Perceiver({"position_estimator": name}) for name in ("mean", "bbox")}
    start = time.perf_counter()
    results: dict[str, Any] = {}
    for env_id in env_ids:
        results[env_id] = accuracy(env_id, args.episodes, args.seed, perceivers, args.table_z)
        if args.agreement_episodes:
            results[env_id]["agreement"] = agreement(
                env_id, args.agreement_episodes, args.seed, Perceiver(), args.check_every,
                args.max_lag, json.loads(args.conditions))
        print(env_id, json.dumps(results[env_id]), flush=True)
    # Worst label per estimator and truth, over the labels the tasks' plans name (what the
    # estimates are used for) and over every label in the scenes.
    summary: dict[str, Any] = {}
    plan_labels = {env_id: {label for label, _ in spec(env_id).plan} for env_id in env_ids}
    for name in perceivers:
        for scope in ("plan", "all"):
            for truth in ("", "_xy", "_vs_visible"):
                rows = [lab[name + truth] for env_id, r in results.items()
                        for label, lab in r["labels"].items()
                        if name + truth in lab and (scope == "all" or
                                                    label in plan_labels[env_id])]
                worst_med = max(row["median"] for row in rows)
                worst_max = max(row["max"] for row in rows)
                summary[f"{name}{truth}_{scope}_labels"] = {
                    "worst_median": worst_med, "worst_max": worst_max,
                    "meets_target": worst_med <= 0.01 and worst_max <= 0.03}
    rates = [r["agreement"]["rate"] for r in results.values() if r.get("agreement")]
    print(json.dumps({"episodes": args.episodes, "envs": results, "summary": summary,
                      "agreement_rate": min(rates) if rates else None,
                      "seconds": round(time.perf_counter() - start, 1)}))


if __name__ == "__main__":
    main()
