"""Procedural cabinets: determinism and validity over many seeds, the committed catalog, splits, errors."""

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from decoup import config
from decoup.errors import UserError
from decoup.sim import cabinets as cab
from decoup.sim import catalog
from tests.conftest import assert_user_error, run_cli, run_main


@settings(max_examples=300, deadline=None)
@given(index=st.integers(0, 100_000), family_seed=st.integers(0, 1000))
def test_generator_is_deterministic_and_valid(index, family_seed):
    cid = cab.cabinet_id(index, family_seed)
    spec = cab.generate(cid)
    assert cab.generate(cid) == spec
    assert cab.problems(spec) == []
    assert 1 <= len(spec.drawers) <= 6
    assert cab.CabinetSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    for t in spec.targets():
        # where the fingers close, the handle is narrower than the Panda's 8 cm opening
        closing = 2 * (t.grasp_half[2] if t.flat[2] else t.grasp_half[1])
        assert 0.008 <= closing < 0.08


def test_families_cover_all_handle_kinds_and_drawer_counts():
    specs = [cab.generate(cab.cabinet_id(i, 7)) for i in range(200)]
    assert {f for s in specs for f in s.handle_families} == set(cab.HANDLE_FAMILIES)
    assert {len(s.drawers) for s in specs} >= {1, 2, 3, 4, 6}
    assert len({(s.width, s.depth, s.height) for s in specs}) == 200


def test_committed_catalog_matches_the_generator():
    committed = json.loads((catalog.CATALOG_DIR / "default.json").read_text())
    regenerated = catalog.catalog_to_json(catalog.make_family(25, 0, 15, 12))
    assert committed == json.loads(json.dumps(regenerated)), "run: python -m decoup.sim.catalog"


def _cab_cfg(*overrides):
    return config.load(list(overrides)).cabinets


def test_fixed_split_is_15_train_12_val_10_test_with_every_family_on_each_side():
    cat = catalog.load_catalog("default")
    split = cat.splits[0]
    assert (len(split["train"]), len(split["val"]), len(split["test"])) == (15, 12, 10)
    assert set(split["train"]) | set(split["val"]) | set(split["test"]) == set(cat.specs)
    for side in ("train", "val", "test"):
        assert {f for c in split[side] for f in cat.specs[c].handle_families} == set(cab.HANDLE_FAMILIES)


@pytest.mark.parametrize("split_id", [0, 1, 2, 3])
def test_train_val_and_test_are_pairwise_disjoint_in_every_split(split_id):
    """Val is the same in every split and never train or test: tuning on it never touches the reported cabinets."""
    for cat in (catalog.load_catalog("default"), catalog.make_family(40, 3)):
        split = cat.splits[split_id]
        sides = [set(split[s]) for s in ("train", "val", "test")]
        assert all(sides) and sum(map(len, sides)) == len(set.union(*sides))
        assert split["val"] == cat.splits[0]["val"]


def test_split_selection():
    train = [s.id for s in catalog.select(_cab_cfg())]
    assert len(train) == 15
    assert [s.id for s in catalog.select(_cab_cfg("cabinets.train_size=5"))] == train[:5]
    assert len(catalog.select(_cab_cfg("cabinets.split=test"))) == 10
    assert [s.id for s in catalog.select(_cab_cfg("cabinets.split=val"))] == [f"proc-{i:04d}" for i in range(25, 37)]
    assert len(catalog.select(_cab_cfg("cabinets.split=all"))) == 37
    others = [[s.id for s in catalog.select(_cab_cfg(f"cabinets.split_id={k}"))] for k in (1, 2, 3)]
    assert all(o != train for o in others) and len({tuple(o) for o in others}) == 3
    gen = catalog.select(_cab_cfg("cabinets.catalog=generated", "cabinets.n=200", "cabinets.split=all"))
    assert len(gen) == 280 and gen[0].id == "proc-0000"  # 120 train, 80 test, 80 val
    assert [s.id for s in catalog.select(_cab_cfg("cabinets.ids=[proc-0003,proc-0011]"))] == ["proc-0003", "proc-0011"]


def test_bad_ids_and_catalogs_are_user_errors(tmp_path, monkeypatch):
    with pytest.raises(UserError, match="proc-9999"):
        catalog.select(_cab_cfg("cabinets.ids=[proc-9999]"))
    with pytest.raises(UserError, match="unknown cabinet id 'drawer-1'"):
        cab.parse_id("drawer-1")
    with pytest.raises(UserError, match="no cabinet catalog 'nope'"):
        catalog.select(_cab_cfg("cabinets.catalog=nope"))
    (tmp_path / "default.json").write_text("{broken")
    monkeypatch.setattr(catalog, "CATALOG_DIR", tmp_path)
    with pytest.raises(UserError, match="corrupted cabinet catalog"):
        catalog.load_catalog("default")


def test_cabinets_list_cli():
    proc = run_cli("cabinets", "list", "--split", "test")
    assert proc.returncode == 0, proc.stderr
    test_ids = catalog.load_catalog("default").splits[0]["test"]
    assert all(i in proc.stdout for i in test_ids)
    proc = run_main("cabinets", "list", "--split", "val")
    assert proc.returncode == 0 and "12 cabinets" in proc.stdout and "proc-0036" in proc.stdout
    assert_user_error(run_main("cabinets", "list", "cabinets.ids=[proc-9999]"), "proc-9999")


def test_the_ood_family_is_committed_valid_for_reporting_only_and_outside_the_training_ranges():
    from decoup.sim.cabinets import OOD, TRAINING

    committed = json.loads((catalog.CATALOG_DIR / "ood.json").read_text())
    assert committed == json.loads(json.dumps(catalog.catalog_to_json(catalog.make_ood())))
    cat = catalog.load_catalog("ood")
    assert len(cat.specs) == catalog.N_OOD and not any(cab.problems(s) for s in cat.specs.values())
    assert all(s["train"] == [] and s["val"] == [] and s["test"] == list(cat.specs) for s in cat.splits.values())
    (lo, hi), = TRAINING.depth
    widths = {1: TRAINING.width_one[0], 2: TRAINING.width_two[0]}
    for spec in cat.specs.values():
        assert spec.id.startswith("ood-")
        assert not lo <= spec.depth <= hi and not widths[spec.cols][0] <= spec.width <= widths[spec.cols][1]
        for d in spec.drawers:  # deeper trays that open further than any training drawer
            assert d.travel / d.depth >= OOD.travel[0][0] - 1e-3 and OOD.travel[0][0] >= TRAINING.travel[0][1]
    assert not set(cat.specs) & set(catalog.load_catalog("default").specs)
    assert_user_error(run_main("train-rl", "--check", "cabinets.catalog=ood"), "no train cabinets", "--split test")


def test_a_stretched_cabinet_keeps_its_layout_and_handles_and_stays_valid():
    spec = catalog.load_catalog("default").specs["proc-0001"]
    same = spec.scaled(1.0, 1.0, 1.0)
    for a, b in zip(spec.drawers, same.drawers, strict=True):  # the generator's layout, up to its rounding
        assert a.y == pytest.approx(b.y, abs=1e-3) and a.z == pytest.approx(b.z, abs=1e-3)
        assert a.width == pytest.approx(b.width, abs=1e-3) and a.travel == pytest.approx(b.travel, abs=1e-4)
    big = spec.scaled(1.2, 0.9, 1.1)
    assert (big.depth, big.width, big.height) == pytest.approx((1.2 * spec.depth, 0.9 * spec.width, 1.1 * spec.height))
    assert big.wall == spec.wall and big.id == spec.id
    inner = (big.depth - spec.wall - 0.01) / (spec.depth - spec.wall - 0.01)
    for a, b in zip(spec.drawers, big.drawers, strict=True):
        assert b.handle.grasp_half == a.handle.grasp_half and b.handle.family == a.handle.family
        assert b.travel == pytest.approx(a.travel * inner) and b.depth == pytest.approx(a.depth * inner)
    for s in catalog.load_catalog("default").specs.values():
        for f in ([1.25, 1.25, 1.25], [0.8, 0.8, 0.8], [1.25, 0.8, 1.1]):
            assert not cab.problems(s.stretched(f)), s.id
    tall = max(catalog.load_catalog("default").specs.values(), key=lambda s: s.height)
    assert cab.problems(tall.scaled(1.0, 1.0, 1.5))  # its top handle out of reach: stretched less, or not at all
    assert tall.stretched([1.0, 1.0, 1.5]).height < 1.5 * tall.height


@pytest.mark.parametrize("value, cause", [("[1.2,0.9]", "randomize_scale"), ("[0.8]", "randomize_scale"),
                                          ("[0.2,1.0]", "randomize_scale")])
def test_bad_stretch_ranges_are_user_errors(value, cause):
    assert_user_error(run_main("train-rl", "--check", f"cabinets.randomize_scale={value}"), cause, "lo <= hi")


def test_stretching_is_for_procedural_cabinets_only():
    assert_user_error(run_main("train-rl", "--check", "cabinets.source=libero", "cabinets.randomize_scale=[0.8,1.2]"),
                      "procedural cabinets", "cabinets.source=procedural")
