"""Scripted-oracle demonstrations for SAC (beyond the paper, off by default: `rl.demo_episodes=0`).

Getting the handle between the fingers by random exploration is the slow part of learning this task (the
paper spent 3M env steps). With `rl.demo_episodes=N`, N oracle episodes on the training cabinets go into a
second replay buffer, and every update draws `rl.demo_ratio` of its batch from it: RLPD's symmetric sampling
(Ball et al., 2023). The loss stays TorchRL's SACLoss; only where the batch comes from changes.

SAC-robot gets the same number of demonstrations (`record_robot`): the oracle acts on the floating gripper and the
paper's whole-body QP turns it into the robot's 13-D action, so direct control of the robot learns from the same
oracle motions that the decoupled skill learns from, as the robot performs them.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from decoup.rollout import Hook
from decoup.sim.opener import Oracle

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


@torch.no_grad()
def record_robot(env, cabinets, episodes: int, seed: int, max_steps: int, on_episode=None) -> TensorDict:
    """As `record`, for the robot (`env` a DrawerEnv of the configured robot): the robot's transitions while it
    tracks the oracle (`decoup.rollout`, moved as the `controller` section says), with the env's reward shift and
    handle noise."""
    from decoup.rollout import Rollout

    rollout = Rollout(env.cfg, cabinets, None, "robot", robot_env=env.gym_env)  # the tracker drives single envs
    try:
        parts = []
        for i in range(episodes):
            rows = Transitions(env)
            rollout.episode(seed + i, {}, max_steps, hooks=[rows])  # both worlds draw the cabinet from the seed
            parts.append(torch.cat(rows.rows))
            if on_episode is not None:
                on_episode()
    finally:
        rollout.close()
    return torch.cat(parts).select(*LOSS_KEYS, ("next", "success"))  # the keys `record` keeps


class Transitions(Hook):
    """A rollout hook: the robot's steps as TorchRL transitions of `env` (its noise, reward shift, done flags)."""

    def __init__(self, env):
        self.env, self.rows = env, []

    def reset(self, rollout, obs) -> None:
        self.obs = self.env.noisy(obs.float(), reset_idx=torch.arange(1))

    def after_step(self, rollout, t: int, out) -> None:
        nxt = self.env.step_td(out)
        self.rows.append(TensorDict(observation=self.obs, action=rollout.last_action().float(), next=nxt,
                                    batch_size=[1]))
        self.obs = nxt["observation"]


def mixed_batch(online, demos, batch_size: int, demo_ratio: float, n: int = 1) -> TensorDict:
    """n batches [n, batch_size], each with round(batch_size * demo_ratio) demonstration transitions and the rest
    from `online`. Both buffers sample uniformly with replacement, so one draw of n * k indices is n draws of k:
    one call instead of n saves the replay buffer's per-call overhead (~0.7 ms of a ~25 ms update on CPU)."""
    n_demo = int(round(batch_size * demo_ratio)) if demos is not None and len(demos) else 0
    if n_demo == 0:
        return online.sample(n * batch_size).reshape(n, batch_size)
    return torch.cat([online.sample(n * (batch_size - n_demo)).select(*LOSS_KEYS).reshape(n, -1),
                      demos.sample(n * n_demo).select(*LOSS_KEYS).reshape(n, -1)], dim=1)
