"""Where decoup's own files are: the configuration folder and the committed cabinet catalogs, both package data
(a wheel runs anywhere). `DECOUP_CONF` names a configuration folder of one's own to use instead, made by
`decoup config copy DIR` and edited there (a robot or an experiment of one's own). Read `paths.CONF_DIR` when it
is needed, not at import: the tests point it at a copy."""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
PACKAGE_CONF = PACKAGE / "conf"
CONF_DIR = Path(os.environ.get("DECOUP_CONF") or PACKAGE_CONF)
CATALOG_DIR = PACKAGE / "data" / "cabinets"
