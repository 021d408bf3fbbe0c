"""train-rl overheads, measured as ratios within one run (the machine is shared and noisy):

1. gradient updates/s of the train-rl update (TorchRL SACLoss + SoftUpdate + replay-buffer sampling) versus a
   plain-PyTorch SAC update (CleanRL style, default Adam) of identical networks and batch size, fed from a plain
   tensor buffer, and the same plain update with the fused Adam that train-rl uses (so the framework's own
   overhead shows apart from the optimizer);
2. collection env-steps/s of TorchRL's Collector over the DrawerEnv adapter (one env, random policy) versus bare
   `env.step` on the same ManiSkill env; plus the two-worker ParallelEnv throughput for reference.

3. with `--against KEY=VALUE ...`: the train-rl update under the run's settings against the same update with those
   settings changed (e.g. `--against rl.hidden=[256,256]`), alternating in one process, the recipe's networks
   (LayerNorm critics, relative features) on both sides; collection is skipped.

    .venv/bin/python benchmarks/train_rl.py [--updates 300] [--rounds 5] [--steps 1000] [key=value ...]
    .venv/bin/python benchmarks/train_rl.py --against rl.hidden=[256,256] [--updates 300] [--rounds 5]
"""

from __future__ import annotations

import argparse
import copy
import json
import time

import torch
import torch.nn.functional as F
from tensordict import TensorDict
from torch import nn

from decoup import config
from decoup.rl import sac
from decoup.sim import catalog
from decoup.stages.train_rl import Trainer
from decoup.threads import SIM_THREADS, torch_threads


# ---- plain PyTorch SAC (the reference) ----------------------------------------------------------------------
def mlp(i, hidden, o):
    layers, d = [], i
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    return nn.Sequential(*layers, nn.Linear(d, o))


class PlainSAC:
    def __init__(self, obs_dim, act_dim, hidden, lr=3e-4, gamma=0.97, tau=0.005, fused=False):
        self.actor = mlp(obs_dim, hidden, 2 * act_dim)
        self.q = nn.ModuleList([mlp(obs_dim + act_dim, hidden, 1) for _ in range(2)])
        self.q_target = copy.deepcopy(self.q)
        self.log_alpha = torch.zeros(1, requires_grad=True)
        # CleanRL's default Adam, or (fused=True) the fused kernel train-rl uses.
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=lr, fused=fused)
        self.opt_q = torch.optim.Adam(self.q.parameters(), lr=lr, fused=fused)
        self.opt_alpha = torch.optim.Adam([self.log_alpha], lr=lr, fused=fused)
        self.gamma, self.tau, self.target_entropy = gamma, tau, -float(act_dim)

    def sample(self, obs):
        loc, raw = self.actor(obs).chunk(2, -1)
        scale = F.softplus(raw + 0.5413) + 1e-4
        dist = torch.distributions.Normal(loc, scale)
        u = dist.rsample()
        a = torch.tanh(u)
        logp = (dist.log_prob(u) - torch.log(1 - a.pow(2) + 1e-6)).sum(-1, keepdim=True)
        return a, logp

    def update(self, obs, act, rew, next_obs, term):
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            na, nlogp = self.sample(next_obs)
            x = torch.cat([next_obs, na], -1)
            tq = torch.min(self.q_target[0](x), self.q_target[1](x)) - alpha * nlogp
            target = rew + self.gamma * (1 - term) * tq
        x = torch.cat([obs, act], -1)
        q_loss = sum(F.mse_loss(q(x), target) for q in self.q)
        a, logp = self.sample(obs)
        xa = torch.cat([obs, a], -1)
        for p in self.q.parameters():
            p.requires_grad_(False)
        actor_loss = (alpha * logp - torch.min(self.q[0](xa), self.q[1](xa))).mean()
        for p in self.q.parameters():
            p.requires_grad_(True)
        alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        (q_loss + actor_loss + alpha_loss).backward()
        for opt in (self.opt_q, self.opt_actor, self.opt_alpha):
            opt.step()
            opt.zero_grad(set_to_none=True)
        with torch.no_grad():
            for p, tp in zip(self.q.parameters(), self.q_target.parameters()):
                tp.lerp_(p, self.tau)


def fill(trainer: Trainer, n: int) -> dict:
    obs_dim, act_dim = trainer.obs_dim, trainer.act_dim
    data = dict(obs=torch.randn(n, obs_dim), act=torch.rand(n, act_dim) * 2 - 1, rew=-torch.rand(n, 1),
                next_obs=torch.randn(n, obs_dim), term=torch.zeros(n, 1))
    td = TensorDict(observation=data["obs"], action=data["act"], batch_size=[n])
    td["next"] = TensorDict(observation=data["next_obs"], reward=data["rew"], done=data["term"].bool(),
                            terminated=data["term"].bool(), truncated=data["term"].bool(), batch_size=[n])
    trainer.buffer.extend(td)
    return data


def bench_updates(cfg, specs, n_updates: int, rounds: int) -> dict:
    trainer = Trainer(cfg, specs, work=config.outputs_dir(cfg) / "bench-work")
    data = fill(trainer, 20_000)
    args = (trainer.obs_dim, trainer.act_dim, list(cfg.rl.hidden), cfg.rl.lr, cfg.rl.gamma, cfg.rl.tau)
    refs = dict(plain=PlainSAC(*args), plain_fused_adam=PlainSAC(*args, fused=True))
    bs = cfg.rl.batch_size
    rates = {k: [] for k in ("train_rl", *refs)}
    for _ in range(rounds):  # alternating, so load changes hit every side alike
        t = time.perf_counter()
        trainer.update(n_updates)  # as the loop calls it: the batches of a chunk of updates sampled together
        rates["train_rl"].append(n_updates / (time.perf_counter() - t))
        for name, ref in refs.items():
            t = time.perf_counter()
            for _ in range(n_updates):
                idx = torch.randint(0, 20_000, (bs,))
                ref.update(data["obs"][idx], data["act"][idx], data["rew"][idx], data["next_obs"][idx],
                           data["term"][idx])
            rates[name].append(n_updates / (time.perf_counter() - t))
    trainer.eval_env.close()
    med = {k: sorted(v)[rounds // 2] for k, v in rates.items()}
    out = {f"{k}_updates_per_s": round(v, 1) for k, v in med.items()}
    out.update({f"ratio_vs_{k}": round(med["train_rl"] / med[k], 3) for k in refs})
    return out


def bench_against(cfg, other, specs, n_updates: int, rounds: int) -> dict:
    """updates/s of the train-rl update under `cfg` and under `other`, alternating."""
    sides = {}
    for name, c in (("run", cfg), ("against", other)):
        trainer = Trainer(c, specs, work=config.outputs_dir(c) / f"bench-work-{name}")
        fill(trainer, 20_000)
        sides[name] = trainer
    rates = {k: [] for k in sides}
    for _ in range(rounds):
        for name, trainer in sides.items():
            t = time.perf_counter()
            trainer.update(n_updates)
            rates[name].append(n_updates / (time.perf_counter() - t))
    for trainer in sides.values():
        trainer.eval_env.close()
    med = {k: sorted(v)[rounds // 2] for k, v in rates.items()}
    return dict(run_updates_per_s=round(med["run"], 1), against_updates_per_s=round(med["against"], 1),
                ratio_against_vs_run=round(med["against"] / med["run"], 3))


def bench_collection(cfg, specs, steps: int) -> dict:
    from torchrl.collectors import Collector
    from torchrl.envs import SerialEnv

    from decoup.rl.torchrl_env import DrawerEnv

    env = DrawerEnv(cfg, cabinets=specs)
    gym_env = env._env
    gym_env.reset(seed=0)
    gym_env.action_space.seed(0)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = gym_env.step(gym_env.action_space.sample())
        if bool(term.any() or trunc.any()):
            gym_env.reset()
    bare = steps / (time.perf_counter() - t)
    env.close()

    serial = SerialEnv(1, lambda: DrawerEnv(cfg, cabinets=specs))
    serial.set_seed(0)
    col = Collector(serial, None, frames_per_batch=cfg.rl.frames_per_batch, total_frames=steps)
    t = time.perf_counter()
    n = sum(d.numel() for d in col)
    ours = n / (time.perf_counter() - t)
    col.shutdown()

    par = sac.make_train_env(cfg, specs)
    col = Collector(par, None, frames_per_batch=cfg.rl.frames_per_batch, total_frames=steps)
    it = iter(col)
    next(it)  # workers warm
    t = time.perf_counter()
    n = sum(d.numel() for d in it)
    two = n / (time.perf_counter() - t)
    col.shutdown()
    return dict(bare_env_steps_per_s=round(bare, 1), collector_env_steps_per_s=round(ours, 1),
                ratio=round(ours / bare, 3), parallel_2_workers_env_steps_per_s=round(two, 1))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--updates", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--against", nargs="+", default=None, metavar="KEY=VALUE",
                    help="compare the update with these settings changed (the recipe's networks on both sides)")
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args()
    if args.against:
        cfg = config.load(["outputs_dir=/tmp/decoup-bench", *args.overrides])
        other = config.load(["outputs_dir=/tmp/decoup-bench", *args.overrides, *args.against])
        torch.manual_seed(0)
        out = bench_against(cfg, other, catalog.select(cfg.cabinets), args.updates, args.rounds)
        print(json.dumps(dict(updates=out, against=args.against, hidden=[list(cfg.rl.hidden), list(other.rl.hidden)],
                              batch=[cfg.rl.batch_size, other.rl.batch_size], threads=torch.get_num_threads())),
              flush=True)
        return
    # Plain MLPs on both sides (the reference has no LayerNorm, relative features or demonstration batches).
    cfg = config.load(["outputs_dir=/tmp/decoup-bench", "rl.critic_layer_norm=false", "rl.relative_features=false",
                       "rl.demo_episodes=0", *args.overrides])
    specs = catalog.select(cfg.cabinets)
    torch.manual_seed(0)
    up = bench_updates(cfg, specs, args.updates, args.rounds)
    print(json.dumps(dict(updates=up, hidden=list(cfg.rl.hidden), batch=cfg.rl.batch_size,
                          threads=torch.get_num_threads())), flush=True)
    with torch_threads(SIM_THREADS):  # as train-rl collects: one torch thread for the simulator, both sides
        print(json.dumps(dict(collection=bench_collection(cfg, specs, args.steps), sim_threads=SIM_THREADS)),
              flush=True)


if __name__ == "__main__":
    main()
