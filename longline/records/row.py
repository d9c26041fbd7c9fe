"""The one writer of a log row (columns ``longline.records.columns.COLUMNS``).

Compiled (``longline.base.jit.njit``) so that the simulator's kernel calls it inside its fused
loop; the MAVLink companion calls the same function from Python, once per control step (its
arguments are the same tuples and the law's own ``Diagnostics`` / ``Setpoint``). The columns a
harness does not know stay as the caller left them (the companion: NaN; the kernel fills the
realistic plant's extras after this call).
"""

from __future__ import annotations

from longline.base import vec as v
from longline.base.jit import njit
from longline.records.columns import (C_ATT, C_ATTD, C_AREF, C_EP, C_ER, C_F, C_LOC, C_MH, C_MT, C_PL,
                                      C_PQ, C_PSIQ, C_PSIR, C_Q, C_QD, C_REF, C_T, C_TAU, C_TEN, C_VL,
                                      C_VQ, C_VREF, C_W, C_WD)


@njit
def put(row, col, x):
    """``row[col:col + len(x)] = x`` (compiled code has no slice assignment from a tuple)."""
    for i in range(len(x)):
        row[col + i] = x[i]


@njit
def fill_row(row, t_s, dg, sp, p_l, v_l, p_q, v_q, q, quat, w_q, r, r_d, e_r, tau, f, m_l, ten):
    """The columns every harness fills the same way.

    ``dg`` / ``sp``: the law's ``Diagnostics`` and ``Setpoint`` of this step (reference, q_d,
    m̂; desired attitude and rates); ``p_l, v_l, p_q, v_q, q, quat, w_q``: the state logged;
    ``r`` / ``r_d``: the attitude and the desired one as matrices; ``e_r``: the attitude error of
    eq (30); ``tau``: the moment applied (NaN: unknown); ``f``: the thrust; ``m_l``: the true
    load mass (NaN: unknown); ``ten``: the cable tension (NaN: unknown).
    Ψ_q = ½|q - q_d|² and Ψ_R = ½|R - R_d|²_F (the errors of Figure 5 (e), (f))."""
    row[C_T] = t_s
    row[C_LOC] = dg.ref.loc
    put(row, C_PL, p_l)
    put(row, C_VL, v_l)
    put(row, C_PQ, p_q)
    put(row, C_VQ, v_q)
    put(row, C_REF, dg.ref.p)
    put(row, C_VREF, dg.ref.v)
    put(row, C_AREF, dg.ref.a)
    put(row, C_Q, q)
    put(row, C_QD, dg.q_d)
    put(row, C_ATT, quat)
    put(row, C_ATTD, sp.quat_d)
    put(row, C_W, w_q)
    put(row, C_WD, sp.w_qd)
    put(row, C_ER, e_r)
    dq = v.sub(q, dg.q_d)
    row[C_PSIQ] = 0.5 * v.dot(dq, dq)
    row[C_PSIR] = 0.5 * v.mat_frob2(v.mat_sub(r, r_d))
    row[C_F] = f
    put(row, C_TAU, tau)
    row[C_MT] = m_l
    row[C_MH] = dg.m_hat
    row[C_TEN] = ten
    row[C_EP] = v.norm(v.sub(p_l, dg.ref.p))
