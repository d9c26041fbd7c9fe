"""Jerk-limited blending of the automaton's reference across location switches.

The automaton's activities are piecewise constant accelerations, so ``p̈_ld`` jumps at every
switch (and ``ṗ_ld`` jumps where a guard resets a speed, e.g. 2 → 3 sets ḣ = 0). The load law
(eq 35) passes the jump to ``q_d``; the cable filters differentiate it twice (eqs 22, 26) and
the attitude loop sees a spike: the paper's 2 N m moments, which a 0.42 kg quad cannot make.

With blending on, the controller tracks a smoothed reference ``(p, v, a)`` produced by a
third-order filter that follows the automaton's reference ``(p_r, v_r, a_r)``:

    j = ω³ (p_r - p) + 3 ω² (v_r - v) + 3 ω (a_r - a),   |j| ≤ j_max,

integrated exactly over each step with ``j`` held (``p̈ = a``, ``ȧ = j``). The filter has a
triple pole at ``-ω``; it follows a constant-acceleration reference with no error in steady
state (its input includes the reference's velocity and acceleration), and its output's
acceleration is continuous with bounded jerk. The guards still act on the automaton's own
state; the blended reference lags it by a transient of a few ``1/ω`` after each switch.
"""

from __future__ import annotations

from typing import NamedTuple

from longline.base import vec as v
from longline.base.jit import njit
from longline.base.vec import Vec3


class BlendState(NamedTuple):
    p: Vec3
    v: Vec3
    a: Vec3


@njit
def blend_init(p, vel, acc):
    return BlendState(p, vel, acc)


@njit
def blend_step(st, p_r, v_r, a_r, dt, omega, j_max):
    """Advance the blended reference by ``dt``; ``(p_r, v_r, a_r)`` is the automaton's reference
    at the same instant as ``st`` (the step's start), so a constant-acceleration reference is
    followed with no offset (the jerk is then zero and the step is exact)."""
    w2 = omega * omega
    j = v.add(v.add(v.scale(w2 * omega, v.sub(p_r, st.p)), v.scale(3.0 * w2, v.sub(v_r, st.v))),
              v.scale(3.0 * omega, v.sub(a_r, st.a)))
    n = v.norm(j)
    if n > j_max:
        j = v.scale(j_max / n, j)
    h2 = 0.5 * dt * dt
    p = v.add(v.add(st.p, v.scale(dt, st.v)), v.add(v.scale(h2, st.a), v.scale(h2 * dt / 3.0, j)))
    vel = v.add(v.add(st.v, v.scale(dt, st.a)), v.scale(h2, j))
    acc = v.axpy(dt, j, st.a)
    return BlendState(p, vel, acc)
