"""Deterministic-policy episodes on a TorchRL drawer env: success, return, length per episode."""

from __future__ import annotations

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type


@torch.no_grad()
def run_episodes(env, policy, episodes: int, seed: int, max_steps: int = 200) -> list[dict]:
    out = []
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for i in range(episodes):
            env.set_seed(seed + i)
            td = env.rollout(max_steps, policy, break_when_any_done=True)
            success = td["next", "success"].reshape(td.shape[-1], -1)[:, 0]
            first = int(success.nonzero()[0, 0]) + 1 if bool(success.any()) else td.shape[-1]
            out.append(dict(seed=seed + i, success=bool(success.any()), length=first,
                            ret=float(td["next", "reward"].sum())))
    return out


def summarize(episodes: list[dict]) -> dict:
    return dict(success_rate=float(np.mean([e["success"] for e in episodes])),
                mean_return=float(np.mean([e["ret"] for e in episodes])),
                mean_length=float(np.mean([e["length"] for e in episodes])))
