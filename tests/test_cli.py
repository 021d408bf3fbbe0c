"""The command line: help, config show, and every user-error path (exit 2, one line, no traceback)."""

import os
import subprocess

import pytest
import yaml

from tests.conftest import DECOUP, assert_user_error, run_cli, run_main
from tests.test_pipeline import ARGS as PIPELINE


def test_help_lists_commands():
    proc = run_cli("--help")
    assert proc.returncode == 0
    for command in ("doctor", "config", "cabinets", "oracle", "train-rl", "eval", "collect", "train-vision"):
        assert command in proc.stdout


@pytest.mark.parametrize("command", [["doctor"], ["config", "show"], ["cabinets", "list"], ["cabinets", "preview"],
                                     ["oracle"], ["train-rl"], ["eval"], ["collect"], ["train-vision"]])
def test_command_help_explains_options(command):
    proc = run_cli(*command, "--help")
    assert proc.returncode == 0, proc.stderr
    assert "key=value" in proc.stdout and "preset" in proc.stdout


def test_config_show_applies_flags_overrides_and_presets(tmp_path):
    proc = run_cli("config", "show", "--split", "test", "preset=smoke", f"outputs_dir={tmp_path}", "seed=7")
    assert proc.returncode == 0, proc.stderr
    cfg = yaml.safe_load(proc.stdout)
    assert cfg["cabinets"]["split"] == "test"
    assert cfg["preset_name"] == "smoke"
    assert cfg["outputs_dir"] == str(tmp_path)
    assert cfg["seed"] == 7
    assert cfg["robot"]["camera"]["width"] == 32  # from the smoke preset


def test_default_preset_is_quick():
    cfg = yaml.safe_load(run_cli("config", "show").stdout)
    assert cfg["preset_name"] == "quick"


@pytest.mark.parametrize(("args", "needle"), [
    (["foo=1"], "foo"),
    (["+foo=1"], "foo"),
    (["cabinets.bogus=1"], "cabinets.bogus"),
    (["seed=abc"], "seed"),
    (["cabinets.train_size=1.5"], "cabinets.train_size"),
    (["cabinets.train_size=7"], "cabinets.train_size"),
    (["cabinets.split=validation"], "cabinets.split"),
    (["--split", "validation"], "cabinets.split"),
    (["preset=nope"], "preset/nope"),
    (["robot.camera=3"], "robot.camera"),
    (["robot.camera.width=0"], "robot.camera.width"),
    (["robot.camera.position=[0,1.5]"], "robot.camera.position"),
    (["sim.open_extent=1.5"], "sim.open_extent"),
    (["controller.track=target"], "controller.track"),
    (["cabinets.source=partnet"], "cabinets.root"),
    (["notanoverride"], "notanoverride"),
    (["--bogus", "1"], "--bogus"),
])
def test_bad_configuration_is_one_line_exit_2(args, needle):
    assert_user_error(run_cli("config", "show", *args), needle)


def test_unknown_command_is_one_line_exit_2():
    assert_user_error(run_cli("frobnicate"), "frobnicate")


def test_flag_names_work_as_bare_overrides():
    cfg = yaml.safe_load(run_cli("config", "show", "split=test", "train_size=5").stdout)
    assert cfg["cabinets"]["split"] == "test" and cfg["cabinets"]["train_size"] == 5


def test_progress_rate_falls_back_to_the_average_for_coarse_updates():
    import time

    from decoup.progress import progress, rate

    with progress("frames") as bar:
        task = bar.add_task("collect", total=100, status="")
        time.sleep(0.05)
        bar.update(task, advance=40)  # one update: rich's windowed rate has nothing to compare it with
        t = bar.tasks[0]
        assert not t.speed and 0 < rate(t) <= 40 / 0.05


def test_progress_logs_a_status_line_on_advance_when_not_a_terminal(capsys):
    from decoup.progress import progress

    with progress("episodes") as bar:
        task = bar.add_task("oracle demos", total=3, status="")
        bar.advance(task)  # the first call after the start logs (the 30 s clock starts at zero)
    assert "[oracle demos] 1/3 episodes" in capsys.readouterr().err


def test_an_unusable_outputs_dir_is_one_line_before_any_work(tmp_path):
    afile = tmp_path / "a-file"
    afile.write_text("")
    for stage in ("oracle", "eval", "train-rl", "collect"):
        assert_user_error(run_main(stage, "preset=smoke", f"outputs_dir={afile / 'out'}"), "is a file", "outputs_dir=")


def test_a_read_only_outputs_dir_is_one_line_before_any_work(tmp_path):
    """A folder without write permission, or (as root, who writes anywhere) a read-only mount."""
    import subprocess

    ro = tmp_path / "ro"
    ro.mkdir()
    mounted = False
    if os.geteuid() == 0:
        mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m,ro", "tmpfs", str(ro)],
                                 capture_output=True).returncode == 0
        if not mounted:
            pytest.skip("running as root without permission to mount: a read-only folder is writable")
    else:
        ro.chmod(0o500)
    try:
        for stage in ("eval", "collect"):
            assert_user_error(run_main(stage, "preset=smoke", f"outputs_dir={ro}"), "not writable")
    finally:
        if mounted:
            subprocess.run(["umount", str(ro)], check=True)
        ro.chmod(0o700)


def test_a_disk_without_room_for_the_stage_is_one_line_before_any_work(tmp_path):
    """Each stage estimates what it writes (a train-rl checkpoint holds every transition) and checks the disk."""
    import shutil

    free = shutil.disk_usage(tmp_path).free
    steps = free // 1024 + 1  # two checkpoints of this many transitions: about twice the free space
    assert_user_error(run_main("train-rl", "preset=smoke", f"rl.total_steps={steps}", f"outputs_dir={tmp_path}"),
                      " free; ", "decoup train-rl writes about", "free space")
    assert not any(tmp_path.iterdir())  # nothing written
    assert_user_error(run_main("pipeline", "preset=smoke", f"rl.total_steps={steps}", f"outputs_dir={tmp_path}"),
                      "decoup pipeline writes about")


def test_check_says_whether_a_command_would_start_and_runs_nothing(tmp_path):
    for command in (["oracle"], ["cabinets", "preview"], ["eval", "eval.policy=oracle"], ["train-rl"], ["pipeline"]):
        proc = run_main(*command, "--check", "preset=smoke", f"outputs_dir={tmp_path}")
        assert proc.returncode == 0 and "ready" in proc.stdout, (command, proc.stderr)
    assert not any(tmp_path.iterdir())
    assert_user_error(run_main("eval", "--check", "preset=smoke", f"outputs_dir={tmp_path}"), "no policy artifact")
    assert_user_error(run_main("train-rl", "--check", "--split", "val", f"outputs_dir={tmp_path}"), "val cabinet")


@pytest.mark.sim
@pytest.mark.parametrize("workers,group", [(1, False), (2, True)], ids=["the-process", "its-process-group"])
def test_sigterm_ends_a_run_with_one_line_and_no_traceback(tmp_path, workers, group):
    """A scheduler's SIGTERM, to the process or to its whole group (env workers included), like Ctrl-C: exit 130,
    one line saying what was kept and how to continue, no worker left behind."""
    import signal
    import subprocess
    import time

    from tests.conftest import DECOUP, REPO

    # stderr to a file, not a pipe: a pipe would also wait for any grandchild holding it open
    log = open(tmp_path / "stderr.txt", "w+")
    proc = subprocess.Popen([*DECOUP, "train-rl", "preset=smoke", "rl.total_steps=100000", f"rl.workers={workers}",
                             f"outputs_dir={tmp_path}"], cwd=REPO, stdout=subprocess.DEVNULL, stderr=log,
                            text=True, start_new_session=group)
    ckpt = None
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None and ckpt is None:
        ckpt = next(tmp_path.glob("train-rl/.work/*/checkpoints/LATEST"), None)  # it is training
        time.sleep(0.5)
    assert ckpt is not None and proc.poll() is None
    if group:
        os.killpg(proc.pid, signal.SIGTERM)
    else:
        proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=120)
    err = (tmp_path / "stderr.txt").read_text()
    assert proc.returncode == 130 and "Traceback" not in err, err[-2000:]
    assert err.strip().splitlines()[-1].startswith("decoup: interrupted") and "resume=true" in err
    if group:  # the group empties: no env worker (nor multiprocessing's resource tracker) outlives the run
        for _ in range(60):
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.5)
        else:
            pytest.fail("processes of the run's group are still alive 30 s after it ended")


def test_every_flag_is_described_once_in_the_configuration():
    from decoup import config
    from decoup.cli import main

    flags = [f for name in dir(main) if name.endswith("_FLAGS") for f in getattr(main, name)]
    assert len(flags) > 25
    for flag, key in flags:
        assert config.describe(key).strip(), (flag, key)  # the --help text of the flag
    assert config.describe("controller.kind") in " ".join(run_cli("eval", "--help").stdout.split())


def test_a_stop_that_surfaces_as_another_exception_ends_with_the_one_line(tmp_path, monkeypatch):
    """A SIGTERM raised inside library code whose cleanup then fails (TorchRL's context managers do) is still a
    stop: exit 130 and the interrupt line, not the cleanup's traceback."""
    import signal
    import time

    from decoup import processes
    from decoup.cli import guard as cli
    from decoup.stages import report

    def run(cfg):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        except KeyboardInterrupt:
            raise RuntimeError("Converting a tensordict to boolean value is not permitted") from None

    monkeypatch.setattr(processes, "STOP", [])
    monkeypatch.setattr(report, "run", run)
    proc = run_main("report", f"outputs_dir={tmp_path}")
    assert proc.returncode == 130 and proc.stderr.startswith("decoup: interrupted; nothing of this run was published")
    assert signal.getsignal(signal.SIGTERM) is not cli._interrupt  # the caller's handler is back


def test_pipeline_check_lists_every_step_before_any_is_run(tmp_path):
    plan = run_cli(*PIPELINE, f"outputs_dir={tmp_path / 'out'}", "--check")
    assert plan.returncode == 0, plan.stderr[-2000:]
    assert "pipeline: 8 steps to run, 0 up to date (nothing was run)" in plan.stdout
    assert "[pipeline] train-vision: to run (after collect, collect (val cabinets))" in plan.stderr
    assert "[pipeline] eval robot-v ood: to run (after train-rl, train-vision)" in plan.stderr
    assert not (tmp_path / "out").exists()



def test_sizes_in_messages_read_as_a_person_reads_them():
    from decoup.config import _size

    assert [_size(n) for n in (0, 512, 2_500, 3.4e6, 120e9)] == ["0 bytes", "512 bytes", "2.5 kB", "3.4 MB", "120 GB"]


def test_a_copied_configuration_folder_is_used_through_decoup_conf(tmp_path):
    conf = tmp_path / "myconf"
    proc = run_main("config", "copy", str(conf))
    assert proc.returncode == 0, proc.stderr
    assert (conf / "config.yaml").is_file() and (conf / "robot" / "mobile_panda.yaml").is_file()
    assert_user_error(run_main("config", "copy", str(conf)), "exists already")
    # a robot of one's own, in the copy only: the shipped folder does not know it, the copy does
    text = (conf / "robot" / "mobile_panda.yaml").read_text().replace("name: mobile_panda", "name: my_panda")
    (conf / "robot" / "my_panda.yaml").write_text(text)
    assert run_cli("config", "show", "robot=my_panda").returncode == 2
    env = {**os.environ, "DECOUP_CONF": str(conf)}
    shown = subprocess.run([*DECOUP, "config", "show", "robot=my_panda"], capture_output=True, text=True, env=env,
                           cwd=tmp_path)
    assert shown.returncode == 0, shown.stderr
    assert yaml.safe_load(shown.stdout)["robot"]["name"] == "my_panda"
    missing = subprocess.run([*DECOUP, "config", "show"], capture_output=True, text=True, cwd=tmp_path,
                             env={**os.environ, "DECOUP_CONF": str(tmp_path / "nowhere")})
    assert_user_error(missing, "DECOUP_CONF", "decoup config copy")
