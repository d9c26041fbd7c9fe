"""The compiled fast path against the readable source: the same equations run by the
interpreter (numba disabled, in a child process) must give the same trajectory."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import textwrap

import numpy as np

from longline import sim
from mission.examples import EXAMPLES
from mission.schema import load_mission

STEPS = 1500  # 1.5 s at 1 kHz: lift-off, the sink and the 1 -> 2 dynamics are all in it


def _run(n: int) -> np.ndarray:
    m = load_mission(EXAMPLES / "paper-mass.yaml")
    su = dataclasses.replace(sim.build(m), n_max=n)
    return sim.run(m, su).log


def test_compiled_kernel_matches_the_interpreted_equations(tmp_path):
    fast = _run(STEPS)
    path = tmp_path / "slow.npy"
    code = textwrap.dedent(f"""
        import numpy as np
        from longline.jit import JIT_ENABLED
        assert not JIT_ENABLED
        from tests.test_kernel import _run
        np.save({str(path)!r}, _run({STEPS}))
    """)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    subprocess.run([sys.executable, "-c", code], env=env, check=True, cwd=root, timeout=300)
    slow = np.load(path)
    assert fast.shape == slow.shape == (STEPS, fast.shape[1])
    scale = np.maximum(1.0, np.abs(slow))
    assert np.max(np.abs(fast - slow) / scale) < 1e-9
