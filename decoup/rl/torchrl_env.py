"""A TorchRL `EnvBase` over `DecoupDrawer-v1` (TorchRL has no ManiSkill wrapper; ManiSkill speaks torch already).

One adapter serves both backends: on the CPU it wraps a single-env ManiSkill instance (run several in a
`ParallelEnv` so both cores simulate); on the GPU it wraps one batched env (`sim.backend=physx_cuda`,
`sim.num_envs=N`) and resets only the environments that are done.

Keys: observation (state vector), action, reward, done / terminated / truncated, success. Success terminates
an episode (no bootstrapping); the 200-step limit truncates it (bootstrapping). The training reward is
ManiSkill1's normalized dense reward shifted by `reward_shift` (default -1, so it is <= 0 and ending an episode
early by succeeding is never worse than continuing).

Beyond the paper, `handle_noise` = (offset, jitter) corrupts the handle positions the agent observes (handle_pose
and handle_open_pose together, as the vision estimate errs): a Gaussian offset (std in m per axis) drawn at each
reset and held for the episode, plus fresh Gaussian jitter each step. A skill trained on it expects the ~1 cm
errors of the vision ensembles. Reward and success stay those of the true state. The
draws come from torch's global generator, which train-rl checkpoints.

Beyond the paper, `execution_noise` (std, in normalized action units) perturbs the floating gripper's six
virtual-joint velocity commands each step before the simulator executes them; the transition records the commanded
action. 0.1 moves the hand up to a few millimetres a step from where the skill sent it: the tracking error of the
robot that will follow the skill. Fingers are not perturbed; SAC-robot, which
trains on the robot itself, is not either.
"""

from __future__ import annotations

from contextlib import contextmanager

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase


class DrawerEnv(EnvBase):
    def __init__(self, cfg, agent: str = "floating_gripper", cabinets=None, reward_shift: float = -1.0,
                 num_envs: int | None = None, device: str = "cpu", handle_noise=(0.0, 0.0),
                 execution_noise: float = 0.0):
        from decoup.sim.env import make_env

        n = num_envs or cfg.sim.num_envs
        super().__init__(batch_size=torch.Size([n]), device=device)
        self.cfg = cfg
        self._env = make_env(cfg, agent=agent, obs_mode="state", cabinets=cabinets, num_envs=n)
        self.reward_shift = reward_shift
        self._next_seed: int | None = None
        obs_dim = self._env.unwrapped.single_observation_space.shape[-1]
        act_dim = self._env.unwrapped.single_action_space.shape[-1]
        self.handle_noise = tuple(float(v) for v in handle_noise)
        self.execution_noise = float(execution_noise) if agent == "floating_gripper" else 0.0  # the robot has its own
        sl = self._env.unwrapped.state_layout.slices
        self._handle_xyz = [sl[f].start + i for f in ("handle_pose", "handle_open_pose") for i in range(3)]
        self._offset = torch.zeros(n, 3)
        self.observation_spec = Composite(
            observation=Unbounded(shape=(n, obs_dim), dtype=torch.float32, device=device),
            success=Categorical(2, shape=(n, 1), dtype=torch.bool, device=device), shape=(n,), device=device)
        self.action_spec = Bounded(-1.0, 1.0, shape=(n, act_dim), dtype=torch.float32, device=device)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=device)
        self.done_spec = Composite(
            done=Categorical(2, shape=(n, 1), dtype=torch.bool, device=device),
            terminated=Categorical(2, shape=(n, 1), dtype=torch.bool, device=device),
            truncated=Categorical(2, shape=(n, 1), dtype=torch.bool, device=device), shape=(n,), device=device)

    @contextmanager
    def noisy_handles(self, handle_noise):
        """handle_noise = (offset, jitter) inside the block, as before after it."""
        before, self.handle_noise = self.handle_noise, tuple(float(v) for v in handle_noise)
        try:
            yield self
        finally:
            self.handle_noise = before

    @property
    def maniskill(self):
        return self._env.unwrapped

    @property
    def gym_env(self):
        """The wrapped gymnasium env (what the whole-body tracker steps when it records robot demonstrations)."""
        return self._env

    def noisy(self, obs: torch.Tensor, reset_idx=None) -> torch.Tensor:
        offset_std, jitter_std = self.handle_noise
        if not (offset_std or jitter_std):
            return obs
        if reset_idx is not None:  # the environments just reset draw their episode's offset
            self._offset[reset_idx] = offset_std * torch.randn(len(reset_idx), 3)
        err = self._offset + jitter_std * torch.randn_like(self._offset)
        obs = obs.clone()
        obs[:, self._handle_xyz] += err.repeat(1, 2).to(obs.device, obs.dtype)
        return obs

    def _obs_td(self, obs: torch.Tensor, success: torch.Tensor, reset_idx=None) -> TensorDict:
        return TensorDict(observation=self.noisy(obs, reset_idx).to(self.device).float(),
                          success=success.reshape(-1, 1).to(self.device), batch_size=self.batch_size,
                          device=self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = tensordict.get("_reset", None) if tensordict is not None else None
        seed, self._next_seed = self._next_seed, None
        if mask is not None and not bool(mask.all()) and self.batch_size[0] > 1:
            idx = mask.reshape(-1).nonzero().reshape(-1)
            obs, info = self._env.reset(seed=seed, options=dict(env_idx=idx))
            idx = idx.cpu()
        else:
            obs, info = self._env.reset(seed=seed)
            idx = torch.arange(self.batch_size[0])
        n = self.batch_size[0]
        zeros = torch.zeros(n, 1, dtype=torch.bool, device=self.device)
        out = self._obs_td(obs, info["success"] if "success" in info else zeros, reset_idx=idx)
        out.update(dict(done=zeros.clone(), terminated=zeros.clone(), truncated=zeros.clone()))
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action")
        if self.execution_noise:
            action = action.clone()
            action[:, :6] = (action[:, :6] + self.execution_noise * torch.randn_like(action[:, :6])).clamp(-1, 1)
        return self.step_td(self._env.step(action))

    def step_td(self, out) -> TensorDictBase:
        """The "next" TensorDict of a ManiSkill step's (obs, reward, terminated, truncated, info): handle noise,
        reward shift, done flags. Also for steps taken outside `step` (the robot demonstrations' tracker)."""
        obs, reward, terminated, truncated, info = out
        out = self._obs_td(obs, info["success"])
        term = terminated.reshape(-1, 1).to(self.device)
        trunc = truncated.reshape(-1, 1).to(self.device) & ~term
        out.update(dict(reward=(reward.reshape(-1, 1).float() + self.reward_shift).to(self.device),
                        terminated=term, truncated=trunc, done=term | trunc))
        return out

    def _set_seed(self, seed: int | None) -> None:
        self._next_seed = seed  # the next reset seeds ManiSkill; later resets follow from its RNG

    def close(self, *, raise_if_closed: bool = True):
        self._env.close()
        super().close(raise_if_closed=raise_if_closed)
