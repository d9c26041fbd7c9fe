"""One place that decides how the core is compiled.

The equations of the core are written once, as plain functions over tuples of floats, in the
subset of Python that numba compiles. ``njit`` compiles them (whole simulation steps are
fused into one machine-code loop, see ``longline.sim.kernel``); with ``NUMBA_DISABLE_JIT=1`` in the
environment numba returns the functions untouched and the very same source runs in the
interpreter. ``tests/processes/test_kernel.py`` runs both and compares them.

Compiled code is cached on disk. numba invalidates a cached function only when *its own* file
changes, not when a function it calls (in another file) does, so a stale kernel could survive an
edit of ``vec.py``. The cache therefore lives in a directory named after a hash of the compiled
sources: every file that uses ``njit`` and every project module those files import (the
constants and parameter tables compiled code freezes in). A compiled function can only call
compiled functions, so an edit anywhere in that set selects a fresh cache, and an edit elsewhere
(a CLI, a tool, a test) keeps the compiled code.
"""

from __future__ import annotations

import ast
import hashlib
import os
from pathlib import Path

import numba

#: ``numba.config.DISABLE_JIT`` mirrors ``NUMBA_DISABLE_JIT``; reported by ``longline bench``.
JIT_ENABLED: bool = not numba.config.DISABLE_JIT

_ROOT = Path(__file__).resolve().parents[2]  # the repository (this file: longline/base/jit.py)
_PACKAGES = ("longline", "companion", "sitl_plant")


def _module_file(name: str) -> Path | None:
    """The project file of module ``name`` (a package's ``__init__.py``), or None outside it."""
    if name.split(".")[0] not in _PACKAGES:
        return None
    base = _ROOT.joinpath(*name.split("."))
    for f in (base.with_suffix(".py"), base / "__init__.py"):
        if f.is_file():
            return f
    return None


def _compiled_sources() -> list[Path]:
    """The files that use ``njit`` and the project modules they import (sorted, unique)."""
    users = [f for pkg in _PACKAGES for f in (_ROOT / pkg).rglob("*.py") if b"njit" in f.read_bytes()]
    files = set(users)
    for f in users:
        for node in ast.walk(ast.parse(f.read_bytes())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] + [f"{node.module}.{a.name}" for a in node.names]
                     if isinstance(node, ast.ImportFrom) and node.module and not node.level else [])
            files.update(m for m in map(_module_file, names) if m is not None)
    return sorted(files)


def _source_hash() -> str:
    h = hashlib.sha1(numba.__version__.encode())
    for f in _compiled_sources():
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
