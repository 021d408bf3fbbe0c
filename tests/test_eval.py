"""decoup eval: records and aggregates (CI arithmetic), the two worlds kept in sync, the robot tracking the
oracle-driven gripper, locked joints, error paths."""

import json

import numpy as np
import pytest
import torch

from decoup import config
from decoup.artifacts import ArtifactStore
from decoup.sim import catalog
from decoup.stages.evaluate import aggregate
from decoup.stats import mean_ci95
from tests.conftest import assert_user_error, run_cli, run_main


def test_ci95_matches_the_t_interval():
    m, h = mean_ci95([0.8, 0.6, 0.7])
    assert m == pytest.approx(0.7)
    assert h == pytest.approx(4.303 * 0.1 / np.sqrt(3), rel=1e-3)  # t(0.975, 2) * sd / sqrt(n)
    assert np.isnan(mean_ci95([0.5])[1])


def test_aggregate_success_is_the_mean_of_per_seed_rates():
    eps = [dict(seed=s, success=ok, length=n, ret=-1.0, ee_pos_err_cm=0.1, max_qdot=q)
           for s, ok, n, q in [(0, True, 50, 1.0), (0, False, 200, 2.0), (1, True, 60, 0.5), (1, True, 70, 3.0)]]
    agg = aggregate(eps, [0, 1])
    assert agg["success_rate"] == pytest.approx(0.75)
    assert agg["success_ci95"] == pytest.approx(12.706 * np.std([0.5, 1.0], ddof=1) / np.sqrt(2))
    assert agg["mean_length"] == pytest.approx((125 + 65) / 2)
    assert agg["max_qdot"] == 3.0 and agg["ee_pos_err_cm"] == pytest.approx(0.1)


@pytest.mark.sim
def test_mirror_puts_the_floating_world_where_the_robot_is():
    from decoup.control.sync import mirror
    from decoup.sim.env import make_env

    cfg = config.load(["preset=smoke"])
    fe, re = make_env(cfg), make_env(cfg, agent="mobile_panda")
    try:
        opts = dict(reconfigure=True, cabinet_index=2, target_drawer=0)
        fe.reset(seed=7, options=opts)
        re.reset(seed=7, options=opts)
        fu, ru = fe.unwrapped, re.unwrapped
        assert fu.episode_specs[0].id == ru.episode_specs[0].id and fu.target_index == ru.target_index
        assert torch.allclose(fu.travel, ru.travel)
        q = ru.cabinet.get_qpos().clone()
        q[0, ru.target_link.joint.active_index[0]] = 0.05
        ru.cabinet.set_qpos(q)
        for _ in range(3):
            re.step(torch.rand(13) * 0.4 - 0.2)
        mirror(fu, ru)
        pf, Rf = fu.hand_pose()
        pr, Rr = ru.hand_pose()
        assert torch.allclose(pf, pr, atol=1e-4) and torch.allclose(Rf, Rr, atol=1e-4)
        # moving as it moves (PhysX's link velocities: at the same centre of mass)
        hf, hr = fu.agent.hand, ru.agent.hand
        assert float(hr.angular_velocity.norm()) > 0.1
        assert torch.allclose(hf.linear_velocity, hr.linear_velocity, atol=2e-3)
        assert torch.allclose(hf.angular_velocity, hr.angular_velocity, atol=2e-3)
        assert torch.allclose(fu.cabinet.get_qpos(), ru.cabinet.get_qpos())
        assert fu.control_freq == ru.control_freq  # one clock
    finally:
        fe.close()
        re.close()


def test_the_world_the_robot_follows_has_the_skills_drive_unless_the_reference_drive_is_given():
    from decoup.sim.env import reference_drive
    assert reference_drive(config.load([])) == (1e4, 2000)  # the oracle's world: rl.floating_drive
    assert reference_drive(config.load(["rl.floating_drive=[3000,500]"])) == (3000, 500)
    assert reference_drive(config.load([]), (3000.0, 500.0)) == (3000, 500)  # a skill's own
    assert reference_drive(config.load(["robot.reference_drive=[5000,1000]"]), (3000.0, 500.0)) == (5000, 1000)
    assert_user_error(run_main("eval", "robot.reference_drive=[1e4]"), "robot.reference_drive")
    assert_user_error(run_main("eval", "rl.floating_drive=[]"), "rl.floating_drive")


@pytest.mark.sim
def test_eval_ee_and_robot_with_the_oracle(tmp_path):
    for agent in ("ee", "robot"):
        proc = run_cli("eval", "preset=smoke", "policy=oracle", f"agent={agent}", "split=test",
                       "eval.episodes=2", f"outputs_dir={tmp_path}")
        assert proc.returncode == 0, proc.stderr[-3000:]
    store = ArtifactStore(tmp_path)
    arts = store.list("results")
    assert [a.manifest["variant"] for a in arts] == ["ee-s", "robot-s"]
    robot = arts[1]
    eps = [json.loads(x) for x in robot.file("episodes.jsonl").read_text().splitlines()]
    test_ids = catalog.load_catalog("default").splits[0]["test"]
    assert [e["cabinet"] for e in eps] == test_ids[:2]  # cabinets of the split taken in turn
    m = robot.manifest["metrics"]
    assert m["success_rate"] == 1.0
    episodes = robot.manifest["cost"]["phases"]["episodes"]
    assert episodes["unit"] == "env steps" and episodes["count"] == sum(e["length"] for e in eps)
    for art in arts:  # the oracle's fingers close around every handle (and a success needs nothing less)
        assert art.manifest["metrics"]["grasp_rate"] == 1.0 and art.manifest["metrics"]["reach_cm"] < 1.0
    assert all(e["grasped"] and e["reach_cm"] < 1.0 for e in eps)
    assert m["max_qdot"] < np.pi  # the arm stays under its velocity limit (impact kicks included: 5% margin)
    assert m["ee_pos_err_cm"] < 1.0
    info = json.loads(robot.file("eval_info.json").read_text())
    assert info["aggregated"]["episodes"] == 2 and info["skill"] == "oracle" and info["controller"] == "qp"
    assert [r["episodes"] for r in info["per_seed"]] == [2]
    assert info["cell"] == dict(variant="robot-s", cabinets="default", split="test", robot="mobile_panda",
                                skill="oracle", settings=[])  # the cell it measured, under its day's defaults
    traces = np.load(robot.file("traces.npz"))
    assert traces["qdot"].shape == (sum(e["length"] for e in eps), 11)
    assert np.abs(traces["qdot"][:, 4:]).max() == pytest.approx(m["max_qdot"])
    assert list(np.unique(traces["episode"])) == [0, 1]


@pytest.mark.sim
def test_parallel_eval_repeats_the_serial_one_and_records(tmp_path):
    common = ("eval", "preset=smoke", "policy=oracle", "agent=ee", "eval.episodes=3", "sim.max_episode_steps=30")
    assert run_cli(*common, "eval.workers=1", f"outputs_dir={tmp_path}").returncode == 0
    proc = run_cli(*common, "eval.workers=2", "eval.record=1", f"outputs_dir={tmp_path}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    serial, parallel = ArtifactStore(tmp_path).list("results")
    keep = ("episode", "seed", "cabinet", "drawer", "success", "length", "ret")
    rows = lambda a: [{k: e[k] for k in keep}  # noqa: E731
                      for e in map(json.loads, a.file("episodes.jsonl").read_text().splitlines())]
    assert rows(serial) == rows(parallel)  # seeded episodes: the worker count changes nothing
    files = sorted(p.name for p in (parallel.path / "recordings").iterdir())
    assert files == ["ee-s-seed0-ep0000.mcap", "ee-s-seed0-ep0000.rrd"]
    assert "recordings/ee-s-seed0-ep0000.mcap" in parallel.manifest["files"]  # hashed like every file


@pytest.mark.sim
def test_locked_joint_never_moves_in_the_robot_episode():
    from decoup.rollout import Hook, Rollout
    from decoup.sim import catalog

    cfg = config.load(["preset=smoke", "controller.kind=qp_uniform", "robot.locked_joints=[right_panda_joint4]"])
    qs = []

    class Joint(Hook):
        def after_step(self, rollout, t, out):
            qs.append(float(rollout.acting.agent.robot.get_qpos()[0, 7]))

    rollout = Rollout(cfg, catalog.select(cfg.cabinets), None, "robot")
    try:
        rollout.reset(1, dict(reconfigure=True))  # the episode's start: the same seed resets it the same way
        q0 = float(rollout.acting.agent.robot.get_qpos()[0, 7])
        rollout.episode(1, dict(reconfigure=True), max_steps=40, hooks=[Joint()])
        assert len(qs) == 40 and max(abs(q - q0) for q in qs) < 2e-3
    finally:
        rollout.close()


def test_eval_errors(tmp_path):
    assert_user_error(run_main("eval", "preset=smoke", f"outputs_dir={tmp_path}"), "decoup train-rl")
    assert_user_error(run_main("eval", "agent=arm", f"outputs_dir={tmp_path}"), "eval.agent")
    assert_user_error(run_main("eval", "controller=mpc"), "controller.kind")
    assert_user_error(run_main("eval", "robot.locked_joints=[elbow]"), "robot.locked_joints")
    assert_user_error(run_main("eval", "eval.open_margin=-0.1"), "eval.open_margin")


def test_the_handle_ablation_moves_only_the_handle_position_and_repeats_per_seed():
    from decoup.control.sync import HandlePerturbation
    from decoup.sim.state import LAYOUT

    class Echo:  # a driver that returns the state it was given
        def act(self, env, obs):
            return obs

    state = torch.zeros(1, LAYOUT.dim)
    hp = LAYOUT.slices["handle_pose"]
    moved = HandlePerturbation(Echo(), [0.02, 0.0, -0.01], 0.0).act(None, state)
    assert moved[0, hp.start:hp.start + 3].tolist() == pytest.approx([0.02, 0.0, -0.01])
    assert float(moved.abs().sum()) == pytest.approx(0.03)  # nothing else changed
    noisy = HandlePerturbation(Echo(), [], 0.01)
    noisy.reseed(7)
    a = noisy.act(None, state)
    noisy.reseed(7)
    assert torch.equal(noisy.act(None, state), a) and float(a[0, hp.start:hp.start + 3].abs().sum()) > 0
    assert_user_error(run_main("eval", "eval.handle_offset=[0.02,0]"), "eval.handle_offset")
    assert_user_error(run_main("eval", "--check", "eval.handle_noise=0.01", "eval.state=vision"), "eval.handle_noise")
    assert_user_error(run_main("eval", "--check", "eval.handle_offset=[0.02,0,0]", "eval.policy=oracle"),
                      "the oracle reads the simulator")


def test_an_interrupted_recording_evaluation_leaves_no_recordings_folder(tmp_path, monkeypatch):
    from decoup.stages import evaluate

    def interrupted(cfg, store, variant, policy_ref, jobs, recorded, rec_dir):
        rec_dir.mkdir(parents=True)
        (rec_dir / "robot-s-seed0-ep0000.rrd").write_bytes(b"half")
        raise KeyboardInterrupt

    monkeypatch.setattr(evaluate, "_episodes", interrupted)
    cfg = config.load(["preset=smoke", "eval.policy=oracle", "eval.record=1", f"outputs_dir={tmp_path}"])
    with pytest.raises(KeyboardInterrupt):
        evaluate.run(cfg)
    assert not list((tmp_path / "results").glob(".recordings-*"))
