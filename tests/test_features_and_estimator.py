"""The SAC networks' relative features and the vision estimator that feeds s_o to the policy (no simulator)."""

import pytest
import torch

from decoup.rl.features import SCALE, RelativeFeatures
from decoup.sim.state import DYNAMIC, LAYOUT, STATIC, layout_of, robot_layout
from decoup.vision.estimator import StateEstimator
from decoup.vision.pointnet import Ensemble

SIZES = dict(LAYOUT.fields)


def _state(**parts) -> torch.Tensor:
    full = {name: torch.zeros(1, n) for name, n in LAYOUT.fields} | {k: torch.tensor([v]) for k, v in parts.items()}
    return LAYOUT.pack(full)


def test_relative_features_are_handle_minus_fingers_in_decimetres():
    s = _state(handle_pose=[1.0, 2.0, 3.0, 1, 0, 0, 0], handle_open_pose=[0.5, 2.0, 3.0, 1, 0, 0, 0],
               finger_pos=[1.0, 2.0, 3.04, 1.0, 2.0, 2.96])
    out = RelativeFeatures(LAYOUT.dim)(s)
    assert out.shape == (1, LAYOUT.dim + 15) and torch.equal(out[:, :LAYOUT.dim], s)
    rel = out[0, LAYOUT.dim:].reshape(5, 3) / SCALE
    expect = torch.tensor([[0, 0, -0.04], [0, 0, 0.04], [0, 0, 0], [0, 0, 0.08], [-0.5, 0, 0]])
    assert torch.allclose(rel, expect, atol=1e-5)


@pytest.mark.parametrize("dof", [9, 13, 15])
def test_relative_features_find_the_fingers_of_any_robot_layout(dof):
    layout = robot_layout(dof)
    assert layout_of(layout.dim) == layout and layout_of(LAYOUT.dim) == LAYOUT
    parts = {name: torch.zeros(1, n) for name, n in layout.fields}
    parts["handle_pose"][0, :3] = torch.tensor([1.0, 2.0, 3.0])
    parts["finger_pos"][0] = torch.tensor([1.0, 2.0, 2.9, 1.0, 2.0, 3.1])
    rel = RelativeFeatures(layout.dim)(layout.pack(parts))[0, layout.dim:].reshape(5, 3) / SCALE
    assert torch.allclose(rel[2], torch.zeros(3), atol=1e-6) and torch.allclose(rel[3], torch.tensor([0, 0, -0.2]))
    with pytest.raises(ValueError):
        layout_of(LAYOUT.dim + 1)


class Counting(Ensemble):
    calls = 0

    def predict(self, pts):
        Counting.calls += 1
        return super().predict(pts)


def test_estimator_replaces_only_the_object_part_and_runs_static_once_per_episode():
    torch.manual_seed(0)
    static = Counting(2, sum(SIZES[f] for f in STATIC), (8, 16), (16,), fields=STATIC)
    dynamic = Ensemble(2, sum(SIZES[f] for f in DYNAMIC), (8, 16), (16,), fields=DYNAMIC)
    est = StateEstimator({"static": static, "dynamic": dynamic})
    cloud = dict(xyz=torch.rand(1, 1200, 3), rgb=torch.rand(1, 1200, 3), mask=torch.rand(1, 1200, 3) > 0.5)
    Counting.calls = 0
    for _ in range(3):
        est.observe(cloud)
    assert Counting.calls == 1 and len(est.infer_s) == 2  # per-step timings leave out the episode's first cloud
    state = torch.randn(1, LAYOUT.dim)
    out = est.substitute(state)
    sl = LAYOUT.slices
    for f in STATIC + DYNAMIC:
        assert torch.equal(out[:, sl[f]], est.last[f]) and not torch.equal(out[:, sl[f]], state[:, sl[f]])
    for f in ("vq_pos", "vq_vel", "finger_pos", "finger_vel"):
        assert torch.equal(out[:, sl[f]], state[:, sl[f]])  # proprioception stays true
    # One error record per observed step, against the true state of the step's first call (not the look-ahead's).
    (handle, opening, travel), = est.errors
    assert handle == pytest.approx(float((est.last["handle_pose"][0, :3] -
                                          state[0, sl["handle_pose"]][:3]).norm()) * 100)
    assert opening == pytest.approx(float((est.last["opening"] - state[:, sl["opening"]]).abs().sum()) * 100)
    assert travel == pytest.approx(float((est.last["travel"] - state[:, sl["travel"]]).sum()) * 100)
    est.substitute(torch.randn(1, LAYOUT.dim))
    assert len(est.errors) == 1
    est.reset()
    est.observe(cloud)
    assert Counting.calls == 2


def test_static_state_is_estimated_again_until_a_cloud_shows_the_handle():
    static = Counting(1, sum(SIZES[f] for f in STATIC), (8,), (8,), fields=STATIC)
    dynamic = Ensemble(1, sum(SIZES[f] for f in DYNAMIC), (8,), (8,), fields=DYNAMIC)
    est = StateEstimator({"static": static, "dynamic": dynamic})
    blind = dict(xyz=torch.rand(1, 1200, 3), rgb=torch.rand(1, 1200, 3), mask=torch.zeros(1, 1200, 3, dtype=torch.bool))
    seen = blind | dict(mask=blind["mask"].clone())
    seen["mask"][0, :5, 0] = True  # five handle points
    Counting.calls = 0
    for cloud in (blind, blind, seen, seen, blind):
        est.observe(cloud)
    assert Counting.calls == 2  # the first (blind) cloud, then the first that shows the handle; never after


def test_positions_are_predicted_relative_to_the_handle_points():
    from decoup.vision.pointnet import anchor

    pts = torch.zeros(2, 1200, 9)
    pts[..., :3] = torch.rand(2, 1200, 3)
    pts[0, :4, 6] = 1  # cloud 0 shows four handle points; cloud 1 none, but drawer points
    pts[1, 10:20, 7] = 1
    a = anchor(pts)
    assert torch.allclose(a[0], pts[0, :4, :3].mean(0)) and torch.allclose(a[1], pts[1, 10:20, :3].mean(0))
    ens = Ensemble(1, 8, (8,), (8,), positions=(1,))
    torch.nn.init.zeros_(ens.members[0].head[-1].weight)
    torch.nn.init.zeros_(ens.members[0].head[-1].bias)  # the network says "no offset"
    mean, _, _ = ens.predict(pts)
    assert torch.allclose(mean[:, 1:4], a) and torch.equal(mean[:, 4:], torch.zeros(2, 4))
    y = torch.rand(2, 8)
    assert torch.allclose(ens.relative(y, a)[:, 1:4], y[:, 1:4] - a)


def test_the_handle_ensemble_sees_the_nearest_points_and_overrides_the_dynamic_handle_pose():
    """...and the global ensembles see every other point of the cloud (points=600)."""
    from decoup.vision.pointnet import anchor, nearest

    torch.manual_seed(0)
    pts = torch.zeros(1, 1200, 9)
    pts[..., :3] = torch.rand(1, 1200, 3)
    pts[0, :4, 6] = 1
    x = pts.clone()
    x[..., :3] -= anchor(pts)[:, None]
    crop = nearest(x, 16)
    far = x[0, :, :3].norm(dim=-1).sort().values
    assert crop.shape == (1, 16, 9) and torch.allclose(crop[0, :, :3].norm(dim=-1).max(), far[15])
    dynamic = Ensemble(2, sum(SIZES[f] for f in DYNAMIC), (8,), (8,), fields=DYNAMIC, points=600)
    handle = Ensemble(2, 7, (8,), (8,), positions=(0,), fields=("handle_pose",), crop=16, points=600)
    seen, seen_dynamic = [], []
    handle.members[0].register_forward_pre_hook(lambda _, args: seen.append(args[0].shape))
    dynamic.members[0].register_forward_pre_hook(lambda _, args: seen_dynamic.append(args[0].clone()))
    est = StateEstimator({"static": Ensemble(2, sum(SIZES[f] for f in STATIC), (8,), (8,), fields=STATIC),
                          "dynamic": dynamic, "handle": handle})
    cloud = dict(xyz=pts[..., :3], rgb=pts[..., 3:6], mask=pts[..., 6:] > 0)
    out = est.observe(cloud)
    assert seen == [(1, 16, 9)]  # the crop, not the whole cloud
    assert len(seen_dynamic) == 1 and torch.equal(seen_dynamic[0], x[:, ::2])  # anchored, every other point
    assert torch.equal(out["handle_pose"], handle.predict(pts)[0])
    assert torch.equal(out["link_pose"], dynamic.predict(pts)[0][:, :7])


def test_folding_batchnorm_keeps_the_eval_function():
    torch.manual_seed(0)
    ens = Ensemble(2, 7, (8, 16), (16,))
    for m in ens.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.uniform_(-1, 1)
            m.running_var.uniform_(0.5, 2)
    pts = torch.rand(3, 1200, 9)
    before = ens.predict(pts)[0]
    for m in ens.members:
        m.fold_batchnorm()
    assert not any(isinstance(m, torch.nn.BatchNorm1d) for m in ens.modules())
    assert torch.allclose(ens.predict(pts)[0], before, atol=1e-5)


def test_open_poses_are_derived_from_the_current_ones_along_the_opening_direction():
    from decoup.vision.estimator import derive_open_poses, opening_direction

    q = torch.tensor([[0.7071068, 0.0, 0.0, 0.7071068]])  # link turned 90 degrees about z: its -x is world -y
    est = dict(link_pose=torch.cat([torch.tensor([[1.0, 2.0, 0.5]]), q], 1),
               handle_pose=torch.cat([torch.tensor([[1.1, 2.0, 0.6]]), q], 1),
               travel=torch.tensor([[0.30]]), opening=torch.tensor([[0.10]]))
    axis = opening_direction(est["link_pose"], torch.tensor([-1.0, 0.0, 0.0]))
    out = derive_open_poses(est, axis)
    assert torch.allclose(out["handle_open_pose"][0, :3], torch.tensor([1.1, 1.8, 0.6]), atol=1e-5)
    assert torch.allclose(out["link_open_pose"][0, :3], torch.tensor([1.0, 1.8, 0.5]), atol=1e-5)
    assert torch.equal(out["handle_open_pose"][:, 3:], q)
    # Past the estimated travel, the drawer is taken as fully open where it is (no travel left, never negative).
    est["opening"] = torch.tensor([[0.35]])
    assert torch.allclose(derive_open_poses(est, axis)["handle_open_pose"][0, :3],
                          torch.tensor([1.1, 2.0, 0.6]))


def test_the_opening_direction_is_recorded_only_when_the_training_drawers_agree_on_one():
    from decoup.stages.train_vision import open_axis
    from decoup.vision.estimator import field_slices

    ss, sd = field_slices(STATIC), field_slices(DYNAMIC)
    n = 6
    static, dynamic = torch.zeros(n, sum(SIZES[f] for f in STATIC)), torch.zeros(n, sum(SIZES[f] for f in DYNAMIC))
    dynamic[:, sd["link_pose"].start + 3] = 1.0  # identity orientation
    dynamic[:, sd["handle_pose"]][:, :3] = torch.rand(n, 3)
    static[:, ss["travel"]] = 0.3
    dynamic[:, sd["opening"]] = torch.linspace(0, 0.25, n)[:, None]
    hp, hop = sd["handle_pose"].start, ss["handle_open_pose"].start
    static[:, hop:hop + 3] = dynamic[:, hp:hp + 3] + (0.3 - dynamic[:, sd["opening"]]) * torch.tensor([0.0, 1.0, 0.0])
    assert open_axis(static, dynamic) == pytest.approx([0.0, 1.0, 0.0])
    static[0, hop:hop + 3] = dynamic[0, hp:hp + 3] + 0.3 * torch.tensor([1.0, 0.0, 0.0])  # one drawer opens another way
    assert open_axis(static, dynamic) is None


def test_the_handle_is_carried_with_the_drawer_through_clouds_that_show_none_of_its_points():
    from decoup.vision.estimator import cloud_tensor, opening_direction

    torch.manual_seed(0)
    ensembles = {"static": Ensemble(2, sum(SIZES[f] for f in STATIC), (8,), (8,), fields=STATIC),
                 "dynamic": Ensemble(2, sum(SIZES[f] for f in DYNAMIC), (8,), (8,), fields=DYNAMIC),
                 "handle": Ensemble(2, 7, (8,), (8,), positions=(0,), fields=("handle_pose",), crop=16)}
    est = StateEstimator(ensembles, open_axis=[-1.0, 0.0, 0.0])

    def cloud(handle_points: int) -> dict:
        pts = torch.rand(1, 1200, 9)
        pts[..., 6:] = 0
        pts[0, :handle_points, 6] = 1
        return dict(xyz=pts[..., :3], rgb=pts[..., 3:6], mask=pts[..., 6:] > 0)

    def closed(out, raw_handle):  # where that look puts the handle of the closed drawer
        return raw_handle[:, :3] - out["opening"] * opening_direction(out["link_pose"], est.open_axis)

    def raw(c):  # the handle ensemble's own estimate for a cloud
        return ensembles["handle"].predict(cloud_tensor(c))[0]

    c1, c2, c3 = cloud(8), cloud(0), cloud(8)
    first = est.observe(c1)
    assert torch.allclose(first["handle_pose"], raw(c1), atol=1e-6)  # one look: the network's estimate
    hidden = est.observe(c2)  # no look: the first one, moved out by the opening now
    expect = closed(first, raw(c1)) + hidden["opening"] * opening_direction(hidden["link_pose"], est.open_axis)
    assert torch.allclose(hidden["handle_pose"][:, :3], expect, atol=1e-6)
    assert torch.allclose(est.observe(c3)["handle_pose"], raw(c3), atol=1e-6)  # seen again: the network's
    est.reset()
    assert torch.allclose(est.observe(c2)["handle_pose"], raw(c2), atol=1e-6)  # nothing seen yet: the network's


def test_the_travel_is_at_least_the_opening_plus_the_open_margin_and_the_open_poses_follow():
    from decoup.vision.estimator import opening_direction

    torch.manual_seed(0)
    pts = torch.rand(1, 1200, 9)
    pts[..., 6:] = 0
    pts[0, :8, 6] = 1
    cloud = dict(xyz=pts[..., :3], rgb=pts[..., 3:6], mask=pts[..., 6:] > 0)
    ensembles = {"static": Ensemble(2, sum(SIZES[f] for f in STATIC), (8,), (8,), fields=STATIC),
                 "dynamic": Ensemble(2, sum(SIZES[f] for f in DYNAMIC), (8,), (8,), fields=DYNAMIC)}

    def estimates(travel: float, opening: float):  # the ensembles' travel and opening (the last static / dynamic field)
        ensembles["static"].mean[-1], ensembles["dynamic"].mean[-1] = travel, opening
        return [StateEstimator(ensembles, open_axis=[-1.0, 0.0, 0.0], open_margin=m).observe(cloud) for m in (0, 0.1)]

    plain, margin = estimates(travel=1.0, opening=0.0)  # closed, the travel estimate well beyond: left as it is
    assert torch.allclose(margin["travel"], plain["travel"]) and torch.allclose(margin["handle_open_pose"],
                                                                                plain["handle_open_pose"])
    plain, margin = estimates(travel=0.0, opening=0.5)  # opened past the travel estimate: travel = opening + margin
    assert torch.allclose(plain["travel"], plain["opening"])  # margin 0: never shorter than the opening
    assert torch.allclose(margin["travel"], margin["opening"] + 0.1)
    # The fully-open handle lies the margin beyond the current one, along the drawer's opening direction.
    step = margin["handle_open_pose"][:, :3] - margin["handle_pose"][:, :3]
    axis = opening_direction(margin["link_pose"], torch.tensor([-1.0, 0.0, 0.0]))
    assert torch.allclose(step, 0.1 * axis, atol=1e-5)
