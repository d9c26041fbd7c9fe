"""``sitl_plant.dynamics`` against conservation laws, the paper's implicit equations, the tension
and the linearised swing.

Oracles:

1. constant thrust does work ``u·Δp_q`` and nothing else does work, so ``E - u·p_q`` is a
   constant of motion (``E`` of eqs (3)-(4)); with ``τ = 0`` the body's rotational energy and
   its world-frame angular momentum ``R J ω`` are constants as well;
2. the paper's eqs (5), (6), (7) in their *implicit* form, solved for ``p̈_l`` and ``ω̇_c`` as
   one coupled 6x6 linear system with ``numpy.linalg.solve`` (``R`` integrated as a 3x3 matrix,
   eq (2), not as a quaternion) and integrated by scipy's DOP853 at tight tolerances;
3. the tension ``T = m_l q·(p̈_l + g e3)``, ``m_l g`` at a static hover;
4. the linearised swing under fixed thrust ``u = m_T g e3``.

Derivation of 4. The centre of mass does not accelerate (``u = m_T g e3`` balances the weight),
so the quad and the load swing about it. For ``q = (sin θ, 0, cos θ)``, ``a = p̈_l + g e3`` is
``(q·u + m_q l θ̇²)/m_T q ≈ g q`` to first order, so the load's horizontal acceleration is
``g θ``. The load sits ``(m_q/m_T) l`` from the centre of mass on the far side of the quad:
``x_l = x_cm - (m_q/m_T) l sin θ``, hence ``-(m_q/m_T) l θ̈ = g θ`` and
``ω² = g m_T / (m_q l)``. Equivalently from eq (12): ``ω̇_c = q × u/(m_q l)``, whose horizontal
part gives ``q̈ ≈ -(m_T g/(m_q l)) q⊥``. (A pendulum from a fixed pivot would give ``g/l``;
the test uses two load masses to tell them apart.)
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from longline.base import vec as v
from sitl_plant import dynamics as D
from sitl_plant.params import VehicleParams, plant_const

C = plant_const(VehicleParams())
M_L = VehicleParams().load_mass_kg
G = C.g
E3 = np.array([0.0, 0.0, 1.0])
JD = np.array([C.jx, C.jy, C.jz])


# Test-local loops are compiled without the on-disk cache: numba's cache is keyed on the source
# file of the cached function only, so a cached loop would keep running the *old* product code
# it inlined after sitl_plant/longline/companion change. (Honours NUMBA_DISABLE_JIT.)
_njit = numba.njit(cache=False)


def S(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def tup(a):
    return tuple(float(x) for x in a)


def np_qmat(qt):
    w, vv = qt[0], np.asarray(qt[1:])
    return np.eye(3) + 2.0 * w * S(vv) + 2.0 * S(vv) @ S(vv)


def tilted(theta, phi):
    return np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi),
                     math.cos(theta)])


def make_state(p_l, v_l, q, w_c, quat, w_q):
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q)
    w_c = np.asarray(w_c, dtype=float)
    w_c = w_c - np.dot(w_c, q) * q  # ω_c ⊥ q
    quat = np.asarray(quat, dtype=float)
    quat = quat / np.linalg.norm(quat)
    return D.PlantState(tup(p_l), tup(v_l), tup(q), tup(w_c), tup(quat), tup(w_q))


@_njit
def _fly(s, f, tau, m_l, dt, c, n, every):
    """``n`` RK4 steps; one row (p_l, v_l, q, w_c, quat, w_q) every ``every`` steps."""
    out = np.empty((n // every + 1, 19))
    j = 0
    for k in range(n + 1):
        if k > 0:
            s = D.rk4_step(s, f, tau, m_l, dt, c)
        if k % every == 0:
            row = (s.p_l[0], s.p_l[1], s.p_l[2], s.v_l[0], s.v_l[1], s.v_l[2],
                   s.q[0], s.q[1], s.q[2], s.w_c[0], s.w_c[1], s.w_c[2],
                   s.quat[0], s.quat[1], s.quat[2], s.quat[3], s.w_q[0], s.w_q[1], s.w_q[2])
            for i in range(19):
                out[j, i] = row[i]
            j += 1
    return out


def row_state(r):
    return D.PlantState(tup(r[0:3]), tup(r[3:6]), tup(r[6:9]), tup(r[9:12]), tup(r[12:16]),
                        tup(r[16:19]))


def check_manifold(rows):
    qn = np.linalg.norm(rows[:, 6:9], axis=1)
    assert np.max(np.abs(qn - 1.0)) < 1e-9
    assert np.max(np.abs(np.einsum("ij,ij->i", rows[:, 6:9], rows[:, 9:12]))) < 1e-9  # q·ω_c
    worst = 0.0
    for r in rows[:: max(1, len(rows) // 400)]:
        rm = np.asarray(v.quat_to_mat(tup(r[12:16]))).reshape(3, 3)
        worst = max(worst, np.max(np.abs(rm.T @ rm - np.eye(3))))
    assert worst < 1e-9


# -- 1. conservation ------------------------------------------------------------------------


def test_energy_minus_thrust_work_is_conserved_for_a_swinging_cable():
    m_t = M_L + C.m_q
    f = m_t * G
    s0 = make_state((1.0, -2.0, 3.0), (0.3, -0.2, 0.5), tilted(math.radians(30), 0.7),
                    (0.8, -1.5, 0.4), (1, 0, 0, 0), (0, 0, 0))
    dt, n = 1e-3, 20_000
    rows = _fly(s0, f, (0.0, 0.0, 0.0), M_L, dt, C, n, 10)
    u = np.array([0.0, 0.0, f])  # level body, no torque, no body rate: u is constant
    inv = np.array([D.energy(row_state(r), M_L, C) - u @ np.asarray(D.quad_position(row_state(r), C))
                    for r in rows])
    drift = np.max(np.abs(inv - inv[0])) / (m_t * G * C.l)
    assert drift < 1e-6
    # the motion is not trivial: the cable swings through tens of degrees, the energy moves
    # between kinetic and potential
    assert np.ptp(np.degrees(np.arccos(np.clip(rows[:, 8], -1, 1)))) > 20.0
    ekin = np.array([D.energy(row_state(r), M_L, C) for r in rows])
    assert np.ptp(ekin) > 1e3 * drift * m_t * G * C.l
    assert np.max(np.abs(rows[:, 12] - 1.0)) == 0.0  # attitude untouched
    check_manifold(rows)


def test_free_tumbling_body_conserves_energy_and_angular_momentum():
    s0 = make_state((0.0, 0.0, 10.0), (0.5, 0.0, 2.0), tilted(math.radians(50), -1.0),
                    (2.0, 1.0, -0.5), (0.9, 0.1, -0.3, 0.2), (2.0, -3.0, 1.5))
    rows = _fly(s0, 0.0, (0.0, 0.0, 0.0), M_L, 1e-3, C, 20_000, 10)
    w = rows[:, 16:19]
    e_rot = 0.5 * np.sum(JD * w * w, axis=1)
    h = np.array([np.asarray(v.quat_to_mat(tup(r[12:16]))).reshape(3, 3) @ (JD * r[16:19])
                  for r in rows])
    assert np.max(np.abs(e_rot - e_rot[0])) / e_rot[0] < 1e-10
    assert np.max(np.linalg.norm(h - h[0], axis=1)) / np.linalg.norm(h[0]) < 1e-10
    # body-frame rate really tumbles (not a trivial spin about a principal axis)
    assert np.min(np.linalg.norm(w - w[0], axis=1)[len(w) // 2:]) < np.ptp(w[:, 0])
    assert np.ptp(w[:, 0]) > 0.5
    # u = 0: total energy is conserved on its own
    e = np.array([D.energy(row_state(r), M_L, C) for r in rows])
    assert np.max(np.abs(e - e[0])) / ((M_L + C.m_q) * G * C.l) < 1e-9
    check_manifold(rows)


# -- 2. the paper's implicit equations as an independent oracle -----------------------------


def implicit_accels(q, w_c, u, m_l):
    """Solve eqs (5) and (6) together for (p̈_l, ω̇_c).

    (5): m_T p̈_l - m_q l S(q) ω̇_c           = u - m_T g e3 + m_q l |ω_c|² q
    (6): m_q S(q) p̈_l + m_q l ω̇_c           = S(q) (u - m_q g e3)
    """
    m_q, l = C.m_q, C.l
    m_t = m_l + m_q
    sq = S(q)
    a = np.zeros((6, 6))
    a[:3, :3] = m_t * np.eye(3)
    a[:3, 3:] = -m_q * l * sq
    a[3:, :3] = m_q * sq
    a[3:, 3:] = m_q * l * np.eye(3)
    b = np.concatenate([u - m_t * G * E3 + m_q * l * np.dot(w_c, w_c) * q,
                        sq @ (u - m_q * G * E3)])
    x = np.linalg.solve(a, b)
    return x[:3], x[3:]


def oracle_rhs(f, tau, m_l):
    tau = np.asarray(tau)

    def rhs(_t, y):
        q, w_c, r, w = y[6:9], y[9:12], y[12:21].reshape(3, 3), y[21:24]
        u = f * r[:, 2]
        pdd, dwc = implicit_accels(q, w_c, u, m_l)
        dr = r @ S(w)  # eq (2)
        dw = (tau - np.cross(w, JD * w)) / JD  # eq (7)
        return np.concatenate([y[3:6], pdd, S(w_c) @ q, dwc, dr.ravel(), dw])

    return rhs


def test_implicit_equations_agree_with_the_documented_explicit_form():
    rng = np.random.default_rng(5)
    for _ in range(200):
        q = rng.normal(size=3)
        q /= np.linalg.norm(q)
        w_c = rng.normal(size=3) * 2
        w_c -= np.dot(w_c, q) * q
        u = rng.normal(size=3) * 5
        m_l = rng.uniform(0.01, 2.0)
        pdd, dwc = implicit_accels(q, w_c, u, m_l)
        m_t = m_l + C.m_q
        # m_T (p̈_l + g e3) = (q·u + m_q l |ω_c|²) q,  ω̇_c = q × u / (m_q l)
        a = (np.dot(q, u) + C.m_q * C.l * np.dot(w_c, w_c)) / m_t * q
        assert np.allclose(pdd + G * E3, a, rtol=0, atol=1e-12)
        assert np.allclose(dwc, np.cross(q, u) / (C.m_q * C.l), rtol=0, atol=1e-12)
        # and the product's derivative() with a random attitude giving this u
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        b3 = np_qmat(quat)[:, 2]
        f = float(rng.uniform(-10, 10))
        w_q = rng.normal(size=3)
        tau = rng.normal(size=3) * 1e-3
        s = make_state(rng.normal(size=3), rng.normal(size=3), q, w_c, quat, w_q)
        d = D.derivative(s, f, tup(tau), m_l, C)
        pdd, dwc = implicit_accels(np.asarray(s.q), np.asarray(s.w_c), f * b3, m_l)
        assert np.allclose(d.v_l, pdd, rtol=0, atol=1e-11)
        assert np.allclose(d.w_c, dwc, rtol=0, atol=1e-11)
        assert np.allclose(d.q, np.cross(s.w_c, s.q), rtol=0, atol=1e-14)
        assert np.allclose(d.p_l, s.v_l, rtol=0, atol=0)
        assert np.allclose(d.w_q, (tau - np.cross(w_q, JD * w_q)) / JD, rtol=0, atol=1e-10)


def test_rk4_matches_the_implicit_equations_integrated_by_dop853():
    m_l = M_L
    f = 1.03 * (m_l + C.m_q) * G
    tau = (2e-5, -1.5e-5, 1e-5)
    quat0 = np.array([math.cos(0.05), math.sin(0.05) * 0.6, math.sin(0.05) * 0.8, 0.0])
    s0 = make_state((0.2, -0.4, 1.0), (0.1, 0.3, -0.2), tilted(math.radians(20), 2.0),
                    (0.5, 0.9, -0.3), quat0, (0.1, -0.2, 0.3))
    dt, t_end, every = 1e-3, 5.0, 100
    rows = _fly(s0, f, tau, m_l, dt, C, int(round(t_end / dt)), every)
    y0 = np.concatenate([s0.p_l, s0.v_l, s0.q, s0.w_c, np_qmat(quat0).ravel(), s0.w_q])
    t_eval = np.arange(len(rows)) * every * dt
    sol = solve_ivp(oracle_rhs(f, tau, m_l), (0.0, t_end), y0, method="DOP853", rtol=1e-11,
                    atol=1e-12, t_eval=t_eval)
    assert sol.success
    y = sol.y.T
    assert y.shape[0] == rows.shape[0]
    # the trajectory is not trivial: the body tilts, the load moves sideways, the cable swings
    assert np.linalg.norm(y[-1, 0:2] - y[0, 0:2]) > 0.2
    assert np.ptp(y[:, 8]) > 0.02
    err = {
        "p_l": np.max(np.abs(rows[:, 0:3] - y[:, 0:3])),
        "v_l": np.max(np.abs(rows[:, 3:6] - y[:, 3:6])),
        "q": np.max(np.abs(rows[:, 6:9] - y[:, 6:9])),
        "w_c": np.max(np.abs(rows[:, 9:12] - y[:, 9:12])),
        "w_q": np.max(np.abs(rows[:, 16:19] - y[:, 21:24])),
        "R": max(np.max(np.abs(np.asarray(v.quat_to_mat(tup(r[12:16]))) - yy[12:21]))
                 for r, yy in zip(rows, y)),
    }
    assert max(err.values()) < 1e-8, err


# -- 3. tension -----------------------------------------------------------------------------


def test_tension_is_m_l_q_dot_a():
    rng = np.random.default_rng(11)
    for _ in range(200):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        m_l = float(rng.uniform(0.01, 2.0))
        f = float(rng.uniform(0, 15))
        s = make_state(rng.normal(size=3), rng.normal(size=3), rng.normal(size=3),
                       rng.normal(size=3) * 3, quat, rng.normal(size=3))
        d = D.derivative(s, f, (0.0, 0.0, 0.0), m_l, C)
        q = np.asarray(s.q)
        t = D.tension(s, f, m_l, C)
        assert t == pytest.approx(m_l * np.dot(q, np.asarray(d.v_l) + G * E3), rel=1e-12, abs=1e-12)
        pdd, _ = implicit_accels(q, np.asarray(s.w_c), f * np_qmat(quat)[:, 2], m_l)
        assert t == pytest.approx(m_l * np.dot(q, pdd + G * E3), rel=1e-10, abs=1e-10)
        # the load's only force besides gravity is the tension along q: m_l (p̈_l + g e3) = T q
        assert np.allclose(m_l * (np.asarray(d.v_l) + G * E3), t * q, rtol=0, atol=1e-11)


@pytest.mark.parametrize("m_l", [0.085, 0.5])
def test_static_hover_is_an_equilibrium_with_tension_equal_to_the_weight(m_l):
    f = (m_l + C.m_q) * G
    s = make_state((1.0, 2.0, 3.0), (0, 0, 0), (0, 0, 1), (0, 0, 0), (1, 0, 0, 0), (0, 0, 0))
    assert D.tension(s, f, m_l, C) == pytest.approx(m_l * G, rel=1e-14)
    d = D.derivative(s, f, (0.0, 0.0, 0.0), m_l, C)
    for field in d:
        assert np.max(np.abs(field)) < 1e-14
    rows = _fly(s, f, (0.0, 0.0, 0.0), m_l, 1e-3, C, 2000, 100)
    assert np.max(np.abs(rows - rows[0])) < 1e-12


# -- 4. linearised swing --------------------------------------------------------------------


@pytest.mark.parametrize("m_l", [0.085, 0.4])
def test_small_swing_period_under_fixed_thrust(m_l):
    m_t = m_l + C.m_q
    omega = math.sqrt(G * m_t / (C.m_q * C.l))
    period = 2 * math.pi / omega
    theta0 = 0.01
    s0 = make_state((0, 0, 1.0), (0, 0, 0), tilted(theta0, 0.3), (0, 0, 0), (1, 0, 0, 0), (0, 0, 0))
    dt = 1e-3
    n = int(10.5 * period / dt)
    rows = _fly(s0, m_t * G, (0.0, 0.0, 0.0), m_l, dt, C, n, 1)
    x = rows[:, 6]  # q_x = sin θ cos φ: a planar swing through zero
    t = np.arange(len(x)) * dt
    k = np.nonzero(np.sign(x[:-1]) != np.sign(x[1:]))[0]
    tz = t[k] - x[k] * dt / (x[k + 1] - x[k])  # linear interpolation of the crossings
    assert len(tz) >= 20
    measured = 2 * (tz[-1] - tz[0]) / (len(tz) - 1)
    # the amplitude correction is θ0²/16 ≈ 6e-6 (as for a pendulum); 1e-4 leaves room for it
    assert measured == pytest.approx(period, rel=1e-4)
    # a fixed-pivot pendulum (2π √(l/g)) is ruled out
    assert abs(measured - 2 * math.pi * math.sqrt(C.l / G)) / period > 0.05
    # the centre of mass stays put: the quad and the load swing about it
    cm = (m_l * rows[:, 0:3] + C.m_q * (rows[:, 0:3] + C.l * rows[:, 6:9])) / m_t
    assert np.max(np.abs(cm - cm[0])) < 1e-9
