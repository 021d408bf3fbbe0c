"""The artifact store: every stage writes one versioned, hashed, atomically published folder.

    <outputs_dir>/<stage>/<run-id>/manifest.json   kind, schema version, created, resolved config, code version,
                                                   parent ids, files with sha256, metrics summary
    <outputs_dir>/<stage>/<run-id>/manifest.sha256 the manifest's own sha256: an edited or damaged manifest
                                                   (metrics, file list) is refused like a damaged file
    <outputs_dir>/<stage>/.tmp-<run-id>/           where a run writes until it is complete

A writer fills the temporary folder, hashes its files, writes the manifest last and renames the folder into
place, so a crash or kill never leaves anything that resolves. Readers name an artifact by run id, by path,
or as `latest` (the newest complete one of a stage); a missing, corrupted or incompatible one is a
`UserError` that says what to do.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import errno
import hashlib
import json
import os
import secrets
import shutil
import subprocess
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from decoup import __version__
from decoup.errors import UserError

MANIFEST = "manifest.json"
MANIFEST_HASH = "manifest.sha256"
TMP_PREFIX = ".tmp-"

# The artifact kinds (each stage's folder under outputs_dir), and the command that makes each: named in errors.
PREVIEW, ORACLE, POLICY, RESULTS = "cabinet-preview", "oracle", "policy", "results"
REPORT, DATASET, VISION, IL_POLICY = "report", "dataset", "vision", "il-policy"
PRODUCERS: dict[str, str] = {
    PREVIEW: "decoup cabinets preview",
    ORACLE: "decoup oracle",
    POLICY: "decoup train-rl",
    RESULTS: "decoup eval",
    REPORT: "decoup report",
    DATASET: "decoup collect",
    VISION: "decoup train-vision",
    IL_POLICY: "decoup train-il",
}


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def code_version() -> str:
    """`git describe` of the checkout when there is one, else the package version."""
    repo = Path(__file__).resolve().parent.parent
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--tags"], cwd=repo, capture_output=True,
                             text=True, timeout=5)
        if out.returncode == 0 and out.stdout.strip():
            return f"{__version__}+git.{out.stdout.strip()}"
    return __version__


def new_run_id() -> str:
    return dt.datetime.now().strftime("%Y%m%d-%H%M%S-") + secrets.token_hex(3)


def tmp_path(path: Path) -> Path:
    """A temporary name beside `path` for one writer: concurrent writers of the same file never share one."""
    return path.with_name(f"{path.name}.{secrets.token_hex(4)}.tmp")


# What torch and tensordict raise, as RuntimeError, where the disk filled under them.
DISK_FULL_MESSAGES = ("No space left on device", "Disk quota exceeded", "iostream error", "unexpected pos")


@contextlib.contextmanager
def disk_errors(path: Path) -> Iterator[None]:
    """A full disk under any writer is `OSError(ENOSPC)` naming `path`, whatever the library's own exception, so
    that every stage ends with the same one line (decoup.cli.main)."""
    try:
        yield
    except RuntimeError as exc:
        if not any(m in str(exc) for m in DISK_FULL_MESSAGES):
            raise
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path)) from exc


def torch_save_atomic(obj: Any, path: Path) -> None:
    """torch.save so that a reader sees the old file or the new one, never half of one (tensor caches)."""
    import torch

    tmp = tmp_path(path)
    try:
        with disk_errors(path):
            torch.save(obj, tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)


def cached(path: Path, build: Callable[[], Any]) -> Any:
    """A tensor cache of a published artifact (which never changes): read back, or built and written atomically
    where missing or unreadable (a truncated file is rebuilt, never trusted)."""
    import torch

    if path.exists():
        try:
            return torch.load(path, weights_only=False)
        except Exception:  # noqa: BLE001 - any damage: the cache is derived data, rebuild it
            path.unlink(missing_ok=True)
    data = build()
    path.parent.mkdir(parents=True, exist_ok=True)
    torch_save_atomic(data, path)
    return data


def require_finite(what: str, state_dicts: dict[str, dict], fix: str) -> None:
    """Refuse to publish weights that hold NaN or inf (a diverged or empty training): every later stage would run
    on them and fail far from the cause, or publish results of a policy that acts at random."""
    import torch

    bad = [f"{name}.{key}" for name, sd in state_dicts.items() for key, v in sd.items()
           if torch.is_tensor(v) and v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        more = f" and {len(bad) - 2} more" if len(bad) > 2 else ""
        raise UserError(f"{what}: weights are not finite ({', '.join(bad[:2])}{more}); nothing published", fix)


CLOUD_BYTES = 1200 * 9 * 4  # a frame's point cloud as float32 in a tensor cache


def cache_bytes(dataset: Artifact) -> int:
    """About what the tensor cache of a dataset takes on disk: its frames' clouds."""
    return int(dataset.manifest.get("metrics", {}).get("frames", 0)) * (CLOUD_BYTES + 512)


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON so that a reader sees the old file or the new one, never half of one."""
    tmp = tmp_path(path)
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2, sort_keys=False)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_manifest(folder: Path, manifest: dict) -> None:
    """The manifest and its sidecar hash: the only way a manifest is written."""
    write_json_atomic(folder / MANIFEST, manifest)
    tmp = tmp_path(folder / MANIFEST_HASH)
    tmp.write_text(sha256_file(folder / MANIFEST) + "\n")
    os.replace(tmp, folder / MANIFEST_HASH)


class DamagedManifest(Exception):
    """A manifest that is missing, unreadable, or not the one its artifact was published with."""


def read_manifest(folder: Path) -> dict:
    try:
        text = (folder / MANIFEST).read_bytes()
        manifest = json.loads(text)
    except (OSError, json.JSONDecodeError) as exc:
        raise DamagedManifest(f"{MANIFEST} is missing or unreadable ({type(exc).__name__})") from None
    try:
        recorded = (folder / MANIFEST_HASH).read_text().strip()
    except OSError:
        raise DamagedManifest(f"{MANIFEST_HASH} is missing") from None
    if hashlib.sha256(text).hexdigest() != recorded:
        raise DamagedManifest(f"{MANIFEST} was changed after publishing (it fails {MANIFEST_HASH})")
    if not isinstance(manifest, dict):
        raise DamagedManifest(f"{MANIFEST} is not an object")
    return manifest


@dataclass
class Artifact:
    """A complete artifact on disk, read back from its manifest."""

    path: Path
    manifest: dict

    @property
    def id(self) -> str:
        return self.manifest["id"]

    @property
    def kind(self) -> str:
        return self.manifest["kind"]

    def file(self, name: str) -> Path:
        return self.path / name

    def torch_load(self, name: str):
        """A torch file of the artifact; one that cannot be unpickled is a corrupted artifact, not a traceback."""
        import torch

        try:
            return torch.load(self.file(name), weights_only=False)
        except Exception as exc:  # noqa: BLE001 - truncated zip, bad pickle, wrong format: all the same to the user
            raise UserError(f"corrupted artifact {self.path}: '{name}' cannot be read ({type(exc).__name__})",
                            f"delete the artifact and rerun '{PRODUCERS.get(self.kind, 'its stage')}'") from None


@dataclass
class ArtifactWriter:
    """Handed to a stage inside `ArtifactStore.write`: put files under `dir`, set `metrics` and `extra`."""

    dir: Path
    run_id: str
    metrics: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)  # stage-specific manifest fields, e.g. state_layout
    cost: Any = None  # the stage's decoup.cost.Cost: its summary, taken at publication, is the manifest's `cost`


PUBLISHED: list[tuple[str, str]] = []  # (kind, id) of each artifact this process published, in order


class ArtifactStore:
    def __init__(self, root: Path | str):
        self.root = Path(root)

    # ---- writing -------------------------------------------------------------------------------------
    @contextlib.contextmanager
    def write(self, kind: str, *, schema_version: int, config: dict, parents: dict[str, str] | None = None,
              run_id: str | None = None) -> Iterator[ArtifactWriter]:
        """Yield a writer over a temporary folder; on clean exit publish it, on any exception delete it."""
        run_id = run_id or new_run_id()
        stage_dir = self.root / kind
        stage_dir.mkdir(parents=True, exist_ok=True)
        final = stage_dir / run_id
        if final.exists():
            raise UserError(f"artifact {kind}/{run_id} exists already", "choose another run id")
        tmp = stage_dir / f"{TMP_PREFIX}{run_id}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        writer = ArtifactWriter(dir=tmp, run_id=run_id)
        try:
            with disk_errors(tmp):
                yield writer
            files = {
                str(p.relative_to(tmp)): {"sha256": sha256_file(p), "bytes": p.stat().st_size}
                for p in sorted(tmp.rglob("*")) if p.is_file()
            }
            manifest = {
                "id": run_id,
                "kind": kind,
                "schema_version": schema_version,
                # microseconds: 'latest' must order two artifacts made in the same second (ids tie-break at random)
                "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="microseconds"),
                "code_version": code_version(),
                "parents": dict(parents or {}),
                "config": config,
                "files": files,
                "metrics": writer.metrics,
                **writer.extra,
                **({"cost": writer.cost.summary()} if writer.cost is not None else {}),
            }
            write_manifest(tmp, manifest)
            os.rename(tmp, final)  # atomic on one filesystem: the artifact appears whole or not at all
            PUBLISHED.append((kind, run_id))
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    # ---- reading -------------------------------------------------------------------------------------
    def published_by(self, kind: str, config: dict, parents: dict[str, str] | None = None) -> Artifact | None:
        """The newest artifact of `kind` that a run of this configuration published (its resume flag and where the
        store lives aside), from these parents where given."""
        plain = lambda c: {k: v for k, v in c.items() if k not in ("resume", "outputs_dir")}  # noqa: E731
        for art in reversed(self.list(kind)):
            if plain(art.manifest.get("config", {})) == plain(config) and (
                    parents is None or art.manifest.get("parents") == parents):
                return art
        return None

    def list(self, kind: str) -> list[Artifact]:
        """Complete artifacts of a stage, oldest first (temporary folders and folders without manifest skipped)."""
        stage_dir = self.root / kind
        found = []
        if stage_dir.is_dir():
            for d in stage_dir.iterdir():
                if d.name.startswith(TMP_PREFIX) or not (d / MANIFEST).is_file():
                    continue
                with contextlib.suppress(DamagedManifest):
                    found.append(Artifact(d, read_manifest(d)))
        return sorted(found, key=lambda a: (a.manifest.get("created", ""), a.path.name))

    def resolve(self, kind: str, ref: str = "latest", *, schema_version: int | None = None,
                expect: dict[str, Any] | None = None, verify: bool = True) -> Artifact:
        """Find an artifact of `kind` by run id, path or 'latest'; check hashes and compatibility."""
        maker = PRODUCERS.get(kind, f"the '{kind}' stage")
        if ref == "latest":
            items = self.list(kind)
            damaged = self._damaged_after(kind, items[-1].path.name if items else "")
            if damaged:  # 'latest' would silently be an older artifact than the user's newest run
                older = f" (older: {items[-1].path.name})" if items else ""
                raise UserError(f"the newest {kind} artifact {damaged[0]} is damaged: {damaged[1]}",
                                f"delete it, or name the artifact you want by id{older}")
            if not items:
                raise UserError(f"no {kind} artifact under {self.root / kind}",
                                f"run '{maker}' first (or set outputs_dir=PATH to where one is)")
            path = items[-1].path
        else:
            path = Path(ref)
            if not (path / MANIFEST).is_file():
                path = self.root / kind / ref
            if not (path / MANIFEST).is_file():
                raise UserError(f"{kind} artifact '{ref}' not found (looked for {path / MANIFEST})",
                                f"give a run id from '{self.root / kind}', a path, or 'latest'; '{maker}' makes one")
        try:
            manifest = read_manifest(path)
        except DamagedManifest as exc:
            raise UserError(f"corrupted artifact {path}: {exc}", f"delete it and rerun '{maker}'") from None
        art = Artifact(path, manifest)
        if art.manifest.get("kind") != kind:
            raise UserError(f"incompatible artifact {path}: kind '{art.manifest.get('kind')}', expected '{kind}'",
                            f"pass a {kind} artifact; '{maker}' makes one")
        if schema_version is not None and art.manifest.get("schema_version") != schema_version:
            raise UserError(
                f"incompatible artifact {path}: schema version {art.manifest.get('schema_version')}, "
                f"this decoup reads {schema_version}", f"rerun '{maker}' to make a current one")
        for key, want in (expect or {}).items():
            have = art.manifest.get(key)
            if have != want:
                raise UserError(f"incompatible artifact {path}: {key} is {have!r}, expected {want!r}",
                                f"rerun '{maker}' with this version of decoup")
        if verify:
            self.verify(art, maker)
        return art

    def _damaged_after(self, kind: str, run_id: str) -> tuple[Path, str] | None:
        """A folder of this stage named after run_id (ids begin with their time) whose manifest is damaged."""
        stage_dir = self.root / kind
        for d in sorted(stage_dir.iterdir() if stage_dir.is_dir() else [], reverse=True):
            if d.name <= run_id:
                break
            if d.is_dir() and not d.name.startswith("."):  # .tmp-<id>, .work: not artifacts
                try:
                    read_manifest(d)
                except DamagedManifest as exc:
                    return d, str(exc)
        return None

    @staticmethod
    def verify(art: Artifact, maker: str = "the stage") -> None:
        files = art.manifest.get("files")
        if not isinstance(files, dict) or not files:
            raise UserError(f"corrupted artifact {art.path}: its manifest lists no files", f"rerun '{maker}'")
        names = (str(p.relative_to(art.path)) for p in art.path.rglob("*") if p.is_file())
        unlisted = sorted(n for n in names if n not in files and n not in (MANIFEST, MANIFEST_HASH))
        if unlisted:
            raise UserError(f"corrupted artifact {art.path}: file '{unlisted[0]}' is not in its manifest",
                            f"delete the artifact and rerun '{maker}'")
        for name, meta in files.items():
            p = art.path / name
            if not p.is_file():
                raise UserError(f"corrupted artifact {art.path}: file '{name}' is missing", f"rerun '{maker}'")
            if sha256_file(p) != meta["sha256"]:
                raise UserError(f"corrupted artifact {art.path}: file '{name}' fails its sha256 check",
                                f"delete the artifact and rerun '{maker}'")
