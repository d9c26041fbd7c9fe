"""Jerk-limited blending of the automaton's reference across location switches.

The automaton's activities are piecewise constant accelerations, so ``p̈_ld`` jumps at every
switch (and ``ṗ_ld`` jumps where a guard resets a speed, e.g. 2 → 3 sets ḣ = 0). The load law
(eq 35) passes the jump to ``q_d``; the cable filters differentiate it twice (eqs 22, 26) and
the attitude loop sees a spike: the paper's 2 N m moments, which a 0.42 kg quad cannot make.

With blending on, the controller tracks a smoothed reference ``(p, v, a)`` produced by a
third-order filter that follows the automaton's reference ``(p_r, v_r, a_r)``:

    j = ω'³ (p_r - p) + 3 ω'² (v_r - v) + 3 ω' (a_r - a),

integrated exactly over each step with ``j`` held (``p̈ = a``, ``ȧ = j``). ``ω' = ω`` while that
jerk is within ``j_max``; beyond it ``ω'`` is the largest bandwidth that keeps it there
(``ω'³|e_p| + 3ω'²|e_v| + 3ω'|e_a| = j_max``, ``bandwidth``). The filter has a triple pole at
``-ω'``; it follows a constant-acceleration reference with no error in steady state (its input
includes the reference's velocity and acceleration), and its output's acceleration is continuous
with bounded jerk. The guards still act on the automaton's own state; the blended reference lags
it by a transient of a few ``1/ω`` after each switch.

**Why the bandwidth, not a clip of the jerk.** A chain of three integrators is not globally
stabilized by a saturated linear feedback (Sussmann and Yang, "On the stabilizability of multiple
integrators by means of bounded feedback controls", IEEE CDC 1991; Teel, "Global stabilization
and restricted tracking for multiple integrators with bounded controls", Systems & Control
Letters 18(3), 1992). With ``j`` clipped at 1 m/s³ and ω = 2 rad/s the filter diverged from a
velocity error of 1.5 m/s (an EKF's load velocity at a lift-off, docs/robust-control.md, "Session
18"): the reference flew the vehicle to 77 m. Shrinking the bandwidth keeps the feedback linear
with a triple pole at ``-ω'`` at every instant; from every start of a grid of 175 (position errors
to 20 m, velocity to 10 m/s, acceleration to 5 m/s²) it converged (tests/cores/test_ground_ops.py).
This is a numerical result, not a proof (the scaling is that of the implicit-Lyapunov designs
for bounded controls, e.g. Polyakov, Efimov and Perruquetti, Automatica 51, 2015).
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
def bandwidth(n_p, n_v, n_a, omega, j_max):
    """The filter's bandwidth: ``omega``, or the positive root ``w < omega`` of
    ``w³ n_p + 3 w² n_v + 3 w n_a = j_max`` when the jerk at ``omega`` would exceed ``j_max``
    (the norms of the position, velocity and acceleration errors). Newton from ``omega``: the
    polynomial is increasing and convex for ``w > 0``, so the iterates fall monotonically onto the
    root and stay above it (the jerk never exceeds ``j_max`` by more than the tolerance)."""
    w = omega
    f = w * (w * (w * n_p + 3.0 * n_v) + 3.0 * n_a) - j_max
    if f <= 0.0:
        return omega
    for _ in range(50):
        df = 3.0 * w * (w * n_p + 2.0 * n_v) + 3.0 * n_a
        w_new = w - f / df
        if w_new >= w or w_new <= 0.0:
            break
        w = w_new
        f = w * (w * (w * n_p + 3.0 * n_v) + 3.0 * n_a) - j_max
        if f <= 1e-12 * j_max:
            break
    return w


@njit
def blend_step(st, p_r, v_r, a_r, dt, omega, j_max):
    """Advance the blended reference by ``dt``; ``(p_r, v_r, a_r)`` is the automaton's reference
    at the same instant as ``st`` (the step's start), so a constant-acceleration reference is
    followed with no offset (the jerk is then zero and the step is exact)."""
    e_p, e_v, e_a = v.sub(p_r, st.p), v.sub(v_r, st.v), v.sub(a_r, st.a)
    w = bandwidth(v.norm(e_p), v.norm(e_v), v.norm(e_a), omega, j_max)
    w2 = w * w
    j = v.add(v.add(v.scale(w2 * w, e_p), v.scale(3.0 * w2, e_v)), v.scale(3.0 * w, e_a))
    h2 = 0.5 * dt * dt
    p = v.add(v.add(st.p, v.scale(dt, st.v)), v.add(v.scale(h2, st.a), v.scale(h2 * dt / 3.0, j)))
    vel = v.add(v.add(st.v, v.scale(dt, st.a)), v.scale(h2, j))
    acc = v.axpy(dt, j, st.a)
    return BlendState(p, vel, acc)
