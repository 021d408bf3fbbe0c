"""decoup report: tables with CIs formatted from the results artifacts, the newest artifact of a configuration
winning, valid PNG figures, provenance, and missing inputs named instead of crashing."""

import json

import numpy as np
import pytest
from PIL import Image

from decoup import config
from decoup.artifacts import ArtifactStore
from decoup.stages import report
from decoup.stages.evaluate import mean_ci95
from tests.conftest import assert_user_error, run_cli

BASE = config.to_dict(config.load(["preset=smoke"]))


def _results(store, variant, split, success, lengths, *, controller=None, train_size=15, split_id=0, locked=(),
             traces=False, run_id=None, **metrics):
    """A results artifact as `decoup eval` writes it: per-seed rates aggregated with the eval stage's mean_ci95."""
    seeds = list(range(len(success)))
    (sr, sci), (ln, lci) = mean_ci95(success), mean_ci95(lengths)
    cfg = json.loads(json.dumps(BASE))
    cfg["cabinets"].update(split=split, train_size=train_size, split_id=split_id)
    cfg["eval"].update(seeds=seeds, controller=controller or "qp")
    cfg["robot"]["locked_joints"] = list(locked)
    info = dict(variant=variant, controller=controller, split=split, train_size=train_size, split_id=split_id,
                skill="oracle", locked_joints=list(locked),
                aggregated=dict(episodes=2 * len(seeds), seeds=seeds, success_rate=sr, success_ci95=sci,
                                mean_length=ln, mean_length_ci95=lci, mean_return=-1.0, **metrics),
                per_seed=[dict(seed=s, success_rate=a, mean_length=b) for s, a, b in zip(seeds, success, lengths)])
    with store.write("results", schema_version=1, config=cfg, run_id=run_id) as w:
        (w.dir / "eval_info.json").write_text(json.dumps(info))
        with open(w.dir / "episodes.jsonl", "w") as f:
            for s in seeds:
                for i in range(2):
                    f.write(json.dumps(dict(episode=i, seed=s, cabinet="c0", success=True, length=50, ret=-1.0)) + "\n")
        if traces:
            rng = np.random.default_rng(len(variant))
            n = 40
            np.savez(w.dir / "traces.npz", qdot=rng.normal(0, 1, (n, 11)), ee_pos=np.cumsum(rng.normal(0, 0.01, (n, 3)), 0),
                     episode=np.repeat([0, 1], n // 2))
    return w.run_id


def _policy(store, agent, success, run_id=None):
    with store.write("policy", schema_version=1, config=BASE, run_id=run_id) as w:
        rows = ["env_steps,eval_success,eval_return"] + [f"{1000 * (i + 1)},{s},{-50 + 10 * s}" for i, s in enumerate(success)]
        (w.dir / "metrics.csv").write_text("\n".join(rows) + "\n")
        w.extra.update(agent=agent)
    return w.run_id


@pytest.fixture
def store(tmp_path):
    s = ArtifactStore(tmp_path)
    ids = dict(
        stale=_results(s, "ee-s", "test", [0.1, 0.1], [190, 190], run_id="r0-stale"),  # superseded below
        ee_train=_results(s, "ee-s", "train", [0.9, 0.8], [70, 80]),
        ee_test=_results(s, "ee-s", "test", [0.8, 0.6], [100, 110], run_id="r1-new"),
        ee_test5=_results(s, "ee-s", "test", [0.3, 0.2], [180, 170], train_size=5),
        split1=_results(s, "ee-s", "test", [0.5, 0.7], [120, 130], split_id=1),
        robot_train=_results(s, "robot-s", "train", [0.6], [90], controller="qp"),
        robot_test=_results(s, "robot-s", "test", [0.5], [120], controller="qp", traces=True,
                            ee_pos_err_cm=0.42, max_qdot=1.5),
        robot_ik=_results(s, "robot-s", "test", [0.2, 0.4], [150, 160], controller="ik", ee_pos_err_cm=2.5),
        robot_locked=_results(s, "robot-s", "test", [0.4], [130], controller="qp", locked=["right_panda_joint4"]),
        sac=_results(s, "sac-robot", "test", [0.0, 0.1], [200, 195], traces=True),
        old_policy=_policy(s, "floating_gripper", [0.0, 0.1], run_id="p0-old"),
        policy=_policy(s, "floating_gripper", [0.1, 0.5, 0.8], run_id="p1-new"),
        sac_policy=_policy(s, "mobile_panda", [0.0, 0.0, 0.1]),
    )
    return s, ids


def _run(store):
    assert report.run(config.load(["preset=smoke", f"outputs_dir={store.root}"])) == 0
    art = store.resolve("report")
    return art, art.file("report.md").read_text()


def _section(text, title):
    return text.split(f"## {title}")[1].split("\n## ")[0]


def test_ci_by_hand_matches_the_eval_stage():
    m, h = mean_ci95([0.8, 0.6])
    assert m == pytest.approx(0.70)
    assert h == pytest.approx(12.706 * 0.1414 / 1.414, rel=1e-3) and f"{h:.2f}" == "1.27"


def test_report_tables_figures_and_provenance(store, capsys):
    s, ids = store
    art, text = _run(s)
    table_i = _section(text, "Table I")
    # ee-s: train seeds 0.9/0.8, lengths 70/80 -> ± 12.706*0.0707/1.414; test seeds 0.8/0.6 -> 0.70 ± 1.27.
    assert "| ee-s | 0.85 ± 0.64 | 0.70 ± 1.27 | 75.0 ± 63.5 | 105.0 ± 63.5 | 4 / 4 | 0.86 / 0.63 | 77 / 101 |" in table_i
    assert "| robot-s | 0.60 | 0.50 | 90.0 | 120.0 | 2 / 2 | 0.83 / 0.61 | 90 / 114 |" in table_i  # one seed: no CI
    assert "| sac-robot | — | 0.05 ± 0.64 | — | 197.5 ± 31.8 | — / 4 |" in table_i
    assert table_i.count("| robot-s |") == 1  # the ik and locked-joint runs go to the ablations
    assert ids["stale"] not in text and "0.10 ± 0.00" not in table_i  # the newer ee-s test run superseded it
    assert "| 1 | ee-s | — | 0.60 ± 1.27 |" in _section(text, "Random splits") and "0.93 / 0.59" in text
    assert "| ee-s | 0.25 ± 0.64 | 0.70 ± 1.27 |" in _section(text, "Training-set size")
    ablation = _section(text, "Controllers")
    assert "| qp | test | 0.50 | 120.0 | 0.42 | 1.50 |" in ablation and "| ik | test | 0.30 ± 1.27 | 155.0 ± 63.5 | 2.50 | — |" in ablation
    assert "right_panda_joint4 (qp) | test | 0.40 |" in ablation
    assert "robot-s (test)" in _section(text, "Joint velocities") and "sac-robot (test)" in text
    for name in ("learning_curves.png", "train_size.png", "joint_velocities.png"):
        assert f"]({name})" in text
        with Image.open(art.file(name)) as im:
            assert im.format == "PNG" and im.size[0] > 100
            im.verify()
    provenance = _section(text, "Provenance")
    for key in ("ee_train", "ee_test", "ee_test5", "split1", "robot_test", "robot_ik", "robot_locked", "sac", "policy",
                "sac_policy"):
        assert f"`{ids[key]}`" in provenance, key
    assert ids["old_policy"] not in text
    assert f"decoup report outputs_dir={s.root}" in text
    assert set(art.manifest["parents"].values()) >= {ids["ee_test"], ids["policy"]}
    out = capsys.readouterr().out
    assert "Table I" in out and "report.md" in out


def test_missing_inputs_name_their_commands(tmp_path):
    s = ArtifactStore(tmp_path)
    _results(s, "ee-s", "test", [0.8, 0.6], [100, 110])
    with s.write("results", schema_version=1, config=BASE) as w:  # an older eval's artifact: no train_size
        (w.dir / "eval_info.json").write_text(json.dumps(dict(variant="ee-s", split="test", aggregated={})))
    bad = w.run_id
    art, text = _run(s)
    assert "| ee-s | — | 0.70 ± 1.27 |" in text
    for needle in ("decoup train-rl --agent floating_gripper", "decoup train-rl --agent mobile_panda",
                   "Fewer than two training-set sizes", "No results on the random splits", "No robot-s results",
                   "No joint-velocity traces", f"`{bad}` (KeyError"):
        assert needle in text, needle
    assert not list(art.path.glob("*.png"))


def test_empty_store_is_one_line_exit_2(tmp_path):
    assert_user_error(run_cli("report", f"outputs_dir={tmp_path}"), "no results artifacts under", "run decoup eval first")


def test_training_seeds_are_pooled_with_a_ci(tmp_path):
    """Runs that differ only in their training seed form one cell: the mean and t-interval across those seeds."""
    from decoup.stages.report import Result, _one

    rs = [Result(id=f"r{s}", path=tmp_path, variant="ee-s", controller=None, split="test", train_size=5, split_id=0,
                 locked=(), agg=dict(success_rate=x, mean_length=100.0, episodes=10), seed=s)
          for s, x in ((0, 0.5), (1, 0.7), (2, 0.6))]
    cell = _one(rs, variant="ee-s", split="test")
    assert cell.agg["success_rate"] == pytest.approx(0.6)
    assert cell.agg["success_ci95"] == pytest.approx(4.303 * 0.1 / np.sqrt(3), rel=1e-3)
    assert cell.agg["episodes"] == 30 and cell.id == "r0, r1, r2"
