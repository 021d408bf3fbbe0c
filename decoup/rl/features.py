"""Relative features in front of the SAC networks (on by default: `rl.relative_features`).

The state layout gives the handle and the fingers in world coordinates; a grasp needs their differences to
about a centimetre, which an MLP has to learn to compute from inputs that vary by metres across episodes.
ManiSkill 3's own state observations include such vectors (tcp_to_handle_pos) for this reason. The layer below
appends them, in decimetres so that they are O(1) near the handle; it has no parameters, so the policy's input
stays the state vector of the layout it records.
"""

from __future__ import annotations

import torch
from torch import nn

from decoup.sim.state import layout_of

SCALE = 10.0  # m -> dm
EXTRA = 15  # five 3-vectors


class RelativeFeatures(nn.Module):
    def __init__(self, obs_dim: int):
        super().__init__()
        s = layout_of(obs_dim).slices
        self.handle, self.handle_open, self.fingers = s["handle_pose"].start, s["handle_open_pose"].start, \
            s["finger_pos"].start
        self.out_dim = obs_dim + EXTRA

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = x[..., self.handle:self.handle + 3]
        f1, f2 = x[..., self.fingers:self.fingers + 3], x[..., self.fingers + 3:self.fingers + 6]
        h_open = x[..., self.handle_open:self.handle_open + 3]
        rel = torch.cat([h - f1, h - f2, h - (f1 + f2) / 2, f1 - f2, h_open - h], dim=-1)
        return torch.cat([x, rel * SCALE], dim=-1)


class QNet(nn.Module):
    """Q(observation, action) with the relative features of the observation."""

    def __init__(self, features: RelativeFeatures, mlp: nn.Module):
        super().__init__()
        self.features, self.mlp = features, mlp

    def forward(self, action: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        return self.mlp(torch.cat([action, self.features(observation)], dim=-1))
