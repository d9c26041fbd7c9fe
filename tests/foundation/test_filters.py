"""``longline.base.filters``: the filtered finite differences against exact and analytic answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from longline.base import filters as F

SET = settings(max_examples=150, deadline=None)


def np_qmul(a, b):
    w, x, y, z = a
    L = np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])
    return L @ np.asarray(b)


def qexp(w, h):
    """Unit quaternion of the rotation by the body rate ``w`` held for ``h`` seconds."""
    w = np.asarray(w, dtype=float)
    th = np.linalg.norm(w) * h
    if th == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(th / 2)], math.sin(th / 2) * w / np.linalg.norm(w)])


def tup(a):
    return tuple(float(x) for x in a)


def _unit(t):
    a = np.asarray(t, dtype=float)
    n = np.linalg.norm(a)
    assume(n > 1e-3)
    return a / n


fl = st.floats(-1.0, 1.0, allow_nan=False)
unit3 = st.tuples(fl, fl, fl).map(_unit)
quat4 = st.tuples(fl, fl, fl, fl).map(_unit)


# -- deriv3 ---------------------------------------------------------------------------------


@pytest.mark.parametrize("tau", [0.0, 0.004, 0.05])
@pytest.mark.parametrize("dt", [1e-3, 4e-3])
def test_deriv3_reproduces_a_ramps_slope_exactly_in_steady_state(tau, dt):
    x0 = np.array([1.5, -0.25, 3.0])
    vel = np.array([0.7, -2.0, 0.013])
    s = F.deriv3_init(tup(x0))
    n = int(40 * max(tau, dt) / dt) + 2  # (1 - α)^n < e^-40
    for k in range(1, n + 1):
        s = F.deriv3_step(s, tup(x0 + vel * (k * dt)), dt, tau)
    assert np.max(np.abs(np.asarray(s.d) - vel)) < 1e-10
    if tau == 0.0:
        # the raw difference: exact from the very first sample
        s1 = F.deriv3_step(F.deriv3_init(tup(x0)), tup(x0 + vel * dt), dt, 0.0)
        assert np.max(np.abs(np.asarray(s1.d) - vel)) < 1e-11
    else:
        # and not before: the filter has its first-order transient (1 - α) per step
        s1 = F.deriv3_step(F.deriv3_init(tup(x0)), tup(x0 + vel * dt), dt, tau)
        assert np.allclose(s1.d, vel * (1.0 - math.exp(-dt / tau)), rtol=1e-9, atol=0)


@pytest.mark.parametrize("tau,freq_hz", [(0.005, 2.0), (0.05, 1.0), (0.05, 5.0), (0.2, 0.5)])
def test_deriv3_follows_a_sine_derivative_with_the_first_order_lag(tau, freq_hz):
    """Steady state of s/(τs+1) on sin(Ωt): Ω/√(1+(Ωτ)²) cos(Ωt - atan(Ωτ)).

    The backward difference lags half a sample and the exact low-pass discretisation leads
    it by about as much, so the discrete filter matches the analytic response to second order:
    observed ≈ (Ω dt)(dt/τ)/12 of the amplitude; the tolerance is twice that plus (Ω dt)²/24.
    """
    dt = 1e-3
    om = 2 * math.pi * freq_hz
    amp = om / math.sqrt(1 + (om * tau) ** 2)
    lag = math.atan(om * tau)
    t_settle = 30 * tau
    n = int((t_settle + 3 / freq_hz) / dt)
    s = F.deriv3_init((0.0, 1.0, 0.0))
    ts = np.arange(1, n + 1) * dt
    d = np.empty((n, 3))
    for k, t in enumerate(ts):
        s = F.deriv3_step(s, (math.sin(om * t), math.cos(om * t), 2.0 * t), dt, tau)
        d[k] = s.d
    m = ts > t_settle
    ref_x = amp * np.cos(om * ts - lag)
    ref_y = -amp * np.sin(om * ts - lag)
    tol = (om * dt) * (dt / tau) / 6 + (om * dt) ** 2 / 24
    assert np.max(np.abs(d[m, 0] - ref_x[m])) / amp < tol
    assert np.max(np.abs(d[m, 1] - ref_y[m])) / amp < tol
    assert np.max(np.abs(d[m, 2] - 2.0)) < 1e-9
    # the lag is really there: the unfiltered derivative is far off
    assert np.max(np.abs(d[m, 0] - om * np.cos(om * ts[m]))) / om > 0.5 * (1 - math.cos(lag))


def test_deriv3_with_tau_zero_is_the_backward_difference():
    dt = 2e-3
    ts = np.arange(0, 200) * dt
    x = np.sin(3.0 * ts) + ts**2
    s = F.deriv3_init((float(x[0]), 0.0, 0.0))
    for k in range(1, len(ts)):
        s = F.deriv3_step(s, (float(x[k]), 0.0, 0.0), dt, 0.0)
        assert s.d[0] == pytest.approx((x[k] - x[k - 1]) / dt, rel=1e-12, abs=1e-12)


def test_lowpass_alpha():
    assert F.lowpass_alpha(1e-3, 0.0) == 1.0
    assert F.lowpass_alpha(1e-3, -1.0) == 1.0
    assert F.lowpass_alpha(1e-3, 0.02) == pytest.approx(1 - math.exp(-0.05), rel=1e-15)


# -- rotation rates -------------------------------------------------------------------------


@SET
@given(quat4, unit3, st.floats(0.0, math.pi - 1e-9), st.floats(1e-4, 1.0))
def test_quat_log_rate_recovers_a_constant_body_rate_exactly(q0, axis, angle, dt):
    w = axis * angle / dt
    q1 = np_qmul(q0, qexp(w, dt))
    for sgn in (1.0, -1.0):  # q and -q are the same rotation
        est = np.asarray(F.quat_log_rate(tup(q0), tup(sgn * q1), dt))
        assert np.max(np.abs(est - w)) <= 1e-11 * max(1.0, np.linalg.norm(w)), (est, w)


@pytest.mark.parametrize("angle", [0.0, 1e-14, 1e-9, 1e-4, 1.0, 3.0, math.pi - 1e-6, math.pi - 1e-8,
                                   math.pi - 1e-9])
def test_quat_log_rate_at_tiny_and_large_angles(angle):
    q0 = np.array([0.5, -0.5, 0.5, 0.5])
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    dt = 0.01
    w = axis * angle / dt
    est = np.asarray(F.quat_log_rate(tup(q0), tup(np_qmul(q0, qexp(w, dt))), dt))
    assert np.max(np.abs(est - w)) <= 1e-11 * max(1.0, np.linalg.norm(w))


@pytest.mark.parametrize("tau", [0.0, 0.02])
def test_rotrate_step_converges_to_a_constant_body_rate(tau):
    dt = 1e-3
    w = np.array([0.8, -2.5, 6.0])
    q = np.array([math.cos(0.4), 0.0, math.sin(0.4), 0.0])
    s = F.rotrate_init(tup(q))
    n = int(40 * max(tau, dt) / dt) + 2
    errs = []
    for _ in range(n):
        q = np_qmul(q, qexp(w, dt))
        q /= np.linalg.norm(q)
        s = F.rotrate_step(s, tup(q), dt, tau)
        errs.append(np.linalg.norm(np.asarray(s.w) - w))
    assert errs[-1] < 1e-9
    if tau > 0.0:
        # first-order approach: error after k steps is |w| (1 - α)^k
        a = 1.0 - math.exp(-dt / tau)
        k = int(tau / dt)
        assert errs[k - 1] == pytest.approx(np.linalg.norm(w) * (1 - a) ** k, rel=1e-6)
    else:
        assert errs[0] < 1e-9
