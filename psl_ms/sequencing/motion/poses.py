"""The one builder of TCP target poses in psl_ms, top-down and horizontal (the tasks' oracles
keep their own copy in `tasks/oracle.py`: tasks do not import the pipeline).

A top-down TCP points straight down (TCP z = world −z) with the fingers closing along a world
yaw (TCP y = (cos yaw, sin yaw, 0)): the rotation Rz(yaw + π/2)·Rx(π). At closing yaw 0 this is
the Panda's TCP at the table scene's rest pose (joint 7 at −π/4).
"""

from __future__ import annotations

import math

import numpy as np
import sapien
import torch


def top_down_quaternion(closing_yaw):
    """wxyz TCP orientations (..., 4) for closing yaws (...,), a tensor or an array/float (then a
    numpy array), in closed form (a reset builds one; the general matrix-to-quaternion
    conversion cost more than the IK)."""
    if isinstance(closing_yaw, torch.Tensor):
        half = (closing_yaw + math.pi / 2) / 2
        zero = torch.zeros_like(half)
        return torch.stack([zero, torch.cos(half), torch.sin(half), zero], -1)
    half = (np.asarray(closing_yaw, dtype=np.float64) + math.pi / 2) / 2
    zero = np.zeros_like(half)
    return np.stack([zero, np.cos(half), np.sin(half), zero], -1)


def horizontal_quaternion(approach_yaw: torch.Tensor, vertical: bool = False) -> torch.Tensor:
    """wxyz TCP orientations (..., 4) pointing horizontally along `approach_yaw` (TCP z =
    (cos a, sin a, 0)) with the fingers closing horizontally across it (TCP y = (−sin a, cos a,
    0)): Rz(a)·Ry(π/2), the oracles' front grasp of a vertical bar. `vertical`: the fingers
    close downwards instead (TCP y = world −z), a quarter turn about the TCP's z: the front
    grasp of a horizontal bar (the Door's lever)."""
    half = approach_yaw / 2
    c, s = torch.cos(half) * math.sqrt(0.5), torch.sin(half) * math.sqrt(0.5)
    if vertical:  # Rz(a)·Ry(π/2)·Rz(−π/2)
        c, s = c * math.sqrt(0.5), s * math.sqrt(0.5)
        return torch.stack([c + s, -c - s, c - s, s - c], -1)
    return torch.stack([c, -s, c, s], -1)


def tcp_z_axis(quaternion: np.ndarray) -> np.ndarray:
    """The world direction a wxyz TCP orientation points along (its z axis)."""
    w, x, y, z = np.asarray(quaternion, dtype=np.float64)
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def top_down_pose(position, closing_yaw: float) -> np.ndarray:
    """(4, 4) top-down TCP pose at `position`, fingers closing along `closing_yaw`: the same
    rotation as `top_down_quaternion`, as a matrix."""
    w, x, y, z = top_down_quaternion(float(closing_yaw))
    pose = np.eye(4)
    pose[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    pose[:3, 3] = np.asarray(position, dtype=np.float64).reshape(3)
    return pose


def pose_to_matrix(pose) -> np.ndarray:
    """(4, 4) from a sapien/ManiSkill pose, a 7-vector (p, wxyz) or a matrix."""
    if hasattr(pose, "raw_pose"):
        pose = pose.raw_pose
    if hasattr(pose, "to_transformation_matrix"):
        return np.asarray(pose.to_transformation_matrix(), dtype=np.float64)
    arr = np.asarray(pose.detach().cpu() if hasattr(pose, "detach") else pose, dtype=np.float64)
    if arr.shape[-2:] == (4, 4):
        return arr.reshape(-1, 4, 4)[0]
    arr = arr.reshape(-1, 7)[0]
    return sapien.Pose(arr[:3], arr[3:]).to_transformation_matrix()
