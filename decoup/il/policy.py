"""The il-policy artifact (BC-robot, BCQ-robot): build its network, load it by id, path or `latest` with its state
layout and point count checked, and act on the mobile Panda's own observation in `decoup eval`."""

from __future__ import annotations

import torch
from torch import nn

from decoup.artifacts import IL_POLICY, ArtifactStore
from decoup.il.bcq import BCQ
from decoup.il.models import OBSERVATION, BCPolicy, observe, to_world_action
from decoup.sim.pointcloud import N_POINTS
from decoup.sim.state import ROBOT_LAYOUT
from decoup.vision.estimator import cloud_tensor
from decoup.vision.pointnet import strided

KIND = IL_POLICY
# 2: egocentric, anchored observations and base-frame base actions (decoup/il/models.py); 3: BCQ's two encoders and
# shifted reward (decoup/il/bcq.py)
SCHEMA_VERSION = 3
FILE = "il_policy.pt"
BCQ_KEYS = ("gamma", "tau", "phi", "lmbda", "samples", "act_samples", "reward_shift")


def spec(il_cfg) -> dict:
    """What rebuilds the network: the algorithm and its sizes (plain values, saved in the artifact)."""
    return dict(algo=il_cfg.algo, width=list(il_cfg.width), feature_dim=il_cfg.feature_dim, hidden=list(il_cfg.hidden),
                points=il_cfg.points, encoder=il_cfg.encoder,
                **({k: il_cfg[k] for k in BCQ_KEYS} if il_cfg.algo == "bcq" else {}))


def build(s: dict) -> nn.Module:
    encoder = s.get("encoder", "pointnet")  # artifacts from before the choice: PointNet
    if s["algo"] == "bc":
        return BCPolicy(s["width"], s["feature_dim"], s["hidden"], encoder)
    return BCQ(s["width"], s["feature_dim"], s["hidden"], **{k: s[k] for k in BCQ_KEYS}, encoder=encoder)


class ILPolicy:
    def __init__(self, art_id: str, payload: dict, device: str = "cpu"):
        self.id, self.algo, self.points = art_id, payload["spec"]["algo"], payload["spec"]["points"]
        self.model = build(payload["spec"]).to(device)
        self.model.load_state_dict(payload["state_dict"])
        self.model.eval()
        self.device = device

    def act(self, pointcloud: dict, robot_state: torch.Tensor) -> torch.Tensor:
        """The 13-D normalized robot action [b, 13] (world-frame base velocity, as the controller takes it) from a
        sampled cloud and robot state vectors [b, 75]; the networks see every k-th of the anchored cloud's points
        (about `points`; training drew random subsets of that size)."""
        state = robot_state.float()
        pts, feat = observe(cloud_tensor(pointcloud), state)
        act = self.model.act(strided(pts, self.points).to(self.device), feat.to(self.device)).cpu()
        return to_world_action(act, state)


def load(store: ArtifactStore, ref: str = "latest", device: str = "cpu") -> ILPolicy:
    art = store.resolve(KIND, ref, schema_version=SCHEMA_VERSION,
                        expect={"state_layout": ROBOT_LAYOUT.version, "points": N_POINTS, "observation": OBSERVATION})
    return ILPolicy(art.id, art.torch_load(FILE), device)


class ILDriver:
    """An il-policy driving the robot directly in `decoup eval` (the robot env observes point clouds)."""

    def __init__(self, policy: ILPolicy):
        self.policy = policy

    def act(self, env, obs) -> torch.Tensor:
        return self.policy.act(obs["pointcloud"], obs["extra"]["state"])

    def reset(self) -> None:
        pass
