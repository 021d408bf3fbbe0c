"""Work directories are one run's at a time; pool workers end with the process that started them."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from decoup.errors import UserError
from decoup.processes import claim


def test_a_claimed_work_directory_refuses_a_second_run_and_is_free_again_after(tmp_path):
    work = tmp_path / "collect" / ".work" / "abc"
    with claim(work, "collect"):
        with pytest.raises(UserError, match="another collect with the same settings is running"):
            with claim(work, "collect"):
                pass
    with claim(work, "collect"):  # released with the first run
        pass


def test_a_killed_run_releases_its_claim(tmp_path):
    work = tmp_path / "w"
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import time
        from pathlib import Path
        from decoup.processes import claim
        with claim(Path({str(work)!r}), "train-rl"):
            print("held", flush=True)
            time.sleep(60)
    """)], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(UserError):
        with claim(work, "train-rl"):
            pass
    holder.kill()
    holder.wait()
    with claim(work, "train-rl"):
        pass


def test_pool_workers_die_with_their_parent(tmp_path):
    parent = subprocess.Popen([sys.executable, "-c", textwrap.dedent("""
        import multiprocessing as mp, os, time
        from decoup.processes import die_with_parent
        if __name__ == "__main__":
            pool = mp.get_context("spawn").Pool(1, initializer=die_with_parent)
            print(pool.apply(os.getpid), flush=True)
            pool.apply_async(time.sleep, (60,))
            time.sleep(60)
    """)], stdout=subprocess.PIPE, text=True)
    worker = int(parent.stdout.readline())
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.time() + 20
    while time.time() < deadline:
        try:
            os.kill(worker, 0)
        except ProcessLookupError:
            return
        if _zombie(worker):
            return
        time.sleep(0.2)
    pytest.fail(f"pool worker {worker} outlived its killed parent")


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] == "Z"
    except FileNotFoundError:
        return True
