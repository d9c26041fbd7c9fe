"""Replay of a flown trajectory through the cable estimator with synthetic degraded load fixes
(pure: arrays in, errors out; the noise comes from a seeded generator). The simulator run that
produces the arrays is the caller's (``longline/tools/estimator_replay.py``).

The quad's high-rate input at each control stamp is what an autopilot would give: position,
velocity and attitude at that instant, and the IMU's mean specific force over the control
interval (``Δv/Δt + g e3``, i.e. a delta-velocity IMU, optionally with white noise), or the
thrust (the row's collective thrust: commanded on the paper plant, the rotors' sum on the
realistic one). Fixes are the true load position at their stamp plus Gaussian noise, delivered
``latency`` later at the first control step at or after it (docs/estimator.md).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from companion import cable_estimator as ce
from longline.base import vec as v
from longline.base.jit import njit


class Trajectory(NamedTuple):
    """Rows at the physics rate (world z up): the truth and the quad's state."""

    t_s: np.ndarray  # (n,)
    p_q: np.ndarray  # (n, 3)
    v_q: np.ndarray
    quat: np.ndarray  # (n, 4) body -> world
    thrust_n: np.ndarray  # (n,) actual collective thrust
    p_l: np.ndarray
    v_l: np.ndarray
    valid: np.ndarray  # (n,) bool: rows to score (taut cable, load in the air)
    m_l: np.ndarray  # (n,) true load mass (the thrust form's m̂ stands in for it)


def _t3(a) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))


def replay(tr: Trajectory, c: ce.EstConst, ratio: int, fix_rate_hz: float, fix_latency_s: float,
           fix_std_m: float, seed: int, vel_std_m_s: float | None = None, acc_std_m_s2: float = 0.0,
           drop_every: int = 0) -> dict[str, Any]:
    """Run the estimator along ``tr`` at every ``ratio``-th row; returns the errors and series.

    ``vel_std_m_s``: fixes also carry the velocity with that noise. ``drop_every``: every n-th
    fix is replaced by garbage (NaN) to exercise the rejection."""
    rng = np.random.default_rng(seed)
    n = len(tr.t_s)
    g = c.g
    t = tr.t_s
    # fixes: stamps on the physics rows nearest to k / rate
    dt = t[1] - t[0]
    stamps = np.arange(0.0, t[-1], 1.0 / fix_rate_hz)
    rows = np.minimum(np.round(stamps / dt).astype(np.int64), n - 1)
    fix_p = tr.p_l[rows] + rng.normal(0.0, fix_std_m, (len(rows), 3))
    fix_v = tr.v_l[rows] + (rng.normal(0.0, vel_std_m_s, (len(rows), 3)) if vel_std_m_s else 0.0)
    if drop_every:
        fix_p[drop_every - 1::drop_every] = np.nan
    arrive = t[rows] + fix_latency_s

    def inp(k: int, k0: int) -> ce.QuadInput:
        r = v.quat_to_mat(_t3(tr.quat[k, :3]) + (float(tr.quat[k, 3]),))
        dv = (tr.v_q[k] - tr.v_q[k0]) / max(t[k] - t[k0], 1e-9) + np.array([0.0, 0.0, g])
        acc_b = v.mat_t_vec(r, _t3(dv))
        if acc_std_m_s2 > 0.0:
            acc_b = v.add(acc_b, _t3(rng.normal(0.0, acc_std_m_s2, 3)))
        return ce.QuadInput(_t3(tr.p_q[k]), _t3(tr.v_q[k]), tuple(float(x) for x in tr.quat[k]),
                            float(tr.thrust_n[k0]), acc_b, float(tr.m_l[k]))

    st = ce.est_init(c, float(t[0]), inp(0, 0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    ks = np.arange(ratio, n, ratio)
    out_q = np.empty((len(ks), 3))
    out_w = np.empty((len(ks), 3))
    out_pl = np.empty((len(ks), 3))
    out_vl = np.empty((len(ks), 3))
    out_al = np.empty((len(ks), 3))
    health = np.empty(len(ks), dtype=np.int64)
    nis = np.empty(len(ks))
    nxt = 0
    for i, k in enumerate(ks):
        st = ce.est_predict(st, float(t[k]), inp(int(k), int(k - ratio)), c)
        while nxt < len(rows) and arrive[nxt] <= t[k] + 1e-9:
            fx = ce.LoadFix(_t3(fix_p[nxt]), _t3(fix_v[nxt]) if vel_std_m_s else (0.0, 0.0, 0.0),
                            bool(vel_std_m_s))
            st = ce.est_update_load_fix(st, float(t[rows[nxt]]), fx, c)
            nxt += 1
        o = ce.est_output(st, float(t[k]), c)
        out_q[i], out_w[i], out_pl[i], out_vl[i], out_al[i] = o.q, o.w_c, o.p_l, o.v_l, o.a_l
        health[i], nis[i] = o.health, o.nis
    d = tr.p_q[ks] - tr.p_l[ks]
    dn = np.linalg.norm(d, axis=1, keepdims=True)
    q_true = d / dn
    w_true = np.cross(q_true, (tr.v_q[ks] - tr.v_l[ks]) / dn)
    a_true = np.gradient(tr.v_l, t, axis=0)[ks]
    cosang = np.clip(np.sum(out_q * q_true, axis=1), -1.0, 1.0)
    ang = np.degrees(np.arccos(cosang))
    ev = np.linalg.norm(out_vl - tr.v_l[ks], axis=1)
    ep = np.linalg.norm(out_pl - tr.p_l[ks], axis=1)
    ew = np.linalg.norm(out_w - w_true, axis=1)
    ea = np.linalg.norm(out_al - a_true, axis=1)
    m = tr.valid[ks]

    def rms(x):
        return float(math.sqrt(np.mean(x[m] ** 2))) if np.any(m) else math.nan

    return {"angle_rmse_deg": rms(ang), "angle_max_deg": float(np.max(ang[m])) if np.any(m) else math.nan,
            "load_vel_rmse_m_s": rms(ev), "load_pos_rmse_m": rms(ep), "cable_rate_rmse_rad_s": rms(ew),
            "load_acc_rmse_m_s2": rms(ea), "n_steps": len(ks), "n_scored": int(np.sum(m)),
            "n_accepted": st.n_acc, "n_rejected": st.n_bad, "healthy_fraction": float(np.mean(health[m] == 0)),
            "t_s": t[ks], "angle_deg": ang, "q": out_q, "nis": nis, "health": health}


@njit
def bench_steps(st, inp, c, n, fix_every):
    """``n`` control steps (predict + output, a fix every ``fix_every`` steps, 50 ms late at
    250 Hz): for timing the compiled filter."""
    acc = 0.0
    t = st.hist[st.head, ce.H_T]
    p_l = v.axpy(-c.l, (0.0, 0.0, 1.0), inp.p_q)
    for k in range(n):
        t += 0.004
        st = ce.est_predict(st, t, inp, c)
        if fix_every > 0 and k % fix_every == 0:
            st = ce.est_update_load_fix(st, t - 0.05, ce.LoadFix(p_l, (0.0, 0.0, 0.0), False), c)
        o = ce.est_output(st, t, c)
        acc += o.q[2]
    return acc
