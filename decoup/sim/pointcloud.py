"""Fused body-camera point clouds with task masks, downsampled to 1200 points the ManiSkill-Learn way.

ManiSkill's `pointcloud` observation fuses the cameras in the world frame with per-point entity ids. Here each
point gets three masks (target handle, target drawer incl. its handle, robot) and the cloud is sampled to
`N_POINTS`: up to `PER_MASK` points from each mask first, then masked points up to `MASKED_TOTAL`, then the
rest. Sampling is batched (no per-env loop) and deterministic for a torch generator.
"""

from __future__ import annotations

import torch

N_POINTS, PER_MASK, MASKED_TOTAL = 1200, 50, 800
MASK_NAMES = ("handle", "drawer", "robot")


def _rank_within(key: torch.Tensor) -> torch.Tensor:
    """Rank of every entry along dim 1 when sorted ascending."""
    order = key.argsort(dim=1)
    rank = torch.empty_like(order)
    rank.scatter_(1, order, torch.arange(key.shape[1], device=key.device).expand_as(order))
    return rank


def sample_indices(masks: torch.Tensor, valid: torch.Tensor, generator: torch.Generator | None = None,
                   n: int = N_POINTS, per_mask: int = PER_MASK, masked_total: int = MASKED_TOTAL) -> torch.Tensor:
    """Indices [b, n] into N points, given masks [b, N, m] and valid [b, N] (bool).

    Tiers: 0 = among the first `per_mask` (random order) of some mask; 1 = other masked points while the
    masked total stays <= `masked_total`; 2 = the rest; 3 = invalid. The first n by (tier, random) are taken;
    when fewer than n points are valid, valid ones repeat.
    """
    b, N, _ = masks.shape
    score = torch.rand((b, N), generator=generator, device=masks.device)
    masks = masks & valid[..., None]
    inf = torch.tensor(float("inf"), device=masks.device)
    tier0 = torch.zeros((b, N), dtype=torch.bool, device=masks.device)
    for k in range(masks.shape[2]):
        rank = _rank_within(torch.where(masks[..., k], score, inf))
        tier0 |= masks[..., k] & (rank < per_mask)
    any_mask = masks.any(dim=2)
    tier1_key = torch.where(any_mask & ~tier0, score, inf)
    room = (masked_total - tier0.sum(dim=1, keepdim=True)).clamp(min=0)
    tier1 = (any_mask & ~tier0) & (_rank_within(tier1_key) < room)
    tier = torch.full((b, N), 2.0, device=masks.device)
    tier = torch.where(tier1, 1.0, tier)
    tier = torch.where(tier0, 0.0, tier)
    tier = torch.where(valid, tier, 3.0)
    idx = (tier + score).argsort(dim=1)[:, :n]
    n_valid = valid.sum(dim=1, keepdim=True).clamp(min=1)
    pos = torch.arange(n, device=masks.device).expand(b, n)
    # Where too few points are valid, wrap around the valid prefix.
    return torch.gather(idx, 1, torch.where(pos < n_valid, pos, pos % n_valid))


def task_masks(seg: torch.Tensor, handle_ids: torch.Tensor, drawer_ids: torch.Tensor,
               robot_ids: torch.Tensor) -> torch.Tensor:
    """Masks [b, N, 3] from per-point entity ids seg [b, N]; handle/drawer ids [b], robot ids [r]."""
    handle = seg == handle_ids[:, None]
    drawer = handle | (seg == drawer_ids[:, None])
    robot = torch.isin(seg, robot_ids)
    return torch.stack([handle, drawer, robot], dim=2)


def fuse_and_sample(pcd: dict, handle_ids, drawer_ids, robot_ids, ground_ids, generator=None,
                    n: int = N_POINTS) -> dict:
    """ManiSkill's fused cloud -> {xyz [b,n,3], rgb [b,n,3] in [0,1], mask [b,n,3] bool}."""
    xyzw = pcd["xyzw"]
    seg = pcd["segmentation"][..., 0].long()
    valid = (xyzw[..., 3] > 0) & ~torch.isin(seg, ground_ids)
    masks = task_masks(seg, handle_ids, drawer_ids, robot_ids)
    idx = sample_indices(masks, valid, generator, n)
    take = lambda x: torch.gather(x, 1, idx[..., None].expand(-1, -1, x.shape[-1]))  # noqa: E731
    return dict(xyz=take(xyzw[..., :3]), rgb=take(pcd["rgb"].float()) / 255.0, mask=take(masks.to(torch.uint8)).bool())
