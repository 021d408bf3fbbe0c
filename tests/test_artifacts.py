"""The artifact store: atomic publication, hash verification, resolution by id/path/latest, lineage, errors."""

import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from decoup.artifacts import ArtifactStore, write_manifest
from decoup.errors import UserError


def _write(store, kind="policy", payload=b"weights", parents=None, run_id=None, **kw):
    with store.write(kind, schema_version=1, config={"seed": 0}, parents=parents, run_id=run_id) as w:
        (w.dir / "weights.bin").write_bytes(payload)
        (w.dir / "sub").mkdir()
        (w.dir / "sub" / "curve.csv").write_text("step,success\n0,0.0\n")
        w.metrics["success"] = 0.5
        w.extra.update(kw)
    return store.resolve(kind, w.run_id)


def test_manifest_records_everything(tmp_path):
    store = ArtifactStore(tmp_path)
    art = _write(store, parents={"cabinets": "abc"}, state_layout="v1")
    m = art.manifest
    assert m["kind"] == "policy" and m["schema_version"] == 1 and m["config"] == {"seed": 0}
    assert m["parents"] == {"cabinets": "abc"}
    assert set(m["files"]) == {"weights.bin", "sub/curve.csv"}
    assert all(len(f["sha256"]) == 64 for f in m["files"].values())
    assert m["metrics"] == {"success": 0.5} and m["state_layout"] == "v1"
    assert m["created"] and m["code_version"].startswith("0.")


def test_latest_is_the_last_written_even_within_one_second(tmp_path):
    store = ArtifactStore(tmp_path)
    ids = [_write(store, run_id=f"20261213-000000-{tag}").id for tag in ("ffffff", "000000", "888888")]
    assert store.resolve("policy").id == ids[-1]  # not the largest random suffix


def test_lineage_resolves_parent(tmp_path):
    store = ArtifactStore(tmp_path)
    parent = _write(store, kind="dataset")
    child = _write(store, kind="vision", parents={"dataset": parent.id})
    assert store.resolve("dataset", child.manifest["parents"]["dataset"]).path == parent.path


def test_exception_mid_write_leaves_nothing(tmp_path):
    store = ArtifactStore(tmp_path)
    with pytest.raises(RuntimeError), store.write("policy", schema_version=1, config={}) as w:
        (w.dir / "weights.bin").write_bytes(b"half")
        raise RuntimeError("crash")
    assert store.list("policy") == []
    assert list((tmp_path / "policy").iterdir()) == []
    with pytest.raises(UserError, match="no policy artifact"):
        store.resolve("policy")


def test_sigkill_mid_write_leaves_no_resolvable_artifact(tmp_path):
    store = ArtifactStore(tmp_path)
    good = _write(store)
    script = textwrap.dedent(f"""
        import os, signal, sys
        from decoup.artifacts import ArtifactStore, write_manifest
        with ArtifactStore({str(tmp_path)!r}).write("policy", schema_version=1, config={{}}) as w:
            (w.dir / "weights.bin").write_bytes(b"half written")
            print("writing", flush=True)
            os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == -signal.SIGKILL and "writing" in proc.stdout
    leftovers = [p.name for p in (tmp_path / "policy").iterdir()]
    assert any(n.startswith(".tmp-") for n in leftovers)  # the partial write is there...
    assert [a.id for a in store.list("policy")] == [good.id]  # ...but it never resolves
    assert store.resolve("policy", "latest").id == good.id


def test_latest_is_newest(tmp_path):
    store = ArtifactStore(tmp_path)
    a = _write(store, run_id="20260101-000000-aaaaaa")
    b = _write(store, run_id="20260101-000001-bbbbbb")
    assert store.resolve("policy").id == b.id
    assert store.resolve("policy", a.id).id == a.id
    assert store.resolve("policy", str(a.path)).id == a.id


def test_flipped_byte_names_the_file(tmp_path):
    store = ArtifactStore(tmp_path)
    art = _write(store)
    path = art.path / "sub" / "curve.csv"
    data = bytearray(path.read_bytes())
    data[3] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(UserError, match=r"sub/curve.csv.*sha256"):
        store.resolve("policy", art.id)


def test_missing_file_and_bad_manifest(tmp_path):
    store = ArtifactStore(tmp_path)
    art = _write(store)
    os.remove(art.path / "weights.bin")
    with pytest.raises(UserError, match="weights.bin.*missing"):
        store.resolve("policy", art.id)
    (art.path / "manifest.json").write_text("{not json")
    with pytest.raises(UserError, match="corrupted"):
        store.resolve("policy", art.id)


def test_incompatible_schema_and_layout(tmp_path):
    store = ArtifactStore(tmp_path)
    art = _write(store, state_layout="v1")
    with pytest.raises(UserError, match="schema version 1"):
        store.resolve("policy", art.id, schema_version=2)
    with pytest.raises(UserError, match="state_layout"):
        store.resolve("policy", art.id, expect={"state_layout": "v2"})
    with pytest.raises(UserError, match="kind 'policy'"):
        store.resolve("dataset", str(art.path))


def test_not_found_names_the_producing_command(tmp_path):
    store = ArtifactStore(tmp_path)
    with pytest.raises(UserError, match="decoup oracle"):
        store.resolve("oracle")
    with pytest.raises(UserError, match="not found"):
        store.resolve("oracle", "nope")


def test_manifest_is_json_with_sorted_files(tmp_path):
    art = _write(ArtifactStore(tmp_path))
    assert json.loads((art.path / "manifest.json").read_text())["id"] == art.id


def test_a_manifest_must_list_every_file(tmp_path):
    store = ArtifactStore(tmp_path)
    art = _write(store)
    (art.path / "extra.bin").write_bytes(b"smuggled")
    with pytest.raises(UserError, match="'extra.bin' is not in its manifest"):
        store.resolve("policy", art.id)
    os.remove(art.path / "extra.bin")
    manifest = json.loads((art.path / "manifest.json").read_text()) | {"files": {}}
    write_manifest(art.path, manifest)  # even with its sidecar hash rewritten to match
    with pytest.raises(UserError, match="lists no files"):  # an empty list would switch hash checks off
        store.resolve("policy", art.id)


def test_an_edited_manifest_is_refused(tmp_path):
    store = ArtifactStore(tmp_path)
    art = _write(store)
    manifest = json.loads((art.path / "manifest.json").read_text())
    manifest["metrics"] = {"success_rate": 1.0}
    (art.path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(UserError, match="changed after publishing"):
        store.resolve("policy", art.id)
    assert store.list("policy") == []
    with pytest.raises(UserError, match=f"newest policy artifact .*{art.id}.*changed after publishing"):
        store.resolve("policy")
    os.remove(art.path / "manifest.sha256")
    with pytest.raises(UserError, match="manifest.sha256 is missing"):
        store.resolve("policy", art.id)


def test_latest_refuses_when_the_newest_manifest_is_damaged(tmp_path):
    store = ArtifactStore(tmp_path)
    old = _write(store, run_id="20260101-000000-aaaaaa")
    new = _write(store, run_id="20260101-000001-bbbbbb")
    (new.path / "manifest.json").write_text("{half a manif")
    with pytest.raises(UserError, match=f"newest policy artifact .*{new.id}.*unreadable.*older: {old.id}"):
        store.resolve("policy")
    assert store.resolve("policy", old.id).id == old.id  # named by id, the older one still resolves


def test_an_unreadable_torch_file_is_a_corrupted_artifact(tmp_path):
    """A truncated policy.pt whose hash was recorded truncated (a disk that filled while publishing): one line."""
    store = ArtifactStore(tmp_path)
    with store.write("policy", schema_version=1, config={"seed": 0}) as w:
        (w.dir / "policy.pt").write_bytes(b"PK\x03\x04 half a zip")
    art = store.resolve("policy", w.run_id)
    with pytest.raises(UserError, match="'policy.pt' cannot be read.*decoup train-rl"):
        art.torch_load("policy.pt")
