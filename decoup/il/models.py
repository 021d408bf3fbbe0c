"""The observation encoder and the BC policy of the point-cloud baselines.

The robot sees no ground-truth object state: what it knows of the drawer comes from its fused 1200-point cloud
(xyz, rgb, three masks: the vision ensembles' PointNet input), beside its own joint positions and velocities and
finger positions. Everything is egocentric (in the mobile base's frame) and anchored like the vision ensembles'
input:

- the cloud is moved into the base frame (x forward, y left; the base's x, y and yaw) and translated to its
  anchor, the centroid of the handle's points (decoup.vision.pointnet.anchor): the PointNet sees local geometry;
- the features: the anchor and both fingers in the base frame, the anchor relative to the fingers' midpoint, the
  lift, arm and finger joint positions, and every joint velocity with the base's expressed in its own frame;
- the action's base velocity (world x, y in the recorded demonstrations and in the robot's controller) is
  learned and produced in the base frame (`to_base_action` / `to_world_action`; both limits are equal, so a
  rotation of the normalized pair is a rotation of the velocity).

In world-frame clouds and actions the policy would have to learn every base pose and cabinet position from 15
cabinets. Features are normalized by the demonstration set's
mean and std (buffers of the encoder, saved with the weights).
"""

from __future__ import annotations

import torch
from torch import nn

from decoup.sim.state import ROBOT_LAYOUT
from decoup.vision.pointnet import DRAWER, HANDLE, ROBOT, PointNet, centered

OBSERVATION = "egocentric-anchored-v1"  # recorded in il-policy artifacts: what the networks' inputs mean
ACT_DIM = 13
FEATURE_DIM = 3 + 6 + 3 + 10 + 13  # anchor, fingers, anchor - fingers, qpos without the base pose, qvel


def base_pose(robot_state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(xy [b, 2], yaw [b]) of the mobile base from robot state vectors [b, ROBOT_LAYOUT.dim]."""
    q = robot_state[..., ROBOT_LAYOUT.slices["robot_qpos"]]
    return q[..., :2], q[..., 2]


def rotate_xy(v: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotate the first two components of v [b, ..., >=2] by angle [b] about z."""
    c, s = torch.cos(angle), torch.sin(angle)
    shape = (-1,) + (1,) * (v.dim() - 2)
    c, s = c.reshape(shape), s.reshape(shape)
    x, y = v[..., 0], v[..., 1]
    return torch.cat([torch.stack([c * x - s * y, s * x + c * y], -1), v[..., 2:]], -1)


def to_base_frame(p: torch.Tensor, xy: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """World positions p [b, n, 3] -> the base frame (its origin at the base's x, y; heights stay)."""
    shifted = torch.cat([p[..., :2] - xy[:, None], p[..., 2:]], -1)
    return rotate_xy(shifted, -yaw)


def observe(pts: torch.Tensor, robot_state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """World cloud [b, n, 9] and robot state [b, ROBOT_LAYOUT.dim] -> (anchored base-frame cloud [b, n, 9],
    features [b, FEATURE_DIM])."""
    s = ROBOT_LAYOUT.slices
    xy, yaw = base_pose(robot_state)
    local = torch.cat([to_base_frame(pts[..., :3], xy, yaw), pts[..., 3:]], -1)
    cloud, a = centered(local)
    fingers = to_base_frame(robot_state[..., s["finger_pos"]].reshape(-1, 2, 3), xy, yaw)
    qvel = robot_state[..., s["robot_qvel"]]
    qvel = torch.cat([rotate_xy(qvel[..., :2], -yaw), qvel[..., 2:]], -1)
    feat = torch.cat([a, fingers.flatten(1), a - fingers.mean(1), robot_state[..., s["robot_qpos"]][..., 3:], qvel], -1)
    return cloud, feat


def to_base_action(action: torch.Tensor, robot_state: torch.Tensor) -> torch.Tensor:
    """A demonstrated action (world-frame base velocity) -> the policy's (base-frame), clipped to [-1, 1]."""
    return rotate_xy(action, -base_pose(robot_state)[1]).clamp(-1, 1)


def to_world_action(action: torch.Tensor, robot_state: torch.Tensor) -> torch.Tensor:
    """The policy's action (base-frame base velocity) -> the controller's (world frame), clipped to [-1, 1]."""
    return rotate_xy(action, base_pose(robot_state)[1]).clamp(-1, 1)


def mlp(d_in: int, hidden: list[int], d_out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for w in hidden:
        layers += [nn.Linear(d_in, w), nn.ReLU()]
        d_in = w
    return nn.Sequential(*layers, nn.Linear(d_in, d_out))


class Encoder(nn.Module):
    """PointNet features of the anchored cloud beside the normalized features: [b, feature_dim + FEATURE_DIM].

    `pointnet_transformer` is the paper's baselines' encoder (ManiSkill-Learn's PointNet + Transformer): one token
    per part of the cloud (the handle's points, the drawer's, the robot's, the rest), each the max over its points of
    one shared per-point PointNet, and a token of the normalized features; two Transformer layers attend over the
    tokens (a part with no point seen is left out), and their max is the cloud's feature."""

    PARTS = 4

    def __init__(self, width: list[int], feature_dim: int, kind: str = "pointnet", heads: int = 4, layers: int = 2):
        """kind: il.encoder."""
        super().__init__()
        self.kind = kind
        self.pointnet = PointNet(feature_dim, tuple(width), head=())
        self.register_buffer("mean", torch.zeros(FEATURE_DIM))
        self.register_buffer("std", torch.ones(FEATURE_DIM))
        self.dim = feature_dim + FEATURE_DIM
        if kind == "pointnet_transformer":
            self.feature_token = nn.Linear(FEATURE_DIM, feature_dim)
            self.part_embedding = nn.Parameter(torch.zeros(self.PARTS + 1, feature_dim))
            layer = nn.TransformerEncoderLayer(feature_dim, heads, 2 * feature_dim, dropout=0.0, batch_first=True)
            self.transformer = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)

    def forward(self, pts: torch.Tensor, feat: torch.Tensor) -> torch.Tensor:
        feat = (feat - self.mean) / self.std
        if self.kind == "pointnet":
            return torch.cat([torch.relu(self.pointnet(pts)), feat], -1)
        return torch.cat([self._attended(pts, feat), feat], -1)

    def _attended(self, pts: torch.Tensor, feat: torch.Tensor) -> torch.Tensor:
        handle, drawer, robot = (pts[..., c] > 0.5 for c in (HANDLE, DRAWER, ROBOT))
        drawer = drawer & ~handle
        parts = torch.stack([handle, drawer, robot, ~(handle | drawer | robot)], 1)  # [b, parts, n]
        per_point = self.pointnet.per_point(pts)  # [b, n, d]
        pooled = per_point[:, None].masked_fill(~parts[..., None], float("-inf")).max(dim=2).values
        seen = parts.any(-1)  # [b, parts]
        tokens = self.pointnet.head(torch.where(seen[..., None], pooled, torch.zeros_like(pooled)))
        tokens = torch.cat([tokens, self.feature_token(feat)[:, None]], 1) + self.part_embedding
        left_out = torch.cat([~seen, torch.zeros_like(seen[:, :1])], 1)
        out = self.transformer(tokens, src_key_padding_mask=left_out)
        return out.masked_fill(left_out[..., None], float("-inf")).max(dim=1).values


class BCPolicy(nn.Module):
    """Behaviour cloning: encoder, MLP, tanh; trained by MSE to the demonstrated normalized action."""

    def __init__(self, width: list[int], feature_dim: int, hidden: list[int], encoder: str = "pointnet"):
        super().__init__()
        self.encoder = Encoder(width, feature_dim, encoder)
        self.head = mlp(self.encoder.dim, hidden, ACT_DIM)

    def forward(self, pts: torch.Tensor, feat: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.head(self.encoder(pts, feat)))

    def encoders(self) -> list[Encoder]:
        return [self.encoder]

    def optimizers(self, lr: float) -> dict[str, torch.optim.Optimizer]:
        return dict(policy=torch.optim.Adam(self.parameters(), lr=lr))

    def update(self, batch: dict, optims: dict) -> dict[str, float]:
        loss = ((self(batch["pts"], batch["feat"]) - batch["action"]) ** 2).mean()
        optims["policy"].zero_grad(set_to_none=True)
        loss.backward()
        optims["policy"].step()
        return dict(loss=loss.item())

    @torch.no_grad()
    def act(self, pts: torch.Tensor, feat: torch.Tensor) -> torch.Tensor:
        return self(pts, feat)
