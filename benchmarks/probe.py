"""README's promises tried as a new user would: bad input, missing and damaged artifacts, kills, full disks, bad
robot and cabinet files, `decoup view`. Each probe runs one decoup command at `preset=smoke` and is judged:

- clean: what README promises. Bad input: exit 2, one line naming the cause (and no traceback). Good input or a
  recovery (resume after a kill, a damaged cache rebuilt): exit 0 and the right result.
- traceback: a Python traceback, or an exit code other than 0, 2 and 130.
- silent wrong: exit 0 where the input should have been refused, or a published artifact that is wrong.
- unclear: refused with one line, but the line does not name the cause.
- data loss: finished work (an artifact, a checkpoint, a complete shard) gone or changed afterwards.

    .venv/bin/python benchmarks/probe.py [--only CLASS,...] [--out probe.md] [--keep DIR]

It builds a small set of smoke artifacts first (a policy, a dataset, a demonstration dataset, a vision artifact,
two minutes on 2 cores), copies them for every probe that damages one, and prints the table BENCHMARKS.md cites
and one line per probe. Full-disk probes mount a small tmpfs (root on Linux; elsewhere they inject the failure).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))  # the tests' cabinet fixtures (tests/mjcf_fixture.py, tests/urdf_fixture.py)

SMOKE = "preset=smoke"
CLASSES = ("bad overrides", "missing / wrong artifacts", "corrupted artifacts / checkpoints",
           "kill / resume / concurrency", "bad or full outputs_dir", "MJCF / URDF / robot files", "decoup view")
OUTCOMES = ("clean", "traceback", "silent wrong", "unclear", "data loss")


@dataclass
class Run:
    code: int
    out: str
    err: str

    @property
    def lines(self) -> list[str]:
        return [ln for ln in self.err.strip().splitlines() if ln.strip()]


def inproc(*args: str) -> Run:
    """decoup's main in this process (the commands that fail before any simulation, and injected faults)."""
    from decoup.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        except BaseException:  # noqa: BLE001 - what the user would see: a traceback
            traceback.print_exc()
            code = 1
    return Run(code, out.getvalue(), err.getvalue())


def cli(*args: str, timeout: float = 900) -> Run:
    p = subprocess.run([sys.executable, "-m", "decoup.cli.main", *args], capture_output=True, text=True, cwd=REPO,
                       timeout=timeout, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    return Run(p.returncode, p.stdout, p.stderr)


def refused(run: Run, *needles: str) -> tuple[str, str]:
    """Bad input: exit 2 and a last line `decoup: error: ...` naming every needle (progress lines may precede it)."""
    last = run.lines[-1] if run.lines else ""
    if "Traceback" in run.err or run.code not in (0, 2, 130):
        return "traceback", (run.lines[-1] if run.lines else f"exit {run.code}")[:160]
    if run.code == 0:
        return "silent wrong", "accepted (exit 0)"
    if run.code != 2 or not last.startswith("decoup: error:"):
        return "unclear", f"exit {run.code}: {last[:140]}"
    missing = [n for n in needles if n not in last]
    return ("unclear", f"does not name {missing[0]!r}: {last[:120]}") if missing else ("clean", last[15:160])


def succeeded(run: Run, *needles: str, also: Callable[[], str | None] = lambda: None) -> tuple[str, str]:
    """Good input or a recovery: exit 0, the needles in its output, and `also` (a check returning what is wrong)."""
    if "Traceback" in run.err or run.code not in (0, 2, 130):
        return "traceback", (run.lines[-1] if run.lines else f"exit {run.code}")[:160]
    if run.code != 0:
        return "unclear", f"refused: {(run.lines[-1] if run.lines else '')[:140]}"
    missing = [n for n in needles if n not in run.out + run.err]
    if missing:
        return "unclear", f"exit 0 without {missing[0]!r}: {(run.lines[0] if run.lines else '')[:100]}"
    wrong = also()
    return ("silent wrong", wrong) if wrong else ("clean", "exit 0")


PROBES: list[tuple[str, str, Callable[[Path], tuple[str, str]]]] = []


def probe(cls: str, name: str):
    def register(fn):
        PROBES.append((cls, name, fn))
        return fn
    return register


# ---- the smoke artifacts probes start from -----------------------------------------------------------------------
BASE: Path | None = None


def build_base(root: Path) -> Path:
    base = root / "base"
    steps = [("train-rl", SMOKE), ("collect", SMOKE, "--skill", "latest"), ("train-vision", SMOKE),
             ("collect", SMOKE, "--demos", "true")]
    for args in steps:
        run = cli(*args, f"outputs_dir={base}")
        if run.code != 0:
            raise SystemExit(f"probe: building the smoke artifacts failed at {' '.join(args)}:\n{run.err[-2000:]}")
    return base


def copy_base(tmp: Path) -> Path:
    out = tmp / "out"
    shutil.copytree(BASE, out, symlinks=True)
    return out


def artifact(out: Path, kind: str, n: int = -1):
    from decoup.artifacts import ArtifactStore

    return ArtifactStore(out).list(kind)[n]


def plain_dataset(out: Path):
    """The newest dataset without actions (the base holds a plain one and a demonstration one)."""
    from decoup.artifacts import ArtifactStore

    return next(a for a in reversed(ArtifactStore(out).list("dataset")) if not a.manifest["demos"])


def flip(path: Path, at: float = 0.5) -> None:
    data = bytearray(path.read_bytes())
    data[int(len(data) * at)] ^= 0x10
    path.write_bytes(bytes(data))


def truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def snapshot(out: Path) -> dict[str, bytes]:
    """Every published file (artifacts only: work folders and caches may change)."""
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()
            and ".work" not in p.parts and "cache" not in p.parts and not p.name.startswith(".")
            and "pipeline" not in p.parts}


def kept(before: dict[str, bytes], out: Path) -> str | None:
    now = snapshot(out)
    gone = [k for k, v in before.items() if now.get(k) != v]
    return f"finished work changed: {gone[0]}" if gone else None


# ---- bad overrides ------------------------------------------------------------------------------------------------
BAD_OVERRIDES = [  # (override, what the line must name); each through `decoup config show` and one stage's --check
    ("rl.tau=5", "rl.tau"), ("vision.val_fraction=1.5", "vision.val_fraction"),
    ("robot.arm_vel_limit=0", "robot.arm_vel_limit"), ("robot.camera.fov_deg=0", "robot.camera.fov_deg"),
    ("eval.seeds=[0,0]", "eval.seeds"), ("rl.warmup_steps=99999999", "rl.warmup_steps"),
    ("collect.noise=-1", "collect.noise"), ("vision.width=[]", "vision.width"), ("rl.buffer_size=1", "rl.buffer_size"),
    ("outputs_dir=", "outputs_dir"), ("rl.lr=abc", "rl.lr"), ("rl.lr=-1", "rl.lr"),
    ("eval.episodes=0", "eval.episodes"),
    ("eval.seeds=x", "eval.seeds"), ("rl.hidden=[a]", "rl.hidden"), ("robot=nope", "nope"), ("foo=1", "foo"),
    ("cabinets.split=banana", "cabinets.split"), ("preset=nope", "nope"), ("experiment=nope", "nope"),
    ("rl.gamma=1.5", "rl.gamma"), ("il.tau=2", "il.tau"), ("collect.episodes=0", "collect.episodes"),
    ("sim.max_episode_steps=0", "sim.max_episode_steps"), ("vision.members=0", "vision.members"),
    ("vision.epochs=-3", "vision.epochs"), ("eval.handle_noise=-0.1", "eval.handle_noise"),
    ("rl.total_steps=1.5", "rl.total_steps"), ("eval.seeds=[0,1", "eval.seeds=[0,1"), ("seed=-1", "seed"),
    ("pipeline.workers=-1", "pipeline.workers"),
    ("cabinets.randomize_scale=[1.2,0.8]", "cabinets.randomize_scale"),
    ("robot.reference_drive=[1]", "robot.reference_drive"), ("rl.utd=0", "rl.utd"),
    ("rl.batch_size=0", "rl.batch_size"),
    ("il.steps=0", "il.steps"), ("rl.checkpoint_every=0", "rl.checkpoint_every"), ("eval.record=-1", "eval.record"),
    ("sim=banana", "banana"), ("cabinets.source=banana", "cabinets.source"), ("eval.agent=banana", "eval.agent"),
    ("eval.state=banana", "eval.state"), ("il.algo=cql", "il.algo"), ("vision.batch_size=1", "vision.batch_size"),
    ("rl.demo_episodes=-1", "rl.demo_episodes"), ("controller.lookahead_every=0", "controller.lookahead_every"),
    ("rl.hidden=[]", "rl.hidden"), ("eval.handle_offset=[0.1]", "eval.handle_offset"),
    ("cabinets.split_id=-1", "cabinets.split_id"),
]
STAGE_OF = {"rl": "train-rl", "il": "train-il", "vision": "train-vision", "collect": "collect"}

for _o, _needle in BAD_OVERRIDES:
    def _bad(tmp, o=_o, needle=_needle):
        stage = STAGE_OF.get(o.split(".")[0], "eval")
        shown = refused(inproc("config", "show", SMOKE, o, f"outputs_dir={tmp}" if not o.startswith("outputs_dir")
                               else o), needle)
        if shown[0] != "clean":
            return shown
        return refused(inproc(stage, "--check", SMOKE, *([] if o.startswith("outputs_dir") else
                                                          [f"outputs_dir={tmp}"]), o), needle)
    probe("bad overrides", _o)(_bad)


# ---- missing / wrong artifacts ------------------------------------------------------------------------------------
def _missing(args: tuple[str, ...], *needles: str, base: bool = False):
    def run(tmp):
        out = copy_base(tmp) if base else tmp / "empty"
        return refused(inproc(*args, SMOKE, f"outputs_dir={out}"), *needles)
    return run


for _name, _args, _needles, _base in [
    ("eval without a policy", ("eval",), ("train-rl",), False),
    ("eval a policy id that does not exist", ("eval", "eval.policy=20990101-000000-abcdef"), ("not found",), True),
    ("eval state=vision without a vision artifact", ("eval", "eval.state=vision"), ("vision",), False),
    ("train-vision without a dataset", ("train-vision",), ("decoup collect",), False),
    ("train-il without a dataset", ("train-il",), ("collect",), False),
    ("collect with a skill that is not there", ("collect", "--skill", "latest"), ("train-rl",), False),
    ("eval an IL policy that is not there", ("eval", "eval.il_policy=latest"), ("train-il",), False),
    ("train-il on a dataset without actions", ("train-il", "il.dataset=PLAIN"), ("demos",), True),
    ("a policy path that holds no artifact", ("eval", "eval.policy=/nonexistent/run"), ("not found",), False),
    ("train-vision on a dataset id that does not exist", ("train-vision", "vision.dataset=nope"), ("not found",), True),
    ("eval the vision artifact id given as a policy", ("eval", "eval.policy=VISION"), ("policy",), True),
    ("eval on cabinets the skill was trained on (another split)", ("eval", "--split", "test", "cabinets.split_id=1"),
     ("trained",), True),
    ("report with no results", ("report",), ("results",), False),
    ("collect on split all", ("collect", "--split", "all"), ("split",), False),
    ("train-rl on the test split", ("train-rl", "--split", "test"), ("test",), False),
]:
    def _miss(tmp, args=_args, needles=_needles, base=_base):
        out = copy_base(tmp) if base else tmp / "empty"
        ids = {}
        if base:
            ids = {"PLAIN": plain_dataset(out).id, "VISION": artifact(out, "vision").id}
        args = tuple(f"{a.split('=')[0]}={ids[a.split('=')[1]]}" if a.split("=")[-1] in ids else a for a in args)
        return refused(inproc(*args, SMOKE, f"outputs_dir={out}"), *needles)
    probe("missing / wrong artifacts", _name)(_miss)


# ---- corrupted artifacts / checkpoints ---------------------------------------------------------------------------
def _damaged(kind: str, file: str, damage: Callable[[Path], None], command: tuple[str, ...], *needles: str):
    def run(tmp):
        out = copy_base(tmp)
        art = artifact(out, kind) if kind != "dataset" else plain_dataset(out)
        pick = (f"vision.dataset={art.id}",) if kind == "dataset" else ()  # not the newest: the demonstrations'
        if kind == "dataset":
            shutil.rmtree(out / "cache", ignore_errors=True)
        if file == "manifest.json (edited)":
            m = json.loads((art.path / "manifest.json").read_text())
            m["metrics"]["edited"] = 1
            (art.path / "manifest.json").write_text(json.dumps(m))
        else:
            damage(art.path / file)
        return refused(inproc(*command, SMOKE, f"outputs_dir={out}", *pick), *needles)
    return run


for _name, _kind, _file, _damage, _cmd, _needles in [
    ("truncated policy.pt", "policy", "policy.pt", truncate, ("eval",), ("policy.pt",)),
    ("bit-flipped policy.pt", "policy", "policy.pt", flip, ("eval",), ("sha256",)),
    ("edited policy manifest", "policy", "manifest.json (edited)", None, ("eval",), ("manifest",)),
    ("policy manifest deleted", "policy", "manifest.json", Path.unlink, ("eval",), ("damaged",)),
    ("policy manifest.sha256 deleted", "policy", "manifest.sha256", Path.unlink, ("eval",), ("manifest",)),
    ("truncated vision model", "vision", "dynamic.pt", truncate, ("eval", "eval.state=vision"), ("dynamic.pt",)),
    ("bit-flipped dataset shard", "dataset", "shard-0000.mcap", flip, ("train-vision",), ("sha256",)),
    ("dataset info.json deleted", "dataset", "info.json", Path.unlink, ("train-vision",), ("info.json",)),
    ("vision schema_version changed", "vision", "manifest.json", lambda p: _edit_manifest(p, schema_version=99),
     ("eval", "eval.state=vision"), ("schema",)),
    ("vision state_layout changed", "vision", "manifest.json", lambda p: _edit_manifest(p, state_layout="v0"),
     ("eval", "eval.state=vision"), ("state_layout",)),
]:
    probe("corrupted artifacts / checkpoints", _name)(_damaged(_kind, _file, _damage, _cmd, *_needles))


def _edit_manifest(path: Path, **changes) -> None:
    from decoup.artifacts import write_manifest

    m = json.loads(path.read_text())
    m.update(changes)
    write_manifest(path.parent, m)  # a consistent manifest with another content, not a damaged one


def _rl_run(out: Path, *extra: str) -> Run:
    return inproc("train-rl", SMOKE, f"outputs_dir={out}", "rl.total_steps=300", "rl.checkpoint_every=100",
                  "rl.workers=1", *extra)


def _checkpoints(out: Path) -> Path:
    return next((out / "train-rl" / ".work").glob("*/checkpoints"))


def _killed_rl(tmp: Path) -> Path:
    """A train-rl run stopped after its second checkpoint (a finished run's checkpoints, pointer moved back)."""
    out = tmp / "out"
    run = _rl_run(out)
    assert run.code == 0, run.err[-2000:]
    shutil.rmtree(out / "policy")
    return _checkpoints(out)


def _resumes(tmp: Path, damage: Callable[[Path], None], expect_ok: bool, *needles: str) -> tuple[str, str]:
    ckpt = _killed_rl(tmp)
    damage(ckpt)
    before = {p.name for p in ckpt.glob("ckpt-*")}
    run = _rl_run(tmp / "out", "resume=true")
    if expect_ok:
        from decoup.artifacts import ArtifactStore

        def right():
            m = ArtifactStore(tmp / "out").resolve("policy").manifest["metrics"]
            return None if m["env_steps"] >= 300 else f"published {m['env_steps']} env steps, not 300"
        return succeeded(run, *needles, also=right)
    verdict = refused(run, *needles)
    if {p.name for p in ckpt.glob("ckpt-*")} != before:
        return "data loss", "a refused resume removed checkpoints"
    return verdict


def _older_pointer(ckpt: Path) -> None:
    names = sorted(p.name for p in ckpt.glob("ckpt-*"))
    (ckpt / "LATEST").write_text(names[0])


for _name, _damage, _ok, _needles in [
    ("checkpoint pointer LATEST missing", lambda c: (c / "LATEST").unlink(), True, ("resumed from ckpt-",)),
    ("LATEST names a checkpoint that is gone", lambda c: (c / "LATEST").write_text("ckpt-000000009999"), True,
     ("resumed from ckpt-",)),
    ("truncated checkpoint state.pt", lambda c: [truncate(p) for p in c.glob("ckpt-*/state.pt")], False,
     ("damaged checkpoint",)),
    ("checkpoint files.json deleted", lambda c: [p.unlink() for p in c.glob("ckpt-*/files.json")], False,
     ("files.json",)),
    ("every checkpoint damaged, no pointer", lambda c: ((c / "LATEST").unlink(), [truncate(p) for p in
                                                                                  c.glob("ckpt-*/state.pt")]),
     False, ("verifies",)),
]:
    probe("corrupted artifacts / checkpoints", _name)(
        lambda tmp, d=_damage, ok=_ok, n=_needles: _resumes(tmp, d, ok, *n))


@probe("corrupted artifacts / checkpoints", "truncated vision cache is rebuilt")
def _cache(tmp):
    out = copy_base(tmp)
    caches = list((out / "cache").glob("vision-*.pt"))
    if not caches:
        return "unclear", "the base run left no vision cache"
    truncate(caches[0])
    return succeeded(inproc("train-vision", SMOKE, f"outputs_dir={out}"), "vision:")


@probe("corrupted artifacts / checkpoints", "bit-flipped finished shard, collect resume=true")
def _shard(tmp):
    out = copy_base(tmp)
    work = out / "collect" / ".work"
    shutil.rmtree(work, ignore_errors=True)
    ds = plain_dataset(out)
    from decoup import config
    from decoup.stages.collect import run_key

    skill = ds.manifest["config"]["collect"]["skill"]
    key = work / run_key(config.load([SMOKE, f"outputs_dir={out}", f"collect.skill={skill}"]))
    key.mkdir(parents=True)
    from decoup.viz.mcap_io import digest_path, sha256_file

    for f in sorted(ds.path.glob("shard-*.mcap")):  # what a killed run leaves: its finished shards and their sha256
        shutil.copy(f, key / f.name)
        digest_path(key / f.name).write_text(json.dumps({"sha256": sha256_file(f)}))
    good = (key / "shard-0000.mcap").read_bytes()
    flip(key / "shard-0000.mcap")
    shutil.rmtree(ds.path)
    run = inproc("collect", SMOKE, f"outputs_dir={out}", f"collect.skill={skill}", "resume=true")

    def right():
        new = plain_dataset(out)
        return None if new.file("shard-0000.mcap").read_bytes() == good else "the published shard is not the original"
    return succeeded(run, "is damaged", also=right)


# ---- kill / resume / concurrency ---------------------------------------------------------------------------------
def _popen(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "decoup.cli.main", *args], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "PYTHONWARNINGS": "ignore"})


def _stop_when(proc: subprocess.Popen, ready: Callable[[], bool], sig: int, limit: float = 300) -> Run:
    deadline = time.time() + limit
    while time.time() < deadline and proc.poll() is None and not ready():
        time.sleep(0.2)
    if proc.poll() is None:
        os.killpg(proc.pid, sig)
    out, err = proc.communicate(timeout=120)
    return Run(proc.returncode, out, err)


def _collect_killed(tmp: Path, sig: int) -> tuple[str, str]:
    """collect stopped after its first shard, then resumed: exit 130 and one line (SIGINT, SIGTERM), the finished
    shard kept, and the dataset byte-identical to the base run's."""
    out = copy_base(tmp)
    base = plain_dataset(out)
    skill = base.manifest["config"]["collect"]["skill"]
    args = ("collect", SMOKE, f"outputs_dir={out}", f"collect.skill={skill}", "collect.workers=1")
    work = out / "collect" / ".work"
    stopped = _stop_when(_popen(*args), lambda: any(work.glob("*/shard-0000.mcap")), sig)
    if sig != signal.SIGKILL and (stopped.code != 130 or "Traceback" in stopped.err):
        return ("traceback" if "Traceback" in stopped.err else "unclear",
                f"stop: exit {stopped.code}: {(stopped.lines[-1] if stopped.lines else '')[:120]}")
    if stopped.code == 0:
        return "unclear", "finished before the stop; nothing probed"
    run = inproc(*args, "resume=true")

    def right():
        new = plain_dataset(out)
        if new.id == base.id:
            return "nothing published"
        same = all(new.file(f.name).read_bytes() == f.read_bytes() for f in base.path.glob("shard-*.mcap"))
        return None if same else "the resumed dataset differs from an uninterrupted one"
    return succeeded(run, "resuming: 1 of 2 shards complete", also=right)


for _sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
    probe("kill / resume / concurrency", f"collect stopped by {_sig.name}, resumed")(
        lambda tmp, s=_sig: _collect_killed(tmp, s))


def _rl_killed(tmp: Path, sig: int) -> tuple[str, str]:
    out = tmp / "out"
    args = ("train-rl", SMOKE, f"outputs_dir={out}", "rl.total_steps=600", "rl.checkpoint_every=100", "rl.workers=1")

    def second():
        p = next(out.glob("train-rl/.work/*/checkpoints/LATEST"), None)
        return p is not None and p.read_text().strip() >= "ckpt-000000000200"
    stopped = _stop_when(_popen(*args), second, sig)
    if stopped.code == 0:
        return "unclear", "finished before the stop; nothing probed"
    if sig != signal.SIGKILL and (stopped.code != 130 or "Traceback" in stopped.err):
        return "traceback" if "Traceback" in stopped.err else "unclear", f"stop: exit {stopped.code}"
    from decoup.artifacts import ArtifactStore
    from decoup.stages.train_rl import updates_due

    if ArtifactStore(out).list("policy"):
        return "silent wrong", "a stopped run published a policy"
    run = inproc(*args, "resume=true")

    def right():
        from decoup import config
        m = ArtifactStore(out).resolve("policy").manifest["metrics"]
        due = updates_due(config.load(list(args[1:])), m["env_steps"], m["demo_steps"])
        return None if m["updates"] == due and m["env_steps"] >= 600 else f"updates {m['updates']} != {due}"
    return succeeded(run, "resumed from ckpt-", also=right)


for _sig in (signal.SIGINT, signal.SIGKILL):
    probe("kill / resume / concurrency", f"train-rl stopped by {_sig.name}, resumed")(
        lambda tmp, s=_sig: _rl_killed(tmp, s))


@probe("kill / resume / concurrency", "two runs of one training at once")
def _twice(tmp):
    out = tmp / "out"
    args = ("train-rl", SMOKE, f"outputs_dir={out}", "rl.total_steps=600", "rl.workers=1")
    first = _popen(*args)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not any(out.glob("train-rl/.work/*")):
            time.sleep(0.2)
        return refused(cli(*args), "running")
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.communicate()


@probe("kill / resume / concurrency", "resume=true on a finished run")
def _finished(tmp):
    out = copy_base(tmp)
    before = len(list((out / "policy").iterdir()))
    run = inproc("train-rl", SMOKE, f"outputs_dir={out}", "resume=true")
    return succeeded(run, "nothing to resume", also=lambda: None if len(list((out / "policy").iterdir())) == before
                     else "published the finished run again")


@probe("kill / resume / concurrency", "resume=true with nothing to resume")
def _nothing(tmp):
    return succeeded(_rl_run(tmp / "out", "resume=true"), "nothing to resume")


@probe("kill / resume / concurrency", "eval interrupted while recording")
def _eval_stop(tmp):
    out = copy_base(tmp)
    proc = _popen("eval", SMOKE, f"outputs_dir={out}", "eval.record=1", "sim.max_episode_steps=400")
    stopped = _stop_when(proc, lambda: any((out / "results").glob(".recordings-*")), signal.SIGINT)
    verdict = ("clean", "exit 130") if stopped.code == 130 and "Traceback" not in stopped.err else (
        "traceback", f"exit {stopped.code}")
    left = list((out / "results").glob(".recordings-*")) if (out / "results").exists() else []
    return ("silent wrong", f"left {left[0].name}") if left else verdict


# ---- bad or full outputs_dir -------------------------------------------------------------------------------------
@probe("bad or full outputs_dir", "outputs_dir is a file")
def _file(tmp):
    f = tmp / "afile"
    f.write_text("x")
    return refused(inproc("train-rl", SMOKE, f"outputs_dir={f}"), "outputs_dir")


@probe("bad or full outputs_dir", "outputs_dir under a file")
def _under(tmp):
    f = tmp / "afile"
    f.write_text("x")
    return refused(inproc("collect", SMOKE, f"outputs_dir={f}/runs"), "outputs_dir")


@contextlib.contextmanager
def small_disk(tmp: Path, size: str):
    mnt = tmp / "disk"
    mnt.mkdir()
    if sys.platform != "linux" or os.geteuid() != 0 or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)], capture_output=True).returncode:
        yield None
        return
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


for _stage, _size in [("train-rl", "2m"), ("collect", "16k"), ("eval", "16k")]:
    def _small(tmp, stage=_stage, size=_size):
        with small_disk(tmp, size) as disk:
            if disk is None:
                return "clean", "skipped: no tmpfs here (needs root on Linux)"
            policy = (f"eval.policy={artifact(BASE, 'policy').path}",) if stage == "eval" else ()
            return refused(inproc(stage, SMOKE, f"outputs_dir={disk}", *policy), "free")
    probe("bad or full outputs_dir", f"{_stage} on a disk too small for it")(_small)


def _full_at(owner, name: str, when: Callable[..., bool]):
    """Replace owner.name by a version that fails as a full disk does, with torch's own exception, when `when`."""
    import errno
    real = getattr(owner, name)

    def full(*a, **k):
        if when(*a, **k):
            if name == "save":
                raise RuntimeError("[enforce fail at inline_container.cc:595] . unexpected pos 64 vs 0")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(*a, **k)
    return real, full


def _disk_fills(tmp: Path, command: tuple[str, ...], owner, name: str, when, resume: tuple[str, ...],
                *needles: str, uncached: bool = False) -> tuple[str, str]:
    out = copy_base(tmp)
    if uncached:  # the cache is what the disk fills under
        shutil.rmtree(out / "cache", ignore_errors=True)
    before = snapshot(out)
    real, full = _full_at(owner, name, when)
    setattr(owner, name, full)
    try:
        first = inproc(*command, SMOKE, f"outputs_dir={out}")
    finally:
        setattr(owner, name, real)
    verdict = refused(first, "No space left on device")
    if verdict[0] != "clean":
        return verdict
    lost = kept(before, out)
    if lost:
        return "data loss", lost
    return succeeded(inproc(*command, SMOKE, f"outputs_dir={out}", *resume), *needles)


def _probe_disk_full():
    import torch

    import decoup.artifacts as artifacts
    from decoup.stages import collect
    rl = ("train-rl", "rl.total_steps=300", "rl.checkpoint_every=100", "rl.workers=1")
    counter = {"n": 0}

    def second_state(obj, f, *a, **k):
        if str(f).endswith("state.pt"):
            counter["n"] += 1
            return counter["n"] == 2
        return False
    cases = [
        ("disk fills mid-checkpoint: train-rl", rl, torch, "save", second_state, ("resume=true",),
         ("resumed from ckpt-",)),
        ("disk fills mid-checkpoint: train-il", ("train-il", "il.checkpoint_every=3"), torch, "save",
         lambda o, f, *a, **k: str(f).endswith("state.pt") and "ckpt-000000000006" in str(f), ("resume=true",),
         ("resumed from ckpt-",)),
        ("disk fills writing the vision cache", ("train-vision",), torch, "save",
         lambda o, f, *a, **k: str(f).endswith(".tmp"), (), ("vision:",)),
        ("disk fills writing a vision model", ("train-vision",), torch, "save",
         lambda o, f, *a, **k: str(f).endswith("static.pt"), (), ("vision:",)),
        ("disk fills publishing a dataset", ("collect", "collect.episodes=2"), collect, "_link_or_copy",
         lambda *a, **k: True, ("resume=true",), ("dataset:",)),
        ("disk fills writing a manifest", ("eval",), artifacts, "write_json_atomic", lambda *a, **k: True, (),
         ("results",)),
    ]
    for name, command, owner, attr, when, resume, needles in cases:
        def run(tmp, command=command, owner=owner, attr=attr, when=when, resume=resume, needles=needles,
                uncached="cache" in name):
            counter["n"] = 0
            return _disk_fills(tmp, command, owner, attr, when, resume, *needles, uncached=uncached)
        probe("bad or full outputs_dir", name)(run)


_probe_disk_full()


# ---- MJCF / URDF / robot files -----------------------------------------------------------------------------------
@contextlib.contextmanager
def conf_copy(tmp: Path):
    from decoup import paths

    conf = tmp / "conf"
    shutil.copytree(paths.PACKAGE_CONF, conf)
    old, paths.CONF_DIR = paths.CONF_DIR, conf
    try:
        yield conf
    finally:
        paths.CONF_DIR = old


def _robot_file(edit: Callable[[str], str], *needles: str, command=("robots", "check", "robot=probe_bot")):
    def run(tmp):
        with conf_copy(tmp) as conf:
            text = (conf / "robot" / "fetch.yaml").read_text().replace("name: fetch", "name: probe_bot")
            (conf / "robot" / "probe_bot.yaml").write_text(edit(text))
            verdict = refused(inproc(*command), *needles)
            if verdict[0] == "clean" and command[:2] == ("robots", "check"):
                listed = inproc("robots", "list")
                if listed.code != 0:
                    return "traceback" if "Traceback" in listed.err else "unclear", "robots list fails with it"
            return verdict
    return run


for _name, _edit, _needles in [
    ("a frame that is not in the URDF", lambda t: t.replace("hand_link: gripper_link", "hand_link: nope"),
     ("hand_link", "nope")),
    ("a number where a list goes", lambda t: t.replace("finger_range: [0.0, 0.04]", "finger_range: 0.04"),
     ("model.finger_range", "0.04")),
    ("text where a number goes", lambda t: t.replace("hand_offset: [-0.0824,", "hand_offset: [a,"),
     ("hand_offset", "'a'")),
    ("a section where a list goes", lambda t: t.replace("finger_joints: [", "finger_joints: {a: 1}\n  unused: ["),
     ("finger_joints",)),
    ("not YAML (a key twice)", lambda t: t + "\nname: again\n", ("line",)),
    ("not YAML (an open bracket)", lambda t: t.replace("finger_range: [0.0, 0.04]", "finger_range: [0.0, 0.04"),
     ("line",)),
    ("a URDF that is not there", lambda t: "\n".join(
        "  urdf: robots/nope/nope.urdf" if ln.strip().startswith("urdf:") else ln for ln in t.splitlines()),
     ("nope.urdf",)),
    ("three base joints", lambda t: t.replace("base_joints: [", "base_joints: [").replace(
        "root_z_rotation_joint, ", "", 1), ("base_joints",)),
    ("a velocity limit of zero", lambda t: t.replace("arm_vel_limit: 1.256", "arm_vel_limit: 0"), ("arm_vel_limit",)),
    ("an unknown key", lambda t: t + "\nspeed: 3\n", ("speed",)),
]:
    probe("MJCF / URDF / robot files", f"robot file: {_name}")(_robot_file(_edit, *_needles))


def _cabinet(make: Callable[[Path], tuple[str, Path]], *needles: str, ok: bool = False):
    def run(tmp):
        source, root = make(tmp)
        r = inproc("cabinets", "list", f"cabinets.source={source}", f"cabinets.root={root}", "--split", "test")
        return succeeded(r, *needles) if ok else refused(r, *needles)
    return run


def _mjcf(tmp):
    from tests import mjcf_fixture
    return mjcf_fixture.write(tmp / "m")


def _urdf(tmp):
    from tests import urdf_fixture
    return urdf_fixture.write(tmp / "u")


def _no_mesh(tmp):
    p = _mjcf(tmp)
    (p.parent / "meshes" / "back.msh").unlink()
    return "mjcf", p


def _floating(tmp):
    from tests import urdf_fixture
    p = _urdf(tmp)
    p.write_text(urdf_fixture.urdf_text().replace('type="revolute"', 'type="floating"'))
    return "urdf", p


for _name, _make, _needles, _ok in [
    ("an MJCF cabinet", lambda t: ("mjcf", _mjcf(t)), ("usable",), True),
    ("a URDF cabinet", lambda t: ("urdf", _urdf(t)), ("usable",), True),
    ("MJCF read as URDF", lambda t: ("urdf", _mjcf(t)), ("MJCF", "cabinets.source=mjcf"), False),
    ("URDF read as MJCF", lambda t: ("mjcf", _urdf(t)), ("URDF", "cabinets.source=urdf"), False),
    ("an MJCF mesh that is not there", _no_mesh, ("back.msh",), False),
    ("a floating joint", _floating, ("floating",), False),
    ("cut-off XML", lambda t: ("mjcf", (t / "cut.xml", (t / "cut.xml").write_text("<mujoco><worldbody>"))[0]),
     ("XML",), False),
    ("a root that is not there", lambda t: ("mjcf", t / "nothing"), ("cabinets.root",), False),
    ("an empty folder", lambda t: ("urdf", (t / "e", (t / "e").mkdir())[0]), ("no URDF",), False),
    ("a text file", lambda t: ("mjcf", (t / "a.xml", (t / "a.xml").write_text("hello"))[0]), ("XML",), False),
    ("a cabinet at a tenth of its size", lambda t: ("mjcf", _mjcf(t)), ("travel",), False),
    ("a source that needs a root, without one", lambda t: ("urdf", ""), ("cabinets.root",), False),
    ("an unknown cabinet id", lambda t: ("mjcf", _mjcf(t).parent), ("nope",), False),
]:
    fn = _cabinet(_make, *_needles, ok=_ok)
    if "tenth" in _name:
        fn = (lambda make: lambda tmp: refused(inproc("cabinets", "list", "cabinets.source=mjcf",
                                                      f"cabinets.root={make(tmp)[1]}", "cabinets.scale=0.1",
                                                      "--split", "test"), "travel"))(_make)
    if "unknown cabinet id" in _name:
        fn = (lambda make: lambda tmp: refused(inproc("cabinets", "list", "cabinets.source=mjcf",
                                                      f"cabinets.root={make(tmp)[1]}", "cabinets.ids=[nope]",
                                                      "--split", "test"), "nope"))(_make)
    probe("MJCF / URDF / robot files", f"cabinet: {_name}")(fn)


# ---- decoup view -------------------------------------------------------------------------------------------------
def _shard_copy(tmp: Path) -> Path:
    src = next(plain_dataset(BASE).path.glob("shard-*.mcap"))
    dst = tmp / "s.mcap"
    shutil.copy(src, dst)
    return dst


for _name, _make, _needles, _ok in [
    ("a file that is not there", lambda t: t / "none.rrd", ("no such file",), False),
    ("a garbage .rrd", lambda t: (t / "g.rrd", (t / "g.rrd").write_bytes(os.urandom(256)))[0], ("rerun",), False),
    ("a garbage .mcap", lambda t: (t / "g.mcap", (t / "g.mcap").write_bytes(os.urandom(256)))[0], ("MCAP",), False),
    ("a truncated .mcap", lambda t: (lambda p: (truncate(p), p)[1])(_shard_copy(t)), ("MCAP",), False),
    ("a bit-flipped .mcap", lambda t: (lambda p: (flip(p), p)[1])(_shard_copy(t)), ("MCAP",), False),
    ("a folder without recordings", lambda t: (t / "e", (t / "e").mkdir())[0], ("no .rrd",), False),
    ("a file that is not a recording", lambda t: (t / "x.txt", (t / "x.txt").write_text("x"))[0],
     ("not a recording",), False),
    ("a dataset shard", _shard_copy, ("Foxglove",), True),
    ("a folder of shards", lambda t: _shard_copy(t).parent, ("recordings",), True),
]:
    probe("decoup view", _name)(
        lambda tmp, make=_make, n=_needles, ok=_ok: (succeeded if ok else refused)(inproc("view", str(make(tmp))), *n))


# ---- running and reporting ---------------------------------------------------------------------------------------
def main(argv=None) -> int:
    global BASE
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--only", default="", help="comma-separated probe classes, by any word of their names")
    ap.add_argument("--out", type=Path, help="also write the report (Markdown) here")
    ap.add_argument("--keep", type=Path, help="build the smoke artifacts here and keep them (default: a temporary "
                    "folder, removed)")
    a = ap.parse_args(argv)
    want = [w.strip() for w in a.only.split(",") if w.strip()]
    chosen = [p for p in PROBES if not want or any(w in p[0] for w in want)]
    root = a.keep or Path(tempfile.mkdtemp(prefix="decoup-probe-"))
    root.mkdir(parents=True, exist_ok=True)
    started = time.time()
    BASE = root / "base" if (root / "base" / "policy").is_dir() else build_base(root)
    rows = []
    for i, (cls, name, fn) in enumerate(chosen, 1):
        tmp = Path(tempfile.mkdtemp(prefix="p-", dir=root))
        t = time.time()
        try:
            outcome, detail = fn(tmp)
        except Exception as exc:  # noqa: BLE001 - the probe's own failure is reported, not hidden
            outcome, detail = "traceback", f"probe failed: {type(exc).__name__}: {exc}"[:160]
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        rows.append((cls, name, outcome, detail))
        print(f"[{i}/{len(chosen)}] {outcome:12s} {cls}: {name} ({time.time() - t:.0f} s): {detail}", flush=True)
    if not a.keep:
        shutil.rmtree(root, ignore_errors=True)
    table = ["| class | probes | " + " | ".join(OUTCOMES) + " |", "|---|---|" + "---|" * len(OUTCOMES)]
    for cls in CLASSES:
        mine = [r for r in rows if r[0] == cls]
        if mine:
            table.append(f"| {cls} | {len(mine)} | " + " | ".join(str(sum(r[2] == o for r in mine)) for o in OUTCOMES)
                         + " |")
    total = [str(sum(r[2] == o for r in rows)) for o in OUTCOMES]
    table.append(f"| all | {len(rows)} | " + " | ".join(total) + " |")
    bad = [f"- {r[2]}: {r[0]}: {r[1]}: {r[3]}" for r in rows if r[2] != "clean"]
    report = "\n".join([*table, "", f"{len(rows)} probes in {(time.time() - started) / 60:.1f} min.", *bad]) + "\n"
    print("\n" + report)
    if a.out:
        a.out.write_text(report)
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
