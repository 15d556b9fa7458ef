"""Shared geometry for the robosuite tasks.

Robosuite measures its arena from the table centre with the Panda's base 0.56 m behind it
(`-0.16 - table_length / 2` for its 0.8 m table); ManiSkill's table scene puts the base at
x = -0.615 with the table top at z = 0. Every robosuite (x, y) is shifted by `ROBOSUITE_DX` so the
objects keep their distance to the robot, and heights are measured from the table top.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

ROBOSUITE_DX = -0.615 - (-0.56)


def from_robosuite(x: float, y: float) -> tuple[float, float]:
    return x + ROBOSUITE_DX, y


def staged_reach(tcp_to_target: torch.Tensor, mult: float = 0.1) -> torch.Tensor:
    """robosuite's reaching term: `(1 - tanh(10 d)) * mult`."""
    return (1 - torch.tanh(10 * tcp_to_target)) * mult


def staged_progress(reach_d: torch.Tensor, grasped: torch.Tensor, lift_d: torch.Tensor,
                    hover: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor:
    """robosuite's staged reward over the objects still to place, (K, B) per object with inf
    distances and False where an object is done: reach (up to 0.1), grasp (0.35), lift
    (0.35–0.5), hover (`hover(r_lift)`, the task's); their max, 0 when no object is left."""
    any_active = torch.isfinite(reach_d).any(dim=0)
    r_reach = staged_reach(reach_d.min(dim=0).values)
    r_grasp = grasped.any(dim=0).float() * 0.35
    r_lift = torch.where(r_grasp > 0, 0.35 + (1 - torch.tanh(
        15 * lift_d.min(dim=0).values)) * 0.15, torch.zeros_like(r_grasp))
    staged = torch.stack([r_reach, r_grasp, r_lift, hover(r_lift)]).max(dim=0).values
    return torch.where(any_active, staged, torch.zeros_like(staged))
