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
(a CLI, a tool, a test) keeps the compiled code. Finding that set parses every file that uses
``njit`` (~0.2 s, in every process that imports the core); the set is remembered beside the caches
(``compiled-sources.txt``) under a digest of every file of the packages, so it is parsed again
only after an edit. Inside it, a function's entry is found by its file's place in the repository,
not by its absolute path (``ProjectCacheLocator``): a second clone of the same tree compiles
nothing.
"""

from __future__ import annotations

import ast
import hashlib
import os
from pathlib import Path

import numba
from numba.core import caching as _caching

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


def _package_files() -> dict[Path, bytes]:
    """Every ``.py`` file of the packages, with its bytes."""
    return {f: f.read_bytes() for pkg in _PACKAGES for f in sorted((_ROOT / pkg).rglob("*.py"))}


def _compiled_sources(files: dict[Path, bytes] | None = None) -> list[Path]:
    """The files that use ``njit`` and the project modules they import (sorted, unique)."""
    files = _package_files() if files is None else files
    users = [f for f, b in files.items() if b"njit" in b]
    out = set(users)
    for f in users:
        for node in ast.walk(ast.parse(files[f])):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] + [f"{node.module}.{a.name}" for a in node.names]
                     if isinstance(node, ast.ImportFrom) and node.module and not node.level else [])
            out.update(m for m in map(_module_file, names) if m is not None)
    return sorted(out)


def _remembered_sources(base: str, files: dict[Path, bytes]) -> list[Path]:
    """``_compiled_sources(files)``, read from ``base/compiled-sources.txt`` when that was written
    for these very files (first line: their digest), else found and written there (best effort:
    a read-only cache directory only costs the parse)."""
    h = hashlib.sha1(numba.__version__.encode())
    for f, b in files.items():
        h.update(f.relative_to(_ROOT).as_posix().encode() + b"\0" + hashlib.sha1(b).digest())
    key, path = h.hexdigest(), os.path.join(base, "compiled-sources.txt")
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.read().splitlines()
        if lines and lines[0] == key and all((_ROOT / r) in files for r in lines[1:]):
            return [_ROOT / r for r in lines[1:]]
    except OSError:
        pass
    found = _compiled_sources(files)
    try:
        os.makedirs(base, exist_ok=True)
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write("\n".join([key] + [f.relative_to(_ROOT).as_posix() for f in found]) + "\n")
        os.replace(tmp, path)
    except OSError:
        pass
    return found


def _source_hash(base: str | None = None) -> str:
    """A digest of the compiled sources (``base``: where their list is remembered; None: found
    afresh)."""
    files = _package_files()
    h = hashlib.sha1(numba.__version__.encode())
    for f in (_compiled_sources(files) if base is None else _remembered_sources(base, files)):
        h.update(f.relative_to(_ROOT).as_posix().encode())
        h.update(files[f])
    return h.hexdigest()[:16]


def _cache_dir() -> str:
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "longline", "numba")
    return os.path.join(base, _source_hash(base))


CACHE_DIR: str = _cache_dir()
numba.config.CACHE_DIR = CACHE_DIR


# numba >= 0.68 names its locator classes publicly and reads its list from a setting
# (``NUMBA_CACHE_LOCATOR_CLASSES``); an older numba keeps its own locators (keyed by absolute path)
_NUMBA_LOCATORS = (getattr(_caching, "UserProvidedCacheLocator", None) is not None
                   and getattr(getattr(_caching, "CacheImpl", None), "_locator_classes", None) is not None
                   and getattr(numba.config, "CACHE_LOCATOR_CLASSES", None) is not None)


class ProjectCacheLocator(_caching.UserProvidedCacheLocator if _NUMBA_LOCATORS else object):  # type: ignore[misc]
    """numba's locator for ``NUMBA_CACHE_DIR``, with the sub-directory named after the file's place
    in the repository (``companion``, ``longline_base``) rather than a hash of its absolute path, so
    that another clone of the same tree (CI's, a copy, a moved checkout) loads what this one
    compiled instead of compiling for two minutes. Safe because numba (0.68) stamps a cached
    function with its source file's content hash, and ``CACHE_DIR`` is named after every compiled
    source: an entry is only loaded for the very same code. Files outside the repository are
    left to numba's own locators."""

    def __init__(self, py_func, py_file):
        super().__init__(py_func, py_file)
        rel = Path(py_file).resolve().parent.relative_to(_ROOT)
        self._cache_path = os.path.join(numba.config.CACHE_DIR, "_".join(rel.parts) or "root")

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            Path(py_file).resolve().relative_to(_ROOT)
        except ValueError:
            return None
        return super().from_function(py_func, py_file)


if _NUMBA_LOCATORS and not numba.config.CACHE_LOCATOR_CLASSES:  # a list the user set is kept
    numba.config.CACHE_LOCATOR_CLASSES = ",".join(
        [f"{__name__}.ProjectCacheLocator"] + [c.__name__ for c in _caching.CacheImpl._locator_classes])


def njit(fn):
    """Compile ``fn`` in nopython mode with an on-disk cache (no fastmath: IEEE results)."""
    return numba.njit(cache=True, fastmath=False, error_model="numpy")(fn)
