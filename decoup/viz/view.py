"""`decoup view PATH`: open an episode recording. An `.rrd` goes to the rerun viewer when there is a display (and
otherwise the user is told how to look at it elsewhere); an `.mcap` is for Foxglove; a folder lists the recordings
it holds (an eval results artifact keeps them under `recordings/`).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from decoup.errors import UserError

SUFFIXES = (".rrd", ".mcap")


def run(path: str) -> int:
    p = Path(path)
    if not p.exists():
        raise UserError(f"no such file or folder: {path}", "pass an .rrd or .mcap recording, or a folder holding some")
    if p.is_dir():
        return _list(p)
    if p.suffix == ".rrd":
        return _view_rrd(p)
    if p.suffix == ".mcap":
        return _view_mcap(p)
    raise UserError(f"'{path}' is not a recording (.rrd or .mcap)", "pass an .rrd (rerun) or .mcap (Foxglove) file")


def has_display() -> bool:
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _view_rrd(p: Path) -> int:
    from decoup.viz.recording import rrd_entities

    try:  # rerun's own reader: the viewer would open a damaged file to an empty scene
        rrd_entities(p)
    except Exception as exc:  # noqa: BLE001 - rerun raises RuntimeError (or a panic's) on a bad file
        raise UserError(f"{p} is not a readable rerun recording ({str(exc).splitlines()[0][:120]})",
                        "record it again (decoup eval eval.record=N)") from None
    # `python -m rerun` is the viewer of the installed rerun-sdk, whether or not the venv's bin/ is on PATH.
    cmd = [sys.executable, "-m", "rerun", str(p)]
    if has_display():
        return subprocess.run(cmd).returncode
    import rerun

    print(f"no display here: copy {p} to a machine with one and run `rerun {p.name}` there "
          f"(pip install rerun-sdk=={rerun.__version__}),")
    print(f"or serve it to a browser from here: `{' '.join(cmd[:3])} --serve-web {p}`, then open "
          "http://localhost:9090 (forward ports 9090 and 9876, e.g. ssh -L 9090:localhost:9090 -L 9876:localhost:9876)")
    return 0


def _view_mcap(p: Path) -> int:
    from decoup.viz.mcap_io import readable
    from decoup.viz.recording import mcap_summary

    if not readable(p, data=True):  # every chunk through its CRC, not only the summary
        raise UserError(f"{p} is not a readable MCAP file (truncated or damaged)", "record it again (decoup eval "
                        "eval.record=N or decoup collect)")
    channels = ", ".join(f"{topic} ({c['schema']}, {c['messages']})" for topic, c in mcap_summary(p).items())
    print(f"open {p} in Foxglove (File > Open local file); channels: {channels or 'none'}")
    return 0


def _list(folder: Path) -> int:
    files = sorted(f for f in folder.rglob("*") if f.suffix in SUFFIXES and f.is_file())
    if not files:
        raise UserError(f"no .rrd or .mcap recordings under {folder}",
                        "pass a recording or a folder holding some (an eval results artifact keeps them in "
                        "recordings/)")
    for f in files:
        print(f"{f.relative_to(folder)}  {f.stat().st_size / 1e6:.2f} MB")
    first = next((f for f in files if f.suffix == ".rrd"), files[0])
    print(f"{len(files)} recordings; open one with `decoup view {first}`")
    return 0
