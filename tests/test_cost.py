"""What a stage costs: phases add up, a resumed run carries its earlier invocations, the manifest records the
summary, and rates below one a second read as seconds per unit."""

import json

from decoup.artifacts import ArtifactStore
from decoup.cost import Cost
from decoup.progress import rate_text


def _busy(seconds: float) -> None:
    import time

    end = time.process_time() + seconds
    while time.process_time() < end:
        pass


def test_phases_add_up_and_give_rates():
    cost = Cost()
    for _ in range(2):
        with cost.phase("update", unit="updates") as p:
            _busy(0.02)
            p.count += 10
    with cost.phase("checkpoint"):
        pass
    s = cost.summary()
    update = s["phases"]["update"]
    assert update["count"] == 20 and update["unit"] == "updates" and update["cpu_s"] >= 0.03
    assert update["per_s"] > 0
    assert "per_s" not in s["phases"]["checkpoint"]  # no work counted: no rate
    assert s["wall_s"] >= update["wall_s"] and 0 < update["share"] <= 1 and s["invocations"] == 1


def test_a_resumed_run_carries_what_its_earlier_invocations_cost():
    first = Cost()
    with first.phase("collect", unit="env steps") as p:
        _busy(0.02)
        p.count += 100
    state = json.loads(json.dumps(first.state()))  # as a checkpoint keeps it
    second = Cost()
    second.carry(state)
    with second.phase("collect", unit="env steps") as p:
        p.count += 50
    s = second.summary()
    assert s["invocations"] == 2 and s["phases"]["collect"]["count"] == 150
    assert s["wall_s"] >= round(state["wall_s"], 2) and s["cpu_s"] >= round(state["cpu_s"], 2)


def test_the_manifest_records_the_cost_summary_at_publication(tmp_path):
    store = ArtifactStore(tmp_path)
    cost = Cost()
    with cost.phase("episodes", unit="env steps") as p:
        p.count += 7
    with store.write("results", schema_version=1, config={}) as w:
        (w.dir / "x.txt").write_text("x")
        w.cost = cost
    manifest = store.resolve("results").manifest
    assert manifest["cost"]["phases"]["episodes"]["count"] == 7 and manifest["cost"]["wall_s"] >= 0


def test_rates_below_one_a_second_read_as_seconds_per_unit():
    assert rate_text(0.04, "episodes").strip() == "25.0 s/episode"
    assert rate_text(12.34, "steps").strip() == "12.3 steps/s"
    assert rate_text(None, "frames").strip() == "- frames/s"
