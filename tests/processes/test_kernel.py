"""The compiled fast path against the readable source: the same equations run by the
interpreter (numba disabled, in a child process) must give the same trajectory."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from longline.sim import run as sim
from mission.examples import EXAMPLES
from mission.schema import load_mission

STEPS = 1500  # 1.5 s at 1 kHz: lift-off, the sink and the 1 -> 2 dynamics are all in it


def _run(n: int, name: str = "paper-mass.yaml") -> np.ndarray:
    m = load_mission(EXAMPLES / name)
    su = dataclasses.replace(sim.build(m), n_max=n)
    return sim.run(m, su).log


@pytest.mark.parametrize("name", ["paper-mass.yaml", "paper-mass-realistic.yaml"])
def test_compiled_kernel_matches_the_interpreted_equations(tmp_path, name):
    """Both plant models: the realistic one with wind, gusts, noise and latency (seeded RNG)."""
    fast = _run(STEPS, name)
    path = tmp_path / "slow.npy"
    code = textwrap.dedent(f"""
        import numpy as np
        from longline.base.jit import JIT_ENABLED
        assert not JIT_ENABLED
        from tests.processes.test_kernel import _run
        np.save({str(path)!r}, _run({STEPS}, {name!r}))
    """)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # the repository
    subprocess.run([sys.executable, "-c", code], env=env, check=True, cwd=root, timeout=300)
    slow = np.load(path)
    assert fast.shape == slow.shape == (STEPS, fast.shape[1])
    assert np.array_equal(np.isnan(fast), np.isnan(slow))  # the paper plant logs no rotors
    scale = np.maximum(1.0, np.abs(np.nan_to_num(slow)))
    assert np.max(np.abs(np.nan_to_num(fast) - np.nan_to_num(slow)) / scale) < 1e-9
