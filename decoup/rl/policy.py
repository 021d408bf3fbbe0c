"""The policy artifact: load it by id, path or `latest`, check its state layout, act."""

from __future__ import annotations

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules.distributions.utils import safetanh_noeps

from decoup.artifacts import POLICY, ArtifactStore
from decoup.rl.sac import make_actor

KIND = POLICY
SCHEMA_VERSION = 1


class Policy:
    def __init__(self, payload: dict, drive, device="cpu", rl: dict | None = None):
        self.meta = {k: v for k, v in payload.items() if k != "actor"}
        self.actor = make_actor(payload["obs_dim"], payload["act_dim"], payload["hidden"], device,
                                features=payload.get("features", False))
        self.actor.load_state_dict(payload["actor"])
        self.actor.eval()
        self._net = self.actor.module[0].module  # observation -> (loc, scale)
        self.device = device
        self.drive = tuple(float(v) for v in drive)  # the floating gripper's virtual-joint drive it trained with
        self.rl = dict(rl or {})  # the rl section it was trained with (which SAC-robot variant it is)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = True) -> torch.Tensor:
        if deterministic:
            # TanhNormal's deterministic sample is its transforms applied to the base mean: with bounds [-1, 1]
            # (make_actor's) its safe tanh of loc, the affine map to the bounds being the identity. Computed here
            # without the TensorDict round trip, which costs more than the network at batch 1
            # (tests/test_policy.py checks it against the actor).
            return safetanh_noeps(self._net(obs.to(self.device).float())[0])
        from tensordict import TensorDict

        td = TensorDict(observation=obs.to(self.device).float(), batch_size=obs.shape[:1])
        kind = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
        with set_exploration_type(kind):
            return self.actor(td)["action"]


def load(store: ArtifactStore, ref: str = "latest", layout: str | None = None, device="cpu") -> Policy:
    art = store.resolve(KIND, ref, schema_version=SCHEMA_VERSION,
                        expect={"state_layout": layout} if layout else None)
    rl = art.manifest["config"]["rl"]
    return Policy(art.torch_load("policy.pt"), tuple(rl["floating_drive"]), device, rl=rl)
