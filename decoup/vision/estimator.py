"""Vision in the loop: the two PointNet ensembles turn a fused point cloud into s_o, which replaces the object
part of the policy's state (the paper's ee-v / robot-v). The agent's own part, s_ee, stays proprioception.

The static ensemble (cabinet pose, fully-open poses, travel) runs on the first cloud of an episode, and again on
later ones only until a cloud shows handle points (its anchor is then the handle, not the drawer): those
quantities do not change within an episode, and it halves the per-step cost. The dynamic one runs every step."""

from __future__ import annotations

import time

import torch

from decoup.sim.state import DYNAMIC, LAYOUT, STATIC
from decoup.vision.pointnet import HANDLE


def cloud_tensor(pointcloud: dict) -> torch.Tensor:
    """ManiSkill obs["pointcloud"] (after our sampling) -> the ensembles' input [b, n, 9]: xyz, rgb, masks."""
    return torch.cat([pointcloud["xyz"], pointcloud["rgb"], pointcloud["mask"].float()], dim=-1).float()


class StateEstimator:
    def __init__(self, ensembles: dict):
        self.static, self.dynamic = ensembles["static"], ensembles["dynamic"]
        self.slices = LAYOUT.slices
        self.last: dict[str, torch.Tensor] | None = None
        self.static_est: dict[str, torch.Tensor] | None = None
        self.static_saw_handle = False
        self.infer_s: list[float] = []

    def reset(self) -> None:
        """A new episode: the next cloud estimates the static state again."""
        self.last = self.static_est = None
        self.static_saw_handle = False

    def _predict(self, ens, fields, x) -> dict[str, torch.Tensor]:
        mean, _, _ = ens.predict(x)
        out, i = {}, 0
        for f in fields:
            n = self.slices[f].stop - self.slices[f].start
            out[f] = mean[:, i:i + n]
            i += n
        return out

    @torch.no_grad()
    def observe(self, pointcloud: dict) -> dict[str, torch.Tensor]:
        """Estimate s_o from one cloud; remembered as the current estimate."""
        t0 = time.perf_counter()
        x = cloud_tensor(pointcloud)
        first = self.static_est is None
        handle_seen = bool((x[..., HANDLE] > 0).any(dim=1).all())
        if first or (handle_seen and not self.static_saw_handle):
            self.static_est = self._predict(self.static, STATIC, x)
            self.static_saw_handle = handle_seen
        est = self.static_est | self._predict(self.dynamic, DYNAMIC, x)
        if not first:  # the per-step cost (mostly the dynamic ensemble alone)
            self.infer_s.append(time.perf_counter() - t0)
        self.last = est
        return est

    def substitute(self, state: torch.Tensor) -> torch.Tensor:
        """The state vector [b, 61] with its object slices replaced by the current estimate."""
        out = state.clone()
        for f, v in (self.last or {}).items():
            out[:, self.slices[f]] = v.to(out.dtype)
        return out
