"""One place that decides how the core is compiled.

The equations of the core are written once, as plain functions over tuples of floats, in the
subset of Python that numba compiles. ``njit`` compiles them (whole simulation steps are
fused into one machine-code loop, see ``longline.kernel``); with ``NUMBA_DISABLE_JIT=1`` in the
environment numba returns the functions untouched and the very same source runs in the
interpreter. ``tests/test_kernel.py`` runs both and compares them.
"""

from __future__ import annotations

import numba

#: ``numba.config.DISABLE_JIT`` mirrors ``NUMBA_DISABLE_JIT``; reported by ``longline bench``.
JIT_ENABLED: bool = not numba.config.DISABLE_JIT


def njit(fn):
    """Compile ``fn`` in nopython mode with an on-disk cache (no fastmath: IEEE results)."""
    return numba.njit(cache=True, fastmath=False, error_model="numpy")(fn)
