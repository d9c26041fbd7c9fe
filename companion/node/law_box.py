"""The companion's control law called once per period with its state kept in compiled code.

``companion_step`` (``companion.controller``) is pure: ``(state, measurement, dt, constants) ->
(state, setpoint, diagnostics)``. Called from the interpreter every period, numba converts the
whole nested state and the constants to native values and back on each call: ~21 µs of a ~22 µs
call on the bench (the law itself is a few µs), and twice that in a lockstep flight with a cold
cache (docs/performance.md). ``LawBox`` keeps both in a one-element typed list, which crosses
into compiled code as a pointer: the same law, the same states, ~5 µs a call. Only the
setpoint, the diagnostics and the two figures the node reads every period (the mass estimate
and the route leg) come back; ``state`` converts the whole state when something needs it.
The boxes are made, and the state read back, by compiled functions of this file: those are
cached on disk with the rest of the core, where the same list built or indexed from the
interpreter (``List([st])``, ``box[0]``) compiles numba's typed-list code in every new process
(~2 s of each companion's start-up, docs/performance.md "Session 11").
With ``NUMBA_DISABLE_JIT=1`` the box is a Python list and the same source runs interpreted.
"""

from __future__ import annotations

from typing import Any

from companion.controller import companion_init, companion_step
from longline.base.jit import JIT_ENABLED, njit

if JIT_ENABLED:
    from numba.typed import List as _List
else:  # the interpreter: a plain list holds the state
    _List = list


@njit
def _box(x):
    """A one-element list holding ``x`` (compiled: cached, unlike the interpreter's ``List``)."""
    lst = _List()
    lst.append(x)
    return lst


@njit
def _unbox(box):
    return box[0]


@njit
def _step_boxed(box, ccb, meas, dt):
    st, sp, dg = companion_step(box[0], meas, dt, ccb[0])
    box[0] = st
    return sp, dg, st.m_hat, st.auto.leg


class LawBox:
    """One flight's controller state, from ``companion_init`` on, advanced by ``step``."""

    def __init__(self, meas: Any, m_hat0: float, cc: Any):
        st = companion_init(meas, m_hat0, cc)
        self._box = _box(st)
        self._cc = _box(cc)
        self.m_hat: float = st.m_hat  # the estimate after the latest step
        self.leg: int = st.auto.leg  # the route leg after the latest step

    def step(self, meas: Any, dt: float) -> tuple[Any, Any]:
        """``companion_step`` of the boxed state: ``(setpoint, diagnostics)``."""
        sp, dg, self.m_hat, self.leg = _step_boxed(self._box, self._cc, meas, dt)
        return sp, dg

    @property
    def state(self) -> Any:
        """The whole controller state (converted: not for every period)."""
        return _unbox(self._box)
