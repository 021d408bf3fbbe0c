"""decoup collect: MCAP shards that read back with their schemas and declared frame counts; resume keeps
complete shards and redoes a partial one."""

import json

import pytest

from decoup import config
from decoup.artifacts import ArtifactStore
from decoup.stages.collect import STATE_FIELDS, ShardMaker, run_key, shard_plan
from decoup.viz.mcap_io import read_frames, shard_metadata
from tests.conftest import assert_user_error, run_cli, run_main


def _episodes_in(art):
    eps = []
    for shard in json.loads(art.file("info.json").read_text())["shards"]:
        eps += [f["episode"] for f in read_frames(art.file(shard["file"])) if f["step"] == 0]
    return eps


@pytest.mark.sim
def test_smoke_collect_writes_mcap_that_reads_back(tmp_path):
    from mcap.reader import make_reader

    proc = run_cli("collect", "preset=smoke", f"outputs_dir={tmp_path}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    art = ArtifactStore(tmp_path).resolve("dataset")
    info = json.loads(art.file("info.json").read_text())
    assert art.manifest["metrics"]["frames"] == info["frames"] == sum(s["frames"] for s in info["shards"])
    total = 0
    for shard in info["shards"]:
        path = art.file(shard["file"])
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        schemas = {s.name: json.loads(s.data) for s in summary.schemas.values()}
        assert set(schemas) == {"foxglove.PointCloud", "foxglove.FrameTransform", "decoup.ObjectState"}
        assert all(s.encoding == "jsonschema" for s in summary.schemas.values())
        counts = {c.topic: summary.statistics.channel_message_counts[i] for i, c in summary.channels.items()}
        assert counts["/robot/points"] == counts["/object_state"] == shard["frames"] == counts["/tf"] // 2
        frames = list(read_frames(path))
        assert len(frames) == shard["frames"] == int(shard_metadata(path)["shard"]["frames"])
        for fr in frames:
            assert fr["xyz"].shape == (1200, 3) and fr["mask"].shape == (1200, 3)
            assert set(fr["state"]) == set(STATE_FIELDS)
            assert set(schemas["decoup.ObjectState"]["properties"]) >= set(STATE_FIELDS)
        total += len(frames)
    assert total == info["frames"] and sorted(set(_episodes_in(art))) == [0, 1]
    assert art.manifest["state_layout"] == "decoup-state-v1"


@pytest.mark.sim
def test_resume_keeps_complete_shards_and_redoes_the_partial_one(tmp_path):
    args = ["preset=smoke", f"outputs_dir={tmp_path}"]
    cfg = config.load(args)
    work = tmp_path / "collect" / ".work" / run_key(cfg)
    work.mkdir(parents=True)
    maker = ShardMaker(cfg, tmp_path)  # what a killed run leaves: shard 0 complete, shard 1 half written
    try:
        maker.write(work / "shard-0000.mcap", shard_plan(cfg)[0])
    finally:
        maker.close()
    (work / "shard-0001.mcap.tmp").write_bytes(b"\x89MCAP0\r\n half a shard")
    first = (work / "shard-0000.mcap").read_bytes()
    (work / "shard-0001.mcap").write_bytes(first[: len(first) // 2])  # a complete name on a truncated file
    proc = run_cli("collect", *args, "resume=true")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "shard shard-0001.mcap is damaged" in proc.stderr
    assert "resuming: 1 of 2 shards complete" in proc.stderr
    art = ArtifactStore(tmp_path).resolve("dataset")
    assert art.file("shard-0000.mcap").read_bytes() == first  # kept, not redone
    assert sorted(_episodes_in(art)) == [0, 1]  # each episode once, none partial
    assert not list(art.path.glob("*.tmp"))


@pytest.mark.sim
def test_a_bit_flipped_finished_shard_is_refused_by_readers_and_collected_again_on_resume(tmp_path):
    """A finished shard whose bytes changed after it was renamed into place (its sha256 is recorded beside it):
    the readers and `decoup view` refuse it with one line, resume collects it again, and the dataset published is
    the one an undisturbed run writes."""
    from decoup.viz.mcap_io import DamagedShard

    args = ["preset=smoke", f"outputs_dir={tmp_path}"]
    cfg = config.load(args)
    work = tmp_path / "collect" / ".work" / run_key(cfg)
    work.mkdir(parents=True)
    maker = ShardMaker(cfg, tmp_path)
    try:
        for i, eps in enumerate(shard_plan(cfg)):
            maker.write(work / f"shard-{i:04d}.mcap", eps)
    finally:
        maker.close()
    shard = work / "shard-0001.mcap"
    good = shard.read_bytes()
    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 0x10
    shard.write_bytes(bytes(flipped))
    with pytest.raises(DamagedShard, match="shard-0001.mcap is damaged"):
        list(read_frames(shard))
    assert_user_error(run_main("view", str(shard)), "not a readable MCAP file")
    proc = run_cli("collect", *args, "resume=true")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "shard shard-0001.mcap is damaged" in proc.stderr and "resuming: 1 of 2 shards complete" in proc.stderr
    art = ArtifactStore(tmp_path).resolve("dataset")
    assert art.file("shard-0001.mcap").read_bytes() == good
    assert not list(art.path.glob("*.mcap.sha256"))  # the records stay in the work folder
    again = run_main("collect", *args, "resume=true")
    assert again.returncode == 0 and "this run finished and published dataset" in again.stderr, again.stderr
    assert len(ArtifactStore(tmp_path).list("dataset")) == 1


@pytest.mark.sim
def test_a_publish_that_fails_at_any_write_keeps_every_shard_for_resume(tmp_path, monkeypatch):
    """Disk full at each write of the publish (the shards into the artifact, info.json, the manifest): the command
    ends with one line, no artifact appears, and the same command with resume=true publishes the shards intact."""
    import errno
    import os
    from pathlib import Path

    import decoup.artifacts as artifacts
    from decoup.stages import collect

    args = ["collect", "preset=smoke", f"outputs_dir={tmp_path}"]
    work = tmp_path / "collect" / ".work" / run_key(config.load(args[1:]))
    full = OSError(errno.ENOSPC, "No space left on device")

    def fail(*_, **__):
        raise full

    real_write_text = Path.write_text
    faults = [(collect, "_link_or_copy", fail),
              (Path, "write_text", lambda self, *a, **k: fail() if self.name == "info.json" else real_write_text(
                  self, *a, **k)),
              (artifacts, "write_json_atomic", fail)]
    shards = None
    for n, (owner, name, fault) in enumerate(faults):
        with monkeypatch.context() as m:
            m.setattr(owner, name, fault)
            proc = run_main(*args, *(["resume=true"] if n else []))
        last = proc.stderr.strip().splitlines()[-1]  # after the progress lines: one line, no traceback
        assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
        assert last.startswith("decoup: error: No space left on device") and "resume=true" in last
        assert not ArtifactStore(tmp_path).list("dataset")
        now = {p.name: p.read_bytes() for p in sorted(work.glob("shard-*.mcap"))}
        assert len(now) == 2 and (shards is None or now == shards)  # nothing lost, nothing redone
        shards = now
    proc = run_main(*args, "resume=true")
    assert proc.returncode == 0, proc.stderr[-3000:]
    art = ArtifactStore(tmp_path).resolve("dataset")  # verifies every file's hash
    assert {name: art.file(name).read_bytes() for name in shards} == shards and not work.exists()
    assert os.path.isfile(art.file("info.json"))


def test_collect_errors(tmp_path):
    assert_user_error(run_main("collect", "preset=smoke", "--split", "all", f"outputs_dir={tmp_path}"), "split")
    assert_user_error(run_main("collect", "preset=smoke", "--skill", "latest", f"outputs_dir={tmp_path}"),
                      "decoup train-rl")
