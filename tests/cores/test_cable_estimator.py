"""The cable/load state estimator (companion/cable_estimator.py, docs/estimator.md): oracles
against the simulator's truth, latency compensation, covariance, bad input, the issue's replay
targets, and the compiled path against the interpreted one."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from pydantic import ValidationError

from companion import cable_estimator as ce
from companion.estimator_eval import replay
from companion.estimator_params import CableEstimatorParams, est_const
from longline.base import vec as v
from longline.tools.estimator_replay import (
    FIX_LATENCY_S,
    FIX_STD_M,
    const_for,
    evaluate,
    trajectory,
)

L_M = 0.75


def _const(**over) -> ce.EstConst:
    return est_const(CableEstimatorParams(**over), L_M, 0.42, 9.81, 250.0)


def _hover_input(p_q=(0.0, 0.0, L_M)) -> ce.QuadInput:
    return ce.QuadInput(p_q, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), 0.505 * 9.81, (0.0, 0.0, 9.81), 0.085)


def _p(st) -> np.ndarray:
    return st.hist[st.head, ce.H_P:ce.H_P + ce.NX * ce.NX].reshape(ce.NX, ce.NX)


def test_perfect_fast_fixes_track_the_truth():
    """Oracle: fixes at the control rate, on time and nearly exact → the estimate is the truth."""
    tr, dt, ratio, m = trajectory("paper-mass.yaml")
    c = const_for(m, ratio, dt, load_fix={"position_noise_std_m": 1e-4, "latency_s": 0.0})
    r = replay(tr, c, ratio, 250.0, 0.0, 1e-4, seed=2)
    assert r["angle_rmse_deg"] < 0.05
    assert r["load_vel_rmse_m_s"] < 0.005
    assert r["load_pos_rmse_m"] < 2e-4
    assert r["n_rejected"] < 0.005 * r["n_accepted"]  # the gate rejects ~0.2 % of good fixes


@pytest.mark.parametrize("name", ["paper-mass.yaml", "paper-mass-realistic.yaml"])
def test_replay_meets_the_issue_targets(name):
    """10 Hz fixes, 50 ms late, 2 cm noise: cable angle RMSE ≤ 1°, load velocity RMSE ≤ 0.05 m/s."""
    r = evaluate(name)
    assert r["angle_rmse_deg"] <= 1.0, r["angle_rmse_deg"]
    assert r["load_vel_rmse_m_s"] <= 0.05, r["load_vel_rmse_m_s"]
    assert r["load_pos_rmse_m"] < FIX_STD_M  # it filters: better than one fix
    assert r["healthy_fraction"] > 0.95


def test_latency_compensation_beats_none():
    """5 mm fixes (with 2 cm the smoothing dominates and 50 ms hardly matter: docs/estimator.md).
    The 6-state filter, whose model is exact on the paper plant: the load-acceleration state of
    the default filter takes up part of an uncompensated delay as a bias, which hides the effect.
    At 50 ms the uncompensated angle and position errors are 1.6 x the compensated ones (0.39
    against 0.24 deg); with the tighter gate of before session 15 (NIS 5) the gate also threw away
    63 of its late fixes and the ratio looked like 3 x. At 100 ms compensation wins 5-9 x."""
    tr, dt, ratio, m = trajectory("paper-mass.yaml")
    fix = {"position_noise_std_m": 0.005}
    for lat, factor in ((FIX_LATENCY_S, 0.7), (0.1, 0.25)):
        on = replay(tr, const_for(m, ratio, dt, load_fix=fix, load_drag=False), ratio, 10.0, lat, 0.005, seed=1)
        off = replay(tr, const_for(m, ratio, dt, load_fix=fix, compensate_latency=False, load_drag=False),
                     ratio, 10.0, lat, 0.005, seed=1)
        for key in ("angle_rmse_deg", "load_vel_rmse_m_s", "cable_rate_rmse_rad_s", "load_pos_rmse_m"):
            assert on[key] < factor * off[key], (lat, key, on[key], off[key])


def _steady_drag_run(c, theta_rad, t_end_s=20.0):
    """A hovering quad whose 0.05 kg load hangs at ``theta`` from the vertical in a steady wind
    (its drag at rest, ``(ρ C_d A / 2m) W²``, balances the weight's share): fixes at 10 Hz, 50 ms
    late, 5 mm noise. Returns the last output, the true cable direction, the wind speed and the state."""
    rng = np.random.default_rng(3)
    m_l = 0.05
    kd = 0.5 * 1.225 * 0.01 / m_l  # the estimator's defaults (air density, C_d A)
    wind = math.sqrt(9.81 * math.tan(theta_rad) / kd)
    q_true = (math.sin(theta_rad), 0.0, math.cos(theta_rad))
    p_q = (0.0, 0.0, 2.0)
    p_l = v.axpy(-L_M, q_true, p_q)
    inp = ce.QuadInput(p_q, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), 5.0, (0.0, 0.0, 9.81), m_l)
    st = ce.est_init(c, 0.0, inp, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    t, k = 0.0, 0
    while t < t_end_s:
        k += 1
        t = k * 0.004
        st = ce.est_predict(st, t, inp, c)
        if k % 25 == 0:
            fix = ce.LoadFix(tuple(float(x) for x in np.add(p_l, rng.normal(0.0, 0.005, 3))), (0.0, 0.0, 0.0), False)
            st = ce.est_update_load_fix(st, t - 0.05, fix, c)
    return ce.est_output(st, t, c), q_true, wind, st


def test_the_drag_model_carries_a_steady_wind():
    """A 0.05 kg load held 20° off the vertical by a steady wind: eq (12) alone swings it back
    towards the vertical between fixes; with the load's drag in the model and the wind in the
    state (docs/estimator.md) the cable angle, the load velocity and the load acceleration (0: at
    rest; eq 11 alone reads the drag as g sin θ cos θ sideways) are right, and the wind is found."""
    fix = {"position_noise_std_m": 0.005}
    errs = {}
    for on in (False, True):
        o, q_true, wind, st = _steady_drag_run(_const(load_fix=fix, load_drag=on), math.radians(20.0))
        errs[on] = (math.degrees(math.acos(min(1.0, v.dot(o.q, q_true)))), v.norm(o.v_l),
                    math.hypot(o.a_l[0], o.a_l[1]), st.hist[st.head, ce.H_X + 6], wind)
    ang_on, vel_on, acc_on, w_on, wind = errs[True]
    ang_off, _vel_off, acc_off, _w, _ = errs[False]
    assert ang_on < 0.5 and vel_on < 0.02 and acc_on < 0.2 and abs(w_on + wind) < 0.1 * wind, errs  # the load trails to -x: the wind blows to -x
    assert acc_off > 2.0 and ang_off > 2.0 * ang_on, errs


def test_a_refused_fix_on_the_ground_re_initialises_the_filter():
    """Session 18 (docs/estimator.md, "Slack and near-zero tension"): over a resting load the
    taut-cable model can swing away from the fixes (in LT the quad hovers 0.735 m over it on a
    0.75 m cable). A fix on the ground that the gate refuses then re-initialises the filter from
    its geometry at once; without a ground (or off it) it is refused, as before."""
    for ground, snaps in ((0.0, True), (-math.inf, False)):
        c = est_const(CableEstimatorParams(), L_M, 0.42, 9.81, 250.0, ground)
        inp = _hover_input()
        st = ce.est_init(c, 0.0, inp, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
        rest = ce.LoadFix((0.0, 0.0, 0.005), (0.0, 0.0, 0.0), True)
        t = 0.0
        for k in range(1, 500):  # converge on the load below the quad
            t = k * 0.004
            st = ce.est_predict(st, t, inp, c)
            if k % 25 == 0:
                st = ce.est_update_load_fix(st, t, rest, c)
        assert st.n_rej == 0
        # the quad 0.3 m aside, 0.735 m from the load (taut by the geometry): the model carries
        # the load along with it
        moved = _hover_input((0.3, 0.0, 0.005 + math.sqrt(0.735 ** 2 - 0.3 ** 2)))
        st = ce.est_predict(st, t + 0.004, moved, c)
        n_acc, n_bad = st.n_acc, st.n_bad
        st = ce.est_update_load_fix(st, t + 0.004, rest, c)
        out = ce.est_output(st, t + 0.004, c)
        err = float(np.linalg.norm(np.subtract(out.p_l, rest.p_l)))
        if snaps:
            assert st.n_acc == n_acc + 1 and err < 0.02 and st.mode == ce.TAUT
        else:
            assert st.n_bad == n_bad + 1 and err > 0.25
    high = est_const(CableEstimatorParams(), L_M, 0.42, 9.81, 250.0, -1.0)  # the load 1 m above it
    st = ce.est_init(high, 0.0, _hover_input(), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    for k in range(1, 500):
        st = ce.est_predict(st, k * 0.004, _hover_input(), high)
        if k % 25 == 0:
            st = ce.est_update_load_fix(st, k * 0.004, ce.LoadFix((0.0, 0.0, 0.005), (0.0, 0.0, 0.0), True), high)
    st = ce.est_predict(st, 2.0, _hover_input((0.3, 0.0, 0.005 + math.sqrt(0.735 ** 2 - 0.3 ** 2))), high)
    n_bad = st.n_bad
    st = ce.est_update_load_fix(st, 2.0, ce.LoadFix((0.0, 0.0, 0.005), (0.0, 0.0, 0.0), True), high)
    assert st.n_bad == n_bad + 1  # in the air a far fix is still an outlier


def test_garbage_and_outliers_are_rejected_and_covariance_stays_positive_definite():
    c = _const()
    inp = _hover_input()
    st = ce.est_init(c, 0.0, inp, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    rng = np.random.default_rng(5)
    t = 0.0
    good = ce.LoadFix((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), False)
    a = math.radians(40.0)  # taut geometry, 40° off: an outlier, not a slack cable
    outlier = ce.LoadFix((-L_M * math.sin(a), 0.0, L_M - L_M * math.cos(a)), (0.0, 0.0, 0.0), False)
    bad = [ce.LoadFix((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0), False),
           ce.LoadFix((0.0, math.inf, 0.0), (0.0, 0.0, 0.0), False),
           ce.LoadFix((0.0, 0.0, 0.0), (math.nan, 0.0, 0.0), True)]
    for k in range(1, 2000):
        t = k * 0.004
        st = ce.est_predict(st, t, inp, c)
        if k % 25 == 0:
            fx = ce.LoadFix(tuple(rng.normal(0.0, 0.02, 3)), (0.0, 0.0, 0.0), False)
            st = ce.est_update_load_fix(st, t - 0.05, fx, c)
        if k % 97 == 0:
            n0 = st.n_bad
            x0 = st.hist[st.head, ce.H_X:ce.H_X + 6].copy()
            st = ce.est_update_load_fix(st, t - 0.03, bad[(k // 97) % 3], c)
            assert st.n_bad == n0 + 1
            assert np.array_equal(st.hist[st.head, ce.H_X:ce.H_X + 6], x0)
        if k % 131 == 0:
            n0 = st.n_bad
            st = ce.est_update_load_fix(st, t - 0.02, outlier, c)
            assert st.n_bad == n0 + 1 and st.mode == ce.TAUT
        if k % 149 == 0:
            n0 = st.n_bad
            st = ce.est_update_load_fix(st, t - 1.0, good, c)  # older than the history
            assert st.n_bad == n0 + 1
        P = _p(st)
        assert np.all(np.isfinite(P)) and np.allclose(P, P.T, atol=1e-15)
        assert np.min(np.linalg.eigvalsh(P)) > 0.0
    o = ce.est_output(st, t, c)
    assert math.degrees(math.acos(min(1.0, o.q[2]))) < 1.0
    assert o.health & ce.UNCERTAIN == 0
    # garbage quad input: the previous one is held, nothing turns NaN
    nan_inp = ce.QuadInput((math.nan,) * 3, (0.0, math.inf, 0.0), (1.0, 0.0, 0.0, 0.0), math.nan,
                           (math.nan, 0.0, 0.0), math.nan)
    st = ce.est_predict(st, t + 0.004, nan_inp, c)
    o = ce.est_output(st, t + 0.004, c)
    assert all(math.isfinite(x) for x in (*o.q, *o.w_c, *o.p_l, *o.v_l, *o.a_l))
    st = ce.est_update_cable_dir(st, t, (math.nan, 0.0, 1.0), c)
    st = ce.est_update_tension(st, t, math.nan, c)
    assert st.n_bad >= 2


def test_slack_cable_is_survived_and_left():
    """Fixes 0.3 m below the quad (slack) → SLACK (covariance inflated, output finite); taut
    fixes again → TAUT and converged."""
    c = _const()
    inp = _hover_input()
    st = ce.est_init(c, 0.0, inp, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    for k in range(1, 500):
        t = k * 0.004
        st = ce.est_predict(st, t, inp, c)
        if k % 25 == 0:
            st = ce.est_update_load_fix(st, t - 0.05, ce.LoadFix((0.1, 0.0, L_M - 0.3), (0.0, 0.0, 0.0), False), c)
    assert st.mode == ce.SLACK
    o = ce.est_output(st, t, c)
    assert o.health & ce.SLACK_BIT and all(math.isfinite(x) for x in (*o.q, *o.p_l, *o.a_l))
    assert np.min(np.linalg.eigvalsh(_p(st))) > 0.0
    st = ce.est_update_tension(st, t, 0.0, c)
    assert st.mode == ce.SLACK
    for k in range(500, 1000):
        t = k * 0.004
        st = ce.est_predict(st, t, inp, c)
        if k % 25 == 0:
            st = ce.est_update_load_fix(st, t - 0.05, ce.LoadFix((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), False), c)
    o = ce.est_output(st, t, c)
    assert st.mode == ce.TAUT and o.health == 0
    assert math.degrees(math.acos(min(1.0, o.q[2]))) < 1.0


def test_parameters_are_validated():
    with pytest.raises(ValidationError, match="max_latency_s"):
        CableEstimatorParams(load_fix={"latency_s": 0.2})
    with pytest.raises(ValidationError):
        CableEstimatorParams(accel_noise_m_s2=-1.0)
    with pytest.raises(ValidationError):
        CableEstimatorParams(input_source="gps")
    c = _const(max_latency_s=0.1)
    assert c.n_hist * 0.004 > 0.1


def _synthetic_run(n: int = 600) -> np.ndarray:
    """A deterministic swing with every kind of observation (late, garbage, slack, tension)."""
    c = _const(load_fix={"velocity": True}, cable_dir={"enabled": True}, tension={"enabled": True})
    rng = np.random.default_rng(11)
    st = ce.est_init(c, 0.0, _hover_input(), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    rows = []
    for k in range(1, n):
        t = k * 0.004
        s = (0.8 * math.sin(2.0 * t), 0.3 * math.cos(3.0 * t), 9.81)
        inp = ce.QuadInput((0.1 * t, 0.0, L_M), (0.1, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), 5.0, s, 0.085)
        st = ce.est_predict(st, t, inp, c)
        if k % 25 == 0:
            p = tuple(float(x) for x in rng.normal(0.0, 0.02, 3))
            vel = tuple(float(x) for x in rng.normal(0.0, 0.05, 3))
            if k % 200 == 0:
                p = (math.nan, 0.0, 0.0)
            if 300 <= k < 350:
                p = (0.1 * t, 0.0, 0.3)  # slack
            st = ce.est_update_load_fix(st, t - 0.05, ce.LoadFix(p, vel, True), c)
        if k % 10 == 0:
            st = ce.est_update_cable_dir(st, t - 0.01, (0.01, -0.01, 1.0), c)
        if k % 50 == 0:
            st = ce.est_update_tension(st, t - 0.01, 0.8, c)
        o = ce.est_output(st, t, c)
        rows.append([*o.q, *o.w_c, *o.p_l, *o.v_l, *o.a_l, o.health, o.nis if math.isfinite(o.nis) else -1.0,
                     o.angle_std_rad, st.mode, st.n_acc, st.n_bad])
    return np.array(rows)


def test_compiled_estimator_matches_the_interpreted_one(tmp_path):
    fast = _synthetic_run()
    path = tmp_path / "slow.npy"
    code = textwrap.dedent(f"""
        import numpy as np
        from longline.base.jit import JIT_ENABLED
        assert not JIT_ENABLED
        from tests.cores.test_cable_estimator import _synthetic_run
        np.save({str(path)!r}, _synthetic_run())
    """)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # the repository
    subprocess.run([sys.executable, "-c", code], env=env, check=True, cwd=root, timeout=300)
    slow = np.load(path)
    assert fast.shape == slow.shape
    assert np.all(np.isfinite(fast))
    scale = np.maximum(1.0, np.abs(slow))
    assert np.max(np.abs(fast - slow) / scale) < 1e-9
