"""PointNet ensembles that estimate object state from a masked point cloud (the paper's state estimator).

Input per point: xyz, rgb, three masks (handle, drawer, robot) = 9 channels, 1200 points. A shared per-point MLP,
max pooling, and an MLP head; M members with independent initializations (and batch orders) per ensemble.
Targets are normalized by the training set's mean and std; the loss is L2.
"""

from __future__ import annotations

import torch
from torch import nn

IN_CHANNELS = 9


class PointNet(nn.Module):
    def __init__(self, out_dim: int, width: tuple[int, ...] = (64, 128, 256), head: tuple[int, ...] = (256, 128)):
        super().__init__()
        layers, d = [], IN_CHANNELS
        for w in width:
            layers += [nn.Conv1d(d, w, 1), nn.BatchNorm1d(w), nn.ReLU()]
            d = w
        self.point_mlp = nn.Sequential(*layers)
        hl = []
        for w in head:
            hl += [nn.Linear(d, w), nn.ReLU()]
            d = w
        self.head = nn.Sequential(*hl, nn.Linear(d, out_dim))

    def forward(self, pts: torch.Tensor) -> torch.Tensor:
        """pts [b, n, 9] -> [b, out_dim]"""
        feat = self.point_mlp(pts.transpose(1, 2)).max(dim=2).values
        return self.head(feat)


class Ensemble(nn.Module):
    """M PointNets predicting the same normalized targets; `forward` returns [M, b, out]."""

    def __init__(self, members: int, out_dim: int, width=(64, 128, 256), head=(256, 128)):
        super().__init__()
        self.members = nn.ModuleList([PointNet(out_dim, width, head) for _ in range(members)])
        self.register_buffer("mean", torch.zeros(out_dim))
        self.register_buffer("std", torch.ones(out_dim))

    def forward(self, pts: torch.Tensor) -> torch.Tensor:
        return torch.stack([m(pts) for m in self.members])

    @torch.no_grad()
    def predict(self, pts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Denormalized (ensemble mean [b, out], spread = std over members [b, out], members [M, b, out])."""
        self.eval()
        y = self(pts) * self.std + self.mean
        return y.mean(0), y.std(0) if y.shape[0] > 1 else torch.zeros_like(y[0]), y
