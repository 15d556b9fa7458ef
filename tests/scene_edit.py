"""Putting an actor where a test wants it, at rest: how the task tests set up a success check."""

import torch
from mani_skill.utils.structs.pose import Pose


def place(actor, xyz, q=None) -> None:
    """Set one env's actor to position `xyz` (and quaternion `q`, wxyz), with no velocity."""
    xyz = torch.as_tensor(xyz, dtype=torch.float32).reshape(1, 3)
    actor.set_pose(Pose.create_from_pq(xyz, None if q is None else q.reshape(1, 4)))
    actor.set_linear_velocity(torch.zeros((1, 3)))
    actor.set_angular_velocity(torch.zeros((1, 3)))
