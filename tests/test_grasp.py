"""The grasp test (`ee_close_to_handle`) reads the robot's fingers as it reads the floating gripper's, and the
episode tally tells a drawer opened by the grasp from one opened with the fingers outside the grasp box."""

import numpy as np
import pytest
import torch

from decoup import config, seeds
from decoup.sim.episode import HOOKED_SHARE, EpisodeTally

CLOSED = 0.02  # m: a finger joint below this has closed (open is 0.04)


def _step_info(close: bool, opening: float, dist: float = 0.0) -> dict:
    return dict(success=torch.tensor([opening >= 0.9]), ee_close_to_handle=torch.tensor([close]),
                dist_ee_to_handle=torch.tensor([[dist, dist]]), opening_frac=torch.tensor([opening]))


def _tally(steps) -> dict:
    tally = EpisodeTally()
    for close, opening in steps:
        tally.add(torch.zeros(1), _step_info(close, opening, 0.0 if close else 0.012))
    return tally.record()


def test_a_drawer_pulled_by_its_grasp_is_not_hooked():
    rec = _tally([(False, 0.0), (True, 0.0), (True, 0.4), (True, 0.95)])
    assert rec["grasped"] and rec["success"] and not rec["hooked"]
    assert rec["opened_ungrasped"] == 0.0


def test_a_drawer_opened_with_the_fingers_outside_the_box_is_hooked():
    rec = _tally([(False, 0.0), (False, 0.3), (False, 0.7), (False, 0.95)])
    assert rec["success"] and not rec["grasped"] and rec["hooked"]
    assert rec["opened_ungrasped"] == pytest.approx(0.95)
    assert rec["reach_cm"] == pytest.approx(1.2)


def test_only_outward_motion_outside_the_box_counts():
    # grasped for the first 0.4, let go, the drawer springs back 0.1 and is dragged out again to 0.95
    rec = _tally([(True, 0.2), (True, 0.4), (False, 0.3), (False, 0.95)])
    assert rec["grasped"] and rec["opened_ungrasped"] == pytest.approx(0.65)
    assert rec["hooked"] == (0.65 >= HOOKED_SHARE)


@pytest.fixture(scope="module")
def cfg():
    return config.load(["preset=smoke"])


@pytest.mark.sim
@pytest.mark.parametrize("agent", ["floating_gripper", "mobile_panda"])
def test_pad_points_lie_on_each_fingers_rubber_tip(cfg, agent):
    from decoup.sim.env import make_env

    env = make_env(cfg, agent=agent)
    try:
        env.reset(seed=3)
        a = env.unwrapped.agent
        for k, link in enumerate((a.finger1_link, a.finger2_link)):
            boxes = [(s.local_pose, np.asarray(s.half_size)) for s in link._objs[0].get_collision_shapes()
                     if hasattr(s, "half_size")]
            pose, half = max(boxes, key=lambda b: b[0].p[2])  # the tip: the box farthest out along the finger
            T = np.linalg.inv(pose.to_transformation_matrix())
            pads = a.pad_points_local[k].numpy()
            in_tip = pads @ T[:3, :3].T + T[:3, 3]
            # on the face towards the other finger (the link's y = 0 plane, the tip's -y or +y face) ...
            np.testing.assert_allclose(np.abs(in_tip[:, 1]), half[1], atol=5e-4)
            assert np.sign(in_tip[0, 1]) == (-1.0 if k == 0 else 1.0)
            # ... across its width at the middle, and along its length
            np.testing.assert_allclose(in_tip[:, 0], 0.0, atol=1e-6)
            assert (np.abs(in_tip[:, 2]) <= half[2] + 1e-6).all()
            assert np.ptp(in_tip[:, 2]) >= 0.9 * 2 * half[2]
    finally:
        env.close()


@pytest.mark.sim
def test_the_robots_fingers_closed_around_the_handle_count_as_grasped_as_the_floating_grippers():
    """The robot follows the oracle; every step the floating gripper is put where the robot is (as the tracker
    does), and both worlds' grasp tests must read the same distances and the same verdict."""
    from decoup.control.sync import mirror
    from decoup.rollout import Hook, Rollout
    from decoup.sim import catalog

    seen = []

    class SameTest(Hook):
        def after_step(self, rollout, t, out):
            info, robot, floating = out[4], rollout.acting, rollout.floating
            mirror(floating, robot)
            fi = floating.evaluate()
            fingers = robot.agent.robot.get_qpos()[0, robot.agent.finger_index]
            seen.append((info["dist_ee_to_handle"][0].numpy(), fi["dist_ee_to_handle"][0].numpy(),
                         bool(info["ee_close_to_handle"][0]), bool(fi["ee_close_to_handle"][0]),
                         bool((fingers < CLOSED).all()), float(info["opening_frac"][0])))

    cfg = config.load(["preset=smoke", "cabinets.split=val"])
    specs = catalog.select(cfg.cabinets)
    rollout = Rollout(cfg, specs, None, "robot")
    try:
        record, _ = rollout.episode(seeds.evaluation(0, 0), dict(reconfigure=True, cabinet_index=0),
                                    hooks=[SameTest()])
    finally:
        rollout.close()
    robot_d, float_d = np.array([s[0] for s in seen]), np.array([s[1] for s in seen])
    np.testing.assert_allclose(robot_d, float_d, atol=1e-4)
    assert [s[2] for s in seen] == [s[3] for s in seen]
    assert record["success"] and record["grasped"] and not record["hooked"]
    assert record["reach_cm"] == 0.0 and record["opened_ungrasped"] < 0.01
    # the test fires once the robot's fingers have closed on the handle, and holds while the drawer opens
    first = next(t for t, s in enumerate(seen) if s[2])
    assert all(s[4] for s in seen[first + 1:])
    assert all(s[2] for s in seen if s[5] > 0.05)
