"""`decoup doctor` on this machine: every check passes, the Vulkan device is named."""

import pytest

from tests.conftest import run_cli

pytestmark = pytest.mark.sim  # both start SAPIEN (the check renders a picture)


def test_doctor_passes_here():
    proc = run_cli("doctor")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "all checks passed" in proc.stdout
    assert "mani-skill" in proc.stdout and "3.0." in proc.stdout
    assert "device" in proc.stdout and ("lavapipe" in proc.stdout or "gpu" in proc.stdout)
    assert "threads" in proc.stdout


def test_doctor_reports_a_broken_vulkan_with_a_remedy(monkeypatch):
    # Point the Vulkan loader at a driver manifest that does not exist: no device can be opened.
    import os
    import subprocess
    import sys

    env = {**os.environ, "VK_ICD_FILENAMES": "/nonexistent/icd.json", "VK_DRIVER_FILES": "/nonexistent/icd.json"}
    proc = subprocess.run([sys.executable, "-m", "decoup.cli.main", "doctor"], capture_output=True, text=True,
                          env=env, timeout=300)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    assert "setup.sh" in proc.stdout and "lavapipe" in proc.stdout
