"""Continuous batch-constrained Q-learning (Fujimoto, Meger, Precup 2019, "Off-Policy Deep Reinforcement Learning
without Exploration", Algorithm 1) on point-cloud observations: the BCQ-robot baseline.

Written here rather than taken from a library: d3rlpy 2.8.1 has BCQ (and a custom encoder factory could have
carried the PointNet), but it pins gymnasium==1.0.0 and requires gym, which would downgrade the gymnasium 1.4 that
ManiSkill runs on here; TorchRL 0.15 has offline losses (CQL, IQL, TD3+BC) but no BCQ. The algorithm is a few
small networks:

- a conditional VAE G(a | s) of the demonstrated actions (latent 2 x action size, decoded through tanh, latents
  clipped to [-0.5, 0.5] when sampling);
- a perturbation network xi(s, a) in [-phi, phi] that nudges generated actions toward higher Q;
- twin Q networks with polyak targets; the target is r + reward_shift + gamma (1 - terminated) max over `samples`
  generated and perturbed actions of lmbda min(Q1', Q2') + (1 - lmbda) max(Q1', Q2');
- acting: `act_samples` generated, perturbed actions (the original's 100), the one with the highest Q1.

The reward is the env's normalized dense reward in [0, 1], and an episode ends on success: with it as it is,
finishing forfeits all later reward and the learned Q prefers never to succeed. `reward_shift` (-1, SAC's
convention, `rl.reward_shift`) makes every step cost, so that finishing is worth more than going on.

Two PointNet encoders, as the original's networks each read the state through their own layers: the generative
side's (VAE), trained by the VAE loss, and the critic's, trained by the critic loss; the perturbation network reads
the critic's features detached. The next state's features come from the same encoders without gradient, the
target heads lagging (DrQ-v2's arrangement): two encoder forwards per side of a transition.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from decoup.il.models import ACT_DIM, Encoder, mlp


class BCQ(nn.Module):
    def __init__(self, width: list[int], feature_dim: int, hidden: list[int], gamma: float = 0.97,
                 tau: float = 0.005, phi: float = 0.05, lmbda: float = 0.75, samples: int = 10,
                 act_samples: int = 100, reward_shift: float = -1.0, encoder: str = "pointnet"):
        super().__init__()
        self.encoder = Encoder(width, feature_dim, encoder)  # the critic's (and the perturbation network's, detached)
        self.vae_encoder = Encoder(width, feature_dim, encoder)
        f, a, self.latent = self.encoder.dim, ACT_DIM, 2 * ACT_DIM
        self.vae_enc = mlp(f + a, hidden, 2 * self.latent)
        self.vae_dec = mlp(f + self.latent, hidden, a)
        self.actor = mlp(f + a, hidden, a)
        self.q1, self.q2 = mlp(f + a, hidden, 1), mlp(f + a, hidden, 1)
        self.actor_target, self.q1_target, self.q2_target = (copy.deepcopy(m) for m in (self.actor, self.q1, self.q2))
        for m in (self.actor_target, self.q1_target, self.q2_target):
            m.requires_grad_(False)
        self.gamma, self.tau, self.phi, self.lmbda, self.samples = gamma, tau, phi, lmbda, samples
        self.act_samples, self.reward_shift = act_samples, reward_shift

    def encoders(self) -> list[Encoder]:
        return [self.encoder, self.vae_encoder]

    # ---- the pieces ---------------------------------------------------------------------------------
    def decode(self, f: torch.Tensor, z: torch.Tensor | None = None) -> torch.Tensor:
        if z is None:
            z = torch.randn(f.shape[0], self.latent, device=f.device).clamp(-0.5, 0.5)
        return torch.tanh(self.vae_dec(torch.cat([f, z], -1)))

    def perturb(self, actor: nn.Module, f: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return (a + self.phi * torch.tanh(actor(torch.cat([f, a], -1)))).clamp(-1, 1)

    @staticmethod
    def q(net: nn.Module, f: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return net(torch.cat([f, a], -1))[:, 0]

    # ---- training -----------------------------------------------------------------------------------
    def optimizers(self, lr: float) -> dict[str, torch.optim.Optimizer]:
        main = [*self.encoder.parameters(), *self.vae_encoder.parameters(), *self.vae_enc.parameters(),
                *self.vae_dec.parameters(), *self.q1.parameters(), *self.q2.parameters()]
        return dict(main=torch.optim.Adam(main, lr=lr), actor=torch.optim.Adam(self.actor.parameters(), lr=lr))

    def update(self, batch: dict, optims: dict) -> dict[str, float]:
        """One BCQ iteration on a batch of transitions {pts, feat, action, reward, next_pts, next_feat, terminated}."""
        a = batch["action"]
        f, g = self.encoder(batch["pts"], batch["feat"]), self.vae_encoder(batch["pts"], batch["feat"])
        # VAE: reconstruct the demonstrated action; KL to N(0, I) weighted 0.5 as in the paper's code.
        mean, log_std = self.vae_enc(torch.cat([g, a], -1)).chunk(2, -1)
        std = log_std.clamp(-4, 15).exp()
        recon = self.decode(g, mean + std * torch.randn_like(std))
        kl = -0.5 * (1 + (2 * std.log()) - mean ** 2 - std ** 2).mean()
        loss_vae = ((recon - a) ** 2).mean() + 0.5 * kl
        # Critic: soft clipped double-Q target over generated, perturbed next actions.
        with torch.no_grad():
            f2 = self.encoder(batch["next_pts"], batch["next_feat"]).repeat_interleave(self.samples, 0)
            g2 = self.vae_encoder(batch["next_pts"], batch["next_feat"]).repeat_interleave(self.samples, 0)
            a2 = self.perturb(self.actor_target, f2, self.decode(g2))
            t1, t2 = self.q(self.q1_target, f2, a2), self.q(self.q2_target, f2, a2)
            tq = self.lmbda * torch.minimum(t1, t2) + (1 - self.lmbda) * torch.maximum(t1, t2)
            tq = tq.reshape(-1, self.samples).max(1).values
            y = batch["reward"] + self.reward_shift + self.gamma * (1 - batch["terminated"]) * tq
        loss_q = ((self.q(self.q1, f, a) - y) ** 2).mean() + ((self.q(self.q2, f, a) - y) ** 2).mean()
        optims["main"].zero_grad(set_to_none=True)
        (loss_vae + loss_q).backward()
        optims["main"].step()
        # Actor: push generated actions toward higher Q1, within phi.
        fd = f.detach()
        with torch.no_grad():
            sampled = self.decode(g.detach())
        loss_actor = -self.q(self.q1, fd, self.perturb(self.actor, fd, sampled)).mean()
        optims["actor"].zero_grad(set_to_none=True)
        loss_actor.backward()
        optims["actor"].step()
        with torch.no_grad():
            for net, target in ((self.actor, self.actor_target), (self.q1, self.q1_target), (self.q2, self.q2_target)):
                for p, tp in zip(net.parameters(), target.parameters()):
                    tp.lerp_(p, self.tau)
        return dict(loss_vae=loss_vae.item(), loss_q=loss_q.item(), loss_actor=loss_actor.item())

    # ---- acting -------------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, pts: torch.Tensor, feat: torch.Tensor) -> torch.Tensor:
        n = self.act_samples
        f = self.encoder(pts, feat).repeat_interleave(n, 0)
        a = self.perturb(self.actor, f, self.decode(self.vae_encoder(pts, feat).repeat_interleave(n, 0)))
        best = self.q(self.q1, f, a).reshape(-1, n).argmax(1)
        return a.reshape(-1, n, ACT_DIM)[torch.arange(len(best)), best]
