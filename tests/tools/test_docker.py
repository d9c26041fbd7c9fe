"""The docker compose stack, end to end, where a Docker engine answers (docker/smoke.sh).

Skipped, with the reason, on machines without a Docker engine; on this project's machines
(which have one) it builds the images from Debian's packages and host-built wheels, flies the
example mission in the stack, checks the failsafe when the companion is cut off, and, where
``../shared/autopilots/ardupilot`` holds the binary, flies the ``ardupilot`` profile (arducopter
SITL with its slung payload) through the slung-payload mission.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from longline.tools.ardupilot_sitl import AP_DIR, binary

ROOT = Path(__file__).resolve().parents[2]


def _docker_answers() -> bool:
    if shutil.which("docker") is None:
        return False
    try:
        return subprocess.run(["docker", "info"], capture_output=True, timeout=20).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


@pytest.mark.skipif(os.environ.get("LONGLINE_SKIP_DOCKER") == "1", reason="LONGLINE_SKIP_DOCKER=1")
def test_compose_stack_smoke(tmp_path):
    if not _docker_answers():
        pytest.skip("no Docker engine answers `docker info`: the compose smoke test needs one")
    if shutil.which("debootstrap") is None and subprocess.run(
            ["docker", "image", "inspect", "longline-base:bookworm"], capture_output=True).returncode != 0:
        pytest.skip("debootstrap is not installed (apt-get install debootstrap) and no base image is cached")
    # smoke.sh runs the host's `longline` commands: the one installed beside this interpreter (the venv
    # is not activated under CI, so it is not on PATH otherwise)
    env = dict(os.environ, SMOKE_LOGS=str(tmp_path / "compose.log"), SMOKE_PROJECT="longline-pytest",
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    proc = subprocess.run(["bash", str(ROOT / "docker" / "smoke.sh")], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=1200)
    print(proc.stdout[-4000:])
    logs = (tmp_path / "compose.log").read_text()[-6000:] if (tmp_path / "compose.log").exists() else ""
    assert proc.returncode == 0, f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}\n--- compose logs ---\n{logs}"
    assert "PASS" in proc.stdout
    assert "summary ok" in proc.stdout and "failsafe landed" in proc.stdout
    ap_dir = Path(os.environ.get("ARDUPILOT_DIR", AP_DIR))  # smoke.sh's variable, same default
    if binary(ap_dir) is not None and os.environ.get("SMOKE_SKIP_ARDUPILOT") != "1":  # issue 13: the
        # ardupilot profile flies arducopter SITL where the binary is (CI has ../shared)
        assert "ardupilot summary ok" in proc.stdout, proc.stdout[-3000:]


pytestmark = pytest.mark.slow  # flies processes (tests/conftest.py: the quick subset is -m "not slow")
