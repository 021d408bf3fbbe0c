"""Vision in the loop: the PointNet ensembles turn a fused point cloud into s_o, which replaces the object part of
the policy's state (the paper's ee-v / robot-v). The agent's own part, s_ee, stays proprioception.

The static ensemble (cabinet pose, fully-open poses, travel) runs on the first cloud of an episode, and again on
later ones only until a cloud shows handle points (its anchor is then the handle, not the drawer): those
quantities do not change within an episode, and it halves the per-step cost. The dynamic ensembles run every
step: the dynamic one, then the handle one (if the artifact has it), whose handle pose replaces the dynamic one's."""

from __future__ import annotations

import time

import torch

from decoup.sim.state import LAYOUT
from decoup.vision.pointnet import HANDLE

STATIC_GROUPS = ("static",)
DYNAMIC_GROUPS = ("dynamic", "handle")  # a later ensemble overrides the fields it shares with an earlier one
SIZES = dict(LAYOUT.fields)


def field_slices(fields) -> dict[str, slice]:
    """Where each named state field sits in a vector that concatenates `fields` in order."""
    out, i = {}, 0
    for f in fields:
        out[f] = slice(i, i + SIZES[f])
        i += SIZES[f]
    return out


def cloud_tensor(pointcloud: dict) -> torch.Tensor:
    """ManiSkill obs["pointcloud"] (after our sampling) -> the ensembles' input [b, n, 9]: xyz, rgb, masks."""
    return torch.cat([pointcloud["xyz"], pointcloud["rgb"], pointcloud["mask"].float()], dim=-1).float()


@torch.no_grad()
def predict_fields(ensembles: dict, groups: tuple[str, ...], x: torch.Tensor) -> dict[str, tuple]:
    """World-frame estimates per state field from the named ensembles present, in order:
    {field: (mean [b, n], spread [b, n], members [M, b, n])}."""
    out = {}
    for name in groups:
        if name not in ensembles:
            continue
        ens = ensembles[name]
        mean, spread, members = ens.predict(x)
        for f, sl in field_slices(ens.fields).items():
            out[f] = (mean[:, sl], spread[:, sl], members[..., sl])
    return out


class StateEstimator:
    def __init__(self, ensembles: dict):
        """Takes the ensembles for inference: they are put in eval mode with BatchNorm folded (in place)."""
        for ens in ensembles.values():
            ens.eval()
            for m in ens.members:
                m.fold_batchnorm()
        self.ensembles = ensembles
        self.slices = LAYOUT.slices
        self.last: dict[str, torch.Tensor] | None = None
        self.static_est: dict[str, torch.Tensor] | None = None
        self.static_saw_handle = False
        self.infer_s: list[float] = []

    def reset(self) -> None:
        """A new episode: the next cloud estimates the static state again."""
        self.last = self.static_est = None
        self.static_saw_handle = False

    def _means(self, groups, x) -> dict[str, torch.Tensor]:
        return {f: v[0] for f, v in predict_fields(self.ensembles, groups, x).items()}

    @torch.no_grad()
    def observe(self, pointcloud: dict) -> dict[str, torch.Tensor]:
        """Estimate s_o from one cloud; remembered as the current estimate."""
        t0 = time.perf_counter()
        x = cloud_tensor(pointcloud)
        first = self.static_est is None
        handle_seen = bool((x[..., HANDLE] > 0).any(dim=1).all())
        if first or (handle_seen and not self.static_saw_handle):
            self.static_est = self._means(STATIC_GROUPS, x)
            self.static_saw_handle = handle_seen
        est = self.static_est | self._means(DYNAMIC_GROUPS, x)
        if not first:  # the per-step cost (the dynamic ensembles alone)
            self.infer_s.append(time.perf_counter() - t0)
        self.last = est
        return est

    def substitute(self, state: torch.Tensor) -> torch.Tensor:
        """The state vector [b, 61] with its object slices replaced by the current estimate."""
        out = state.clone()
        for f, v in (self.last or {}).items():
            out[:, self.slices[f]] = v.to(out.dtype)
        return out
