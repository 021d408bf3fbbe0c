"""Where decoup keeps the files it derives from assets outside `outputs_dir`: robot URDFs with absolute mesh paths
(and grafted arms), cabinets converted from MJCF / URDF files. `$DECOUP_CACHE`, else `$XDG_CACHE_HOME/decoup`, else
`~/.cache/decoup`. Every file in it is rebuilt when missing, so deleting the folder is always safe. (Tensor caches
of datasets live in `<outputs_dir>/cache/`, beside the artifacts they are decoded from.)"""

from __future__ import annotations

import os
from pathlib import Path


def root() -> Path:
    if os.environ.get("DECOUP_CACHE"):
        return Path(os.environ["DECOUP_CACHE"]).expanduser()
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "decoup"
