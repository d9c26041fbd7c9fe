"""One place that decides how the core is compiled.

The equations of the core are written once, as plain functions over tuples of floats, in the
subset of Python that numba compiles. ``njit`` compiles them (whole simulation steps are
fused into one machine-code loop, see ``longline.sim.kernel``); with ``NUMBA_DISABLE_JIT=1`` in the
environment numba returns the functions untouched and the very same source runs in the
interpreter. ``tests/processes/test_kernel.py`` runs both and compares them.

Compiled code is cached on disk. numba invalidates a cached function only when *its own* file
changes, not when a function it calls (in another file) does, so a stale kernel could survive an
edit of ``vec.py``. The cache therefore lives in a directory named after a hash of every source
file of the compiled packages: any edit anywhere selects a fresh cache.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

#: ``numba.config.DISABLE_JIT`` mirrors ``NUMBA_DISABLE_JIT``; reported by ``longline bench``.
JIT_ENABLED: bool = not numba.config.DISABLE_JIT

_ROOT = Path(__file__).resolve().parents[2]  # the repository (this file: longline/base/jit.py)
_PACKAGES = ("longline", "companion", "sitl_plant")


def _source_hash() -> str:
    h = hashlib.sha1(numba.__version__.encode())
    for pkg in _PACKAGES:
        for f in sorted((_ROOT / pkg).rglob("*.py")):
            h.update(f.relative_to(_ROOT).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _cache_dir() -> str:
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "longline", "numba")
    return os.path.join(base, _source_hash())


CACHE_DIR: str = _cache_dir()
numba.config.CACHE_DIR = CACHE_DIR


def njit(fn):
    """Compile ``fn`` in nopython mode with an on-disk cache (no fastmath: IEEE results)."""
    return numba.njit(cache=True, fastmath=False, error_model="numpy")(fn)
