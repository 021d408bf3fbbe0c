"""PartNet-Mobility as a source, on a fixture in the dataset's exact layout."""

import json

import pytest

from decoup import config
from decoup.errors import UserError
from decoup.sim import partnet
from tests.conftest import assert_user_error, run_main
from tests.partnet_fixture import write_fixture

IDS = list(json.loads(partnet.info_path().read_text()))


@pytest.fixture
def root(tmp_path):
    return write_fixture(tmp_path / "partnet_mobility", IDS[:2])


def _cfg(root, *more):
    return config.load(["cabinets=partnet", f"cabinets.root={root}", "preset=smoke", *more])


def test_the_25_ids_are_manisKills_drawer_list():
    assert len(IDS) == 25


def test_fixture_loads_with_its_handle_as_target(root):
    specs = partnet.select(_cfg(root, f"cabinets.ids=[{IDS[0]}]").cabinets)
    (spec,) = specs
    (t,) = spec.targets()
    assert t.link == "link_1" and t.family == "partnet"
    assert t.travel == pytest.approx(0.4 * spec.scale)
    assert max(t.grasp_half) < 0.1


@pytest.mark.sim
def test_fixture_cabinet_opens_with_the_oracle(root):
    from decoup.rollout import Rollout
    from decoup.sim import catalog

    cfg = _cfg(root, f"cabinets.ids=[{IDS[0]}]")
    rollout = Rollout(cfg, catalog.select(cfg.cabinets), None, "ee")
    try:
        assert rollout.episode(0, {})[0]["success"]
    finally:
        rollout.close()


def test_missing_root_id_folder_and_unknown_id_are_one_line_errors(root, tmp_path):
    with pytest.raises(UserError, match="not a folder"):
        partnet.select(_cfg(tmp_path / "nope").cabinets)
    with pytest.raises(UserError, match=f"{IDS[5]} not found"):
        partnet.select(_cfg(root, f"cabinets.ids=[{IDS[5]}]").cabinets)
    with pytest.raises(UserError, match="unknown PartNet-Mobility cabinet id '42'"):
        partnet.select(_cfg(root, "cabinets.ids=['42']").cabinets)
    assert_user_error(run_main("cabinets", "list", "cabinets=partnet", f"cabinets.root={tmp_path / 'nope'}"),
                      "cabinets.root")
    assert_user_error(run_main("cabinets", "list", "cabinets=partnet"), "cabinets.root")
