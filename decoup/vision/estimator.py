"""Vision in the loop: the PointNet ensembles turn a fused point cloud into s_o, which replaces the object part of
the policy's state (the paper's ee-v / robot-v). The agent's own part, s_ee, stays proprioception.

The static ensemble (cabinet pose, fully-open poses, travel) runs on the first cloud of an episode, and again on
later ones only until a cloud shows handle points (its anchor is then the handle, not the drawer): those
quantities do not change within an episode, and it halves the per-step cost. The dynamic ensembles run every
step: the dynamic one, then the handle one (if the artifact has it), whose handle pose replaces the dynamic one's.

Beyond the paper, the fully-open poses are not taken from the static ensemble when the training data shows the
drawers opening along one fixed direction of their link frame (`open_axis`, recorded by train-vision): they are
the current handle and link estimates moved by the remaining travel (travel - opening) along that direction.
Regressed from the whole cloud, far-away poses err by centimetres, while the handle crop is accurate where the
cloud shows handle points (`benchmarks/vision_field_ablation.py` measures what each field costs). With the same
direction, the handle is carried through the clouds that show none of its points (`_track_handle`)."""

from __future__ import annotations

import time

import numpy as np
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


def opening_direction(link_pose: torch.Tensor, open_axis: torch.Tensor) -> torch.Tensor:
    """World direction [b, 3] in which the drawer opens, from its link pose [b, 7] and `open_axis` (link frame)."""
    from mani_skill.utils.geometry.rotation_conversions import quaternion_apply

    q = link_pose[:, 3:]
    return quaternion_apply(q / q.norm(dim=1, keepdim=True), open_axis.expand(len(q), 3))


def derive_open_poses(est: dict[str, torch.Tensor], axis: torch.Tensor) -> dict[str, torch.Tensor]:
    """The fully-open handle and link poses from the current ones: moved by the remaining travel along the
    drawer's opening direction `axis` [b, 3] (world frame), orientations unchanged (a prismatic joint)."""
    to_open = (est["travel"] - est["opening"]).clamp(min=0) * axis
    out = dict(est)
    for open_f, now_f in (("handle_open_pose", "handle_pose"), ("link_open_pose", "link_pose")):
        out[open_f] = torch.cat([est[now_f][:, :3] + to_open, est[now_f][:, 3:]], 1)
    return out


class StateEstimator:
    def __init__(self, ensembles: dict, open_axis=None, open_margin: float = 0.0):
        """Takes the ensembles for inference: they are put in eval mode with BatchNorm folded (in place).
        `open_axis`: the drawers' opening direction in their link frame (None: the static ensemble's open poses).
        `open_margin` (m): the travel is taken to be at least the current opening plus this. No camera sees the
        travel while the drawer is closed (the static ensemble guesses near the training drawers' travel, short on a
        deeper drawer), and a skill told the drawer is fully open stops pulling; so the drawer is assumed to open
        further until the joint limit stops it. While it is closed the estimate stays as it is: adding the margin
        to it from the start shows the skill drawers deeper than any it trained on. The margin was chosen on the
        val cabinets (BENCHMARKS.md, "Defaults checked on val")."""
        for ens in ensembles.values():
            ens.eval()
            for m in ens.members:
                m.fold_batchnorm()
        self.ensembles = ensembles
        self.open_axis = None if open_axis is None else torch.as_tensor(open_axis, dtype=torch.float32)
        self.open_margin = float(open_margin)
        self.slices = LAYOUT.slices
        self.last: dict[str, torch.Tensor] | None = None
        self.static_est: dict[str, torch.Tensor] | None = None
        self.static_saw_handle = False
        self.handle_ref: tuple[torch.Tensor, torch.Tensor] | None = None  # last look, whether any
        self.infer_s: list[float] = []
        # Per step, the estimate against the true state the skill would have seen: handle position (cm), opening
        # (cm, absolute) and travel (cm, estimate - truth). Taken at the first substitute after each observe: the
        # step's own call (the QP's look-ahead starts from the same state and reuses the estimate).
        self.errors: list[tuple[float, float, float]] = []
        self._fresh = False

    def reset(self) -> None:
        """A new episode: the next cloud estimates the static state again."""
        self.last = self.static_est = self.handle_ref = None
        self.static_saw_handle = False

    def episode_errors(self) -> dict[str, float]:
        """An episode's figures, then cleared for the next: the median per-step inference time (ms) and the median
        over its steps of the handle position, opening and travel errors (cm)."""
        err = np.asarray(self.errors, dtype=float).reshape(-1, 3)
        out = dict(vision_infer_ms=float(np.median(self.infer_s) * 1e3) if self.infer_s else float("nan"))
        for k, name in enumerate(("vision_handle_err_cm", "vision_opening_err_cm", "vision_travel_err_cm")):
            out[name] = float(np.median(err[:, k])) if len(err) else float("nan")
        self.infer_s.clear()
        self.errors.clear()
        return out

    def _track_handle(self, est: dict[str, torch.Tensor], seen: torch.Tensor, axis: torch.Tensor) -> None:
        """The handle moves only with the drawer, along its axis. Where a cloud shows no handle point (the hand
        hides it, or the view misses it) the network's handle estimate is ~6 cm off, against ~1 cm where it is
        seen: the handle is then the last one seen, moved by the change in opening since. Before the first look,
        the network's own estimate. seen: [b, 1]; axis: the opening direction [b, 3], world frame."""
        closed = est["handle_pose"][:, :3] - est["opening"] * axis  # where this look puts the closed drawer's handle
        if self.handle_ref is None:
            self.handle_ref = (closed, seen)
        last, have = self.handle_ref
        last, have = torch.where(seen, closed, last), have | seen
        self.handle_ref = (last, have)
        est["handle_pose"] = torch.cat([torch.where(have, last + est["opening"] * axis, est["handle_pose"][:, :3]),
                                        est["handle_pose"][:, 3:]], 1)

    def _means(self, groups, x) -> dict[str, torch.Tensor]:
        return {f: v[0] for f, v in predict_fields(self.ensembles, groups, x).items()}

    @torch.no_grad()
    def observe(self, pointcloud: dict) -> dict[str, torch.Tensor]:
        """Estimate s_o from one cloud; remembered as the current estimate."""
        t0 = time.perf_counter()
        x = cloud_tensor(pointcloud)
        first = self.static_est is None
        seen = (x[..., HANDLE] > 0).any(dim=1, keepdim=True)
        handle_seen = bool(seen.all())
        if first or (handle_seen and not self.static_saw_handle):
            self.static_est = self._means(STATIC_GROUPS, x)
            self.static_saw_handle = handle_seen
        est = self.static_est | self._means(DYNAMIC_GROUPS, x)
        est["travel"] = torch.maximum(est["travel"], est["opening"] + self.open_margin)
        if self.open_axis is not None:
            axis = opening_direction(est["link_pose"], self.open_axis)
            self._track_handle(est, seen, axis)
            est = derive_open_poses(est, axis)
        if not first:  # the per-step cost (the dynamic ensembles and the geometry, not the static ensemble)
            self.infer_s.append(time.perf_counter() - t0)
        self.last = est
        self._fresh = True
        return est

    def substitute(self, state: torch.Tensor) -> torch.Tensor:
        """The state vector [b, 61] with its object slices replaced by the current estimate."""
        out = state.clone()
        for f, v in (self.last or {}).items():
            out[:, self.slices[f]] = v.to(out.dtype)
        if self._fresh and self.last is not None:
            self._fresh = False
            err = (out - state)[0]
            hp, op, tr = (self.slices[f] for f in ("handle_pose", "opening", "travel"))
            self.errors.append((float(err[hp][:3].norm()) * 100, float(err[op].abs().sum()) * 100,
                                float(err[tr].sum()) * 100))
        return out
