"""The policy artifact's deterministic action equals the TorchRL actor's, computed without the TensorDict."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from decoup.rl.policy import Policy
from decoup.rl.sac import make_actor
from decoup.sim.state import LAYOUT


@pytest.mark.parametrize("features", [False, True])
def test_deterministic_action_is_the_actors(features):
    torch.manual_seed(0)
    actor = make_actor(LAYOUT.dim, 8, [32, 32], "cpu", features=features)
    with torch.no_grad():  # large outputs too, where tanh saturates
        actor.module[0].module[-2][-1].weight.mul_(50)
    pol = Policy(dict(actor=actor.state_dict(), obs_dim=LAYOUT.dim, act_dim=8, hidden=[32, 32], features=features),
                 (1.0, 1.0))
    obs = torch.randn(64, LAYOUT.dim)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        expected = pol.actor(TensorDict(observation=obs, batch_size=[64]))["action"]
    assert torch.equal(pol.act(obs), expected)
    assert not torch.equal(pol.act(obs, deterministic=False), expected)
