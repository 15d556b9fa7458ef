"""A scene point cloud sampled from the simulator's collision shapes (privileged).

For tests and benchmarks of the planner on its own, and as a perception-free option: the same
kind of cloud the cameras give (world frame, robot left out), but complete and noise-free.
"""

from __future__ import annotations

import numpy as np
import sapien.physx as physx
import trimesh
from mani_skill.utils.geometry.trimesh_utils import merge_meshes

WORKSPACE = ((-0.8, 0.8), (-0.8, 0.8), (-0.02, 1.2))
_Z_TO_X = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0])
"""trimesh builds cylinders and capsules along z, PhysX along x."""


def get_component_mesh(component, to_world_frame: bool = True) -> trimesh.Trimesh | None:
    """The component's collision shapes as one mesh (world frame): ManiSkill's
    `trimesh_utils.get_component_mesh`, with PhysX's cylinders and capsules along their own
    axis, x (ManiSkill's leaves trimesh's z: a standing cylinder would lie on its side)."""
    meshes = []
    for geom in component.get_collision_shapes():
        if isinstance(geom, physx.PhysxCollisionShapeBox):
            mesh = trimesh.creation.box(extents=2 * geom.half_size)
        elif isinstance(geom, physx.PhysxCollisionShapeCapsule):
            mesh = trimesh.creation.capsule(height=2 * geom.half_length, radius=geom.radius)
            mesh.apply_transform(_Z_TO_X)
        elif isinstance(geom, physx.PhysxCollisionShapeCylinder):
            mesh = trimesh.creation.cylinder(radius=geom.radius, height=2 * geom.half_length)
            mesh.apply_transform(_Z_TO_X)
        elif isinstance(geom, physx.PhysxCollisionShapeSphere):
            mesh = trimesh.creation.icosphere(radius=geom.radius)
        elif isinstance(geom, (physx.PhysxCollisionShapeConvexMesh,
                               physx.PhysxCollisionShapeTriangleMesh)):
            mesh = trimesh.Trimesh(vertices=geom.vertices * geom.scale,
                                   faces=geom.get_triangles())
        else:  # planes: the ground, never an obstacle the arm reaches
            continue
        mesh.apply_transform(geom.get_local_pose().to_transformation_matrix())
        meshes.append(mesh)
    mesh = merge_meshes(meshes)
    if mesh is not None and to_world_frame:
        mesh.apply_transform(component.pose.to_transformation_matrix())
    return mesh


def _entities(obj):
    return [getattr(o, "entity", o) for o in getattr(obj, "_objs", [obj])]


def sim_scene_points(env, exclude=(), spacing: float = 0.0075, workspace=WORKSPACE,
                     seed: int = 0) -> np.ndarray:
    """(N, 3) world points on every actor and non-robot link surface of env 0, cropped to the
    workspace; `exclude` lists actors/links to leave out (e.g. the target being grasped)."""
    base = env.unwrapped
    skip = {int(e.per_scene_id) for obj in exclude for e in _entities(obj)}
    skip |= {int(e.per_scene_id) for link in base.agent.robot.links for e in _entities(link)}
    bodies = list(base.scene.actors.values())
    for art in base.scene.articulations.values():
        if art is not base.agent.robot:
            bodies.extend(art.links)
    lo, hi = np.array(workspace, dtype=np.float64).T
    out = []
    for body in bodies:
        obj = body._objs[0]
        entity = getattr(obj, "entity", obj)
        if int(entity.per_scene_id) in skip:
            continue
        component = obj if isinstance(obj, physx.PhysxRigidBaseComponent) \
            else entity.find_component_by_type(physx.PhysxRigidBaseComponent)
        if component is None:
            continue
        mesh = get_component_mesh(component, to_world_frame=True)
        if mesh is None or len(mesh.faces) == 0:
            continue
        # clip huge shapes (the table) to the workspace before sampling
        area = _area_in_box(mesh, lo, hi)
        if area <= 0:
            continue
        n = int(min(400_000, max(50, area / spacing**2)))
        pts, _ = trimesh.sample.sample_surface_even(mesh, n, seed=seed) if mesh.area <= 2 * area \
            else trimesh.sample.sample_surface(mesh, int(n * mesh.area / area), seed=seed)
        pts = np.concatenate([pts, mesh.vertices])
        out.append(pts[np.all((pts >= lo) & (pts <= hi), axis=1)])
    return np.concatenate(out) if out else np.zeros((0, 3))


def _area_in_box(mesh: trimesh.Trimesh, lo: np.ndarray, hi: np.ndarray) -> float:
    centers = mesh.triangles_center
    inside = np.all((centers >= lo) & (centers <= hi), axis=1)
    return float(mesh.area_faces[inside].sum())
