"""Cable/load state estimator: an extended Kalman filter on the cable direction q, the cable
angular velocity ω_c and the wind w at the load, driven at the control rate by the quad's
high-rate state and corrected by low-rate, noisy, late load observations. Equations, noise and
latency handling: docs/estimator.md.

Pure and numba-compiled (``longline.base.jit.njit``): plain functions over NamedTuples of floats,
tuples and small numpy arrays; the same source runs interpreted with ``NUMBA_DISABLE_JIT=1``.

Model (world frame z up, q from the load to the quad, ``p_q = p_l + l q``):

- eq (1): ``q̇ = ω_c × q``;
- eq (12) written with the quad's specific force ``s = a_q + g e3`` (world): the load feels only
  the tension along q, so the normal part of ``q̈ = (a_q - a_l)/l`` is ``(I - qqᵀ) s / l`` and
  ``ω̇_c = q × s / l``. With ``m_q s = u - T q`` (eq 6) this is exactly eq (12),
  ``ω̇_c = q × u / (m_q l)``: the IMU form (``s = R acc_b``) and the thrust form
  (``s = f R e3 / m_q``) give the same cable rate; the IMU form also carries the actual rotor
  thrust, motor lag and quad drag;
- the load's drag (not in the paper): ``a_d = -(ρ C_d A / 2 m̂) |v_r| v_r`` on its airspeed
  ``v_r = v_l - w``, so ``ω̇_c = q × (s - a_d) / l``; ``w`` a random walk (``drag_k`` 0: the
  paper's model, and ``w`` stays out of it);
- eq (11): ``p̈_l + g e3 = (q·s + l|ω_c|²) q``, mass-free with the IMU; with the thrust only,
  ``(q·u + m_q l|ω_c|²) q / (m_q + m̂_l)``; plus the drag's part normal to q.

State ownership: ``EstState.hist`` (a ring buffer of past inputs and posteriors, used to
re-propagate from a late observation's stamp) is updated **in place**; every call returns the
state to use next and the state passed in must not be used again (``est_copy`` makes a snapshot).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from companion.ekf_linalg import chol_solve, cholesky, matmul, matmul_t, skew_into
from longline.base import vec as v
from longline.base.jit import njit
from longline.base.vec import Quat, Vec3

# the state x = (q, ω_c, w): NX entries (w: the wind at the load); history row layout
NX = 9
H_T, H_PQ, H_VQ, H_S, H_X = 0, 1, 4, 7, 10
H_P = H_X + NX
H_W = H_P + NX * NX

TAUT, SLACK = 0, 1
# health bits (0: healthy)
STALE, REJECTING, SLACK_BIT, UNCERTAIN = 1, 2, 4, 8
# observation kinds
K_POS, K_POSVEL, K_DIR = 0, 1, 2


class EstConst(NamedTuple):
    """Constants of the estimator (built once by ``companion.estimator_params.est_const``)."""

    l: float  # cable length [m]
    m_q: float  # quad mass [kg]
    g: float  # gravity [m/s^2]
    use_imu: bool  # s from the IMU specific force (else from thrust, eq 12)
    q_acc: float  # PSD of the unmodelled specific force normal to q [(m/s^2)^2/Hz]
    q_angle: float  # PSD of a random walk on q [rad^2/s]
    p0_angle: float  # initial variance of q [rad^2]
    p0_rate: float  # initial variance of ω_c [(rad/s)^2]
    pos_var: float  # load position fix variance [m^2]
    vel_var: float  # load velocity fix variance [(m/s)^2]
    dir_var: float  # cable direction variance [rad^2]
    slack_tension_n: float  # a tension reading below this: slack
    slack_margin_m: float  # |p_q - p_l| below l - margin at a fix: slack
    gate: float  # NIS gate (chi² of the observation's dimension scaled: per 3 dof)
    n_reset: int  # consecutive rejections before the filter re-initialises from a fix
    fix_timeout_s: float  # no accepted fix for longer: STALE
    max_angle_std_rad: float  # angle std above this: UNCERTAIN
    compensate: bool  # re-propagate from the observation's stamp (else: apply it as if now)
    n_hist: int  # rows of the ring buffer (covers the largest latency)
    max_substep_s: float  # RK4 sub-step of the prediction
    drag_k: float  # ρ C_d A / 2 of the load [kg/m]: drag acceleration -(drag_k/m̂)|v_r| v_r; 0: no drag model
    drag_min_mass_kg: float  # the m̂ the drag acceleration divides by is at least this
    q_wind: float  # PSD of the random walk on the horizontal wind w [(m/s)^2/s]
    wind_tau_s: float  # w decays to 0 with this time constant when unobserved [s]
    p0_wind: float  # initial variance of w, horizontal [(m/s)^2]; 0 with q_wind 0: the 6-state filter
    ground_top_z: float  # a fix below this height is on the ground [m] (-inf: no ground known)


class QuadInput(NamedTuple):
    """The quad's high-rate state at the control stamp (world, SI)."""

    p_q: Vec3
    v_q: Vec3
    quat: Quat  # body -> world
    thrust_n: float  # collective thrust (thrust form; also the last setpoint sent)
    acc_b: Vec3  # specific force, body, mean over the interval since the previous call (IMU form)
    m_hat_kg: float  # load-mass estimate (thrust form's load acceleration, eq 11)


class LoadFix(NamedTuple):
    p_l: Vec3  # load position [m], world
    v_l: Vec3  # load velocity [m/s], world (ignored unless has_vel)
    has_vel: bool


class EstState(NamedTuple):
    hist: np.ndarray  # (n_hist, H_W) ring buffer; row ``head`` is the current posterior
    head: int
    count: int  # valid rows
    mode: int  # TAUT / SLACK
    t_fix: float  # stamp of the last accepted position fix [s]
    nis: float  # normalised innovation squared of the last observation (per dof)
    n_rej: int  # consecutive rejected observations
    n_acc: int  # accepted observations (total)
    n_bad: int  # rejected observations (total: garbage, gated, too old)
    m_hat: float
    p_fix: Vec3  # last accepted load position (slack output)
    len_m: float  # quad-load distance at the last fix (slack output)


class EstOutput(NamedTuple):
    q: Vec3
    w_c: Vec3
    p_l: Vec3
    v_l: Vec3
    a_l: Vec3  # load acceleration p̈_l [m/s^2] (eq 11)
    health: int  # bit mask STALE | REJECTING | SLACK_BIT | UNCERTAIN; 0: healthy
    nis: float
    angle_std_rad: float


# --------------------------------------------------------------------------- small linear algebra

@njit
def _finite3(a):
    return math.isfinite(a[0]) and math.isfinite(a[1]) and math.isfinite(a[2])


# --------------------------------------------------------------------------- the filter

@njit
def _x_of(hist, j):
    """``(q, ω_c, w)`` of history row ``j`` (``wnd``: the wind ``w``; ``w`` is ω_c in the code)."""
    b = H_X
    return ((hist[j, b], hist[j, b + 1], hist[j, b + 2]), (hist[j, b + 3], hist[j, b + 4], hist[j, b + 5]),
            (hist[j, b + 6], hist[j, b + 7], hist[j, b + 8]))


@njit
def _p_of(hist, j):
    P = np.empty((NX, NX))
    for i in range(NX * NX):
        P[i // NX, i % NX] = hist[j, H_P + i]
    return P


@njit
def _write(hist, j, t, p_q, v_q, s, q, w, wnd, P):
    hist[j, H_T] = t
    for i in range(3):
        hist[j, H_PQ + i] = p_q[i]
        hist[j, H_VQ + i] = v_q[i]
        hist[j, H_S + i] = s[i]
        hist[j, H_X + i] = q[i]
        hist[j, H_X + 3 + i] = w[i]
        hist[j, H_X + 6 + i] = wnd[i]
    for i in range(NX * NX):
        hist[j, H_P + i] = P[i // NX, i % NX]


@njit
def _vec_of(hist, j, col):
    return (hist[j, col], hist[j, col + 1], hist[j, col + 2])


@njit
def _condition(q, w, wnd, P):
    """Back onto the constraint set: |q| = 1, ω_c ⊥ q; P projected onto the tangent space
    (``Π P Πᵀ``, Π = diag(I - qqᵀ, I - qqᵀ, I)), symmetrised, plus 1e-12 along q in the q and
    ω_c blocks and on the wind's diagonal (positive definite). ``wnd``: the wind (unconstrained)."""
    q = v.normalize(q)
    w = v.proj_perp(q, w)
    Pi = np.zeros((NX, NX))
    for b in range(2):
        for i in range(3):
            for j in range(3):
                Pi[3 * b + i, 3 * b + j] = (1.0 if i == j else 0.0) - q[i] * q[j]
    for i in range(3):
        Pi[6 + i, 6 + i] = 1.0
    Pn = matmul_t(matmul(Pi, P), Pi)
    for i in range(NX):
        for j in range(i):
            a = 0.5 * (Pn[i, j] + Pn[j, i])
            Pn[i, j] = a
            Pn[j, i] = a
    for b in range(2):
        for i in range(3):
            for j in range(3):
                Pn[3 * b + i, 3 * b + j] += 1e-12 * q[i] * q[j]
    for i in range(6, 9):
        Pn[i, i] += 1e-12  # the vertical wind (never driven) and a filter without the drag model
    return q, w, wnd, Pn


@njit
def _drag(q, w, wind, v_q, kd, l):
    """The load's drag acceleration ``-kd |v_r| v_r``, ``v_r = v_l - w``, ``v_l = v_q - l ω_c × q``."""
    vr = v.sub(v.axpy(-l, v.cross(w, q), v_q), wind)
    return v.scale(-kd * v.norm(vr), vr), vr


@njit
def _f(q, w, wind, s, v_q, kd, l, tau):
    """Eqs (1), (12) with the load's drag (docs/estimator.md): ``q̇ = ω_c × q``,
    ``ω̇_c = q × (s - a_d) / l``, ``ẇ = -w / τ_w``."""
    a_d, _vr = _drag(q, w, wind, v_q, kd, l)
    return v.cross(w, q), v.scale(1.0 / l, v.cross(q, v.sub(s, a_d))), v.scale(-1.0 / tau, wind)


@njit
def _kd(m_hat, c):
    """``ρ C_d A / (2 m̂)``; 0 (no drag model) while the mass estimate is unknown (NaN or 0)."""
    return c.drag_k / max(m_hat, c.drag_min_mass_kg) if m_hat > 0.0 else 0.0


@njit
def _propagate(q, w, wnd, P, s, v_q, kd, dt, mode, c):
    """Prediction over ``dt`` with the specific force ``s`` and the quad's velocity ``v_q`` held
    (RK4 sub-steps; P by the second-order transition ``Φ = I + F h + F² h²/2``); ``wnd``: the
    wind. Slack: the pendulum model does not hold; q and the wind are kept, ω_c is zeroed and P
    grows towards its initial values."""
    if dt <= 0.0:
        return q, w, wnd, P
    if mode == SLACK:
        Pn = P.copy()
        k = min(1.0, dt / 0.1)
        for i in range(3):
            Pn[i, i] += k * (c.p0_angle - Pn[i, i]) if Pn[i, i] < c.p0_angle else 0.0
            Pn[3 + i, 3 + i] += k * (c.p0_rate - Pn[3 + i, 3 + i]) if Pn[3 + i, 3 + i] < c.p0_rate else 0.0
        return _condition(q, (0.0, 0.0, 0.0), wnd, Pn)
    n = int(math.ceil(dt / c.max_substep_s))
    h = dt / n
    tau = c.wind_tau_s
    l = c.l
    for _ in range(n):
        a_d, vr = _drag(q, w, wnd, v_q, kd, l)
        F = np.zeros((NX, NX))
        skew_into(F, 0, 0, w, 1.0)
        skew_into(F, 0, 3, q, -1.0)
        skew_into(F, 3, 0, v.sub(s, a_d), -1.0 / l)
        if kd > 0.0:  # through the drag: G = ∂ω̇/∂v_r = (kd / l) S(q) (|v_r| I + v_r v_rᵀ/|v_r|)
            nr = max(v.norm(vr), 1e-9)
            M = np.zeros((3, 3))
            for i in range(3):
                for j in range(3):
                    M[i, j] = (nr if i == j else 0.0) + vr[i] * vr[j] / nr
            Sq = np.zeros((3, 3))
            skew_into(Sq, 0, 0, q, 1.0)
            G = matmul(Sq, M)
            Sw = np.zeros((3, 3))
            skew_into(Sw, 0, 0, w, 1.0)
            Gq = matmul(G, Sw)  # ∂v_r/∂q = -l S(ω): G (-l S(ω)) · kd/l
            Gw = matmul(G, Sq)  # ∂v_r/∂ω = l S(q)
            for i in range(3):
                for j in range(3):
                    F[3 + i, j] += -kd * Gq[i, j]
                    F[3 + i, 3 + j] += kd * Gw[i, j]
                    F[3 + i, 6 + j] = -kd / l * G[i, j]  # ∂v_r/∂w = -I
        for i in range(3):
            F[6 + i, 6 + i] = -1.0 / tau
        F2 = matmul(F, F)
        Phi = np.zeros((NX, NX))
        for i in range(NX):
            for j in range(NX):
                Phi[i, j] = (1.0 if i == j else 0.0) + F[i, j] * h + 0.5 * F2[i, j] * h * h
        P = matmul_t(matmul(Phi, P), Phi)
        qa = c.q_angle * h
        qw = c.q_acc * h / (l * l)
        for i in range(3):
            for j in range(3):
                pij = (1.0 if i == j else 0.0) - q[i] * q[j]
                P[i, j] += qa * pij
                P[3 + i, 3 + j] += qw * pij
        P[6, 6] += c.q_wind * h
        P[7, 7] += c.q_wind * h
        k1q, k1w, k1n = _f(q, w, wnd, s, v_q, kd, l, tau)
        k2q, k2w, k2n = _f(v.axpy(0.5 * h, k1q, q), v.axpy(0.5 * h, k1w, w), v.axpy(0.5 * h, k1n, wnd), s, v_q, kd, l, tau)
        k3q, k3w, k3n = _f(v.axpy(0.5 * h, k2q, q), v.axpy(0.5 * h, k2w, w), v.axpy(0.5 * h, k2n, wnd), s, v_q, kd, l, tau)
        k4q, k4w, k4n = _f(v.axpy(h, k3q, q), v.axpy(h, k3w, w), v.axpy(h, k3n, wnd), s, v_q, kd, l, tau)
        q = v.axpy(h / 6.0, v.add(v.add(k1q, k4q), v.scale(2.0, v.add(k2q, k3q))), q)
        w = v.axpy(h / 6.0, v.add(v.add(k1w, k4w), v.scale(2.0, v.add(k2w, k3w))), w)
        wnd = v.axpy(h / 6.0, v.add(v.add(k1n, k4n), v.scale(2.0, v.add(k2n, k3n))), wnd)
        q, w, wnd, P = _condition(q, w, wnd, P)
    return q, w, wnd, P


@njit
def _specific_force(inp, c):
    r = v.quat_to_mat(inp.quat)
    if c.use_imu:
        return v.mat_vec(r, inp.acc_b)
    return v.scale(inp.thrust_n / c.m_q, v.mat_col(r, 2))


@njit
def est_init(c, t_s, inp, q0, w0):
    """The estimator at ``t_s`` with the quad at ``inp``, the cable at ``q0`` (unit, load → quad;
    e.g. ``(0, 0, 1)``: hanging) and ``w0``, with the initial covariance of the parameters."""
    hist = np.zeros((c.n_hist, H_W))
    P = np.zeros((NX, NX))
    for i in range(3):
        P[i, i] = c.p0_angle
        P[3 + i, 3 + i] = c.p0_rate
    P[6, 6] = c.p0_wind
    P[7, 7] = c.p0_wind
    q, w, wnd, P = _condition(q0, w0, (0.0, 0.0, 0.0), P)
    _write(hist, 0, t_s, inp.p_q, inp.v_q, _specific_force(inp, c), q, w, wnd, P)
    return EstState(hist, 0, 1, TAUT, t_s, 0.0, 0, 0, 0, inp.m_hat_kg, v.axpy(-c.l, q, inp.p_q), c.l)


@njit
def est_copy(st):
    """A snapshot that later calls on ``st`` do not change."""
    return EstState(st.hist.copy(), st.head, st.count, st.mode, st.t_fix, st.nis, st.n_rej, st.n_acc,
                    st.n_bad, st.m_hat, st.p_fix, st.len_m)


@njit
def est_predict(st, t_s, inp, c):
    """Advance to the control stamp ``t_s`` [s] with the quad's state ``inp`` (eqs 1, 12).

    Non-finite quad inputs are replaced by the previous ones (the step is still taken)."""
    hist, j = st.hist, st.head
    t0 = hist[j, H_T]
    p_q, v_q, s = inp.p_q, inp.v_q, _specific_force(inp, c)
    if not (_finite3(p_q) and _finite3(v_q)):
        p_q, v_q = _vec_of(hist, j, H_PQ), _vec_of(hist, j, H_VQ)
    if not _finite3(s):
        s = _vec_of(hist, j, H_S)
    m_hat = inp.m_hat_kg if math.isfinite(inp.m_hat_kg) else st.m_hat
    if not (t_s > t0):  # same or earlier stamp: refresh the quad's state only
        for i in range(3):
            hist[j, H_PQ + i] = p_q[i]
            hist[j, H_VQ + i] = v_q[i]
        return EstState(hist, j, st.count, st.mode, st.t_fix, st.nis, st.n_rej, st.n_acc, st.n_bad,
                        m_hat, st.p_fix, st.len_m)
    q, w, wnd = _x_of(hist, j)
    q, w, wnd, P = _propagate(q, w, wnd, _p_of(hist, j), s, v_q, _kd(m_hat, c), t_s - t0, st.mode, c)
    jn = (j + 1) % c.n_hist
    _write(hist, jn, t_s, p_q, v_q, s, q, w, wnd, P)
    return EstState(hist, jn, min(st.count + 1, c.n_hist), st.mode, st.t_fix, st.nis, st.n_rej,
                    st.n_acc, st.n_bad, m_hat, st.p_fix, st.len_m)


@njit
def _kalman(q, w, wnd, P, z, hx, H, Rd, gate):
    """Joseph-form EKF update; returns ``(q, w, wnd, P, nis_per_dof, accepted)``."""
    m = z.shape[0]
    HP = matmul(H, P)
    S = matmul_t(HP, H)
    for i in range(m):
        S[i, i] += Rd[i]
    L, ok = cholesky(S)
    if not ok:
        return q, w, wnd, P, math.inf, False
    nu = np.empty((m, 1))
    for i in range(m):
        nu[i, 0] = z[i] - hx[i]
    sn = chol_solve(L, nu)
    nis = 0.0
    for i in range(m):
        nis += nu[i, 0] * sn[i, 0]
    nis = nis / m
    if not (nis <= gate):
        return q, w, wnd, P, nis, False
    K = np.transpose(chol_solve(L, HP))  # P Hᵀ S⁻¹ (NX x m)
    dx = matmul(K, nu)
    ikh = -matmul(K, H)
    for i in range(NX):
        ikh[i, i] += 1.0
    Pn = matmul_t(matmul(ikh, P), ikh)
    for i in range(NX):
        for j in range(NX):
            s = 0.0
            for r in range(m):
                s += K[i, r] * Rd[r] * K[j, r]
            Pn[i, j] += s
    q = (q[0] + dx[0, 0], q[1] + dx[1, 0], q[2] + dx[2, 0])
    w = (w[0] + dx[3, 0], w[1] + dx[4, 0], w[2] + dx[5, 0])
    wnd = (wnd[0] + dx[6, 0], wnd[1] + dx[7, 0], wnd[2] + dx[8, 0])
    q, w, wnd, Pn = _condition(q, w, wnd, Pn)
    return q, w, wnd, Pn, nis, True


@njit
def _measure(kind, q, w, p_q, v_q, obs, c):
    """``(z, h(x), H, R diagonal)`` of an observation (docs/estimator.md, measurement models)."""
    if kind == K_DIR:
        z = np.array([obs[0], obs[1], obs[2]])
        hx = np.array([q[0], q[1], q[2]])
        H = np.zeros((3, NX))
        for i in range(3):
            H[i, i] = 1.0
        return z, hx, H, np.full(3, c.dir_var)
    m = 6 if kind == K_POSVEL else 3
    z = np.empty(m)
    hx = np.empty(m)
    H = np.zeros((m, NX))
    Rd = np.empty(m)
    pl = v.axpy(-c.l, q, p_q)  # p_l = p_q - l q
    for i in range(3):
        z[i] = obs[i]
        hx[i] = pl[i]
        H[i, i] = -c.l
        Rd[i] = c.pos_var
    if m == 6:
        vl = v.axpy(-c.l, v.cross(w, q), v_q)  # v_l = v_q - l ω_c × q
        for i in range(3):
            z[3 + i] = obs[3 + i]
            hx[3 + i] = vl[i]
            Rd[3 + i] = c.vel_var
        skew_into(H, 3, 0, w, -c.l)
        skew_into(H, 3, 3, q, c.l)
    return z, hx, H, Rd


@njit
def _reinit(p_q, v_q, obs, has_vel, wind, P_old, c):
    """Cable state from one fix's geometry: q = (p_q - p_l)/|p_q - p_l|, ω_c = q × (v_q - v_l)/|d|;
    the wind and its variance are kept (the air did not change with the cable)."""
    d = v.sub(p_q, (obs[0], obs[1], obs[2]))
    n = max(v.norm(d), 1e-6)
    q = v.scale(1.0 / n, d)
    w = (0.0, 0.0, 0.0)
    if has_vel:
        w = v.scale(1.0 / n, v.cross(q, v.sub(v_q, (obs[3], obs[4], obs[5]))))
    P = np.zeros((NX, NX))
    for i in range(3):
        P[i, i] = c.pos_var / (n * n) + 1e-6
        P[3 + i, 3 + i] = c.vel_var / (n * n) + 1e-4 if has_vel else c.p0_rate
        for j in range(3):
            P[6 + i, 6 + j] = P_old[6 + i, 6 + j]
    q, w, d, P = _condition(q, w, wind, P)
    return q, w, d, P, n


@njit
def _count(st, mode, nis, d_acc, d_bad):
    """``st`` with a new mode and NIS and its counters advanced. A non-finite or impossible frame
    is refused (``d_bad``) without counting towards ``reset_after_rejections``: it says nothing of
    whether the filter has lost the load (only a gated fix, in ``_observe``, counts)."""
    return EstState(st.hist, st.head, st.count, mode, st.t_fix, nis, st.n_rej, st.n_acc + d_acc,
                    st.n_bad + d_bad, st.m_hat, st.p_fix, st.len_m)


@njit
def _observe(st, t_obs, kind, obs, c):
    """Rewind to the observation's stamp, update there, re-propagate to now (docs/estimator.md)."""
    hist, head, N = st.hist, st.head, c.n_hist
    for i in range(obs.shape[0]):
        if not math.isfinite(obs[i]):
            return _count(st, st.mode, math.inf, 0, 1)
    t_now = hist[head, H_T]
    if not math.isfinite(t_obs) or not c.compensate or t_obs > t_now:
        t_obs = t_now
    j, k = head, 0
    while k < st.count - 1 and hist[j, H_T] > t_obs:
        j = (j - 1) % N
        k += 1
    if hist[j, H_T] > t_obs:  # older than the buffer
        return _count(st, st.mode, st.nis, 0, 1)
    q, w, wnd = _x_of(hist, j)
    P = _p_of(hist, j)
    kd = _kd(st.m_hat, c)
    p_q, v_q = _vec_of(hist, j, H_PQ), _vec_of(hist, j, H_VQ)
    jn = (j + 1) % N
    if j != head:  # to the stamp with the next interval's input; quad state interpolated
        tau = t_obs - hist[j, H_T]
        a = tau / (hist[jn, H_T] - hist[j, H_T])
        p_q = v.axpy(a, v.sub(_vec_of(hist, jn, H_PQ), p_q), p_q)
        v_q = v.axpy(a, v.sub(_vec_of(hist, jn, H_VQ), v_q), v_q)
        q, w, wnd, P = _propagate(q, w, wnd, P, _vec_of(hist, jn, H_S), _vec_of(hist, jn, H_VQ), kd, tau, st.mode, c)
    mode, n_rej, n_acc, n_bad, t_fix, p_fix, len_m = st.mode, st.n_rej, st.n_acc, st.n_bad, st.t_fix, st.p_fix, st.len_m
    nis = 0.0
    accepted = False
    if kind == K_POS or kind == K_POSVEL:
        has_vel = kind == K_POSVEL
        pl = (obs[0], obs[1], obs[2])
        dist = v.norm(v.sub(p_q, pl))
        margin = max(c.slack_margin_m, 4.0 * math.sqrt(c.pos_var))
        slack_now = dist < c.l - margin
        if slack_now or mode == SLACK or n_rej + 1 >= c.n_reset and n_rej > 0:
            # slack, back to taut, or lost: the geometry of this fix (no gate)
            q, w, wnd, P, len_m = _reinit(p_q, v_q, obs, has_vel, wnd, P, c)
            mode = SLACK if slack_now else TAUT
            len_m = min(len_m, c.l) if mode == SLACK else c.l
            accepted = True
        else:
            z, hx, H, Rd = _measure(kind, q, w, p_q, v_q, obs, c)
            q, w, wnd, P, nis, accepted = _kalman(q, w, wnd, P, z, hx, H, Rd, c.gate)
            if not accepted and pl[2] < c.ground_top_z:
                # a fix on the ground that the filter refuses: the ground does not swing, the
                # filter's pendulum does (a taut-looking cable over a resting load): its geometry
                q, w, wnd, P, len_m = _reinit(p_q, v_q, obs, has_vel, wnd, P, c)
                accepted = True
        if accepted:
            t_fix, p_fix = max(t_fix, t_obs), pl
    elif kind == K_DIR:
        if mode == TAUT:
            z, hx, H, Rd = _measure(kind, q, w, p_q, v_q, obs, c)
            q, w, wnd, P, nis, accepted = _kalman(q, w, wnd, P, z, hx, H, Rd, c.gate)
        else:
            accepted = True  # slack: the direction of a slack line says nothing of the load
    if not accepted:
        return EstState(hist, head, st.count, mode, t_fix, nis, n_rej + 1, n_acc, n_bad + 1, st.m_hat,
                        p_fix, len_m)
    if j == head:
        _write(hist, head, t_obs, p_q, v_q, _vec_of(hist, head, H_S), q, w, wnd, P)
    else:
        q, w, wnd, P = _propagate(q, w, wnd, P, _vec_of(hist, jn, H_S), _vec_of(hist, jn, H_VQ), kd,
                                hist[jn, H_T] - t_obs, mode, c)
        _write(hist, jn, hist[jn, H_T], _vec_of(hist, jn, H_PQ), _vec_of(hist, jn, H_VQ),
               _vec_of(hist, jn, H_S), q, w, wnd, P)
        i = jn
        while i != head:
            i2 = (i + 1) % N
            q, w, wnd, P = _propagate(q, w, wnd, P, _vec_of(hist, i2, H_S), _vec_of(hist, i2, H_VQ), kd,
                                    hist[i2, H_T] - hist[i, H_T], mode, c)
            _write(hist, i2, hist[i2, H_T], _vec_of(hist, i2, H_PQ), _vec_of(hist, i2, H_VQ),
                   _vec_of(hist, i2, H_S), q, w, wnd, P)
            i = i2
    return EstState(hist, head, st.count, mode, t_fix, nis, 0, n_acc + 1, n_bad, st.m_hat, p_fix, len_m)


@njit
def est_update_load_fix(st, t_fix_s, fix, c):
    """Fuse a load position fix (and velocity, if ``fix.has_vel``) stamped ``t_fix_s`` [s] (the
    instant it describes, not its arrival). Garbage (non-finite), gated (NIS above ``c.gate``) and
    too old observations are rejected and counted; a slack geometry switches to SLACK."""
    if fix.has_vel:
        obs = np.array([fix.p_l[0], fix.p_l[1], fix.p_l[2], fix.v_l[0], fix.v_l[1], fix.v_l[2]])
        return _observe(st, t_fix_s, K_POSVEL, obs, c)
    return _observe(st, t_fix_s, K_POS, np.array([fix.p_l[0], fix.p_l[1], fix.p_l[2]]), c)


@njit
def est_update_cable_dir(st, t_s, q_obs, c):
    """Fuse a measured cable direction (world, unit, load → quad; an encoder's angles rotated
    into the world frame by the caller) stamped ``t_s``."""
    n = v.norm(q_obs)
    if not (n > 0.5 and n < 2.0):
        return _count(st, st.mode, math.inf, 0, 1)
    u = v.scale(1.0 / n, q_obs)
    return _observe(st, t_s, K_DIR, np.array([u[0], u[1], u[2]]), c)


@njit
def est_update_tension(st, t_s, tension_n, c):
    """A tension reading: below ``c.slack_tension_n`` the cable is slack (the pendulum model is
    suspended, covariance inflated); above it a slack estimator waits for the next fix to
    re-initialise (it is taut again only when a fix's geometry says so)."""
    if not math.isfinite(tension_n):
        return _count(st, st.mode, math.inf, 0, 1)
    if tension_n < c.slack_tension_n:
        return _count(st, SLACK, st.nis, 1, 0)
    return _count(st, st.mode, st.nis, 1, 0)


@njit
def est_output(st, t_s, c):
    """q, ω_c, p_l, v_l, p̈_l (eq 11 plus the drag's part normal to q) at the current stamp, the
    health bits and the last NIS."""
    hist, j = st.hist, st.head
    q, w, wnd = _x_of(hist, j)
    p_q, v_q, s = _vec_of(hist, j, H_PQ), _vec_of(hist, j, H_VQ), _vec_of(hist, j, H_S)
    pa = hist[j, H_P] + hist[j, H_P + NX + 1] + hist[j, H_P + 2 * (NX + 1)]
    angle_std = math.sqrt(max(pa, 0.0))
    health = 0
    if t_s - st.t_fix > c.fix_timeout_s:
        health |= STALE
    if st.n_rej > 0:
        health |= REJECTING
    if angle_std > c.max_angle_std_rad:
        health |= UNCERTAIN
    zero = (0.0, 0.0, 0.0)
    if st.mode == SLACK:
        health |= SLACK_BIT
        return EstOutput(q, zero, st.p_fix, zero, (0.0, 0.0, -c.g), health, st.nis, angle_std)
    qdot = v.cross(w, q)
    p_l = v.axpy(-c.l, q, p_q)
    v_l = v.axpy(-c.l, qdot, v_q)
    w2 = v.dot(w, w)
    if c.use_imu:
        k = v.dot(q, s) + c.l * w2
    else:
        k = c.m_q * (v.dot(q, s) + c.l * w2) / (c.m_q + max(st.m_hat, 0.0))
    k = max(k, 0.0)  # the cable only pulls
    a_d, _vr = _drag(q, w, wnd, v_q, _kd(st.m_hat, c), c.l)
    a_d = v.proj_perp(q, a_d)  # along q the drag changes the tension only
    a_l = (k * q[0] + a_d[0], k * q[1] + a_d[1], k * q[2] - c.g + a_d[2])
    return EstOutput(q, w, p_l, v_l, a_l, health, st.nis, angle_std)
