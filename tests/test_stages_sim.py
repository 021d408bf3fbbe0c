"""The simulation commands end to end through the CLI: oracle and cabinet preview write complete artifacts."""

import json

import pytest
from PIL import Image

from decoup.artifacts import ArtifactStore
from tests.conftest import run_cli

pytestmark = pytest.mark.sim


def test_oracle_command_opens_test_cabinets(tmp_path):
    proc = run_cli("oracle", "preset=smoke", "--split", "test", f"outputs_dir={tmp_path}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    art = ArtifactStore(tmp_path).resolve("oracle")
    m = art.manifest["metrics"]
    assert m["episodes"] == 10 and m["cabinets"] == 10
    assert m["success_rate"] >= 0.9 and m["reward_rises_by_stage"] == 1.0
    episodes = [json.loads(line) for line in art.file("episodes.jsonl").read_text().splitlines()]
    assert len(episodes) == 10 and all(len(e["rewards"]) == e["length"] for e in episodes)
    assert art.file("reward_by_stage.png").stat().st_size > 10_000
    assert art.manifest["config"]["cabinets"]["split"] == "test"


def test_preview_renders_a_contact_sheet(tmp_path):
    proc = run_cli("cabinets", "preview", "preset=smoke", "cabinets.ids=[proc-0000,proc-0001,proc-0002,proc-0003]",
                   f"outputs_dir={tmp_path}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    art = ArtifactStore(tmp_path).resolve("cabinet-preview")
    img = Image.open(art.file("contact_sheet.png"))
    assert img.size == (3 * 64, 2 * (64 + 30))
    assert len(set(img.convert("L").getdata())) > 20  # rendered, not blank
