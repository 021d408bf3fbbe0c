"""PointNet ensembles that estimate object state from a masked point cloud (the paper's state estimator).

Input per point: xyz, rgb, three masks (handle, drawer, robot) = 9 channels, 1200 points. A shared per-point MLP,
max pooling, and an MLP head; M members with independent initializations (and batch orders) per ensemble.
Targets are normalized by the training set's mean and std; the loss is L2.

Beyond the paper: every cloud is translated so that its anchor (the centroid of the handle's points, or of the
drawer's where the handle is not seen, or of all non-robot points) is the origin, and positions are predicted
relative to it. The network then learns a small residual instead of world coordinates. An ensemble
with `crop=k` sees only the k points nearest the anchor (the handle ensemble): local geometry, which generalizes
to unseen handles better than the whole cabinet, which the network memorizes. The other (global) ensembles see
`points` of the cloud's points: a random subset per training batch, every k-th point at inference (the cloud is
sampled in random order within its mask tiers, so a stride keeps the tiers' shares), which halves their cost.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

IN_CHANNELS = 9
HANDLE, DRAWER, ROBOT = 6, 7, 8  # mask channels


def anchor(pts: torch.Tensor) -> torch.Tensor:
    """[b, n, 9] -> [b, 3]: centroid of the handle's points; of the drawer's where no handle point is seen; of
    every non-robot point where neither is (and of all points if even those are missing)."""
    w = torch.ones_like(pts[..., :1])
    for weights in (1 - pts[..., ROBOT:ROBOT + 1], pts[..., DRAWER:DRAWER + 1], pts[..., HANDLE:HANDLE + 1]):
        w = torch.where(weights.sum(1, keepdim=True) > 0, weights, w)
    return (pts[..., :3] * w).sum(1) / w.sum(1)


def centered(pts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The cloud translated so its anchor is the origin, and the anchor."""
    a = anchor(pts)
    out = pts.clone()
    out[..., :3] -= a[:, None]
    return out, a


def nearest(x: torch.Tensor, k: int) -> torch.Tensor:
    """An anchored cloud [b, n, 9] -> its k points nearest the origin (the anchor) [b, k, 9]."""
    if not 0 < k < x.shape[1]:
        return x
    idx = x[..., :3].norm(dim=-1).topk(k, dim=1, largest=False).indices
    return torch.gather(x, 1, idx[..., None].expand(-1, -1, x.shape[-1]))


def strided(x: torch.Tensor, points: int) -> torch.Tensor:
    """[b, n, 9] -> every k-th point, k = n // points, so that about `points` remain (0 or >= n: all)."""
    if not 0 < points < x.shape[1]:
        return x
    return x[:, ::x.shape[1] // points]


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

    def fold_batchnorm(self) -> None:
        """Inference only: every Conv1d + BatchNorm1d pair becomes one Conv1d computing the same eval-mode function
        (one op less per layer)."""
        mods, out, i = list(self.point_mlp), [], 0
        while i < len(mods):
            if isinstance(mods[i], nn.Conv1d) and i + 1 < len(mods) and isinstance(mods[i + 1], nn.BatchNorm1d):
                out.append(fuse_conv_bn_eval(mods[i], mods[i + 1]))
                i += 2
            else:
                out.append(mods[i])
                i += 1
        self.point_mlp = nn.Sequential(*out)

    def forward(self, pts: torch.Tensor) -> torch.Tensor:
        """pts [b, n, 9] -> [b, out_dim]. The per-point layers run on the points as rows ([b * n, channels]): the
        same function as the Conv1d layers on [b, channels, n], about 1.15x faster to train on a CPU (one matrix
        product a layer, no strided copies); the parameters stay the Conv1d's, so every artifact loads."""
        return self.head(self.per_point(pts).max(dim=1).values)

    def per_point(self, pts: torch.Tensor) -> torch.Tensor:
        """pts [b, n, 9] -> every point's features [b, n, width[-1]], before the pooling."""
        b, n, _ = pts.shape
        x = pts.reshape(b * n, -1)
        for layer in self.point_mlp:
            x = F.linear(x, layer.weight[..., 0], layer.bias) if isinstance(layer, nn.Conv1d) else layer(x)
        return x.view(b, n, -1)


class Ensemble(nn.Module):
    """M PointNets predicting the same normalized targets; `forward` takes an anchored (and cropped) cloud and
    returns [M, b, out]. `positions` are the start indices of the xyz triplets in the targets: those are predicted
    relative to the cloud's anchor (`relative` for training targets, added back in `predict`). `fields` names the
    state-layout fields the targets concatenate; `crop` > 0: the members see the `crop` points nearest the anchor;
otherwise `points` > 0: they see every k-th point (`strided`)."""

    def __init__(self, members: int, out_dim: int, width=(64, 128, 256), head=(256, 128),
                 positions: tuple[int, ...] = (), fields: tuple[str, ...] = (), crop: int = 0, points: int = 0):
        super().__init__()
        self.members = nn.ModuleList([PointNet(out_dim, width, head) for _ in range(members)])
        self.positions, self.fields, self.crop = tuple(positions), tuple(fields), int(crop)
        self.points = 0 if self.crop else int(points)
        self.register_buffer("mean", torch.zeros(out_dim))
        self.register_buffer("std", torch.ones(out_dim))

    def forward(self, pts: torch.Tensor) -> torch.Tensor:
        return torch.stack([m(pts) for m in self.members])

    def view(self, x: torch.Tensor) -> torch.Tensor:
        """An anchored cloud -> the points the members see at inference."""
        return nearest(x, self.crop) if self.crop else strided(x, self.points)

    def _shift(self, y: torch.Tensor, a: torch.Tensor, sign: float) -> torch.Tensor:
        """y [..., b, out] with `sign * a` [b, 3] added to every position triplet."""
        y = y.clone()
        for i in self.positions:
            y[..., i:i + 3] += sign * a
        return y

    def relative(self, y: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """World-frame targets [b, out] -> the network's targets, given the clouds' anchors [b, 3]."""
        return self._shift(y, a, -1.0)

    @torch.no_grad()
    def predict(self, pts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """World-frame estimates from raw clouds: (ensemble mean [b, out], spread = std over members [b, out],
        members [M, b, out])."""
        self.eval()
        x, a = centered(pts)
        y = self._shift(self(self.view(x)) * self.std + self.mean, a, 1.0)
        return y.mean(0), y.std(0) if y.shape[0] > 1 else torch.zeros_like(y[0]), y
