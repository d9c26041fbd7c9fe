"""The control laws written once more, in numpy matrix form, exactly as the paper prints them.

``companion.load_control`` (eqs 17, 20, 21, 23, 24, 26, 34, 35), ``companion.setpoint`` (eqs 27,
28, 32) and ``sitl_plant.attitude`` (eqs 30, 31, 33) are compared with matrix formulas built
from ``S(q)`` (``S(q)² = q qᵀ - I``) on random inputs. The one deliberate deviation from the
print, the sign of the centripetal term of eq (17), is proved by closing the loop with the
plant's own equation (11): only the corrected sign gives eq (18).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion import load_control as L
from companion import setpoint as SP
from companion.params import EstimatorParams, GainParams, ModelParams
from longline.base import vec as v
from sitl_plant import attitude as A
from sitl_plant import dynamics as D
from sitl_plant.params import AutopilotParams, VehicleParams, attitude_const, plant_const

E3 = np.array([0.0, 0.0, 1.0])
N_RANDOM = 300


# Test-local loops are compiled without the on-disk cache: numba's cache is keyed on the source
# file of the cached function only, so a cached loop would keep running the *old* product code
# it inlined after sitl_plant/longline/companion change. (Honours NUMBA_DISABLE_JIT.)
_njit = numba.njit(cache=False)


def S(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def vee(m):
    """S⁻¹ of a skew-symmetric matrix."""
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def tup(a):
    return tuple(float(x) for x in np.ravel(a))


def M(t):
    return np.asarray(t, dtype=float).reshape(3, 3)


def unit(rng, n=3):
    x = rng.normal(size=n)
    return x / np.linalg.norm(x)


def np_qmat(qt):
    w, vv = qt[0], np.asarray(qt[1:])
    return np.eye(3) + 2.0 * w * S(vv) + 2.0 * S(vv) @ S(vv)


def default_load_const():
    m, g, e = ModelParams(), GainParams(), EstimatorParams()
    return L.LoadConst(m.quad_mass_kg, m.cable_length_m, m.gravity_m_s2, g.k1, g.k2, g.k3, g.k4,
                       g.nu, g.c1, e.min_mass_kg, e.max_mass_kg)


def random_load_const(rng):
    lo = float(rng.uniform(0.0, 0.5))
    return L.LoadConst(float(rng.uniform(0.1, 3.0)), float(rng.uniform(0.2, 5.0)),
                       float(rng.uniform(9.0, 10.0)), *(float(x) for x in rng.uniform(0.05, 5, 4)),
                       float(rng.uniform(0.0, 0.1)), float(rng.uniform(0.0, 2.0)), lo,
                       lo + float(rng.uniform(0.1, 2.0)))


def consts(rng):
    yield default_load_const()
    for _ in range(N_RANDOM - 1):
        yield random_load_const(rng)


# -- eqs (35), (21), (34) -------------------------------------------------------------------


def test_desired_mu_is_eq_35_and_desired_cable_is_eq_21():
    rng = np.random.default_rng(1)
    for c in consts(rng):
        e_p, e_v, a_ld = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        m_hat = float(rng.uniform(0, 1))
        mu_d = np.asarray(L.desired_mu(tup(e_p), tup(e_v), tup(a_ld), m_hat, c))
        ref = -c.k1 * e_p - c.k2 * e_v + m_hat * (a_ld + c.g * E3)
        assert np.allclose(mu_d, ref, rtol=0, atol=1e-13)
        q = unit(rng)
        q_d = np.asarray(L.desired_cable(tup(mu_d), tup(q)))
        assert np.allclose(q_d, ref / np.linalg.norm(ref), rtol=0, atol=1e-14)
    # μ_d = 0: q_d undefined, the current q is kept
    q = (0.6, 0.0, 0.8)
    assert L.desired_cable((0.0, 0.0, 0.0), q) == q


def test_mass_rate_is_eq_34():
    rng = np.random.default_rng(2)
    for c in consts(rng):
        a_ld, e_p, e_v = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        rate = L.mass_rate(tup(a_ld), tup(e_p), tup(e_v), c)
        ref = -c.nu * np.dot(a_ld + c.g * E3, e_v + c.c1 * e_p)
        assert rate == pytest.approx(ref, rel=1e-13, abs=1e-14)
    # the load lags below its reference (e_p, ė_p < 0 along e3) -> the estimate grows
    c = default_load_const()
    assert L.mass_rate((0.0, 0.0, 0.0), (0.0, 0.0, -0.1), (0.0, 0.0, -0.05), c) > 0.0


_LC = default_load_const()
_fin = dict(allow_nan=False, allow_infinity=False)


@settings(max_examples=400, deadline=None)
@given(st.floats(_LC.m_min, _LC.m_max), st.floats(-1e9, 1e9, **_fin), st.floats(0.0, 100.0, **_fin))
def test_mass_update_stays_within_its_bounds(m_hat, rate, dt):
    c = _LC
    m = L.mass_update(m_hat, rate, dt, c)
    assert c.m_min <= m <= c.m_max
    free = m_hat + rate * dt
    if c.m_min <= free <= c.m_max:
        assert m == free  # plain explicit Euler inside the bounds
    elif free < c.m_min:
        assert m == c.m_min
    else:
        assert m == c.m_max


@settings(max_examples=200, deadline=None)
@given(st.floats(1e-6, 10.0), st.floats(1e-4, 0.05))
def test_mass_update_leaves_a_bound_as_soon_as_the_rate_turns_inwards(rate, dt):
    c = _LC
    # held at the bound while the rate points outwards ...
    m = c.m_min
    for _ in range(5):
        m = L.mass_update(m, -rate, dt, c)
    assert m == c.m_min
    # ... and free at once when it turns (no wind-up)
    m = L.mass_update(m, rate, dt, c)
    assert m == pytest.approx(min(c.m_min + rate * dt, c.m_max), rel=1e-15)
    assert m > c.m_min
    m = c.m_max
    for _ in range(5):
        m = L.mass_update(m, rate, dt, c)
    assert m == c.m_max
    m = L.mass_update(m, -rate, dt, c)
    assert m == pytest.approx(max(c.m_max - rate * dt, c.m_min), rel=1e-15)
    assert m < c.m_max


# -- eqs (17), (20), (23), (24), (26) -------------------------------------------------------


def paper_force(q, w_c, a, mu_d, q_d, w_cd, dw_cd, c, printed_sign=False):
    """u∥, u⊥, e_q, e_ωc with S(q) matrices, as printed (eq 17 with the corrected sign unless
    ``printed_sign``)."""
    sq = S(q)
    s2 = sq @ sq  # = q qᵀ - I
    qqt = np.outer(q, q)
    mu = qqt @ mu_d  # eq (20)
    cent = c.m_q * c.l * np.dot(w_c, w_c) * q
    u_par = mu + (cent if printed_sign else -cent) + c.m_q * qqt @ a  # eq (17)
    e_q = S(q_d) @ q  # eq (23)
    e_wc = w_c + s2 @ w_cd  # eq (24)
    qdot = S(w_c) @ q  # eq (1)
    inner = c.k3 * e_q + c.k4 * e_wc + np.dot(q, w_cd) * qdot + s2 @ dw_cd
    u_perp = c.m_q * c.l * sq @ inner - c.m_q * s2 @ a  # eq (26)
    return u_par, u_perp, e_q, e_wc, inner


def random_force_inputs(rng, c, m_l=None):
    q = unit(rng)
    w_c = rng.normal(size=3) * 2
    w_c -= np.dot(w_c, q) * q
    m_hat = float(rng.uniform(0.01, 1.0)) if m_l is None else m_l
    mu_d = np.asarray(L.desired_mu(tup(rng.normal(size=3)), tup(rng.normal(size=3)),
                                   tup(rng.normal(size=3)), m_hat, c))
    q_d = np.asarray(L.desired_cable(tup(mu_d), tup(q)))
    return q, w_c, mu_d, q_d, rng.normal(size=3), rng.normal(size=3) * 3


def test_control_force_is_eqs_17_20_23_24_26_in_matrix_form():
    rng = np.random.default_rng(3)
    for c in consts(rng):
        q, w_c, mu_d, q_d, w_cd, dw_cd = random_force_inputs(rng, c)
        a = rng.normal(size=3) * 5
        out = L.control_force(tup(q), tup(w_c), tup(a), tup(mu_d), tup(q_d), tup(w_cd),
                              tup(dw_cd), c)
        u_par, u_perp, e_q, e_wc, _ = paper_force(q, w_c, a, mu_d, q_d, w_cd, dw_cd, c)
        scale = 1.0 + np.linalg.norm(u_par) + np.linalg.norm(u_perp)
        assert np.allclose(out.u_par, u_par, rtol=0, atol=1e-12 * scale)
        assert np.allclose(out.u_perp, u_perp, rtol=0, atol=1e-12 * scale)
        assert np.allclose(out.u, u_par + u_perp, rtol=0, atol=1e-12 * scale)
        assert np.allclose(out.e_q, e_q, rtol=0, atol=1e-13)
        assert np.allclose(out.e_wc, e_wc, rtol=0, atol=1e-12)
        # the split is the one of eqs (8)-(10): u∥ ∥ q, u⊥ ⊥ q
        assert np.linalg.norm(np.cross(out.u_par, q)) < 1e-12 * scale
        assert abs(np.dot(out.u_perp, q)) < 1e-12 * scale


def _closed_loop_accel(q, w_c, mu_d, q_d, w_cd, dw_cd, c, m_l, force):
    """Fixed point a = α q of the plant's eq (11), m_T a = (q·u(a) + m_q l|ω_c|²) q, for the
    control force ``force(a)``; q·u is affine in α, so two evaluations solve it exactly."""
    m_t = m_l + c.m_q
    b0 = np.dot(q, force(0.0 * q))
    b1 = np.dot(q, force(q)) - b0
    alpha = (b0 + c.m_q * c.l * np.dot(w_c, w_c)) / (m_t - b1)
    a = alpha * q
    # it is the fixed point
    assert np.allclose(m_t * a, (np.dot(q, force(a)) + c.m_q * c.l * np.dot(w_c, w_c)) * q,
                       rtol=0, atol=1e-11 * (1 + abs(m_t * alpha)))
    return a


def test_eq_17_with_corrected_sign_closes_the_loop_to_eq_18_and_the_printed_sign_does_not():
    rng = np.random.default_rng(4)
    vp = VehicleParams()
    pc = plant_const(vp)
    worst_printed = 0.0
    for _ in range(N_RANDOM):
        # the controller's model is the truth (m_q, l, g); the true mass is in μ_d (eq 19)
        c = default_load_const()._replace(k1=float(rng.uniform(0.1, 3)),
                                          k3=float(rng.uniform(0.05, 3)),
                                          k4=float(rng.uniform(0.5, 5)))
        m_l = float(rng.uniform(0.02, 1.0))
        q, w_c, mu_d, q_d, w_cd, dw_cd = random_force_inputs(rng, c, m_l=m_l)
        mu = np.outer(q, q) @ mu_d

        def product(a):
            return np.asarray(L.control_force(tup(q), tup(w_c), tup(a), tup(mu_d), tup(q_d),
                                              tup(w_cd), tup(dw_cd), c).u)

        a = _closed_loop_accel(q, w_c, mu_d, q_d, w_cd, dw_cd, c, m_l, product)
        assert np.allclose(m_l * a, mu, rtol=0, atol=1e-11 * (1 + np.linalg.norm(mu)))  # (18)

        def printed(a):
            u_par, u_perp, *_ = paper_force(q, w_c, a, mu_d, q_d, w_cd, dw_cd, c,
                                            printed_sign=True)
            return u_par + u_perp

        a_pr = _closed_loop_accel(q, w_c, mu_d, q_d, w_cd, dw_cd, c, m_l, printed)
        # m_l a = μ + 2 m_q l |ω_c|² q: the centripetal term is doubled instead of cancelled
        assert np.allclose(m_l * a_pr - mu, 2 * c.m_q * c.l * np.dot(w_c, w_c) * q, rtol=0,
                           atol=1e-10 * (1 + np.linalg.norm(mu)))
        worst_printed = max(worst_printed, np.linalg.norm(m_l * a_pr - mu))

        # the same loop through the plant itself: fly u with R e3 = u/|u|, f = |u|
        u = product(a)
        quat = v.mat_to_quat(SP.desired_rotation(tup(u), (1.0, 0.0, 0.0)))
        s = D.PlantState((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), tup(q), tup(w_c), quat, (0.0, 0.0, 0.0))
        d = D.derivative(s, float(np.linalg.norm(u)), (0.0, 0.0, 0.0), m_l, pc)
        a_plant = np.asarray(d.v_l) + pc.g * E3
        assert np.allclose(m_l * a_plant, mu, rtol=0, atol=1e-10 * (1 + np.linalg.norm(mu)))
        # and u⊥ gives the cable dynamics it was designed for (eqs 25, 26):
        # ω̇_c = -(I - q qᵀ)(k3 e_q + k4 e_ωc + (q·ω_cd) q̇ + S(q)² ω̇_cd)
        *_, inner = paper_force(q, w_c, a, mu_d, q_d, w_cd, dw_cd, c)
        assert np.allclose(d.w_c, -(np.eye(3) - np.outer(q, q)) @ inner, rtol=0,
                           atol=1e-10 * (1 + np.linalg.norm(inner)))
    assert worst_printed > 1e-2  # the printed sign is measurably wrong on these inputs


# -- eqs (27), (28), (32) -------------------------------------------------------------------


def test_desired_rotation_is_eq_28_and_thrust_is_eq_32():
    rng = np.random.default_rng(6)
    for _ in range(N_RANDOM):
        u = rng.normal(size=3) * rng.uniform(0.1, 20)
        b1 = rng.normal(size=3) * rng.uniform(0.1, 3)
        r_d = M(SP.desired_rotation(tup(u), tup(b1)))
        assert np.max(np.abs(r_d.T @ r_d - np.eye(3))) < 1e-13
        assert abs(np.linalg.det(r_d) - 1.0) < 1e-13
        b3 = u / np.linalg.norm(u)  # eq (27)
        h = S(b3)
        c1 = -(h @ h @ b1) / np.linalg.norm(h @ h @ b1)  # eq (28) as printed
        c2 = (h @ b1) / np.linalg.norm(h @ b1)
        assert np.allclose(r_d[:, 2], b3, rtol=0, atol=1e-14)
        assert np.allclose(r_d[:, 0], c1, rtol=0, atol=1e-13)
        assert np.allclose(r_d[:, 1], c2, rtol=0, atol=1e-13)
        proj = b1 - np.dot(b1, b3) * b3
        assert np.allclose(r_d[:, 0], proj / np.linalg.norm(proj), rtol=0, atol=1e-13)
        # eq (32), for R_d and for an arbitrary attitude
        assert SP.thrust(tup(u), tup(r_d)) == pytest.approx(np.linalg.norm(u), rel=1e-13)
        r = np_qmat(unit(rng, 4))
        assert SP.thrust(tup(u), tup(r)) == pytest.approx(float(u @ r @ E3), rel=1e-12, abs=1e-12)


def test_desired_rotation_with_the_heading_along_the_thrust_falls_back_to_body_y():
    for u in [(0.0, 0.0, 3.0), (1.0, 0.0, 1.0), (0.3, -0.2, 5.0)]:
        r_d = M(SP.desired_rotation(u, u))
        assert np.all(np.isfinite(r_d))
        assert np.max(np.abs(r_d.T @ r_d - np.eye(3))) < 1e-13
        assert np.allclose(r_d[:, 2], np.asarray(u) / np.linalg.norm(u), atol=1e-14)


# -- eqs (30), (31), (33) -------------------------------------------------------------------

AC = attitude_const(AutopilotParams(), VehicleParams())
JD = np.array([AC.jx, AC.jy, AC.jz])


def test_attitude_const_from_the_defaults_is_table_3():
    ap = AutopilotParams()
    assert AC.k_r == pytest.approx(1e-4 / 1e-2**2) and ap.k5 == 1e-4 and ap.epsilon == 1e-2
    assert AC.k_w == pytest.approx(2e-4 / 1e-2) and ap.k6 == 2e-4
    assert (AC.jx, AC.jy, AC.jz) == (2.2383e-3, 2.9858e-3, 4.8334e-3)


def test_attitude_control_is_eqs_30_31_33_in_matrix_form():
    rng = np.random.default_rng(7)
    ap = AutopilotParams()
    k5, k6, eps = ap.k5, ap.k6, ap.epsilon
    jm = np.diag(JD)
    for _ in range(N_RANDOM):
        r, r_d = np_qmat(unit(rng, 4)), np_qmat(unit(rng, 4))
        w, w_d, dw_d = rng.normal(size=3) * 3, rng.normal(size=3) * 3, rng.normal(size=3) * 10
        out = A.attitude_control(tup(r), tup(w), tup(r_d), tup(w_d), tup(dw_d), AC)
        e_r = 0.5 * vee(r_d.T @ r - r.T @ r_d)  # eq (30)
        e_w = w - r.T @ r_d @ w_d  # eq (31)
        tau = (-(k5 / eps**2) * e_r - (k6 / eps) * e_w + np.cross(w, jm @ w)
               - jm @ (S(w) @ r.T @ r_d @ w_d - r.T @ r_d @ dw_d))  # eq (33)
        assert np.allclose(out.e_r, e_r, rtol=0, atol=1e-14)
        assert np.allclose(out.e_w, e_w, rtol=0, atol=1e-13)
        assert np.allclose(out.tau, tau, rtol=0, atol=1e-14)


@_njit
def _qexp(w, h):
    th = v.norm(w) * h
    if th == 0.0:
        return (1.0, 0.0, 0.0, 0.0)
    k = math.sin(0.5 * th) / v.norm(w)
    return (math.cos(0.5 * th), k * w[0], k * w[1], k * w[2])


@_njit
def _body_rhs(quat, w, tau, c):
    jw = (c.jx * w[0], c.jy * w[1], c.jz * w[2])
    g = v.cross(w, jw)
    dw = ((tau[0] - g[0]) / c.jx, (tau[1] - g[1]) / c.jy, (tau[2] - g[2]) / c.jz)
    return v.quat_rate(quat, w), dw


@_njit
def _q4(k, a, b):
    return (k * a[0] + b[0], k * a[1] + b[1], k * a[2] + b[2], k * a[3] + b[3])


@_njit
def _fly_body(quat, w, quat_d0, w_d, c, dt, n):
    """Euler's equations + quaternion kinematics, RK4, moment of eq (33) held per 1 ms step.

    ``R_d(t) = R_d0 exp(S(ω_d) t)`` (body-frame rate ω_d, ω̇_d = 0). Returns the attitude error
    angle of ``R_dᵀ R`` and the Lyapunov function ½ωᵀJω + k_R tr(I - R_dᵀR)/2 at every step."""
    ang = np.empty(n + 1)
    lyap = np.empty(n + 1)
    zero = (0.0, 0.0, 0.0)
    for k in range(n + 1):
        qd = v.quat_mul(quat_d0, _qexp(w_d, k * dt))
        e = v.quat_mul((qd[0], -qd[1], -qd[2], -qd[3]), quat)
        ang[k] = 2.0 * math.atan2(math.sqrt(e[1] ** 2 + e[2] ** 2 + e[3] ** 2), abs(e[0]))
        ew = v.sub(w, v.mat_vec(v.mat_t_mul(v.quat_to_mat(quat), v.quat_to_mat(qd)), w_d))
        psi = 2.0 * (e[1] ** 2 + e[2] ** 2 + e[3] ** 2)  # ½ tr(I - R_dᵀR) = 2 sin²(θ/2)
        lyap[k] = 0.5 * (c.jx * ew[0] ** 2 + c.jy * ew[1] ** 2 + c.jz * ew[2] ** 2) + c.k_r * psi
        if k == n:
            break
        tau = A.attitude_control(v.quat_to_mat(quat), w, v.quat_to_mat(qd), w_d, zero, c).tau
        k1q, k1w = _body_rhs(quat, w, tau, c)
        k2q, k2w = _body_rhs(_q4(0.5 * dt, k1q, quat), v.axpy(0.5 * dt, k1w, w), tau, c)
        k3q, k3w = _body_rhs(_q4(0.5 * dt, k2q, quat), v.axpy(0.5 * dt, k2w, w), tau, c)
        k4q, k4w = _body_rhs(_q4(dt, k3q, quat), v.axpy(dt, k3w, w), tau, c)
        h = dt / 6.0
        quat = _q4(h, k1q, _q4(2 * h, k2q, _q4(2 * h, k3q, _q4(h, k4q, quat))))
        quat = v.quat_normalize(quat)
        w = v.axpy(h, k1w, v.axpy(2 * h, k2w, v.axpy(2 * h, k3w, v.axpy(h, k4w, w))))
    return ang, lyap


def _axis_quat(axis, angle):
    n = np.asarray(axis, dtype=float)
    n /= np.linalg.norm(n)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * n])


def _qmul(a, b):
    return np.asarray(v.quat_mul(tup(a), tup(b)))


@pytest.mark.parametrize("axis,deg", [((1, 0, 0), 170), ((0, 1, 0), 170), ((0, 0, 1), 170),
                                      ((1, 1, 1), 170), ((1, -2, 0.5), 175), ((0, 1, 1), 90)])
def test_attitude_loop_converges_from_large_errors_to_a_constant_setpoint(axis, deg):
    quat_d = _axis_quat((0.3, -0.5, 0.8), 0.7)
    quat0 = _qmul(quat_d, _axis_quat(axis, math.radians(deg)))
    dt, t_end = 1e-3, 8.0
    ang, lyap = _fly_body(tup(quat0), (0.0, 0.0, 0.0), tup(quat_d), (0.0, 0.0, 0.0), AC, dt,
                          int(t_end / dt))
    assert ang[0] == pytest.approx(math.radians(deg), rel=1e-9)
    assert np.max(ang[-500:]) < 1e-3  # settled over the last 0.5 s
    # V = ½ωᵀJω + k_R Ψ does not increase (dV/dt = -k_w |ω|² in continuous time; the moment
    # held over each 1 ms step lets a single step gain up to ~5e-8 V(0))
    assert np.all(np.diff(lyap) <= 1e-6 * lyap[0])
    assert lyap[-1] < 1e-6 * lyap[0]


@pytest.mark.parametrize("w_d", [(0.4, -0.7, 1.1), (3.0, 0.0, 0.0), (0.0, -2.0, 2.0)])
def test_attitude_loop_tracks_a_constant_rate_setpoint(w_d):
    quat_d0 = _axis_quat((1.0, 0.2, -0.4), 1.2)
    quat0 = _qmul(quat_d0, _axis_quat((0.0, 1.0, 0.3), math.radians(60)))
    dt, t_end = 1e-3, 8.0
    ang, _ = _fly_body(tup(quat0), (0.0, 0.0, 0.0), tup(quat_d0), w_d, AC, dt, int(t_end / dt))
    assert np.max(ang[-500:]) < 1e-3
    # the setpoint really moves: it turns through many radians during the run
    assert np.linalg.norm(w_d) * t_end > 5.0


def test_desired_rotation_is_defined_when_heading_and_thrust_are_both_along_world_y():
    from companion.setpoint import desired_rotation as dr

    r = np.array(dr((0.0, 1.0, 0.0), (0.0, 1.0, 0.0))).reshape(3, 3)
    assert np.all(np.isfinite(r))
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(r[:, 2], [0.0, 1.0, 0.0], atol=1e-12)


def test_mass_update_ignores_a_non_finite_rate():
    from companion.load_control import LoadConst, mass_update as mu

    c = LoadConst(0.42, 0.75, 9.81, 0.5, 0.9, 0.125, 3.0, 0.02, 0.5, 0.0, 1.0)
    assert mu(0.05, float("nan"), 0.004, c) == 0.05
    assert mu(0.05, float("inf"), 0.004, c) == 0.05
