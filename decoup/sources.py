"""Where cabinets come from (`cabinets.source`): one entry per source, nothing else names them.

A source is a pair of functions, given as `module:function` so that reading the registry (the config's validation
does) loads no simulator: `select(cab_cfg)` returns the cabinets a run uses (explicit `cabinets.ids`, or the
configured split) and `sides(cab_cfg)` maps each cabinet id the source holds to train | val | test. A test-only
source's cabinets are all test cabinets (for reporting only): it refuses the train and val splits, and its sides
default to "test" for every cabinet it selects. `root` is what `cabinets.root` must point at (None: the source needs
no files of the user's); `installed_fn` names a function that raises a one-line error naming the install command
when the optional extra the source reads from is missing (None: always there).

Adding a source: write its select (and sides, unless every cabinet is a test cabinet) in a module of its own and add
an entry here; `decoup cabinets list cabinets.source=<name>` shows what it selects.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from decoup.errors import UserError


@dataclass(frozen=True)
class CabinetSource:
    name: str
    select_fn: str  # "module:function", (cab_cfg) -> list of cabinet specs
    sides_fn: str | None = None  # "module:function", (cab_cfg) -> {id: side}; None: every cabinet a test cabinet
    test_only: bool = False
    root: str | None = None  # what cabinets.root must name, said in the error when it is missing
    suffix: str | None = None  # the files a folder given as cabinets.root is searched for
    installed_fn: str | None = None  # "module:function", () -> None, raising UserError when the extra is missing

    def select(self, cab_cfg) -> list:
        if self.test_only and not cab_cfg.ids and cab_cfg.split in ("train", "val"):
            raise UserError(f"cabinets.source={self.name} has no {cab_cfg.split} split: its cabinets are test "
                            "cabinets", "use --split test (they are for reporting only)")
        return _call(self.select_fn, cab_cfg)

    def sides(self, cab_cfg) -> dict[str, str]:
        if self.sides_fn is not None:
            return _call(self.sides_fn, cab_cfg)
        from omegaconf import OmegaConf

        every = OmegaConf.merge(cab_cfg, {"split": "test", "ids": []})
        return {s.id: "test" for s in self.select(every)}

    def ids(self, cab_cfg) -> list[str]:
        """Every cabinet id the source holds, whatever the split."""
        return list(self.sides(cab_cfg))

    def require_installed(self) -> None:
        if self.installed_fn is not None:
            _call(self.installed_fn)


def _call(ref: str, *args):
    module, name = ref.split(":")
    return getattr(importlib.import_module(module), name)(*args)


SOURCES: dict[str, CabinetSource] = {s.name: s for s in (
    # The procedural generator's catalogs (decoup/sim/catalog.py): train, val and test sides per split id.
    CabinetSource("procedural", "decoup.sim.catalog:select_procedural", "decoup.sim.catalog:procedural_sides"),
    # LIBERO's four cabinets, read from the [libero] extra's installed files.
    CabinetSource("libero", "decoup.sim.libero:select", "decoup.sim.libero:sides", test_only=True,
                  installed_fn="decoup.sim.libero:asset_dir"),
    # The user's own MJCF or URDF files (decoup/sim/articulated.py).
    CabinetSource("mjcf", "decoup.sim.articulated:select", test_only=True, suffix=".xml",
                  root="<a .xml file or a folder of them>"),
    CabinetSource("urdf", "decoup.sim.articulated:select", test_only=True, suffix=".urdf",
                  root="<a .urdf file or a folder of them>"),
    # ManiSkill's PartNet-Mobility cabinets, with their own 15 / 10 train / test splits.
    CabinetSource("partnet", "decoup.sim.partnet:select", "decoup.sim.partnet:sides",
                  root="PATH (the folder holding dataset/<id>/mobility.urdf)"),
)}


def source(name: str) -> CabinetSource:
    try:
        return SOURCES[name]
    except KeyError:
        raise UserError(f"unknown cabinet source '{name}'", f"use cabinets.source={' | '.join(SOURCES)}") from None
