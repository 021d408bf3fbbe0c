"""decoup report: tables with CIs formatted from the results artifacts, the newest artifact of a configuration
winning, valid PNG figures, provenance, and missing inputs named instead of crashing."""

import json

import numpy as np
import pytest
from PIL import Image

from decoup import cells, config
from decoup.artifacts import ArtifactStore
from decoup.stages import report
from decoup.stats import mean_ci95, wilson
from tests.conftest import assert_user_error, run_cli

BASE = config.to_dict(config.load(["preset=smoke"]))


def _results(store, variant, split, success, lengths, *, controller=None, train_size=15, split_id=0, locked=(),
             traces=False, run_id=None, skill="oracle", eval_seed=0, episodes=2, track="commanded", evals=None,
             cabinets=None, robot=None, controller_cfg=None, vision=None, **metrics):
    """A results artifact as `decoup eval` writes it: per-seed rates aggregated with the shared mean_ci95. Its
    train_size and split_id are the eval command's; the report takes a learned skill's from the skill."""
    seeds = list(range(len(success)))
    (sr, sci), (ln, lci) = mean_ci95(success), mean_ci95(lengths)
    cfg = json.loads(json.dumps(BASE))
    cfg["seed"] = eval_seed
    cfg["cabinets"].update(split=split, train_size=train_size, split_id=split_id, **(cabinets or {}))
    cfg["eval"].update(seeds=seeds, **(evals or {}))
    if robot:  # that robot's own section (its file's limits and base), then the overrides
        cfg["robot"] = config.to_dict(config.load(["preset=smoke", f"robot={robot['name']}"]))["robot"] | robot
    cfg["robot"].update(locked_joints=list(locked))
    cfg["controller"].update(kind=controller or "qp", track=track, **(controller_cfg or {}))
    info = dict(variant=variant, controller=controller, split=split, train_size=train_size, split_id=split_id,
                skill=skill, locked_joints=list(locked),
                aggregated=dict(episodes=episodes * len(seeds), seeds=seeds, success_rate=sr, success_ci95=sci,
                                mean_length=ln, mean_length_ci95=lci, mean_return=-1.0, **metrics),
                per_seed=[dict(seed=s, success_rate=a, mean_length=b) for s, a, b in zip(seeds, success, lengths)])
    parents = ({} if skill == "oracle" else {"policy": skill}) | ({"vision": vision} if vision else {})
    with store.write("results", schema_version=1, config=cfg, run_id=run_id, parents=parents) as w:
        (w.dir / "eval_info.json").write_text(json.dumps(info))
        with open(w.dir / "episodes.jsonl", "w") as f:
            for s in seeds:
                for i in range(episodes):
                    f.write(json.dumps(dict(episode=i, seed=s, cabinet="c0", success=True, length=50, ret=-1.0)) + "\n")
        if traces:
            rng = np.random.default_rng(len(variant))
            n = 40
            np.savez(w.dir / "traces.npz", qdot=rng.normal(0, 1, (n, 11)),
                     ee_pos=np.cumsum(rng.normal(0, 0.01, (n, 3)), 0), episode=np.repeat([0, 1], n // 2))
    return w.run_id


def _policy(store, agent, success=(0.5,), run_id=None, seed=0, train_size=15, split_id=0, preset="quick",
            cabinets=None, rl=None):
    """A skill as train-rl writes it: its recipe's configuration with the given training settings."""
    cfg = config.to_dict(config.load([f"preset={preset}"]))
    cfg.update(seed=seed)
    cfg["rl"].update(rl or {})
    cfg["cabinets"].update(split="train", train_size=train_size, split_id=split_id, **(cabinets or {}))
    with store.write("policy", schema_version=1, config=cfg, run_id=run_id) as w:
        rows = ["env_steps,eval_success,eval_return"] + [f"{1000 * (i + 1)},{s},{-50 + 10 * s}"
                                                         for i, s in enumerate(success)]
        (w.dir / "metrics.csv").write_text("\n".join(rows) + "\n")
        w.extra.update(agent=agent)
    return w.run_id


def _vision(store, robot, vision=None):
    """A vision artifact whose ensembles learnt from the clouds of `robot` (its dataset's robot.name), with these
    vision settings."""
    cfg = json.loads(json.dumps(BASE))
    cfg["robot"]["name"] = robot
    with store.write("dataset", schema_version=1, config=cfg) as w:
        (w.dir / "info.json").write_text("{}")
    vcfg = json.loads(json.dumps(BASE))
    vcfg["vision"].update(vision or {})
    with store.write("vision", schema_version=1, config=vcfg, parents={"dataset": w.run_id}) as v:
        (v.dir / "metrics.json").write_text("{}")
    return v.run_id


@pytest.fixture
def store(tmp_path):
    s = ArtifactStore(tmp_path)
    old_policy = _policy(s, "floating_gripper", [0.0, 0.1], run_id="p0-old")
    skill5 = _policy(s, "floating_gripper", train_size=5)
    skill_split1 = _policy(s, "floating_gripper", split_id=1)
    skill = _policy(s, "floating_gripper", [0.1, 0.5, 0.8], run_id="p1-new")  # the newest: Fig. 4's curve
    sac_policy = _policy(s, "mobile_panda", [0.0, 0.0, 0.1], rl=dict(demo_episodes=0))  # the paper's pure SAC
    sac_demos = _policy(s, "mobile_panda", [0.0, 0.3, 0.6])  # the recipe's SAC: its oracle demonstrations
    ids = dict(
        stale=_results(s, "ee-s", "test", [0.1, 0.1], [190, 190], run_id="r0-stale", skill=skill),  # superseded below
        ee_train=_results(s, "ee-s", "train", [0.9, 0.8], [70, 80], skill=skill, episodes=10),
        ee_test=_results(s, "ee-s", "test", [0.8, 0.6], [100, 110], run_id="r1-new", skill=skill, episodes=10),
        ee_ood=_results(s, "ee-s", "test", [0.5, 0.5], [120, 130], skill=skill, episodes=10,
                        cabinets=dict(catalog="ood")),
        ee_libero=_results(s, "ee-s", "test", [0.4, 0.2], [150, 150], skill=skill, episodes=10,
                           cabinets=dict(source="libero")),
        fetch=_results(s, "robot-s", "test", [0.4, 0.6], [120, 110], controller="qp", skill=skill, episodes=10,
                       robot=dict(name="fetch", base="diff_drive"), ee_pos_err_cm=0.5, max_qdot=1.2,
                       qp_solve_ms_p50=0.1),
        ee_test5=_results(s, "ee-s", "test", [0.3, 0.2], [180, 170], skill=skill5, episodes=10),
        split1=_results(s, "ee-s", "test", [0.5, 0.7], [120, 130], skill=skill_split1, episodes=10),
        robot_train=_results(s, "robot-s", "train", [0.6], [90], controller="qp", skill=skill, episodes=10),
        robot_test=_results(s, "robot-s", "test", [0.5], [120], controller="qp", traces=True, skill=skill,
                            episodes=10, ee_pos_err_cm=0.42, max_qdot=1.5),
        robot_ik=_results(s, "robot-s", "test", [0.2, 0.4], [150, 160], controller="ik", ee_pos_err_cm=2.5,
                          skill=skill, episodes=10),
        robot_locked=_results(s, "robot-s", "test", [0.4], [130], controller="qp", locked=["right_panda_joint4"],
                              skill=skill, episodes=10),
        sac=_results(s, "sac-robot", "test", [0.0, 0.1], [200, 195], traces=True, skill=sac_policy, episodes=10),
        # recorded as "sac-robot" before the two were told apart: its policy's demonstrations make it +demos
        sac_demos=_results(s, "sac-robot", "test", [0.3, 0.5], [150, 140], skill=sac_demos, episodes=10),
        oracle=_results(s, "robot-s", "test", [1.0], [60], controller="qp", episodes=10),
        old_policy=old_policy, policy=skill, sac_policy=sac_policy,
    )
    return s, ids


def _run(store):
    assert report.run(config.load(["preset=smoke", f"outputs_dir={store.root}"])) == 0
    art = store.resolve("report")
    return art, art.file("report.md").read_text()


def _section(text, title):
    return text.split(f"## {title}")[1].split("\n## ")[0]


def test_wilson_interval_stays_within_zero_and_one():
    assert wilson(0, 30)[0] == 0.0 and wilson(30, 30)[1] == 1.0
    lo, hi = wilson(5, 30)
    assert (round(lo, 2), round(hi, 2)) == (0.07, 0.34)


def test_ci_by_hand_matches_the_eval_stage():
    m, h = mean_ci95([0.8, 0.6])
    assert m == pytest.approx(0.70)
    assert h == pytest.approx(12.706 * 0.1414 / 1.414, rel=1e-3) and f"{h:.2f}" == "1.27"


def test_report_tables_figures_and_provenance(store, capsys):
    s, ids = store
    art, text = _run(s)
    table_i = _section(text, "Table I")
    # One skill: Wilson across its episodes (ee-s train: 17 of 20; test: 14 of 20). Lengths: t across eval seeds.
    # Beside the test split, the out-of-distribution family (10 of 20) and LIBERO's cabinets (6 of 20).
    assert "| ee-s | quick | 0.85 [0.64, 0.95] | 0.70 [0.48, 0.85] | 0.50 [0.30, 0.70] | 0.30 [0.15, 0.52] | " \
           "75.0 ± 63.5 | 105.0 ± 63.5 | 1 x 20 / 1 x 20 / 1 x 20 / 1 x 20 | 0.86 / 0.63 | 77 / 101 |" in table_i
    assert "| variant | recipe | train success | test success | ood success | libero success |" in table_i
    assert "| robot-s | quick | 0.60 [0.31, 0.83] | 0.50 [0.24, 0.76] | — | — | 90.0 | 120.0 | " \
           "1 x 10 / 1 x 10 / — / — |" in table_i
    assert "| sac-robot | quick | — | 0.05 [0.01, 0.24] | — | — | — | 197.5 ± 31.8 | — / 1 x 20 / — / — | " \
           "0.08 / 0.03 |" in table_i  # beside the paper's pure SAC-robot
    assert "| sac-robot+demos | quick | — | 0.40 [0.22, 0.61] | — | — | — | 145.0 ± 63.5 | — / 1 x 20 / — / — | " \
           "— | — |" in table_i  # no paper figure: the paper's SAC-robot had no demonstrations
    assert table_i.count("| robot-s |") == 1  # the ik, locked-joint and oracle runs go elsewhere
    assert "1.00" not in table_i  # the oracle's result never reaches Table I
    assert ids["stale"] not in text and "0.10" not in table_i  # the newer ee-s test run superseded it
    assert "| 1 | ee-s | — | 0.60 [0.39, 0.78] |" in _section(text, "Random splits") and "0.93 / 0.59" in text
    assert "| ee-s | 0.25 [0.11, 0.47] (1 x 20) | 0.70 [0.48, 0.85] (1 x 20) |" in _section(text, "Training-set size")
    oracle = _section(text, "The scripted oracle")
    assert "| robot-s | qp | — | test | 1.00 [0.72, 1.00] | 1 x 10 | 60.0 |" in oracle
    ablation = _section(text, "Controllers")
    assert "| qp | test | 0.50 [0.24, 0.76] | 1 x 10 | 120.0 | 0.42 | 1.50 |" in ablation
    assert "| ik | test | 0.30 [0.15, 0.52] | 1 x 20 | 155.0 ± 63.5 | 2.50 | — |" in ablation
    assert "right_panda_joint4 (qp) | test | 0.40 [" in ablation
    assert "robot-s (test)" in _section(text, "Joint velocities") and "sac-robot (test)" in text
    for name in ("learning_curves.png", "train_size.png", "joint_velocities.png"):
        assert f"]({name})" in text
        with Image.open(art.file(name)) as im:
            assert im.format == "PNG" and im.size[0] > 100
            im.verify()
    provenance = _section(text, "Provenance")
    for key in ("ee_train", "ee_test", "ee_test5", "split1", "robot_test", "robot_ik", "robot_locked", "sac", "policy",
                "sac_policy", "sac_demos", "oracle"):
        assert f"`{ids[key]}`" in provenance, key
    assert ids["old_policy"] not in text
    assert f"decoup report outputs_dir={s.root}" in text
    assert set(art.manifest["parents"].values()) >= {ids["ee_test"], ids["policy"]}
    out = capsys.readouterr().out
    assert "Table I" in out and "report.md" in out


def test_two_evaluations_of_one_skill_are_one_training_seed(tmp_path):
    """Re-evaluating a skill with another top-level seed adds no training seed: the newest evaluation is the cell.
    The training seed, training-set size and split come from the skill's artifact, not the eval command."""
    s = ArtifactStore(tmp_path)
    skill = _policy(s, "floating_gripper", seed=3)
    _results(s, "ee-s", "test", [0.2], [150], skill=skill, eval_seed=0, episodes=10)
    newer = _results(s, "ee-s", "test", [0.9], [60], skill=skill, eval_seed=1, train_size=5, split_id=2, episodes=10)
    results, _ = report.load_results(s)
    assert len(results) == 1
    (r,) = results
    assert (r.id, r.seed, r.train_size, r.split_id, r.recipe) == (newer, 3, 15, 0, "quick")
    other = _policy(s, "floating_gripper", seed=4)
    _results(s, "ee-s", "test", [0.5], [100], skill=other, episodes=10)
    cell = report._one(report.load_results(s)[0], variant="ee-s", split="test")
    assert len(cell.members) == 2 and cell.agg["training_seeds"] == [3, 4]
    assert report.fmt_n(cell) == "2 x 10" and cell.agg["success_rate"] == pytest.approx(0.7)


def test_an_evaluation_setting_off_its_default_is_an_experiment_not_a_table_cell(tmp_path):
    s = ArtifactStore(tmp_path)
    skill = _policy(s, "floating_gripper")
    _results(s, "robot-s", "val", [0.9], [80], controller="qp", skill=skill, episodes=10)
    _results(s, "robot-s", "test", [0.5], [90], controller="qp", skill=skill, episodes=10)
    _results(s, "robot-s", "test", [0.1], [190], controller="qp", skill=skill, episodes=10, track="reached")
    _results(s, "robot-s", "val", [0.2], [180], controller="qp", skill=skill, episodes=10, track="reached")
    _results(s, "robot-s", "val", [0.4], [150], controller="qp", skill=skill, episodes=10,
             evals={"handle_offset": [0.02, 0.0, 0.0]})
    _, text = _run(s)
    assert "| robot-s | quick | — | 0.50 [" in _section(text, "Table I")  # the newer reached run stays out
    experiments = _section(text, "Settings off their defaults")
    assert "| robot-s | val | defaults | 0.90 [" in experiments \
        and "| robot-s | val | controller.track=reached | 0.20 [" in experiments \
        and "| robot-s | test | controller.track=reached | 0.10 [" in experiments \
        and "| robot-s | val | eval.handle_offset=[0.02,0.0,0.0] | 0.40 [" in experiments
    assert "0.20" not in _section(text, "Controllers")


def test_recipes_make_separate_rows(tmp_path):
    s = ArtifactStore(tmp_path)
    for preset, rate in (("quick", 0.9), ("paper", 0.1)):
        skill = _policy(s, "floating_gripper", preset=preset)
        _results(s, "ee-s", "test", [rate], [100], skill=skill, episodes=10)
    _, text = _run(s)
    table_i = _section(text, "Table I")
    assert "| ee-s | paper | — | 0.10 [" in table_i and "| ee-s | quick | — | 0.90 [" in table_i


def test_missing_inputs_name_their_commands(tmp_path):
    s = ArtifactStore(tmp_path)
    _results(s, "ee-s", "test", [0.8, 0.6], [100, 110], skill=_policy(s, "floating_gripper"), episodes=10)
    with s.write("results", schema_version=1, config=BASE) as w:  # an older eval's artifact: no train_size
        (w.dir / "eval_info.json").write_text(json.dumps(dict(variant="ee-s", split="test", aggregated={})))
    bad = w.run_id
    art, text = _run(s)
    assert "| ee-s | quick | — | 0.70 [0.48, 0.85] |" in text
    for needle in ("decoup train-rl --agent mobile_panda",
                   "Fewer than two training-set sizes", "No results on the random splits", "No robot-s results",
                   "No joint-velocity traces", f"`{bad}` (KeyError"):
        assert needle in text, needle
    assert [p.name for p in art.path.glob("*.png")] == ["learning_curves.png"]  # the one figure with its input


def test_empty_store_is_one_line_exit_2(tmp_path):
    assert_user_error(run_cli("report", f"outputs_dir={tmp_path}"), "no results artifacts under",
                      "run decoup eval first")


def test_training_seeds_are_pooled_with_a_ci(tmp_path):
    """Runs that differ only in their training seed form one cell: the mean and t-interval across those seeds."""
    from decoup.stages.report import Result, _one

    rs = [Result(id=f"r{s}", path=tmp_path, variant="ee-s", controller=None, split="test", train_size=5, split_id=0,
                 locked=(), agg=dict(success_rate=x, mean_length=100.0, episodes=10), skill=f"p{s}", seed=s)
          for s, x in ((0, 0.5), (1, 0.7), (2, 0.6))]
    cell = _one(rs, variant="ee-s", split="test")
    assert cell.agg["success_rate"] == pytest.approx(0.6)
    assert cell.agg["success_ci95"] == pytest.approx(4.303 * 0.1 / np.sqrt(3), rel=1e-3)
    assert cell.agg["episodes"] == 30 and cell.id == "r0, r1, r2"
    half = 4.303 * 0.1 / np.sqrt(3)
    assert report.fmt_success(cell) == f"0.60 [{0.6 - half:.2f}, {0.6 + half:.2f}]" and report.fmt_n(cell) == "3 x 10"


def test_one_skill_many_robots(store):
    s, ids = store
    _, text = _run(s)
    robots = _section(text, "One skill, many robots")
    # the mobile Panda's robot-s (5 of 10) and Fetch's (10 of 20) beside ee-s (14 of 20): 0.71 of it each
    assert "| mobile_panda | holonomic | robot-s | — | quick | 0.50 [" in robots
    assert "| fetch | diff_drive | robot-s | — | quick | 0.50 [0.30, 0.70] | 1 x 20 | 0.71 | 0.50 | 1.20 | 0.10 |" \
        in robots
    assert "| mobile_panda | holonomic | sac-robot | — | quick | 0.05 [" in robots  # trained on the robot itself
    assert "fetch" not in _section(text, "Table I")  # Table I is the default robot's


def test_robot_v_rows_keep_apart_ensembles_trained_on_other_robots_clouds(store):
    s, ids = store
    def cameras(name):  # the robot's own rig, not the smoke preset's small images
        return config.to_dict(config.load([f"robot={name}"]))["robot"]["camera"]

    fetch = dict(name="fetch", base="diff_drive", camera=cameras("fetch"))
    panda_eyes, fetch_eyes = _vision(s, "mobile_panda"), _vision(s, "fetch")
    _results(s, "robot-v", "test", [0.7], [100], controller="qp", skill=ids["policy"], episodes=10, vision=panda_eyes,
             robot=dict(name="mobile_panda", camera=cameras("mobile_panda")))
    _results(s, "robot-v", "test", [0.1], [190], controller="qp", skill=ids["policy"], episodes=10, robot=fetch,
             vision=panda_eyes)
    _results(s, "robot-v", "test", [0.3], [170], controller="qp", skill=ids["policy"], episodes=10, robot=fetch,
             vision=fetch_eyes)  # newer, but another measurement: it must not replace the row above
    _, text = _run(s)
    robots = _section(text, "One skill, many robots")
    assert "| fetch | diff_drive | robot-v | mobile_panda | quick | 0.10 [" in robots
    assert "| fetch | diff_drive | robot-v | fetch | quick | 0.30 [" in robots
    assert "| mobile_panda | holonomic | robot-v | mobile_panda | quick | 0.70 [" in robots
    table = _section(text, "Table I")
    assert "| robot-v | quick | — | 0.70 [" in table  # the default robot with its own ensembles


def test_a_skill_trained_off_a_default_training_setting_is_an_experiment(store):
    s, ids = store
    wide = _policy(s, "floating_gripper", cabinets=dict(randomize_scale=[0.8, 1.25]))
    _results(s, "ee-s", "test", [0.2, 0.2], [150, 150], skill=wide, episodes=10)
    _results(s, "ee-s", "test", [0.9, 0.9], [150, 150], skill=wide, episodes=10, cabinets=dict(catalog="ood"))
    _, text = _run(s)
    assert "| ee-s | quick | 0.85 [0.64, 0.95] | 0.70 [" in _section(text, "Table I")  # the default skill alone
    rows = _section(text, "Settings off their defaults").splitlines()
    assert any("| ee-s | test | skill cabinets.randomize_scale=[0.8,1.25] | 0.20 [" in r for r in rows)
    assert any("| ee-s | test (ood) | skill cabinets.randomize_scale=[0.8,1.25] | 0.90 [" in r for r in rows)
    assert any("| ee-s | test (ood) | defaults | 0.50 [" in r for r in rows)


def test_every_evaluation_key_is_a_setting_or_neutral():
    """A key that changes what an episode does but is in neither list would put an experiment into Table I."""
    cfg = config.to_dict(config.load([]))

    def keys(node, prefix):
        for k, v in node.items():
            key = f"{prefix}.{k}"
            if isinstance(v, dict) and key not in cells.SETTINGS and not key.startswith(cells.NEUTRAL):
                yield from keys(v, key)
            else:
                yield key

    for section in ("eval", "controller", "robot", "cabinets", "sim"):
        for key in keys(cfg[section], section):
            assert key in cells.SETTINGS or key.startswith(cells.NEUTRAL), key


def test_an_evaluation_with_other_controller_weights_is_an_experiment(store):
    s, ids = store
    _results(s, "robot-s", "test", [1.0], [40], controller="qp", skill=ids["policy"], episodes=10,
             controller_cfg=dict(omega1=2.0))
    _, text = _run(s)
    assert "controller.omega1=2.0" in _section(text, "Settings off their defaults")
    assert "| robot-s | quick | 0.60 [0.31, 0.83] | 0.50 [0.24, 0.76] |" in _section(text, "Table I")  # unchanged


def _cost(wall, phase, unit, count):
    from decoup.cost import Cost

    c = Cost()
    c.carry(dict(wall_s=wall, cpu_s=wall, invocations=0,
                 phases={phase: dict(unit=unit, wall_s=wall, cpu_s=wall, count=count)}))
    return c


def test_where_the_time_went_lists_each_artifact_behind_the_report_with_its_cost(tmp_path):
    s = ArtifactStore(tmp_path)
    cfg = json.loads(json.dumps(BASE))
    with s.write("policy", schema_version=1, config=cfg) as w:
        (w.dir / "metrics.csv").write_text("env_steps,eval_success,eval_return\n1000,0.5,-40\n")
        w.extra.update(agent="floating_gripper")
        w.cost = _cost(1800.0, "update", "updates", 36000)
    skill = w.run_id
    _results(s, "ee-s", "train", [0.5], [100], skill=skill)  # made before stages recorded their cost
    art, text = _run(s)
    cost = _section(text, "Where the time went")
    assert f"| train-rl | `{skill}` | 30.0 min | 100.0% | 1.00 | update: 20.0 updates/s | update 100% |" in cost
    assert "| train-rl | 30.0 min | 100.0% |" in cost
    _results(s, "ee-s", "test", [0.5], [100], skill=skill)
    with s.write("results", schema_version=1, config=cfg, parents={"policy": skill}) as w:
        (w.dir / "x").write_text("x")
        w.cost = _cost(600.0, "episodes", "env steps", 6000)
    lineage = report._lineage(s, [w.run_id])
    assert [a.id for a in lineage] == [skill, w.run_id]  # the results artifact and the skill it evaluated


def test_a_report_on_artifacts_without_costs_says_so(store):
    s, _ = store
    _, text = _run(s)
    assert "No artifact behind this report records its cost" in _section(text, "Where the time went")


def test_a_skill_of_another_step_budget_is_never_pooled_with_the_recipes_trainings(tmp_path):
    """Two recipe trainings (seeds 0, 1) and a third with rl.total_steps off the recipe under a reused seed number:
    Table I pools the two; the third is an experiment of its own and replaces neither."""
    s = ArtifactStore(tmp_path)
    for seed, rate in ((0, 0.6), (1, 0.8)):
        _results(s, "ee-s", "test", [rate], [100], skill=_policy(s, "floating_gripper", seed=seed), episodes=10)
    short = _policy(s, "floating_gripper", seed=1, rl=dict(total_steps=30_000))
    _results(s, "ee-s", "test", [0.1], [190], skill=short, episodes=10)
    _, text = _run(s)
    assert "| ee-s | quick | — | 0.70 [" in _section(text, "Table I")
    assert "2 x 10" in _section(text, "Table I")
    assert "skill rl.total_steps=30000 | 0.10 [" in _section(text, "Settings off their defaults")


def test_every_training_key_makes_another_skill_or_is_neutral():
    """Changing any key of a training's sections other than the declared neutral ones makes another skill; each
    neutral key exists in the configuration (a renamed key is not silently neutral)."""
    quick = config.to_dict(config.load([]))
    leaves = cells.leaves({s: quick[s] for s in cells.training_sections("sac-robot") + ("il",)})
    assert all(any(k == n or k.startswith(f"{n}.") for k in leaves) for n in cells.TRAINING_NEUTRAL), \
        [n for n in cells.TRAINING_NEUTRAL if not any(k == n or k.startswith(f"{n}.") for k in leaves)]
    for kind in ("skill", "sac-robot", "il-policy"):
        sections = cells.training_sections(kind)
        for key, value in cells.leaves({s: quick[s] for s in sections}).items():
            other = (not value if isinstance(value, bool) else value + 1 if isinstance(value, int | float)
                     else [*value, 0] if isinstance(value, list) else f"{value}x")
            cfg = json.loads(json.dumps(quick))
            node = cfg
            *path, leaf = key.split(".")
            for part in path:
                node = node[part]
            node[leaf] = other
            off = cells.training_off(cfg, quick, sections)
            assert bool(off) != cells.training_neutral(key), key


def test_a_second_vision_artifact_of_other_settings_makes_its_own_row(store):
    s, ids = store
    recipe = _vision(s, "mobile_panda")
    fewer = _vision(s, "mobile_panda", vision=dict(epochs=1))
    robot = dict(name="mobile_panda", camera=config.to_dict(config.load([]))["robot"]["camera"])  # not smoke's
    for vision, rate, length in ((recipe, 0.7, 100), (fewer, 0.2, 180)):
        _results(s, "robot-v", "test", [rate], [length], controller="qp", skill=ids["policy"], episodes=10,
                 vision=vision, robot=robot)
    _, text = _run(s)
    assert "| robot-v | quick | — | 0.70 [" in _section(text, "Table I")  # the newer one takes nothing over
    assert "vision vision.epochs=1 | 0.20 [" in _section(text, "Settings off their defaults")


def test_robot_model_and_the_il_variants_cameras_are_settings():
    cfg = json.loads(json.dumps(BASE))
    cfg["robot"]["model"]["held_joints"] = {"right_panda_joint1": 0.5}
    cfg["robot"]["camera"]["fov_deg"] = 30
    assert ("robot.model.held_joints.right_panda_joint1", 0.5) in cells.settings_off(cfg, "robot-s")
    assert ("robot.camera.fov_deg", 30) in cells.settings_off(cfg, "bc-robot")
    assert cells.settings_off(cfg, "ee-s") == ()


def test_a_result_is_judged_by_the_cell_it_recorded(store):
    """A default of its day that today's configuration has moved: the result keeps the cell its evaluation recorded
    (the recipe's) instead of becoming an experiment of today's defaults; and the converse."""
    s, ids = store
    then_default = _results(s, "robot-s", "val", [0.9], [80], controller="qp", skill=ids["policy"], episodes=10,
                            controller_cfg=dict(omega1=5.0))
    off_then = _results(s, "robot-s", "val", [0.4], [150], controller="qp", skill=ids["policy"], episodes=10)
    for rid, settings in ((then_default, []), (off_then, [["controller.omega2", 0.5]])):
        art = s.resolve("results", rid)
        info = json.loads(art.file("eval_info.json").read_text())
        info["cell"] = dict(variant="robot-s", cabinets="default", split="val", robot="mobile_panda",
                            skill=ids["policy"], settings=settings, seed=0, recipe="quick", train_size=15, split_id=0,
                            skill_settings=[])
        (art.path / "eval_info.json").write_text(json.dumps(info))
    results, _ = report.load_results(s)
    val = {r.id: r for r in results if r.split == "val"}
    assert val[then_default].changed == () and val[off_then].changed == (("controller.omega2", 0.5),)


def test_a_result_older_than_a_key_keeps_the_value_it_ran_with():
    cfg = json.loads(json.dumps(config.to_dict(config.load([]))))
    del cfg["robot"]["camera"]["draw_robot"], cfg["controller"]["lookahead_every"]
    assert ("robot.camera.draw_robot", "visual") in cells.settings_off(cfg, "robot-v")
    assert ("controller.lookahead_every", 1) in cells.settings_off(cfg, "robot-s")  # the default is another
    # a robot-file key added since is its default in the older result, not a setting of its own
    del cfg["robot"]["model"]["package_dirs"]
    assert not [k for k, _ in cells.settings_off(cfg, "robot-s") if k.startswith("robot.model")]
    # BCQ trained before its reward shift was a key learnt from the unshifted reward
    il_cfg = json.loads(json.dumps(config.to_dict(config.load(["il.algo=bcq"]))))
    default = json.loads(json.dumps(config.to_dict(config.load(["il.algo=bcq"]))))
    del il_cfg["il"]["reward_shift"], il_cfg["il"]["act_samples"]
    off = dict(cells.training_off(il_cfg, default, ("il",)))
    assert off["skill il.reward_shift"] == 0.0 and off["skill il.act_samples"] == 10


def test_settings_the_report_is_given_are_its_recipe(tmp_path):
    """Results made with a setting off today's default are an experiment; a report given that setting (an
    experiment file's, or its command line's) reports them as its recipe's cells, and today's as the experiment."""
    s = ArtifactStore(tmp_path)
    skill = _policy(s, "floating_gripper")
    _results(s, "robot-s", "test", [0.5], [90], controller="qp", skill=skill, episodes=10)
    _results(s, "robot-s", "test", [0.1], [190], controller="qp", skill=skill, episodes=10, track="reached")
    cfg = config.load(["controller.track=reached"])
    assert report.recipe_of(cfg) == {"controller.track": "reached"} and report.recipe_of(config.load([])) == {}
    results, _ = report.load_results(s, recipe=report.recipe_of(cfg))
    cell = report._one(results, variant="robot-s", split="test", changed=())
    assert cell.agg["success_rate"] == 0.1
    today = report._one(results, variant="robot-s", split="test", changed=(("controller.track", "commanded"),))
    assert today.agg["success_rate"] == 0.5  # today's default, off the recipe: an experiment


def test_an_il_policy_is_judged_by_its_own_training_settings(tmp_path):
    # what eval records for bc-robot / bcq-robot: the IL policy's seed, recipe and training cabinets (its dataset's)
    s = ArtifactStore(tmp_path)
    data_cfg = json.loads(json.dumps(BASE))
    data_cfg["cabinets"].update(split="train", train_size=10)
    with s.write("dataset", schema_version=1, config=data_cfg) as d:
        (d.dir / "info.json").write_text("{}")
    il_cfg = json.loads(json.dumps(BASE))
    il_cfg["seed"] = 3
    il_cfg["il"].update(algo="bcq", steps=il_cfg["il"]["steps"] + 1)
    with s.write("il-policy", schema_version=1, config=il_cfg, parents={"dataset": d.run_id}) as w:
        (w.dir / "model.pt").write_bytes(b"")
    seed, recipe, train_size, split_id, off = cells.trained(s, "il-policy", w.run_id)
    assert (seed, recipe, train_size, split_id) == (3, "smoke", 10, 0)
    assert ("skill il.steps", il_cfg["il"]["steps"]) in off  # another budget: an experiment
