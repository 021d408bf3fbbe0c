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


@torch.no_grad()
def record_robot(env, cabinets, episodes: int, seed: int, max_steps: int, on_episode=None) -> TensorDict:
    """As `record`, for the mobile Panda (`env` a DrawerEnv of agent mobile_panda): the robot's transitions while it
    tracks the oracle through the QP (k = 10, w1 = 20, w2 = 0.1), with the env's reward shift and handle noise."""
    from decoup.control.sync import OracleDriver, RobotTracker
    from decoup.sim.env import make_env, reference_drive

    float_env = make_env(env.cfg, cabinets=cabinets, num_envs=1,  # the tracker drives single envs
                         floating_drive=reference_drive(env.cfg))
    try:
        tracker = RobotTracker(float_env, env.gym_env, OracleDriver(Oracle(float_env.unwrapped)), track=env.cfg.robot.track)
        parts = [_tracked_episode(env, tracker, seed + i, max_steps, on_episode) for i in range(episodes)]
    finally:
        float_env.close()
    return torch.cat(parts).select(*LOSS_KEYS, ("next", "success"))  # the keys `record` keeps


def _tracked_episode(env, tracker, seed: int, max_steps: int, on_episode) -> TensorDict:
    obs, _ = tracker.reset(seed, {})  # both worlds draw the same cabinet from the seed
    obs = env.noisy(obs.float(), reset_idx=torch.arange(1))
    rows = []
    for _ in range(max_steps):
        nxt = env.step_td(tracker.step())
        rows.append(TensorDict(observation=obs, action=tracker.last_action.float(), next=nxt, batch_size=[1]))
        obs = nxt["observation"]
        if bool(nxt["done"]):
            break
    if on_episode is not None:
        on_episode()
    return torch.cat(rows)


def mixed_batch(online, demos, batch_size: int, demo_ratio: float, n: int = 1) -> TensorDict:
    """n batches [n, batch_size], each with round(batch_size * demo_ratio) demonstration transitions and the rest
    from `online`. Both buffers sample uniformly with replacement, so one draw of n * k indices is n draws of k:
    one call instead of n saves the replay buffer's per-call overhead (~0.7 ms of a ~25 ms update on CPU)."""
    n_demo = int(round(batch_size * demo_ratio)) if demos is not None and len(demos) else 0
    if n_demo == 0:
        return online.sample(n * batch_size).reshape(n, batch_size)
    return torch.cat([online.sample(n * (batch_size - n_demo)).select(*LOSS_KEYS).reshape(n, -1),
                      demos.sample(n * n_demo).select(*LOSS_KEYS).reshape(n, -1)], dim=1)
