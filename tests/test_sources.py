"""The cabinet-source registry: every source the config accepts has one entry whose functions exist, test-only
sources refuse the train and val splits, a missing root and a missing extra are one line each."""

import importlib

import pytest
from omegaconf import OmegaConf

from decoup import config
from decoup.errors import UserError
from decoup.sim import catalog
from decoup.sources import SOURCES, source
from tests import mjcf_fixture


def _cab_cfg(*overrides):
    return config.load(list(overrides)).cabinets


@pytest.mark.parametrize("name", list(SOURCES))
def test_every_entry_names_functions_that_exist(name):
    s = SOURCES[name]
    assert s.name == name
    for ref in (s.select_fn, s.sides_fn, s.installed_fn):
        if ref is not None:
            module, fn = ref.split(":")
            assert callable(getattr(importlib.import_module(module), fn)), ref
    assert (s.suffix is not None) <= (s.root is not None), "a source searched for files needs a root"


def test_the_config_accepts_exactly_the_registered_sources():
    assert config.CHOICES["cabinets.source"] == tuple(SOURCES)
    with pytest.raises(UserError, match="cabinets.source"):
        config.load(["cabinets.source=nowhere"])
    with pytest.raises(UserError, match="unknown cabinet source 'nowhere'"):
        source("nowhere")


@pytest.mark.parametrize("name", [n for n, s in SOURCES.items() if s.root])
def test_a_source_that_reads_files_needs_a_root(name):
    with pytest.raises(UserError, match=f"cabinets.source={name} needs cabinets.root") as err:
        config.load([f"cabinets.source={name}"])
    assert err.value.fix.startswith("pass cabinets.root=")


@pytest.mark.parametrize("name", [n for n, s in SOURCES.items() if s.test_only])
@pytest.mark.parametrize("split", ["train", "val"])
def test_test_only_sources_refuse_train_and_val(name, split):
    cab = OmegaConf.create({"source": name, "split": split, "ids": [], "root": "/nonexistent", "scale": None})
    with pytest.raises(UserError, match=f"has no {split} split"):
        catalog.select(cab)


def test_procedural_goes_through_the_registry(monkeypatch):
    calls = []
    real = catalog.select_procedural
    monkeypatch.setattr(catalog, "select_procedural", lambda c: calls.append(c.split) or real(c))
    assert len(catalog.select(_cab_cfg("cabinets.split=test"))) == 10
    assert calls == ["test"]
    assert set(catalog.sides(_cab_cfg()).values()) == {"train", "val", "test"}
    assert len(SOURCES["procedural"].ids(_cab_cfg())) == 37


def test_a_test_only_source_without_sides_calls_every_cabinet_test(tmp_path):
    path = mjcf_fixture.write(tmp_path)
    cab = OmegaConf.create({"source": "mjcf", "split": "train", "ids": [], "root": str(path), "scale": None})
    assert SOURCES["mjcf"].sides_fn is None
    assert catalog.sides(cab) == {path.stem: "test"}
    assert catalog.held_out(cab, [path.stem]) == [path.stem]


def test_a_missing_extra_is_one_line(monkeypatch):
    from decoup.sim import libero

    monkeypatch.setattr(libero, "PACKAGE", "no_such_package_here")
    with pytest.raises(UserError, match="needs LIBERO's cabinets") as err:
        SOURCES["libero"].require_installed()
    assert "pip install" in err.value.fix
