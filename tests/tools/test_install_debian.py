"""The README's set-up commands on a stock Debian bookworm, exactly as written (issue 16, item 7).

Where a Docker engine answers: the Debian bookworm base image (``docker/build-base.sh``:
debootstrap minbase with Debian's python3 and python3-venv, the README's stated prerequisite;
an existing image is reused) gets a copy of this clone at the same path, and runs, as root on
the system ``python3``, the commands of README.md's "Set up and run" block, read from README.md
by this test (so the README and the test cannot drift), then ``.venv/bin/longline --version``.

No network in the container (``--network none``): pip reads a wheelhouse built on the host from
the package registry (``pip wheel ".[test]"``, cached under ``~/.cache/longline/wheelhouse``)
through ``PIP_NO_INDEX``/``PIP_FIND_LINKS`` in the environment; the commands themselves are
unchanged. The host's numba cache of this exact source tree (if any) is lent to the container,
so the flight does not compile again what the host has compiled (a copy: the host's is not
touched). ``LONGLINE_SKIP_DOCKER=1`` skips it.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
IMAGE = os.environ.get("LONGLINE_BASE_IMAGE", "longline-base:bookworm")
EXCLUDE = (".venv", "runs", ".git", "docker/wheels", "build", "dist", ".pytest_cache", ".hypothesis")

# in the default run (CI): ~90 s where the compose smoke test (earlier in the run) has built the
# base image and the wheelhouse is cached, a few minutes more on a machine that has neither
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(os.environ.get("LONGLINE_SKIP_DOCKER") == "1", reason="LONGLINE_SKIP_DOCKER=1")]


def setup_commands() -> list[str]:
    """The lines of the first ```bash block of README.md's "Set up and run" section."""
    text = (ROOT / "README.md").read_text()
    body = text.split("## Set up and run", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```bash\n(.*?)```", body, flags=re.S)
    assert block, "README.md: no bash block in 'Set up and run'"
    return [ln for ln in block.group(1).splitlines() if ln.strip() and not ln.lstrip().startswith("#")]


def _docker_answers() -> bool:
    if shutil.which("docker") is None:
        return False
    try:
        return subprocess.run(["docker", "info"], capture_output=True, timeout=30).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def _image() -> None:
    if subprocess.run(["docker", "image", "inspect", IMAGE], capture_output=True).returncode == 0:
        return
    if shutil.which("debootstrap") is None:
        pytest.skip(f"no image {IMAGE} and no debootstrap to build it (apt-get install debootstrap)")
    r = subprocess.run(["bash", str(ROOT / "docker" / "build-base.sh"), IMAGE], capture_output=True, text=True,
                       timeout=1800)
    assert r.returncode == 0, f"docker/build-base.sh failed:\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"


def _wheelhouse() -> Path:
    """Every wheel ``pip install -e ".[test]"`` needs (and setuptools for the editable build),
    built once per pyproject.toml from the package registry."""
    if sys.version_info[:2] != (3, 11):
        pytest.skip("the wheelhouse is built with this interpreter: it must be Python 3.11, bookworm's")
    key = hashlib.sha1((ROOT / "pyproject.toml").read_bytes()).hexdigest()[:12]
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    wh = base / "longline" / "wheelhouse" / f"cp311-{key}"
    if (wh / ".complete").exists():
        return wh
    wh.mkdir(parents=True, exist_ok=True)
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--wheel-dir", str(wh), ".[test]",
                        "setuptools>=68", "wheel"], cwd=ROOT, capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, f"pip wheel failed (the package registry is needed once):\n{r.stderr[-3000:]}"
    for w in wh.glob("longline-*.whl"):
        w.unlink()  # the README installs the clone itself, not a wheel of it
    (wh / ".complete").write_text("")
    return wh


def test_readme_setup_on_debian_bookworm_system_python(tmp_path):
    if not _docker_answers():
        pytest.skip("no Docker engine answers `docker info`")
    cmds = setup_commands()
    assert len(cmds) == 2 and cmds[0].startswith("python3 -m venv"), cmds
    _image()
    wh = _wheelhouse()
    from longline.base.jit import CACHE_DIR

    cache = tmp_path / "numba"
    if Path(CACHE_DIR).is_dir():
        shutil.copytree(CACHE_DIR, cache / Path(CACHE_DIR).name, symlinks=True)
    cache.mkdir(exist_ok=True)
    excludes = " ".join(f"--exclude=./{e}" for e in EXCLUDE)
    script = "\n".join([
        "set -eu",
        'echo "system python: $(command -v python3) $(python3 --version)"',
        f"mkdir -p {ROOT} && tar -C /repo {excludes} --exclude=__pycache__ --exclude='*.egg-info' -cf - . "
        f"| tar -C {ROOT} -xf -",
        f"cd {ROOT}",
        *[f"echo '+ {c}' && {c}" for c in cmds],  # the README's commands, verbatim
        ".venv/bin/longline --version",
        "python3 -c 'import json; s = json.load(open(\"runs/paper-mass/summary.json\")); "
        "print(\"summary:\", s[\"status\"], s[\"stable\"], s[\"landing_error_m\"])'",
    ])
    r = subprocess.run(["docker", "run", "--rm", "--network", "none", "--user", "root",
                        "-v", f"{ROOT}:/repo:ro", "-v", f"{wh}:/wheelhouse:ro",
                        "-v", f"{cache}:/root/.cache/longline/numba",
                        "-e", "PIP_NO_INDEX=1", "-e", "PIP_FIND_LINKS=/wheelhouse",
                        "-e", "PIP_DISABLE_PIP_VERSION_CHECK=1", "-e", "MPLBACKEND=Agg",
                        IMAGE, "bash", "-c", script], capture_output=True, text=True, timeout=3600)
    print(r.stdout[-3000:])
    assert r.returncode == 0, f"exit {r.returncode}\n{r.stdout[-4000:]}\n{r.stderr[-4000:]}"
    assert "system python: /usr/bin/python3 Python 3.11" in r.stdout, r.stdout[:500]
    assert re.search(r"^longline \d+\.\d+\.\d+ \(Python 3\.11", r.stdout, flags=re.M), r.stdout[-2000:]
    assert "summary: completed True" in r.stdout, r.stdout[-2000:]
