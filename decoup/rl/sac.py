"""SAC factories in the shape of TorchRL's sota-implementations/sac/utils.py: env, model, loss, optimizers,
replay buffer, collector. The loop lives in decoup/stages/train_rl.py.
"""

from __future__ import annotations

import functools
import os

import torch
from tensordict.nn import InteractionType, TensorDictModule
from tensordict.nn.distributions import NormalParamExtractor
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyMemmapStorage, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import EnvCreator, ParallelEnv, SerialEnv
from torchrl.modules import MLP, ProbabilisticActor, ValueOperator
from torchrl.modules.distributions import TanhNormal
from torchrl.objectives import SoftUpdate
from torchrl.objectives.sac import SACLoss

from decoup.rl.features import QNet, RelativeFeatures
from decoup.rl.torchrl_env import DrawerEnv


def torch_device(cfg) -> torch.device:
    if cfg.device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(cfg.device)


def handle_noise(cfg) -> tuple[float, float]:
    return cfg.rl.handle_offset_noise, cfg.rl.handle_jitter_noise


def _env_factory(cfg, cabinets, agent, reward_shift):
    # Workers re-import decoup; the config travels as a plain container.
    import multiprocessing

    from omegaconf import OmegaConf

    if multiprocessing.parent_process() is not None:  # a ParallelEnv worker, not the learner building its specs
        from decoup.processes import env_worker

        env_worker()

    cfg = OmegaConf.create(cfg)
    device = "cuda" if cfg.sim.backend == "physx_cuda" else "cpu"  # ManiSkill's tensors stay where they are
    return DrawerEnv(cfg, agent=agent, cabinets=cabinets, reward_shift=reward_shift, device=device,
                     handle_noise=handle_noise(cfg), execution_noise=cfg.rl.execution_noise)


def make_train_env(cfg, cabinets):
    """CPU: `rl.workers` processes with one ManiSkill env each. GPU backend: one batched env in this process."""
    from omegaconf import OmegaConf

    plain = OmegaConf.to_container(cfg, resolve=True)
    make = functools.partial(_env_factory, plain, cabinets, cfg.rl.agent, cfg.rl.reward_shift)
    if cfg.sim.backend == "physx_cuda":
        env = make()
    elif cfg.rl.workers > 1:
        # Workers get one torch thread (TorchRL's default); the learner keeps the cores the workers leave, since
        # oversubscribed cores make every small tensor op slow (TorchRL would give it workers + 1 threads).
        learner_threads = max(1, (os.cpu_count() or 1) - cfg.rl.workers)
        env = ParallelEnv(cfg.rl.workers, EnvCreator(make), mp_start_method="spawn", num_threads=learner_threads)
    else:
        env = SerialEnv(1, make)
    env.set_seed(cfg.seed)
    return env


def make_eval_env(cfg, cabinets):
    return DrawerEnv(cfg, agent=cfg.rl.agent, cabinets=cabinets, reward_shift=cfg.rl.reward_shift, num_envs=1)


def make_actor(obs_dim: int, act_dim: int, hidden: list[int], device, features: bool = False) -> ProbabilisticActor:
    front = [RelativeFeatures(obs_dim)] if features else []
    in_dim = front[0].out_dim if features else obs_dim
    net = nn.Sequential(*front, MLP(in_features=in_dim, num_cells=list(hidden), out_features=2 * act_dim,
                                    activation_class=nn.ReLU, device=device),
                        NormalParamExtractor(scale_mapping="biased_softplus_1.0", scale_lb=1e-4))
    module = TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"])
    low = -torch.ones(act_dim, device=device)
    return ProbabilisticActor(module=module, in_keys=["loc", "scale"], out_keys=["action"],
                              distribution_class=TanhNormal,
                              distribution_kwargs={"low": low, "high": -low, "tanh_loc": False},
                              default_interaction_type=InteractionType.RANDOM, return_log_prob=False)


def make_qvalue(obs_dim: int, act_dim: int, hidden: list[int], device, layer_norm: bool = False,
                features: bool = False) -> ValueOperator:
    norm = dict(norm_class=nn.LayerNorm, norm_kwargs=[{"normalized_shape": w} for w in hidden]) if layer_norm else {}
    feats = RelativeFeatures(obs_dim) if features else None
    in_dim = (feats.out_dim if feats else obs_dim) + act_dim
    net = MLP(in_features=in_dim, num_cells=list(hidden), out_features=1, activation_class=nn.ReLU, device=device,
              **norm)
    return ValueOperator(module=QNet(feats, net) if feats else net, in_keys=["action", "observation"])


def make_loss(cfg, actor, qvalue, act_dim: int):
    loss = SACLoss(actor_network=actor, qvalue_network=qvalue, num_qvalue_nets=2, loss_function="l2",
                   delay_actor=False, delay_qvalue=True, alpha_init=cfg.rl.alpha_init,
                   target_entropy=-float(act_dim))  # the usual -|A|
    loss.make_value_estimator(gamma=cfg.rl.gamma)
    return loss, SoftUpdate(loss, tau=cfg.rl.tau)


def adam(params, lr: float) -> torch.optim.Adam:
    """Adam with the fused kernel where torch has one for the parameters' device: the same update rule in one
    kernel instead of a loop over tensors (~1.2 ms of a ~20 ms CPU update; benchmarks/train_rl.py)."""
    params = list(params)
    fused = params[0].device.type in ("cpu", "cuda")
    return torch.optim.Adam(params, lr=lr, fused=fused)


def make_optimizers(cfg, loss):
    critic = loss.qvalue_network_params.flatten_keys().values()
    actor = loss.actor_network_params.flatten_keys().values()
    return dict(actor=adam(actor, cfg.rl.lr), critic=adam(critic, cfg.rl.lr), alpha=adam([loss.log_alpha], cfg.rl.lr))


def make_replay_buffer(cfg, scratch_dir=None) -> TensorDictReplayBuffer:
    if cfg.rl.buffer_memmap:
        storage = LazyMemmapStorage(cfg.rl.buffer_size, scratch_dir=scratch_dir)
    else:
        storage = LazyTensorStorage(cfg.rl.buffer_size)
    return TensorDictReplayBuffer(storage=storage)  # sampled with explicit sizes (demos.mixed_batch)


def save_buffer(buffer: TensorDictReplayBuffer, path) -> None:
    """A checkpoint's copy of a replay buffer: its filled part only (a lazy storage dumps its whole capacity, 0.6 GB
    for 25k transitions in a 1e6 buffer), or all of it once its write cursor has wrapped."""
    from pathlib import Path

    n = len(buffer)
    if n >= buffer.storage.max_size:
        buffer.dumps(path)
    else:
        buffer.storage[:n].memmap(Path(path) / "filled")


def load_buffer(buffer: TensorDictReplayBuffer, path) -> None:
    """Refill an empty buffer from save_buffer's copy: the same transitions in the same slots."""
    from pathlib import Path

    from tensordict import TensorDict

    filled = Path(path) / "filled"
    if filled.is_dir():
        buffer.extend(TensorDict.load_memmap(filled).clone())
    else:
        buffer.loads(path)


def make_demo_buffer(transitions: int) -> TensorDictReplayBuffer:
    return TensorDictReplayBuffer(storage=LazyTensorStorage(max(1, transitions)))


def make_collector(cfg, env, policy, total_frames: int, random_frames: int) -> Collector:
    return Collector(env, policy, frames_per_batch=cfg.rl.frames_per_batch, total_frames=total_frames,
                     init_random_frames=random_frames, device=torch_device(cfg), env_device="cpu"
                     if cfg.sim.backend != "physx_cuda" else None)
