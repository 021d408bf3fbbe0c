"""The observation encoder and the BC policy of the point-cloud baselines.

Observation: the fused 1200-point cloud (xyz, rgb, three masks: the vision ensembles' PointNet input) and the
robot's proprioception (the `robot_qpos`, `robot_qvel` slices of ROBOT_LAYOUT), normalized by the demonstration
set's mean and std. The robot sees no ground-truth object state: what it knows of the drawer comes from the cloud.
"""

from __future__ import annotations

import torch
from torch import nn

from decoup.sim.state import ROBOT_LAYOUT
from decoup.vision.pointnet import PointNet

PROPRIO = ("robot_qpos", "robot_qvel")
PROPRIO_DIM = sum(n for name, n in ROBOT_LAYOUT.fields if name in PROPRIO)
ACT_DIM = 13


def proprio(robot_state: torch.Tensor) -> torch.Tensor:
    """The policy's proprioception [b, 26] from robot state vectors [b, ROBOT_LAYOUT.dim]."""
    s = ROBOT_LAYOUT.slices
    return torch.cat([robot_state[..., s[f]] for f in PROPRIO], -1)


def mlp(d_in: int, hidden: list[int], d_out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for w in hidden:
        layers += [nn.Linear(d_in, w), nn.ReLU()]
        d_in = w
    return nn.Sequential(*layers, nn.Linear(d_in, d_out))


class Encoder(nn.Module):
    """PointNet features of the cloud beside the normalized proprioception: [b, feature_dim + 26]."""

    def __init__(self, width: list[int], feature_dim: int):
        super().__init__()
        self.pointnet = PointNet(feature_dim, tuple(width), head=())
        self.register_buffer("mean", torch.zeros(PROPRIO_DIM))
        self.register_buffer("std", torch.ones(PROPRIO_DIM))
        self.dim = feature_dim + PROPRIO_DIM

    def forward(self, pts: torch.Tensor, prop: torch.Tensor) -> torch.Tensor:
        return torch.cat([torch.relu(self.pointnet(pts)), (prop - self.mean) / self.std], -1)


class BCPolicy(nn.Module):
    """Behaviour cloning: encoder, MLP, tanh; trained by MSE to the demonstrated normalized action."""

    def __init__(self, width: list[int], feature_dim: int, hidden: list[int]):
        super().__init__()
        self.encoder = Encoder(width, feature_dim)
        self.head = mlp(self.encoder.dim, hidden, ACT_DIM)

    def forward(self, pts: torch.Tensor, prop: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.head(self.encoder(pts, prop)))

    def optimizers(self, lr: float) -> dict[str, torch.optim.Optimizer]:
        return dict(policy=torch.optim.Adam(self.parameters(), lr=lr))

    def update(self, batch: dict, optims: dict) -> dict[str, float]:
        loss = ((self(batch["pts"], batch["prop"]) - batch["action"]) ** 2).mean()
        optims["policy"].zero_grad(set_to_none=True)
        loss.backward()
        optims["policy"].step()
        return dict(loss=loss.item())

    @torch.no_grad()
    def act(self, pts: torch.Tensor, prop: torch.Tensor) -> torch.Tensor:
        return self(pts, prop)
