"""BCQ on a task built here, small enough to solve in seconds: from every state the demonstrations hold two
actions, one that finishes the task (reward 1, the episode ends) and one that lingers near the goal (reward 0.8,
the episode goes on), half each. Behaviour cloning averages the two; BCQ must pick the one that finishes. With
the env's reward as it is (no shift), lingering forever is worth 0.8 / (1 - gamma) and the learned Q prefers never
to finish: the reason for `reward_shift`."""

import pytest
import torch

from decoup.il.bcq import BCQ
from decoup.il.models import ACT_DIM, FEATURE_DIM, BCPolicy, Encoder

N, POINTS, GOOD = 256, 16, 0.6


def _task(seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    # N / 2 states, each twice: once with either action, so that no state tells which one was taken
    pts = torch.rand(N // 2, POINTS, 9, generator=g).repeat(2, 1, 1)
    feat = torch.randn(N // 2, FEATURE_DIM, generator=g).repeat(2, 1)
    finish = torch.arange(N) < N // 2
    action = torch.where(finish[:, None], GOOD, -GOOD) * torch.ones(N, ACT_DIM)
    nxt = torch.randint(N, (N,), generator=g)
    return dict(pts=pts, feat=feat, action=action, reward=torch.where(finish, 1.0, 0.8),
                terminated=finish.float(), next=nxt)


def _train(model, data, steps: int = 600, seed: int = 0) -> None:
    torch.manual_seed(seed)
    optims = model.optimizers(1e-3)
    for _ in range(steps):
        i = torch.randint(N, (64,))
        j = data["next"][i]
        model.update(dict(pts=data["pts"][i], feat=data["feat"][i], action=data["action"][i],
                          reward=data["reward"][i], terminated=data["terminated"][i], next_pts=data["pts"][j],
                          next_feat=data["feat"][j]), optims)


def _direction(model, data) -> float:
    """The chosen actions' mean along the finishing action (+1: finishes, -1: lingers, 0: the average)."""
    return float(model.act(data["pts"], data["feat"]).mean() / GOOD)


@pytest.fixture(scope="module")
def data():
    torch.set_num_threads(1)
    return _task()


def _small(**kw):
    return dict(width=[16], feature_dim=8, hidden=[64, 64]) | kw


@pytest.mark.parametrize("encoder", ["pointnet", "pointnet_transformer"])
def test_bcq_picks_the_action_that_finishes_where_bc_averages(data, encoder):
    bcq = BCQ(**_small(), tau=0.05, encoder=encoder)
    _train(bcq, data)
    bc = BCPolicy(**_small(), encoder=encoder)
    _train(bc, data, steps=300)
    assert _direction(bcq, data) > 0.7
    assert abs(_direction(bc, data)) < 0.3


def test_without_the_reward_shift_bcq_prefers_never_to_finish(data):
    unshifted = BCQ(**_small(), tau=0.05, reward_shift=0.0)
    _train(unshifted, data)
    assert _direction(unshifted, data) < -0.5


def test_the_papers_encoder_sees_the_cloud_as_a_set_of_parts():
    # a token per part of the cloud (handle, drawer, robot, the rest): the order of the points changes nothing, and
    # a part with no point seen is left out rather than read as a feature
    torch.manual_seed(0)
    enc = Encoder(width=[16, 32], feature_dim=8, kind="pointnet_transformer").eval()
    pts = torch.rand(3, 40, 9)
    pts[..., 6:] = 0
    pts[:, :10, 6] = 1  # handle
    pts[:, 10:30, 7] = 1  # drawer
    pts[0, 30:, 8] = 1  # the first cloud has robot points; the others have "rest" points instead
    feat = torch.randn(3, FEATURE_DIM)
    with torch.no_grad():
        out = enc(pts, feat)
        shuffled = enc(pts[:, torch.randperm(40)], feat)
        without_rest = enc(pts[1:, :30], feat[1:])
    assert out.shape == (3, enc.dim) and torch.isfinite(out).all()
    torch.testing.assert_close(out, shuffled)
    assert not torch.allclose(out[1:], without_rest)  # the rest's points count where they are seen
