"""Scripted-oracle demonstrations for SAC (beyond the paper, off by default: `rl.demo_episodes=0`).

Getting the handle between the fingers by random exploration is the slow part of learning this task (the
paper spent 3M env steps). With `rl.demo_episodes=N`, N oracle episodes on the training cabinets go into a
second replay buffer, and every update draws `rl.demo_ratio` of its batch from it: RLPD's symmetric sampling
(Ball et al., 2023). The loss stays TorchRL's SACLoss; only where the batch comes from changes.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from decoup.sim.oracle import Oracle

# What SACLoss reads; both buffers' samples are cut to these so they can be concatenated.
LOSS_KEYS = ("observation", "action", ("next", "observation"), ("next", "reward"), ("next", "done"),
             ("next", "terminated"))


class OraclePolicy:
    """The scripted opener as a TorchRL policy: reads the simulator's privileged state, writes "action"."""

    def __init__(self, env):
        self.oracle = Oracle(env.maniskill)

    def __call__(self, td: TensorDict) -> TensorDict:
        td.set("action", self.oracle.act().to(td.device))
        return td


@torch.no_grad()
def record(env, episodes: int, seed: int, max_steps: int, on_episode=None) -> TensorDict:
    """Flat transitions [n] of `episodes` oracle episodes, seeds seed, seed+1, ... (one reset each)."""
    policy = OraclePolicy(env)
    parts = []
    for i in range(episodes):
        env.set_seed(seed + i)
        policy.oracle.reset()
        td = env.rollout(max_steps, policy, break_when_any_done=True)
        parts.append(td.reshape(-1).select(*LOSS_KEYS, ("next", "success")))
        if on_episode is not None:
            on_episode()
    return torch.cat(parts)


def mixed_batch(online, demos, batch_size: int, demo_ratio: float, n: int = 1) -> TensorDict:
    """n batches [n, batch_size], each with round(batch_size * demo_ratio) demonstration transitions and the rest
    from `online`. Both buffers sample uniformly with replacement, so one draw of n * k indices is n draws of k:
    one call instead of n saves the replay buffer's per-call overhead (~0.7 ms of a ~25 ms update on CPU)."""
    n_demo = int(round(batch_size * demo_ratio)) if demos is not None and len(demos) else 0
    if n_demo == 0:
        return online.sample(n * batch_size).reshape(n, batch_size)
    return torch.cat([online.sample(n * (batch_size - n_demo)).select(*LOSS_KEYS).reshape(n, -1),
                      demos.sample(n * n_demo).select(*LOSS_KEYS).reshape(n, -1)], dim=1)
