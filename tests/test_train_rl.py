"""train-rl end to end on the smoke preset: a loadable policy, exact-count resume after SIGKILL, seeded
repeatability, bad options."""

import csv
import os
import signal
import subprocess
import sys
import time

import pytest
import torch

from decoup import config
from decoup.artifacts import ArtifactStore
from decoup.rl import policy as policy_mod
from decoup.sim.state import LAYOUT
from decoup.stages.train_rl import checkpoint_dir, updates_due
from tests.conftest import REPO, assert_user_error, run_cli, run_main


def _train(outputs, *extra, timeout=600):
    return run_cli("train-rl", "preset=smoke", f"outputs_dir={outputs}", *extra, timeout=timeout)


def _virtual_joint_drive(env) -> tuple[float, float]:
    env.reset(seed=0)  # the agent is rebuilt at every reset on the CPU backend
    joint = env.unwrapped.agent.robot.active_joints[0]
    return float(joint.damping[0]), float(joint.force_limit[0])


@pytest.mark.sim
def test_smoke_trains_and_writes_a_loadable_policy_whose_worlds_keep_its_drive(tmp_path):
    proc = _train(tmp_path, "rl.floating_drive=[3000,500]")
    assert proc.returncode == 0, proc.stderr[-3000:]
    store = ArtifactStore(tmp_path)
    art = store.resolve("policy")
    m = art.manifest
    assert m["state_layout"] == LAYOUT.version and m["agent"] == "floating_gripper"
    assert m["metrics"]["env_steps"] == 300 and m["metrics"]["updates"] == 100
    phases = m["cost"]["phases"]  # where the run's time went, with the work each phase did
    assert phases["update"]["count"] == 100 and phases["collect"]["count"] >= 300 - 100  # random frames included
    assert phases["evaluate"]["count"] > 0 and phases["checkpoint"]["count"] >= 1
    assert m["cost"]["wall_s"] >= sum(p["wall_s"] for p in phases.values()) - 0.05
    rows = list(csv.DictReader(open(art.file("metrics.csv"))))
    assert [int(r["env_steps"]) for r in rows] == [150, 300]
    pol = policy_mod.load(store, "latest", layout=LAYOUT.version)
    act = pol.act(torch.zeros(4, LAYOUT.dim))
    assert act.shape == (4, 8) and bool((act.abs() <= 1).all())
    with pytest.raises(Exception, match="state_layout"):
        policy_mod.load(store, "latest", layout="decoup-state-v0")

    # The skill acts in worlds with the drive it trained with, whatever the evaluation's own rl.floating_drive;
    # robot.reference_drive overrides the world the robot follows only. Both kinds of world share one process.
    from decoup.stages.evaluate import Evaluator

    assert pol.drive == (3000.0, 500.0)
    ee = Evaluator(config.load(["preset=smoke", "eval.agent=ee", f"outputs_dir={tmp_path}"]), tmp_path)
    robot = Evaluator(config.load(["preset=smoke", "eval.agent=robot", f"outputs_dir={tmp_path}"]), tmp_path)
    stiff = Evaluator(config.load(["preset=smoke", "eval.agent=robot", "robot.reference_drive=[5000,1000]",
                                   f"outputs_dir={tmp_path}"]), tmp_path)
    try:
        for _ in range(2):
            assert _virtual_joint_drive(stiff.rollout.float_env) == (5000.0, 1000.0)
            assert _virtual_joint_drive(ee.rollout.float_env) == _virtual_joint_drive(robot.rollout.float_env) \
                == pol.drive
    finally:
        for ev in (ee, robot, stiff):
            ev.close()


@pytest.mark.sim
def test_killed_run_resumes_with_no_lost_or_repeated_updates(tmp_path):
    # With one oracle demonstration: its buffer is checkpointed too, and its steps earn no updates.
    args = ["preset=smoke", f"outputs_dir={tmp_path}", "rl.total_steps=600", "rl.checkpoint_every=100",
            "rl.workers=1", "rl.demo_episodes=1"]
    cfg = config.load(args)
    ckpt = checkpoint_dir(cfg)
    proc = subprocess.Popen([sys.executable, "-m", "decoup.cli.main", "train-rl", *args], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 300
    while time.time() < deadline:
        latest = ckpt / "LATEST"
        if latest.exists() and int(latest.read_text().split("-")[1]) >= 200:
            break
        time.sleep(0.2)
    else:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("no checkpoint appeared")
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = int((ckpt / "LATEST").read_text().split("-")[1])
    assert killed_at < 600
    assert ArtifactStore(tmp_path).list("policy") == []  # a killed run publishes nothing
    last = ckpt / (ckpt / "LATEST").read_text().strip()
    files = [p for p in last.rglob("*") if p.is_file()]
    assert sum(p.stat().st_size for p in files) < 20e6  # the buffer's filled part, not its 1e6 capacity
    buffer = max((p for p in files if "buffer" in p.parts), key=lambda p: p.stat().st_size)
    data = buffer.read_bytes()
    buffer.write_bytes(data[: len(data) // 2])  # a disk that filled up mid-write
    assert_user_error(run_cli("train-rl", *args, "resume=true"), "damaged checkpoint", "truncated")
    buffer.write_bytes(data)
    resumed = run_cli("train-rl", *args, "resume=true")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "resumed from ckpt-" in resumed.stderr
    manifest = ArtifactStore(tmp_path).resolve("policy").manifest
    assert manifest["cost"]["invocations"] == 2  # the killed run's cost, from its checkpoint, and the resumed one's
    m = manifest["metrics"]
    assert 0 < m["demo_steps"] <= 200 and 600 <= m["env_steps"] < 600 + 50  # whole collector batches
    assert m["updates"] == updates_due(cfg, m["env_steps"], m["demo_steps"])
    rows = list(csv.DictReader(open(ArtifactStore(tmp_path).resolve("policy").file("metrics.csv"))))
    steps = [int(r["env_steps"]) for r in rows]
    assert steps == sorted(set(steps))


@pytest.mark.sim
def test_seeded_runs_repeat(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        proc = _train(out, "seed=3")
        assert proc.returncode == 0, proc.stderr[-3000:]
    wa = torch.load(ArtifactStore(a).resolve("policy").file("policy.pt"))["actor"]
    wb = torch.load(ArtifactStore(b).resolve("policy").file("policy.pt"))["actor"]
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


@pytest.mark.parametrize(("args", "needle"), [
    (["rl.total_steps=-5"], "rl.total_steps"),
    (["rl.agent=hexapod"], "rl.agent"),
    (["--train-size", "7"], "cabinets.train_size"),
    (["rl.hidden=[]"], "rl.hidden"),
    (["rl.gamma=1.5"], "rl.gamma"),
    (["--device", "tpu"], "device"),
    (["rl.demo_ratio=1.5"], "rl.demo_ratio"),
    (["rl.demo_episodes=-1"], "rl.demo_episodes"),
    (["rl.handle_offset_noise=-0.01"], "rl.handle_offset_noise"),
    (["rl.execution_noise=-0.1"], "rl.execution_noise"),
    (["rl.floating_drive=[1e4]"], "rl.floating_drive"),
])
def test_bad_options_fail_with_one_line(tmp_path, args, needle):
    assert_user_error(run_main("train-rl", "preset=smoke", f"outputs_dir={tmp_path}", *args), needle)


@pytest.mark.sim
def test_sac_robot_baseline_trains_and_is_evaluated_directly(tmp_path):
    # With one demonstration, which the robot performs through the QP (the floating gripper's runs get theirs too).
    proc = _train(tmp_path, "--agent", "mobile_panda", "rl.workers=1", "rl.demo_episodes=1", "rl.eval_every=1000")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "oracle demos: 1 episodes" in proc.stderr and "success 1.00" in proc.stderr
    art = ArtifactStore(tmp_path).resolve("policy")
    assert art.manifest["agent"] == "mobile_panda" and art.manifest["state_layout"] == "decoup-robot-state-v1"
    assert art.manifest["metrics"]["demo_steps"] > 0
    ev = run_cli("eval", "preset=smoke", "--agent", "robot", f"outputs_dir={tmp_path}")
    assert ev.returncode == 0, ev.stderr[-3000:]
    res = ArtifactStore(tmp_path).resolve("results")
    assert res.manifest["variant"] == "sac-robot+demos" and res.manifest["parents"]["policy"] == art.id
    # A policy given by path from another outputs directory: the results land there, the lineage names it.
    other = tmp_path / "other"
    ev = run_cli("eval", "preset=smoke", "--agent", "robot", "--policy", str(art.path), "eval.episodes=1",
                 f"outputs_dir={other}")
    assert ev.returncode == 0, ev.stderr[-3000:]
    assert ArtifactStore(other).resolve("results").manifest["parents"]["policy"] == art.id
    assert_user_error(run_cli("eval", "preset=smoke", "--agent", "ee", f"outputs_dir={tmp_path}"), "--agent robot")


@pytest.mark.sim
def test_handle_noise_moves_only_the_observed_handle_and_holds_its_offset_for_the_episode():
    from tensordict import TensorDict

    from decoup.rl.torchrl_env import DrawerEnv
    from decoup.sim import catalog

    cfg = config.load(["preset=smoke"])
    specs = catalog.select(cfg.cabinets)
    noisy, clean = (DrawerEnv(cfg, cabinets=specs, num_envs=1, handle_noise=h) for h in ((0.01, 0.0), (0.0, 0.0)))
    handle = [LAYOUT.slices[f].start + i for f in ("handle_pose", "handle_open_pose") for i in range(3)]
    errs = []
    for episode in range(2):
        for env in (noisy, clean):
            env.set_seed(episode)
        tds = [env.reset() for env in (noisy, clean)]
        for t in range(3):
            diff = tds[0]["observation"] - tds[1]["observation"]
            rest = torch.ones(LAYOUT.dim, dtype=torch.bool)
            rest[handle] = False
            assert torch.equal(diff[0, rest], torch.zeros(int(rest.sum())))  # the rest, and the truth, untouched
            d = diff[0, handle].reshape(2, 3)
            assert torch.allclose(d[0], d[1], atol=1e-6) and float(d.abs().max()) > 0
            errs.append((episode, d[0]))
            act = TensorDict(action=torch.zeros(1, 8), batch_size=[1])
            tds = [env.step(act.clone())["next"] for env in (noisy, clean)]
    first = [e for ep, e in errs if ep == 0]
    assert all(torch.allclose(first[0], e, atol=1e-6) for e in first)  # held for the episode (no jitter)
    assert not torch.allclose(first[0], errs[-1][1], atol=1e-4)  # drawn again at the next reset
    noisy.close()
    clean.close()


@pytest.mark.sim
def test_execution_noise_moves_the_hand_off_its_command_and_leaves_the_fingers_and_the_recorded_action():
    from tensordict import TensorDict

    from decoup.rl.torchrl_env import DrawerEnv
    from decoup.sim import catalog

    cfg = config.load(["preset=smoke"])
    specs = catalog.select(cfg.cabinets)
    noisy, clean = (DrawerEnv(cfg, cabinets=specs, num_envs=1, execution_noise=s) for s in (0.1, 0.0))
    try:
        for env in (noisy, clean):
            env.set_seed(3)
        tds = [env.reset() for env in (noisy, clean)]
        assert torch.equal(tds[0]["observation"], tds[1]["observation"])
        action = torch.zeros(1, 8)
        action[:, -2:] = -1.0  # close the fingers
        outs = [env.step(TensorDict(action=action.clone(), batch_size=[1])) for env in (noisy, clean)]
        assert all(torch.equal(o["action"], action) for o in outs)  # the transition keeps the command
        q = [env.maniskill.agent.robot.get_qpos()[0] for env in (noisy, clean)]
        assert float((q[0][:6] - q[1][:6]).abs().max()) > 1e-3  # the hand went elsewhere (~2.5 mm a step)
        assert torch.allclose(q[0][6:], q[1][6:], atol=1e-4)  # the fingers did not
    finally:
        noisy.close()
        clean.close()


@pytest.mark.sim
def test_robot_demonstrations_are_the_robots_own_transitions_as_its_env_replays_them():
    """SAC-robot's demonstrations: the oracle through the QP succeeds, and replaying the recorded 13-D actions
    open-loop in a fresh robot env reproduces the recorded observations and rewards."""
    from tensordict import TensorDict

    from decoup.rl import demos
    from decoup.rl.torchrl_env import DrawerEnv
    from decoup.sim import catalog
    from decoup.sim.state import ROBOT_LAYOUT

    cfg = config.load(["preset=smoke", "rl.agent=mobile_panda"])
    specs = catalog.select(cfg.cabinets)
    env = DrawerEnv(cfg, agent="mobile_panda", cabinets=specs, num_envs=1)
    try:
        torch.manual_seed(0)
        data = demos.record_robot(env, specs, 1, seed=5, max_steps=cfg.sim.max_episode_steps)
        n = data.numel()
        assert data["action"].shape == (n, 13) and data["observation"].shape == (n, ROBOT_LAYOUT.dim)
        assert bool(data["next", "success"][-1]) and bool(data["next", "terminated"][-1])
        assert not bool(data["next", "done"][:-1].any())
        assert torch.equal(data["next", "observation"][:-1], data["observation"][1:])
        assert bool((data["next", "reward"] <= 0).all())  # the training reward's shift
        torch.manual_seed(0)  # the robot's base placement draws from torch's generator
        env.set_seed(5)
        td = env.reset()
        assert torch.allclose(td["observation"], data["observation"][:1], atol=1e-5)
        for t in range(n):
            td = env.step(TensorDict(action=data["action"][t:t + 1], batch_size=[1]))["next"]
            assert torch.allclose(td["observation"], data["next", "observation"][t:t + 1], atol=1e-3), t
            assert torch.allclose(td["reward"], data["next", "reward"][t:t + 1], atol=1e-4), t
    finally:
        env.close()
