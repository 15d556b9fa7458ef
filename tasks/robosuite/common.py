"""Shared geometry for the robosuite tasks.

Robosuite measures its arena from the table centre with the Panda's base 0.56 m behind it
(`-0.16 - table_length / 2` for its 0.8 m table); ManiSkill's table scene puts the base at
x = -0.615 with the table top at z = 0. Every robosuite (x, y) is shifted by `ROBOSUITE_DX` so the
objects keep their distance to the robot, and heights are measured from the table top.
"""

from __future__ import annotations

import torch

ROBOSUITE_DX = -0.615 - (-0.56)


def from_robosuite(x: float, y: float) -> tuple[float, float]:
    return x + ROBOSUITE_DX, y


def staged_reach(tcp_to_target: torch.Tensor, mult: float = 0.1) -> torch.Tensor:
    """robosuite's reaching term: `(1 - tanh(10 d)) * mult`."""
    return (1 - torch.tanh(10 * tcp_to_target)) * mult
