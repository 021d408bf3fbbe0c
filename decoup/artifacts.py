"""The artifact store: every stage writes one versioned, hashed, atomically published folder.

    <outputs_dir>/<stage>/<run-id>/manifest.json   kind, schema version, created, resolved config, code version,
                                                   parent ids, files with sha256, metrics summary
    <outputs_dir>/<stage>/.tmp-<run-id>/           where a run writes until it is complete

A writer fills the temporary folder, hashes its files, writes the manifest last and renames the folder into
place, so a crash or kill never leaves anything that resolves. Readers name an artifact by run id, by path,
or as `latest` (the newest complete one of a stage); a missing, corrupted or incompatible one is a
`UserError` that says what to do.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import hashlib
import json
import os
import secrets
import shutil
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from decoup import __version__
from decoup.errors import UserError

MANIFEST = "manifest.json"
TMP_PREFIX = ".tmp-"

# Which command makes an artifact of each stage: named in "not found" errors. Stages add themselves here.
PRODUCERS: dict[str, str] = {
    "cabinet-preview": "decoup cabinets preview",
    "oracle": "decoup oracle",
    "policy": "decoup train-rl",
    "results": "decoup eval",
    "report": "decoup report",
    "dataset": "decoup collect",
    "vision": "decoup train-vision",
    "il-policy": "decoup train-il",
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


def torch_save_atomic(obj: Any, path: Path) -> None:
    """torch.save so that a reader sees the old file or the new one, never half of one (tensor caches)."""
    import torch

    tmp = tmp_path(path)
    torch.save(obj, tmp)
    os.replace(tmp, path)


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON so that a reader sees the old file or the new one, never half of one."""
    tmp = tmp_path(path)
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2, sort_keys=False)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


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
            }
            write_json_atomic(tmp / MANIFEST, manifest)
            os.rename(tmp, final)  # atomic on one filesystem: the artifact appears whole or not at all
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    # ---- reading -------------------------------------------------------------------------------------
    def list(self, kind: str) -> list[Artifact]:
        """Complete artifacts of a stage, oldest first (temporary folders and folders without manifest skipped)."""
        stage_dir = self.root / kind
        found = []
        if stage_dir.is_dir():
            for d in stage_dir.iterdir():
                if d.name.startswith(TMP_PREFIX) or not (d / MANIFEST).is_file():
                    continue
                with contextlib.suppress(json.JSONDecodeError, OSError):
                    found.append(Artifact(d, json.loads((d / MANIFEST).read_text())))
        return sorted(found, key=lambda a: (a.manifest.get("created", ""), a.path.name))

    def resolve(self, kind: str, ref: str = "latest", *, schema_version: int | None = None,
                expect: dict[str, Any] | None = None, verify: bool = True) -> Artifact:
        """Find an artifact of `kind` by run id, path or 'latest'; check hashes and compatibility."""
        maker = PRODUCERS.get(kind, f"the '{kind}' stage")
        if ref == "latest":
            items = self.list(kind)
            if not items:
                raise UserError(f"no {kind} artifact under {self.root / kind}",
                                f"run '{maker}' first (or set outputs_dir=PATH to where one is)")
            path = items[-1].path
            damaged = self._damaged_after(kind, path.name)
            if damaged:  # 'latest' would silently be an older artifact than the user's newest run
                raise UserError(f"the newest {kind} artifact {damaged} has a missing or unreadable manifest.json",
                                f"delete it, or name the artifact you want by id (older: {path.name})")
        else:
            path = Path(ref)
            if not (path / MANIFEST).is_file():
                path = self.root / kind / ref
            if not (path / MANIFEST).is_file():
                raise UserError(f"{kind} artifact '{ref}' not found (looked for {path / MANIFEST})",
                                f"give a run id from '{self.root / kind}', a path, or 'latest'; '{maker}' makes one")
        try:
            manifest = json.loads((path / MANIFEST).read_text())
        except (json.JSONDecodeError, OSError) as exc:
            raise UserError(f"corrupted artifact {path}: manifest.json unreadable ({exc})",
                            f"delete it and rerun '{maker}'") from None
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

    def _damaged_after(self, kind: str, run_id: str) -> Path | None:
        """A folder of this stage named after run_id (ids begin with their time) whose manifest cannot be read."""
        for d in sorted((self.root / kind).iterdir(), reverse=True):
            if d.name <= run_id:
                break
            if d.is_dir() and not d.name.startswith(TMP_PREFIX):
                try:
                    json.loads((d / MANIFEST).read_text())
                except (OSError, json.JSONDecodeError):
                    return d
        return None

    @staticmethod
    def verify(art: Artifact, maker: str = "the stage") -> None:
        files = art.manifest.get("files")
        if not isinstance(files, dict) or not files:
            raise UserError(f"corrupted artifact {art.path}: its manifest lists no files", f"rerun '{maker}'")
        unlisted = sorted(str(p.relative_to(art.path)) for p in art.path.rglob("*")
                          if p.is_file() and p.name != MANIFEST and str(p.relative_to(art.path)) not in files)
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
