"""``sitl_plant.realistic`` (slack cable, ground contact, rotors, wind, drag, sensors) and
``longline.base.rng`` against conservation laws, contact rules and statistics.

Oracles: linear momentum through the jerk (the impulse and the tension are internal, so the
momentum changes only by the integral of thrust + gravity); restitution (the relative speed
along the cable after the jerk is ``-e`` times the one before); a load resting on the ground is
held exactly until ``T q_z > m_l g``; the paper's equations (``sitl_plant.dynamics.rk4_step``)
when every realistic effect is switched off; the mixer's allocation matrix; the exact first-order
step response; the stationary std-dev and correlation of a Gauss-Markov (Dryden) process; the
terminal velocity ``sqrt(2 m g / (rho CdA))``. The compiled and interpreted code are compared in
a child process with ``NUMBA_DISABLE_JIT=1``.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
import time

import numba
import numpy as np
import pytest

from longline.base import vec as v
from longline.base.rng import rng_init, rng_normal, rng_uniform
from sitl_plant import dynamics as D
from sitl_plant import realistic as R
from sitl_plant.params import (PlantConfig, RealismParams, SensorParams, VehicleParams, plant_const,
                               realism_const, sensor_const, sensors_on)

VP = VehicleParams()
RP = RealismParams(model="realistic")
C = realism_const(RP, VP)
M_L = 0.085
DT = 1e-3
ZERO = (0.0, 0.0, 0.0)
LEVEL = (1.0, 0.0, 0.0, 0.0)
_njit = numba.njit(cache=False)  # test-local loops: never a stale on-disk cache


def _state(p_q, p_l, v_q=ZERO, v_l=ZERO, rotor=0.0, taut=0.0, lg=0.0, qg=0.0, quat=LEVEL, w_q=ZERO):
    return R.RealState(p_q, v_q, quat, w_q, p_l, v_l, (rotor,) * 4, ZERO, rng_init(1), taut, lg, qg)


# --------------------------------------------------------------------------- rng

def test_rng_is_seeded_reproducible_and_uniform():
    a, b, c = rng_init(7), rng_init(7), rng_init(8)
    ua, ub, uc = [], [], []
    for _ in range(20000):
        a, x = rng_uniform(a)
        b, y = rng_uniform(b)
        c, z = rng_uniform(c)
        ua.append(x), ub.append(y), uc.append(z)
    assert ua == ub and ua != uc
    u = np.array(ua)
    assert 0.0 < u.min() and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.01 and abs(u.std() - math.sqrt(1 / 12)) < 0.01
    st, zs = rng_init(3), []
    for _ in range(20000):
        st, z = rng_normal(st)
        zs.append(z)
    assert abs(np.mean(zs)) < 0.03 and abs(np.std(zs) - 1.0) < 0.03
    for seed in (-5, 0, 2**40):  # any integer is a valid seed
        assert all(0 < x for x in rng_init(seed))


# --------------------------------------------------------------------------- actuators

def test_mixer_allocates_exactly_inside_the_limits():
    f, tau = 6.0, (0.02, -0.03, 0.01)
    rot = R.mixer(f, tau, C)
    f2, tau2 = R.rotor_wrench(rot, C)
    assert abs(f2 - f) < 1e-12 and max(abs(a - b) for a, b in zip(tau, tau2)) < 1e-12


@pytest.mark.parametrize("f, tau", [(6.0, (0.0, 0.0, 0.5)), (6.0, (0.3, 0.2, 0.5)), (13.0, (0.3, 0.0, 0.1)),
                                    (1.0, (0.2, -0.2, -0.3)), (20.0, (0.1, 0.1, 0.1)), (0.0, (0.1, 0.0, 0.0))])
def test_mixer_saturation_keeps_thrust_then_roll_pitch_and_drops_yaw_first(f, tau):
    rot = R.mixer(f, tau, C)
    assert all(C.f_min <= x <= C.f_max for x in rot)
    f2, tau2 = R.rotor_wrench(rot, C)
    feasible_f = min(4 * C.f_max, max(4 * C.f_min, f))
    assert abs(f2 - feasible_f) < 1e-9  # thrust kept whenever it is feasible
    # roll/pitch: same direction, scaled by alpha <= 1; yaw: scaled by beta <= alpha-independent
    rp, rp2 = np.array(tau[:2]), np.array(tau2[:2])
    if np.linalg.norm(rp2) > 1e-12:
        alpha = np.dot(rp2, rp) / np.dot(rp, rp)
        assert 0.0 < alpha <= 1.0 + 1e-12 and np.allclose(rp2, alpha * rp, atol=1e-12)
        beta = tau2[2] / tau[2]
        assert -1e-12 <= beta <= 1.0 + 1e-12
        if beta > 1e-9:  # yaw is only kept when roll/pitch are whole
            assert alpha > 1.0 - 1e-9
    elif f2 == feasible_f and 0 < feasible_f < 4 * C.f_max:
        assert np.linalg.norm(rp) < 1e-12 or abs(tau2[2]) < 1e-12


def test_a_large_yaw_command_is_given_up_before_roll():
    rot = R.mixer(6.0, (0.2, 0.0, 1.0), C)
    f2, tau2 = R.rotor_wrench(rot, C)
    assert abs(f2 - 6.0) < 1e-9 and abs(tau2[0] - 0.2) < 1e-12 and 0.0 <= tau2[2] < 1.0


def test_motor_lag_reaches_63_percent_after_one_time_constant():
    n = int(round(C.motor_tau_s / DT))
    rot = (0.0,) * 4
    for _ in range(n):
        rot = R.motor_lag(rot, (2.0,) * 4, DT, C)
    assert abs(rot[0] / 2.0 - (1.0 - math.exp(-1.0))) < 1e-12
    assert R.motor_lag((0.0,) * 4, (2.0,) * 4, DT, C._replace(motor_tau_s=0.0)) == (2.0,) * 4


# --------------------------------------------------------------------------- cable

def _drop(restitution: float, drag: bool):
    """Quad hovering (thrust m_q g), load released at rest 0.3 m below it: free fall, jerk."""
    c = C._replace(restitution=restitution, ground_z=-100.0)
    if not drag:
        c = c._replace(cda_q=0.0, cda_l=0.0)
    f = c.m_q * c.g
    s = _state((0.0, 0.0, 2.0), (0.0, 0.0, 1.7), rotor=f / 4)
    p0, imp, k, before = R.real_momentum(s, M_L, c), [0.0, 0.0, 0.0], 0, None
    while k < 1000:
        fe0 = R.real_external_force(s, M_L, c)
        n = R.real_step(s, f, ZERO, M_L, DT, c)
        fe1 = R.real_external_force(n, M_L, c)
        imp = [imp[i] + 0.5 * DT * (fe0[i] + fe1[i]) for i in range(3)]
        if before is None and n.taut + (1.0 if restitution > 0 and n.v_l[2] > s.v_l[2] + 1e-3 else 0.0) > 0.5:
            # relative speed along the (vertical) cable just before the impulse (no drag: the
            # quad hovers and the load gains g dt in the step)
            before = v.sub(s.v_q, s.v_l)[2] + c.g * DT
            after = v.sub(n.v_q, n.v_l)[2]
            k_jerk = k
        s = n
        k += 1
    return p0, R.real_momentum(s, M_L, c), imp, before, after, k_jerk, s, c


def test_drop_test_conserves_momentum_through_the_inelastic_jerk():
    p0, p1, imp, before, after, k_jerk, s, c = _drop(0.0, drag=False)
    assert 100 < k_jerk < 400  # the load fell 0.45 m (about 0.3 s) before the cable went taut
    assert before > 1.0  # it was stretching at ~3 m/s
    assert abs(after) < 1e-12  # restitution 0: no relative speed along the cable afterwards
    err = max(abs(p1[i] - p0[i] - imp[i]) for i in range(3))
    print(f"\ndrop test: momentum change {p1[2] - p0[2]:.9f} kg m/s, integral of external forces "
          f"{imp[2]:.9f} N s, error {err:.2e}")
    assert err < 1e-12
    assert abs(v.norm(v.sub(s.p_q, s.p_l)) - c.l) < 1e-12 and s.taut == 1.0


def test_drop_test_with_drag_momentum_follows_the_external_impulse():
    p0, p1, imp, *_ = _drop(0.0, drag=True)
    # the trapezoid rule of the test straddles the jump of the drag at the jerk (~0.05 N over half a
    # step: ~3e-5 N s); elsewhere it agrees with RK4's quadrature to O(dt^2)
    assert max(abs(p1[i] - p0[i] - imp[i]) for i in range(3)) < 1e-4


def test_restitution_reverses_the_relative_speed():
    _, _, _, before, after, *_ = _drop(0.5, drag=False)
    assert abs(after + 0.5 * before) < 1e-9


def test_cable_never_pushes_and_tension_is_never_negative():
    # quad diving faster than the load falls: the cable must go slack, not push
    s = _state((0.0, 0.0, 2.75), (0.0, 0.0, 2.0), taut=1.0, rotor=0.0)
    s = s._replace(v_q=(0.0, 0.0, -3.0))
    for _ in range(200):
        s = R.real_step(s, 0.0, ZERO, M_L, DT, C._replace(ground_z=-100.0))
        assert R.real_tension(s, M_L, C) >= 0.0
        assert v.norm(v.sub(s.p_q, s.p_l)) <= C.l + 1e-12
    assert s.taut == 0.0


# --------------------------------------------------------------------------- ground

def test_load_resting_on_the_ground_stays_until_the_tension_exceeds_its_weight():
    c = C._replace(cda_q=0.0, cda_l=0.0)
    s = _state((0.0, 0.0, c.l), (0.0, 0.0, 0.0), taut=1.0, lg=1.0, rotor=c.m_q * c.g / 4)
    f, k, lifted_at = c.m_q * c.g, 0, None
    while k < 4000:
        f += 0.5 * DT  # a slow thrust ramp: 0.5 N/s
        t_before = R.real_tension(s, M_L, c)
        s = R.real_step(s, f, ZERO, M_L, DT, c)
        if s.load_on_ground > 0.5:
            assert s.p_l == (0.0, 0.0, 0.0) and s.v_l == ZERO  # held exactly
            assert t_before <= M_L * c.g + 1e-9
        elif lifted_at is None:
            lifted_at = k
            t_lift = t_before
        k += 1
    assert lifted_at is not None and s.p_l[2] > 0.01 and s.load_on_ground == 0.0
    print(f"\nload lift-off at tension {t_lift:.6f} N (weight {M_L * c.g:.6f} N)")
    assert abs(t_lift - M_L * c.g) < 0.5 * DT + 1e-3  # within one step of the ramp and the lag


def test_landed_start_quad_lifts_with_a_slack_cable_then_the_load_follows():
    s = R.real_init_landed((1.0, 2.0, 0.0), M_L, C)
    assert s.quad_on_ground == s.load_on_ground == 1.0 and s.taut == 0.0
    assert v.norm(v.sub(s.p_q, s.p_l)) < C.l
    w = (C.m_q + M_L) * C.g
    seen = []
    for k in range(4000):
        s = R.real_step(s, 1.15 * w, ZERO, M_L, DT, C)
        state = (s.quad_on_ground, s.taut, s.load_on_ground)
        if not seen or seen[-1] != state:
            seen.append(state)
        assert s.p_l[2] >= 0.0 and s.p_q[2] - C.skid_h >= 0.0
    assert seen[0] == (1.0, 0.0, 1.0) or seen[0] == (0.0, 0.0, 1.0)
    assert (0.0, 0.0, 1.0) in seen  # airborne, slack, load on the ground
    assert seen[-1] == (0.0, 1.0, 0.0) and s.p_l[2] > 0.3  # finally carrying the load


def test_nothing_goes_below_the_ground_in_a_fall_from_height():
    quat = v.quat_normalize((0.9, 0.3, -0.2, 0.1))
    s = _state((0.3, 0.0, 5.0), (0.0, 0.2, 4.4), v_q=(1.0, -0.5, 2.0), quat=quat, w_q=(3.0, -2.0, 1.0))
    for _ in range(5000):
        s = R.real_step(s, 0.0, ZERO, M_L, DT, C)
        assert s.p_l[2] >= C.ground_z and s.p_q[2] - C.skid_h >= C.ground_z
        assert v.norm(v.sub(s.p_q, s.p_l)) <= C.l + 1e-9
    assert s.quad_on_ground == 1.0 and s.load_on_ground == 1.0
    assert s.v_q == ZERO and s.v_l == ZERO and s.w_q == ZERO
    assert abs(s.quat[1]) < 1e-12 and abs(s.quat[2]) < 1e-12  # landed level on its skids


def test_quad_touches_down_on_its_skids_and_rests():
    s = _state((0.0, 0.0, 0.5), (0.4, 0.0, 0.0), lg=1.0, rotor=0.25 * 0.9 * C.m_q * C.g)
    for _ in range(3000):
        s = R.real_step(s, 0.9 * C.m_q * C.g, ZERO, M_L, DT, C)
    assert s.quad_on_ground == 1.0 and s.p_q[2] == C.ground_z + C.skid_h and s.p_l == (0.4, 0.0, 0.0)


# --------------------------------------------------------------------------- paper equivalence

def test_with_realistic_effects_off_it_flies_the_paper_trajectory():
    pc = plant_const(VP)
    c = C._replace(motor_tau_s=0.0, cda_q=0.0, cda_l=0.0, ground_z=-1e4, f_min=-1e6, f_max=1e6)
    q0 = v.normalize((0.3, 0.1, 1.0))
    ps = D.PlantState((0.0, 0.0, 3.0), (0.5, 0.0, 0.2), q0, v.proj_perp(q0, (0.0, 0.4, 0.0)),
                      v.quat_normalize((1.0, 0.05, -0.03, 0.2)), (0.2, -0.1, 0.3))
    f, tau = 6.0, (0.001, -0.002, 0.0005)
    s = R.real_from_paper(ps, c, f)
    for _ in range(1000):
        ps = D.rk4_step(ps, f, tau, M_L, DT, pc)
        s = R.real_step(s, f, tau, M_L, DT, c)
    assert s.taut == 1.0
    err = max(v.norm(v.sub(s.p_l, ps.p_l)), v.norm(v.sub(s.p_q, D.quad_position(ps, pc))),
              v.norm(v.sub(s.v_l, ps.v_l)), max(abs(a - b) for a, b in zip(s.quat, ps.quat)))
    assert err < 1e-9  # measured 4e-12 (two RK4s of different coordinates: O(dt^4) apart)
    ten = R.real_tension(s, M_L, c)
    assert abs(ten - D.tension(ps, f, M_L, pc)) < 1e-6


# --------------------------------------------------------------------------- wind and drag

def test_dryden_gusts_are_seeded_and_have_the_configured_statistics():
    sigma, dt = 0.8, 0.01
    c = C._replace(gust_sigma=sigma, gust_tau_s=0.5)
    s0 = R.real_init_landed(ZERO, M_L, c, seed=11)
    g = run_gusts(s0, c, dt, 200_000)
    g2 = run_gusts(s0, c, dt, 1000)
    assert np.array_equal(g[:1000], g2)  # the same seed: the same gusts
    g3 = run_gusts(R.real_init_landed(ZERO, M_L, c, seed=12), c, dt, 1000)
    assert not np.array_equal(g2, g3)
    tail = g[1000:]
    std, mean = tail.std(axis=0), tail.mean(axis=0)
    lag = int(round(0.5 / dt))
    rho = [np.corrcoef(tail[:-lag, i], tail[lag:, i])[0, 1] for i in range(3)]
    print(f"\ngusts: std {std} (sigma {sigma}), mean {mean}, correlation at tau {rho} (e^-1 = 0.368)")
    assert np.all(np.abs(std / sigma - 1.0) < 0.08) and np.all(np.abs(mean) < 0.1 * sigma)
    assert np.all(np.abs(np.array(rho) - math.exp(-1.0)) < 0.08)


def run_gusts(s, c, dt, n):
    out = np.empty((n, 3))
    for k in range(n):
        s = R.real_step(s, 0.0, ZERO, M_L, dt, c)
        out[k] = s.gust
    return out


def test_drag_gives_the_terminal_velocity():
    s = _state((0.0, 0.0, 1000.0 + C.l), (0.0, 0.0, 1000.0), taut=1.0)
    for _ in range(40000):
        s = R.real_step(s, 0.0, ZERO, M_L, DT, C)
    vt = math.sqrt(2.0 * (C.m_q + M_L) * C.g / (C.rho * (C.cda_q + C.cda_l)))
    assert s.load_on_ground == 0.0 and s.p_l[2] > 100.0
    assert abs(-s.v_q[2] / vt - 1.0) < 0.01 and abs(-s.v_l[2] / vt - 1.0) < 0.01


def test_wind_pushes_a_hovering_quad_downwind():
    rp = RealismParams(model="realistic", wind={"mean_speed_m_s": 3.0, "direction_deg": 90.0})
    c = realism_const(rp, VP)
    assert abs(c.wind_y - 3.0) < 1e-12 and abs(c.wind_x) < 1e-12  # from the east: towards the west (+y)
    s = _state((0.0, 0.0, 2.0 + C.l), (0.0, 0.0, 2.0), taut=1.0)
    w = (c.m_q + M_L) * c.g
    for _ in range(500):
        s = R.real_step(s, w, ZERO, M_L, DT, c)
    assert s.v_q[1] > 0.0 and s.v_l[1] > 0.0


# --------------------------------------------------------------------------- sensors

def test_zero_noise_sensors_return_the_exact_state():
    s = _state((0.1, 0.2, 1.5), (0.0, 0.0, 0.8), v_q=(0.3, 0.0, 0.1), taut=1.0, rotor=1.3,
               quat=v.quat_normalize((1.0, 0.1, 0.0, 0.2)), w_q=(0.1, 0.2, 0.3))
    sc = sensor_const(SensorParams())
    assert not sensors_on(SensorParams())
    r = R.real_reading(s, M_L, C)
    rng, noisy = R.sense(rng_init(2), r, sc)
    assert noisy == r and rng == rng_init(2)
    p_l, v_l, q, w_c, quat = R.real_measurement(s, C)
    assert abs(v.norm(q) - 1.0) < 1e-15 and abs(v.dot(q, w_c)) < 1e-15
    d = v.sub(s.p_q, s.p_l)
    assert max(abs(a - b) for a, b in zip(v.cross(w_c, q), v.scale(1 / v.norm(d), v.proj_perp(q, v.sub(s.v_q, s.v_l))))) < 1e-12


def test_sensor_noise_and_bias_are_seeded_and_have_the_configured_statistics():
    sp = SensorParams(position_noise_std_m=0.02, position_bias_m=(0.1, -0.2, 0.0), gyro_noise_std_rad_s=0.01,
                      attitude_noise_std_rad=0.005, load_velocity_noise_std_m_s=0.05, tension_noise_std_n=0.1)
    assert sensors_on(sp)
    sc = sensor_const(sp)
    s = _state((0.0, 0.0, 1.5), (0.0, 0.0, 0.75), taut=1.0, rotor=1.3)
    r = R.real_reading(s, M_L, C)
    rng, pos, att = rng_init(5), [], []
    for _ in range(5000):
        rng, n = R.sense(rng, r, sc)
        pos.append(n.p_q)
        att.append(2.0 * math.acos(min(1.0, abs(n.quat[0]))))
    pos = np.array(pos)
    assert np.allclose(pos.mean(axis=0), (0.1, -0.2, 1.5), atol=0.002)
    assert np.allclose(pos.std(axis=0), 0.02, rtol=0.05)
    assert 0.0 < np.mean(att) < 0.05
    rng2, n2 = R.sense(rng_init(5), r, sc)
    rng3, n3 = R.sense(rng_init(5), r, sc)
    assert n2 == n3 and rng2 == rng3


# --------------------------------------------------------------------------- parameters

def test_parameters_are_validated_with_a_named_error():
    with pytest.raises(ValueError, match="restitution"):
        PlantConfig.model_validate({"realism": {"cable": {"restitution": 1.5}}})
    with pytest.raises(ValueError, match="cable length"):
        PlantConfig.model_validate({"realism": {"model": "realistic", "ground": {"quad_start_offset_x_m": -0.9}}})
    with pytest.raises(ValueError, match="position_bias_m"):
        PlantConfig.model_validate({"realism": {"sensors": {"position_bias_m": [0.1, 0.2]}}})
    with pytest.raises(ValueError, match="min_thrust_per_rotor_n"):
        PlantConfig.model_validate({"realism": {"model": "realistic", "rotors": {"min_thrust_per_rotor_n": 5.0}}})
    with pytest.raises(ValueError, match="model"):
        PlantConfig.model_validate({"realism": {"model": "ideal"}})
    cfg = PlantConfig.model_validate({"realism": {"model": "realistic", "sensors": {"gyro_bias_rad_s": [0.0, 0.01, 0]}}})
    assert cfg.realism.sensors.gyro_bias_rad_s == (0.0, 0.01, 0.0)


# --------------------------------------------------------------------------- compiled vs interpreted

def scenario() -> np.ndarray:
    """Landed start, lift-off, wind + gusts, noisy sensors: every branch of the core."""
    rp = RealismParams(model="realistic", wind={"mean_speed_m_s": 1.0, "direction_deg": 30.0,
                                                  "turbulence_sigma_m_s": 0.5, "length_scale_m": 5.0},
                       cable={"restitution": 0.3},
                       sensors={"position_noise_std_m": 0.01, "attitude_noise_std_rad": 0.01,
                                "load_velocity_noise_std_m_s": 0.02, "gyro_bias_rad_s": [0.01, 0.0, 0.0]})
    c = realism_const(rp, VP)
    sc = sensor_const(rp.sensors)
    s = R.real_init_landed((0.0, 0.0, 0.0), M_L, c, seed=rp.wind.seed)
    rng = rng_init(rp.sensors.seed)
    w = (c.m_q + M_L) * c.g
    rows = []
    for k in range(2500):
        f = 1.2 * w if k < 1500 else 0.6 * w
        tau = (0.002 * math.sin(k * 0.01), 0.001, -0.003 if k % 500 < 250 else 0.003)
        s = R.real_step(s, f, tau, M_L, DT, c)
        rng, r = R.sense(rng, R.real_reading(s, M_L, c), sc)
        m = R.measurement_of(r)
        rows.append([*s.p_q, *s.v_q, *s.quat, *s.w_q, *s.p_l, *s.v_l, *s.rotors, *s.gust, s.taut,
                     s.load_on_ground, s.quad_on_ground, *m[2], *m[3], r.tension_n, *s.rng])
    u, st = [], rng_init(99)
    for _ in range(1000):
        st, x = rng_uniform(st)
        u.append(x)
    rows.append(u[:len(rows[0])] + [0.0] * (len(rows[0]) - min(len(u), len(rows[0]))))
    return np.array(rows, dtype=float)


def test_compiled_and_interpreted_give_the_same_numbers(tmp_path):
    fast = scenario()
    path = tmp_path / "slow.npy"
    code = textwrap.dedent(f"""
        import numpy as np
        from longline.base.jit import JIT_ENABLED
        assert not JIT_ENABLED
        from tests.cores.test_realistic import scenario
        np.save({str(path)!r}, scenario())
    """)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # the repository
    subprocess.run([sys.executable, "-c", code], env=env, check=True, cwd=root, timeout=300)
    slow = np.load(path)
    assert fast.shape == slow.shape
    assert np.array_equal(fast[:, -6:], slow[:, -6:])  # rng states and the uniform stream: bit-identical
    assert np.array_equal(fast[-1], slow[-1])
    scale = np.maximum(1.0, np.abs(slow))
    assert np.max(np.abs(fast - slow) / scale) < 1e-9
    assert fast[:-1, 26].min() == 0.0 and fast[:-1, 26].max() == 1.0  # slack and taut
    assert fast[:-1, 28].min() == 0.0 and fast[:-1, 27].max() == 1.0  # flew, load on the ground


# --------------------------------------------------------------------------- cost

@_njit
def _loop_real(s, n, f, tau, m_l, dt, c):
    for _ in range(n):
        s = R.real_step(s, f, tau, m_l, dt, c)
    return s


@_njit
def _loop_paper(s, n, f, tau, m_l, dt, c):
    for _ in range(n):
        s = D.rk4_step(s, f, tau, m_l, dt, c)
    return s


def test_step_cost_side_by_side():
    pc = plant_const(VP)
    ps = D.PlantState((0.0, 0.0, 3.0), ZERO, (0.0, 0.0, 1.0), ZERO, LEVEL, ZERO)
    s = R.real_from_paper(ps, C, (C.m_q + M_L) * C.g)
    f = (C.m_q + M_L) * C.g
    _loop_real(s, 10, f, ZERO, M_L, DT, C)
    _loop_paper(ps, 10, f, ZERO, M_L, DT, pc)
    n = 200_000
    best = {}
    for name, fn, st, c in (("real_step", _loop_real, s, C), ("rk4_step", _loop_paper, ps, pc)):
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            fn(st, n, f, ZERO, M_L, DT, c)
            ts.append((time.perf_counter() - t0) / n * 1e9)
        best[name] = min(ts)
    print(f"\nstep cost (compiled loop, best of 3, {n} steps): real_step {best['real_step']:.0f} ns, "
          f"rk4_step {best['rk4_step']:.0f} ns, ratio {best['real_step'] / best['rk4_step']:.2f}")
    assert best["real_step"] < 50_000  # sanity only: the machine is shared
