"""Episode recordings (.rrd + MCAP) and `decoup view`, on synthetic frames: no simulator."""

import base64
import json
import sys

import numpy as np
import pytest
import rerun as rr
from mcap.reader import make_reader
from rerun.chunk import RrdReader

from decoup.viz import view
from decoup.viz.mcap_io import decode_points
from decoup.viz.recording import EpisodeRecording, Frame, mcap_summary, rrd_entities
from tests.conftest import assert_user_error, run_cli, run_main

JOINTS = ["base_x", "base_y", "base_yaw", "torso_lift", *[f"arm_joint{i}" for i in range(1, 8)]]
STEPS, N = 5, 64
META = {"cabinet": "proc-0003", "seed": 7, "variant": "robot-s", "success": True}


@pytest.fixture(autouse=True)
def strict_rerun():
    """Make a malformed rerun archetype fail the test instead of logging a warning."""
    before = rr.strict_mode()
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(before)


def _pose(rng) -> tuple[np.ndarray, np.ndarray]:
    q = rng.normal(size=4)
    return rng.normal(size=3), q / np.linalg.norm(q)


def _frames(robot: bool, seed: int = 0) -> list[Frame]:
    rng = np.random.default_rng(seed)
    frames = []
    for t in range(STEPS):
        points = None
        if robot:
            masks = rng.random((N, 3)) < 0.3
            points = (rng.normal(size=(N, 3)).astype(np.float32), rng.random((N, 3)).astype(np.float32), masks)
        frames.append(Frame(step=t, time_s=t * 0.05, hand=_pose(rng), gripper=_pose(rng) if robot else None,
                            reward=float(t) / STEPS, success=t == STEPS - 1,
                            joint_vel=rng.normal(size=len(JOINTS)) if robot else None, points=points))
    return frames


def _record(stem, robot: bool) -> tuple[list[Frame], tuple]:
    frames = _frames(robot)
    rec = EpisodeRecording(stem, META, JOINTS if robot else None)
    for f in frames:
        rec.add(f)
    return frames, rec.save()


def test_robot_recording_files_and_mcap_channels(tmp_path):
    frames, (rrd, mcap) = _record(tmp_path / "episode-000", robot=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode-000.mcap", "episode-000.rrd"]  # no temp files
    assert mcap_summary(mcap) == {
        "/points": {"schema": "foxglove.PointCloud", "messages": STEPS},
        "/tf": {"schema": "foxglove.FrameTransform", "messages": 2 * STEPS},
        "/joint_velocity": {"schema": "decoup.JointVelocity", "messages": STEPS},
        "/reward": {"schema": "decoup.Reward", "messages": STEPS},
    }
    with open(mcap, "rb") as fh:
        reader = make_reader(fh)
        msgs = [(ch.topic, json.loads(m.data)) for _, ch, m in reader.iter_messages()]
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    assert meta["episode"] == {k: str(v) for k, v in META.items()}
    clouds = [decode_points(base64.b64decode(m["data"])) for topic, m in msgs if topic == "/points"]
    for f, (xyz, rgb, mask) in zip(frames, clouds, strict=True):
        np.testing.assert_allclose(xyz, f.points[0], rtol=0, atol=1e-6)
        np.testing.assert_allclose(rgb, f.points[1], atol=1 / 255)
        assert (mask == f.points[2]).all()
    tf = [m for topic, m in msgs if topic == "/tf"]
    assert [m["child_frame_id"] for m in tf[:2]] == ["hand", "gripper"]
    assert tf[0]["rotation"]["w"] == pytest.approx(frames[0].hand[1][0])
    joints = [m for topic, m in msgs if topic == "/joint_velocity"]
    assert joints[2][JOINTS[3]] == pytest.approx(frames[2].joint_vel[3])
    assert [m["success"] for topic, m in msgs if topic == "/reward"] == [False] * (STEPS - 1) + [True]


def test_robot_recording_rrd_entities(tmp_path):
    _, (rrd, _) = _record(tmp_path / "episode-000", robot=True)
    assert rrd_entities(rrd) == {
        "meta", "world", "world/points", "world/points_masked", "world/hand", "world/gripper",
        "world/hand_trajectory", "world/gripper_trajectory", "reward", "success", *(f"joints/{j}" for j in JOINTS)}
    reader = RrdReader(rrd)
    assert [r.application_id for r in reader.recordings()] == ["decoup"]
    assert [c.name for c in reader.store().schema().index_columns()] == ["step", "time"]  # no wall-clock log_time


def test_ee_recording(tmp_path):
    _, (rrd, mcap) = _record(tmp_path / "ee" / "episode-001", robot=False)
    assert mcap_summary(mcap) == {"/tf": {"schema": "foxglove.FrameTransform", "messages": STEPS},
                                  "/reward": {"schema": "decoup.Reward", "messages": STEPS}}
    assert rrd_entities(rrd) == {"meta", "world", "world/hand", "world/hand_trajectory", "reward", "success"}


def test_failed_save_leaves_no_file(tmp_path, monkeypatch):
    rec = EpisodeRecording(tmp_path / "episode-000", META, JOINTS)
    rec.add(_frames(robot=True)[0])

    def broken(path):
        path.write_bytes(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(rec, "_write_mcap", broken)
    with pytest.raises(OSError):
        rec.save()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode-000.rrd"]


def test_view_missing_and_unsupported_paths(tmp_path):
    assert_user_error(run_cli("view", str(tmp_path / "nope.rrd")), "no such file", "nope.rrd")
    (tmp_path / "notes.txt").write_text("x")
    assert_user_error(run_cli("view", str(tmp_path / "notes.txt")), "not a recording", "notes.txt")
    empty = tmp_path / "empty"
    empty.mkdir()
    assert_user_error(run_cli("view", str(empty)), "no .rrd or .mcap recordings")
    (tmp_path / "cut.mcap").write_bytes(b"\x89MCAP0\r\n then nothing")
    assert_user_error(run_main("view", str(tmp_path / "cut.mcap")), "not a readable MCAP file")
    (tmp_path / "garbage.rrd").write_bytes(b"not a recording at all")
    assert_user_error(run_main("view", str(tmp_path / "garbage.rrd")), "not a readable rerun recording")


@pytest.fixture
def no_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")


def test_view_without_display_prints_instructions(tmp_path, no_display, monkeypatch, capsys):
    monkeypatch.setattr(view.subprocess, "run", lambda *a, **k: pytest.fail("spawned a viewer without a display"))
    _, (rrd, mcap) = _record(tmp_path / "recordings" / "episode-000", robot=True)
    assert view.run(str(rrd)) == 0
    out = capsys.readouterr().out
    assert "no display" in out and "--serve-web" in out and len(out.strip().splitlines()) == 2
    assert view.run(str(mcap)) == 0
    out = capsys.readouterr().out.strip()
    assert "Foxglove" in out and "/points (foxglove.PointCloud, 5)" in out and len(out.splitlines()) == 1
    assert view.run(str(tmp_path)) == 0
    out = capsys.readouterr().out
    assert "recordings/episode-000.rrd" in out and "recordings/episode-000.mcap" in out


def test_view_with_display_spawns_rerun(tmp_path, monkeypatch):
    _, (rrd, _) = _record(tmp_path / "episode-000", robot=False)
    monkeypatch.setenv("DISPLAY", ":0")
    calls = []
    monkeypatch.setattr(view.subprocess, "run", lambda cmd: calls.append(cmd) or type("P", (), {"returncode": 0}))
    assert view.run(str(rrd)) == 0
    assert calls == [[sys.executable, "-m", "rerun", str(rrd)]]
