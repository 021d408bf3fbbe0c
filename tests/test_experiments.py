"""Experiments are files: each shipped one plans its cells (variants x columns x trainings [x robots, grid]), every
step after the steps it needs; a bad experiment is one line; a step's SLURM job is what submitit would submit."""

import sys

import pytest

from decoup import config, paths
from decoup import variants as registry
from decoup.stages import pipeline
from tests.conftest import assert_user_error, run_main

EXPERIMENTS = sorted(p.stem for p in (paths.PACKAGE_CONF / "experiment").glob("*.yaml"))


def test_the_experiments_of_the_paper_ship():
    assert {"default", "table_i", "table_ii", "fig5", "robots"} <= set(EXPERIMENTS)


def _cells(cfg) -> int:
    """How many cells an experiment declares: per variant, its trainings x columns, x robots where it is on one."""
    p = cfg.pipeline
    points = len(pipeline.grid_points(cfg))
    cols = len(pipeline.columns(cfg))
    total = 0
    for name in p.variants:
        v = registry.get(name)
        trainings = p.il_trainings if v.policy == registry.IL else p.trainings
        total += len(trainings) * cols * (len(p.robots) or 1 if v.on_robot else 1)
    return total * points


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_each_experiment_plans_its_cells_each_step_after_what_it_needs(name, tmp_path):
    cfg = config.load([f"experiment={name}", f"outputs_dir={tmp_path}"])
    assert cfg.experiment_name == name
    steps = pipeline.graph(cfg)
    cells = [s for s in steps if s.cell]
    assert len(cells) == _cells(cfg) > 0
    assert len({tuple(sorted(s.cell.items())) for s in cells}) == len(cells)  # no cell twice
    assert len({s.name for s in steps}) == len(steps)  # names tell the steps apart
    for order in (steps, pipeline.by_chain(steps)):  # as planned, and as the scheduler takes them
        assert sorted(map(id, order)) == sorted(map(id, steps))
        for i, step in enumerate(order):
            assert all(order.index(n) < i for n in step.needs), step.name
    for s in cells:  # each evaluation reads the skill of its own training seed (or its IL policy's)
        policy = s.overrides.get("eval.il_policy") or s.overrides["eval.policy"]
        assert policy.overrides["seed"] == s.cell["training"], s.name
        if s.cell["robot"] and len(cfg.pipeline.robots) > 1:
            assert s.overrides["eval.agent"] == "robot"
            robot = s.overrides.get("robot", cfg.robot)
            assert robot.name == s.cell["robot"], s.name
    proc = run_main("pipeline", f"experiment={name}", f"outputs_dir={tmp_path}", "--check")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"[pipeline] experiment {name}: {len(cells)} cells" in proc.stderr
    assert f"pipeline: {len(steps)} steps to run, 0 up to date (nothing was run)" in proc.stdout
    assert not (tmp_path / "pipeline").exists()  # a check writes nothing


def test_the_steps_with_the_longest_chain_after_them_start_first():
    # the main job: the collections (-> vision -> its evaluations) before the trainings (-> their evaluations), the
    # trainings in graph order (the skill first), the evaluations last
    order = [s.name for s in pipeline.by_chain(pipeline.graph(config.load([])))]
    assert order[:5] == ["collect", "collect (val cabinets)", "train-rl", "train-rl (sac-robot+demos)", "train-vision"]
    assert all(name.startswith("eval ") for name in order[5:])


def test_table_i_runs_three_trainings_of_the_skill_and_of_each_sac_robot_and_one_vision_artifact():
    steps = pipeline.graph(config.load(["experiment=table_i"]))
    trainings = [s for s in steps if s.module == "train_rl"]
    demos = lambda s: str(s.overrides.get("rl.demo_episodes", "recipe"))  # noqa: E731
    assert sorted((s.overrides["rl.agent"], demos(s), s.overrides["seed"]) for s in trainings) == \
        [("floating_gripper", "recipe", 0), ("floating_gripper", "recipe", 1), ("floating_gripper", "recipe", 2),
         *[("mobile_panda", "0", k) for k in range(3)], *[("mobile_panda", "recipe", k) for k in range(3)]]
    for s in steps:  # each SAC-robot variant's evaluations read its own trainings
        if s.cell and s.cell["variant"].startswith("sac-robot"):
            assert s.overrides["eval.policy"].name.startswith(f"train-rl ({s.cell['variant']}")
    assert [s.name for s in steps if s.module == "train_vision"] == ["train-vision"]
    train = [s for s in steps if s.cell and s.cell["column"] == "train"]
    assert {s.overrides["cabinets.split"] for s in train} == {"train"}
    assert {s.overrides["eval.episodes"] for s in train} == {15}


def test_a_recipe_without_demonstrations_has_one_sac_robot(capsys):
    from rich.console import Console

    cfg = config.load(["experiment=table_i", "preset=paper"])
    steps = pipeline.graph(cfg, Console(file=sys.stdout, width=200))
    assert "sac-robot+demos: this recipe's SAC-robot has rl.demo_episodes=0, so it is sac-robot" in \
        capsys.readouterr().out
    assert {s.cell["variant"] for s in steps if s.cell} >= {"sac-robot"}
    assert not [s for s in steps if s.cell and s.cell["variant"] == "sac-robot+demos"]


def test_one_skill_serves_every_robot_and_each_robot_has_its_own_ensembles():
    steps = pipeline.graph(config.load(["experiment=robots", "pipeline.trainings=[0]"]))
    assert [s.name for s in steps if s.module == "train_rl"] == ["train-rl"]
    visions = [s for s in steps if s.module == "train_vision"]
    assert len(visions) == 3
    for s in steps:
        if s.cell and s.cell["variant"] == "robot-v":
            assert s.overrides["eval.vision"].name.endswith(f"({s.cell['robot']})")
    assert sum(s.cell["variant"] == "ee-s" for s in steps if s.cell) == 1  # the floating gripper, once


def test_a_grid_gives_each_point_its_own_skills(tmp_path):
    steps = pipeline.graph(config.load(["experiment=fig5", "pipeline.trainings=[0]"]))
    sizes = sorted(s.overrides["cabinets.train_size"] for s in steps if s.module == "train_rl")
    assert sizes == [5, 10, 15]
    for s in steps:
        if s.cell:
            assert s.overrides["eval.policy"].overrides["cabinets.train_size"] == s.cell["cabinets.train_size"]


@pytest.mark.parametrize("override, needle", [
    ("pipeline.columns=[test,nowhere]", "pipeline.columns"),
    ("pipeline.trainings=[0,0]", "pipeline.trainings"),
    ("pipeline.trainings=[]", "pipeline.trainings"),
    ("pipeline.robots=[mobile_panda,r2d2]", "r2d2"),
    ("pipeline.launcher=cloud", "pipeline.launcher"),
    ("pipeline.sets.test.split=holdout", "pipeline.sets.test.split"),
    ("+pipeline.sets.test.cabinets.colour=red", "colour"),
    ("experiment=table_iii", "experiment"),
])
def test_a_bad_experiment_is_one_line(override, needle, tmp_path):
    assert_user_error(run_main("pipeline", override, f"outputs_dir={tmp_path}", "--check"), needle)


def test_a_grid_over_the_training_seed_is_refused(tmp_path):
    assert_user_error(run_main("pipeline", "+pipeline.grid.seed=[1,2]", f"outputs_dir={tmp_path}", "--check"),
                      "pipeline.grid", "pipeline.trainings")


def test_a_steps_slurm_job_runs_the_step_with_the_cpus_it_uses(tmp_path, monkeypatch):
    # No SLURM here: stand-ins for srun (submitit looks for it) and sbatch (prints what sbatch prints).
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "srun").write_text("#!/bin/sh\nexit 0\n")
    (bin_dir / "sbatch").write_text(f"#!/bin/sh\ncp \"$1\" {tmp_path}/submitted.sh\necho 'Submitted batch job 42'\n")
    for f in bin_dir.iterdir():
        f.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}:{__import__('os').environ['PATH']}")
    cfg = config.load(["preset=smoke", "pipeline.launcher=slurm", "pipeline.slurm.partition=cpu",
                       "pipeline.slurm.time=30", "eval.workers=2", f"outputs_dir={tmp_path / 'out'}"])
    steps = pipeline.graph(cfg)
    evaluation = next(s for s in steps if s.module == "evaluate")
    script = pipeline.slurm_script(cfg, evaluation, tmp_path / "logs")
    for line in ("#SBATCH --partition=cpu", "#SBATCH --time=30", "#SBATCH --cpus-per-task=2",
                 "#SBATCH --job-name=decoup-evaluate", "-m submitit.core._submit"):
        assert line in script, script

    job = tmp_path / "job.json"
    submitted = pipeline.slurm_executor(cfg, steps[0], tmp_path / "logs").submit(pipeline.slurm_command(job))
    assert submitted.job_id == "42"
    assert "#SBATCH --cpus-per-task=1" in (tmp_path / "submitted.sh").read_text()  # train-rl: one process
    pickled = next((tmp_path / "logs" / "slurm").glob("42_submitted.pkl"))
    function = _unpickled(pickled)
    assert function.command == pipeline.slurm_command(job)


def _unpickled(path):
    """submitit's pickled job: (function, args, kwargs) in a DelayedSubmission."""
    from submitit.core.utils import DelayedSubmission

    return DelayedSubmission.load(path).function
