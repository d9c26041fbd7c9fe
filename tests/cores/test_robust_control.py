"""The ``robust`` controller (docs/robust-control.md): Routh bound, closed loop in process on the
realistic plant (wind, light load, partial and full release), gap tolerance, and the paper's
law untouched when ``controller: paper`` (or the default on the paper plant)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.controller import Measurement, companion_init, companion_step
from companion.params import CompanionParams
from companion.robust_control import (cable_ff_tau, quad_dob_step, quad_mass_step, routh_ok, scheduled_gains,
                                      vertical_body_force)
from longline.records import columns as C
from longline.records.summary import summarize
from longline.sim.run import run
from mission.compile import companion_const
from mission.examples import EXAMPLES
from mission.schema import load_mission, parse_mission, read_mapping

COL = {n: i for i, n in enumerate(C.COLUMNS)}


def _mission(name: str, **over):
    data = read_mapping(EXAMPLES / name)
    for path, val in over.items():
        node = data
        *head, last = path.split("__")
        for k in head:
            node = node.setdefault(k, {})
        node[last] = val
    return parse_mission(data, name)


def _fly(m):
    r = run(m)
    return r, summarize(r)


# ------------------------------------------------------------------------------------- Routh
def test_routh_bound_explains_the_paper_laws_lightest_load():
    tau = 0.10  # filters.cable_ff_tau_s
    assert routh_ok(0.085, tau, 0.5, 0.9)  # the paper's gains at its loads
    assert routh_ok(0.055, tau, 0.5, 0.9)
    assert not routh_ok(0.045, tau, 0.5, 0.9)  # k2 < 2 m / tau fails at and below 0.045 kg
    assert not routh_ok(0.02, tau, 0.5, 0.9)


@pytest.mark.parametrize("m", [0.02, 0.045, 0.1, 0.3])
def test_scheduled_gains_are_inside_the_bound_at_every_mass(m):
    c = companion_const(_mission("paper-mass-realistic.yaml"))
    rc = c.robust
    assert rc.on
    k1, k2, ki = scheduled_gains(m, rc)
    tau = cable_ff_tau(m, rc.m_floor_kg, rc.zeta, rc.cable_ff_tau_s, rc.cable_ff_tau_min_s)
    assert routh_ok(m, tau, k1, k2, ki) and routh_ok(m, tau, k1, k2)
    # under the floor the gains stay m_floor's and the filter shortens with m-hat: with the
    # paper's filter (0.1 s) an estimate twice the truth is stable too; the schedule's filter at
    # the floor (0.2 s) needs the estimate near the truth there (docs/robust-control.md §2)
    assert routh_ok(m, rc.cable_ff_tau_min_s, *scheduled_gains(2.0 * m, rc)[:2])


def test_the_cable_feed_forward_filter_is_scheduled_inside_the_routh_bound():
    """§2: τ is robust.cable_ff_tau_s at m-hat >= m_floor; below it shrinks with (1+ζ²)/(1+rζ²),
    r = m_floor/m-hat, so ωτ(1 + rζ²) stays where τ_max puts it at r = 1; never under the paper's
    filter; no estimate (0, NaN) gives the shortest."""
    rc = companion_const(_mission("paper-mass-realistic.yaml")).robust
    w, z, mf = rc.omega_rad_s, rc.zeta, rc.m_floor_kg
    assert (rc.cable_ff_tau_s, rc.cable_ff_tau_min_s) == (0.2, 0.1)

    def tau(m):
        return cable_ff_tau(m, mf, z, rc.cable_ff_tau_s, rc.cable_ff_tau_min_s)

    assert tau(mf) == tau(0.3) == 0.2 and tau(0.0) == tau(math.nan) == 0.1 == tau(1e-4)
    assert tau(mf / 2.0) == pytest.approx(0.2 * 2.0 / 3.0)
    for r in (1.02, 1.5, 2.0, 2.7, 3.0):  # m = m_floor / r, down to the flyable floor (mission.schema)
        x = w * tau(mf / r) * (1.0 + r * z * z) / z
        assert x < 1.0 and (x == pytest.approx(w * 0.2 * (1.0 + z * z) / z) or tau(mf / r) == 0.1)
    r = 3.7  # under the flyable floor (r ~ 3.2) the shortest filter no longer holds it
    assert tau(mf / r) == 0.1 and w * 0.1 * (1.0 + r * z * z) / z > 1.0


def test_unstable_robust_tuning_is_refused():
    with pytest.raises(ValueError, match="omega"):
        CompanionParams.model_validate({"controller": "robust", "robust": {"omega_rad_s": 8.0}})


# ------------------------------------------------------------------- the paper law unchanged
def test_paper_plant_default_is_the_paper_law_bit_for_bit():
    base = load_mission(EXAMPLES / "paper-mass.yaml")
    assert not companion_const(base).robust.on
    explicit = _mission("paper-mass.yaml", companion__controller="paper")
    a, b = run(base).log, run(explicit).log
    assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True)  # NaN: rotor columns


def test_realistic_default_is_robust_and_paper_selectable():
    assert companion_const(load_mission(EXAMPLES / "paper-mass-realistic.yaml")).robust.on
    assert not companion_const(_mission("paper-mass-realistic.yaml", companion__controller="paper")).robust.on


# ------------------------------------------------------------ closed loop, realistic plant
def test_partial_release_mass_back_fast_and_lands():
    r, s = _fly(load_mission(EXAMPLES / "paper-mass-realistic.yaml"))
    assert s["status"] == "completed" and s["stable"] and s["quad_landed_disarmed"]
    assert s["landing_error_m"] < 0.05 and s["rotors_within_limits"]
    L = r.log
    k = r.event_steps[0] + 1
    mt, mh = L[k:, COL["mass_true_kg"]], L[k:, COL["mass_est_kg"]]
    bad = np.nonzero(np.abs(mh - mt) > 0.05 * mt)[0]
    back_s = (bad[-1] + 1) * (L[1, 0] - L[0, 0]) if len(bad) else 0.0
    assert back_s <= 0.5  # simulated seconds after the drop (paper law: > 3 s here)


@pytest.mark.parametrize("mass, events", [(0.02, []),
                                          (0.085, [{"at_load_along_m": 3.0, "mass_change_kg": -0.02},
                                                   {"at_load_along_m": 6.0, "mass_change_kg": -0.02}])])
def test_light_loads_stay_stable(mass, events):
    _, s = _fly(_mission("paper-mass-realistic.yaml", vehicle__load_mass_kg=mass, events=events))
    assert s["status"] == "completed" and s["stable"], s
    assert s["max_load_pos_err_m"] < 0.1 and s["max_psi_q"] < 0.01
    assert s["landing_error_m"] < 0.05


def test_light_loads_on_the_paper_plant_stay_stable():
    """No tension on the paper plant, and no full release allowed there: a light load flies to the
    end under the robust law, and nothing takes its estimate's transient for a release. Until
    session 16 this failed (xfail): the load law's estimate of a 0.02 kg load stayed near 0.01 kg
    and ran to 0 at the end. The light-load mode (§9: m-hat below 0.05 kg) flies the quad, and
    the estimate ends near 0.011 kg; the load lands within 3 mm."""
    r, s = _fly(_mission("paper-mass.yaml", companion__controller="robust", vehicle__load_mass_kg=0.02,
                         events=[]))
    assert s["status"] == "completed" and s["stable"] and s["max_psi_q"] < 0.01, s
    assert s["full_release"] is None and np.all(r.log[:, COL["mass_est_kg"]][-100:] > 0.01)
    assert s["landing_error_m"] < 0.02


def test_quad_mass_estimate_converges_and_holds_where_it_cannot_see():
    """§5b: hovering under a 0.05 kg load on a cable tilted 10°, a quad 15 % heavier than its
    model: the estimate reaches the true mass; it stays put without a tension, while falling,
    and within its range."""
    rc = companion_const(_mission("paper-mass-realistic.yaml")).robust
    m_model, m_true, g = 0.42, 0.42 * 1.15, 9.81
    th = math.radians(10.0)
    q = (math.sin(th), 0.0, math.cos(th))
    tension = 0.05 * g / math.cos(th)
    f = m_true * g + tension * q[2]  # level quad: (R e3)_z = 1, a_q = 0
    quat, acc0 = (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    m = m_model
    for _ in range(int(5.0 / 0.004)):
        m = quad_mass_step(m, f, quat, tension, q, acc0, 0.004, m_model, g, rc)
    assert abs(m - m_true) < 0.01 * m_true
    assert quad_mass_step(m_model, f, quat, math.nan, q, acc0, 0.004, m_model, g, rc) == m_model
    assert quad_mass_step(m_model, f, quat, tension, q, (0.0, 0.0, -7.0), 0.004, m_model, g, rc) == m_model
    for _ in range(int(20.0 / 0.004)):  # a thrust that says 2x the mass: bounded
        m = quad_mass_step(m, 2.0 * f, quat, tension, q, acc0, 0.004, m_model, g, rc)
    assert m == pytest.approx(m_model * (1.0 + rc.quad_mass_range))


@pytest.mark.parametrize("k", [0.8, 1.2])
def test_a_light_load_under_a_mismatched_quad_flies_with_the_quad_mass_estimate(k):
    """The lift-off of a 0.05 kg load under a quad 20 % off its model (docs/robust-control.md
    §5b, "Session 13"): with the model's mass the load law cannot carry the weight it misses and
    the flight leaves the stable envelope; with the estimate it is stable and lands. The load law's
    own (the light-load mode off: with it, §9, the quad loop's integral absorbs the mismatch too)."""
    def fly(tau):
        return _fly(_mission("paper-mass-realistic.yaml", vehicle__load_mass_kg=0.05,
                             vehicle__quad_mass_kg=0.42 * k, events=[],
                             companion__robust__quad_mass_tau_s=tau,
                             companion__robust__light_mass_kg=None))[1]
    s = fly(1.0)
    assert s["status"] == "completed" and s["stable"] and s["landing_error_m"] < 0.02, s
    assert s["max_load_pos_err_m"] < 0.6 and s["rotors_within_limits"]
    off = fly(None)
    assert not off["stable"] and off["max_load_pos_err_m"] > 2.0 * s["max_load_pos_err_m"], off


def test_the_quad_dob_reads_the_quads_drag_bounded_and_only_with_a_tension():
    """§10: a quad hovering in a steady 0.3 N drag along +y under a cable tilted 10° along x, tilted
    so that its thrust balances both: the observer reads the drag, not the cable's pull; without a
    tension it stays put; a drag larger than its bound is clipped."""
    rc = companion_const(_mission("robustness.yaml")).robust
    m_q, g, dt = 1.5, 9.81, 0.004
    th = math.radians(10.0)
    q = (math.sin(th), 0.0, math.cos(th))
    tension = 0.1 * g / math.cos(th)

    def hover(drag_y):  # thrust vector = m_q g e3 + T q - d (a_q = 0)
        f_vec = (tension * q[0], tension * q[1] - drag_y, m_q * g + tension * q[2])
        f = math.sqrt(sum(x * x for x in f_vec))
        b = tuple(x / f for x in f_vec)  # R e3; the rotation that carries e3 to b
        ang = math.acos(b[2])
        ax = (-b[1], b[0], 0.0)
        n = math.hypot(ax[0], ax[1])
        quat = (math.cos(ang / 2), ax[0] / n * math.sin(ang / 2), ax[1] / n * math.sin(ang / 2), 0.0)
        d = (0.0, 0.0, 0.0)
        for _ in range(int(3.0 / dt)):
            d = quad_dob_step(d, f, quat, tension, q, (0.0, 0.0, 0.0), m_q, dt, g, rc)
        return d, f, quat

    d, f, quat = hover(0.3)
    assert d[0] == pytest.approx(0.0, abs=1e-6) and d[1] == pytest.approx(0.3, abs=1e-3) and d[2] == 0.0
    assert quad_dob_step((0.0, 0.0, 0.0), f, quat, math.nan, q, (0.0, 0.0, 0.0), m_q, dt, g, rc) == (0.0, 0.0, 0.0)
    big, _, _ = hover(10.0)
    assert math.hypot(big[0], big[1]) == pytest.approx(rc.quad_dob_max_frac * m_q * g)


def test_the_quad_dob_halves_the_gust_error_in_cruise():
    """§10: cruise at 2 m/s in 5 m/s of wind with σ 1 m/s gusts (robustness.yaml, its precise
    tracker): the load's error over locations 3 and 5 is mostly the gusts' drag on the quad. With
    the quad's disturbance observer its RMSE meets issue 12's 0.10 m; without it, it does not."""
    def rmse(tau):
        r = run(_mission("robustness.yaml", betas__cruise_speed_m_s=2.0, plant__wind__mean_speed_m_s=5.0,
                         plant__wind__turbulence_sigma_m_s=1.0, companion__robust__quad_dob_tau_s=tau))
        log = np.asarray(r.log)
        sel = np.isin(log[:, COL["location"]], (3, 5))
        e = log[sel][:, [COL["load_x_m"], COL["load_y_m"], COL["load_z_m"]]] - \
            log[sel][:, [COL["ref_x_m"], COL["ref_y_m"], COL["ref_z_m"]]]
        return float(np.sqrt((e ** 2).sum(axis=1).mean()))

    with_dob, without = rmse(0.3), rmse(None)
    assert with_dob < 0.10 < 0.15 < without, (with_dob, without)


def test_wind_5_m_s_with_gusts_lands():
    m = _mission("robustness.yaml", betas__cruise_speed_m_s=2.0, plant__wind__mean_speed_m_s=5.0,
                 plant__wind__turbulence_sigma_m_s=1.0)
    _, s = _fly(m)
    assert s["status"] == "completed" and s["stable"] and s["quad_landed_disarmed"]
    assert s["landing_error_m"] < 0.10 and s["rotors_within_limits"]


def test_full_release_switches_to_the_quad_loop_and_lands():
    m = _mission("paper-mass-realistic.yaml",
                 events=[{"at_load_along_m": 5.0, "mass_change_kg": -0.085}])  # the whole load (1e-7 kg
    # left is now refused by the flyable-mass rule: below the robust floor, and not a full release)
    r, s = _fly(m)
    assert s["status"] == "completed" and s["quad_landed_disarmed"], s
    assert s["mass_final_estimate_kg"] == 0.0  # released: quad-only
    assert s["rotors_within_limits"] and s["min_body_z_m"] > -0.01
    L = r.log
    k = r.event_steps[0] + 1
    f = L[k:, COL["thrust_n"]]
    assert np.all(np.isfinite(f)) and np.max(f) < 0.9 * 4 * m.plant.rotors.max_thrust_per_rotor_n
    # no thrust drop that would drop the quad: it stays above the cable length of ground until set-down
    airborne = L[k:, COL["location"]] < 9
    assert np.min(L[k:, COL["quad_z_m"]][airborne]) > 0.5


# ------------------------------------------------------------------ whole-body vertical loop
def test_vertical_body_force_is_the_quads_share_bounded_and_off_by_default():
    rc_off = companion_const(load_mission(EXAMPLES / "paper-mass-realistic.yaml")).robust
    assert rc_off.vertical_omega_rad_s == 0.0 and vertical_body_force(0.3, 0.1, 3.0, 9.8, rc_off) == 0.0
    rc = companion_const(load_mission(EXAMPLES / "ardupilot-slung-payload.yaml")).robust
    w, zeta = rc.vertical_omega_rad_s, rc.zeta
    assert w == 1.2
    assert vertical_body_force(0.1, -0.05, 3.0, 9.8, rc) == pytest.approx(-3.0 * (w * w * 0.1 - 2 * zeta * w * 0.05))
    assert vertical_body_force(5.0, 0.0, 3.0, 9.8, rc) == pytest.approx(-0.2 * 3.0 * 9.8)  # bounded
    assert vertical_body_force(-5.0, 0.0, 3.0, 9.8, rc) == pytest.approx(0.2 * 3.0 * 9.8)


def test_vertical_body_loop_holds_the_height_through_a_release_under_a_heavy_quad():
    """The ArduPilot mission (3 kg quad, 0.5 -> 0.3 kg load) on the in-process plant: eq (35)'s
    feedback alone, k1 = m_s w^2, moves the whole 3.3 kg, and the release's estimate lag lifts the
    load ~1 m above its reference; with the quad's share (``vertical_omega_rad_s``) it stays
    within 0.25 m (ArduCopter SITL: 0.30 m -> 0.05 m, docs/ardupilot.md)."""
    dz = {}
    for w in (None, 1.2):
        r = run(_mission("ardupilot-slung-payload.yaml", companion__robust__vertical_omega_rad_s=w))
        L = r.log
        loc = L[:, COL["location"]]
        fly = (loc >= 1) & (loc <= 6)
        dz[w] = float(np.max(np.abs(L[fly, COL["load_z_m"]] - L[fly, COL["ref_z_m"]])))
    assert dz[None] > 0.5, dz
    assert dz[1.2] < 0.25, dz


# ----------------------------------------------------------------------------- late periods
def test_long_gap_does_not_blow_up():
    m = load_mission(EXAMPLES / "paper-mass-realistic.yaml")
    cc = companion_const(m)
    z = (0.0, 0.0, 0.0)
    quat = (1.0, 0.0, 0.0, 0.0)
    l = m.vehicle.cable_length_m

    def meas(x):
        return Measurement((x, 0.0, 0.6), (0.3, 0.0, 0.0), (0.0, 0.0, 1.0), z, quat, (x, 0.0, 0.6 + l),
                           (0.3, 0.0, 0.0), 0.085 * 9.81)

    st = companion_init(meas(0.0), 0.085, cc)
    st, sp, dg = companion_step(st, meas(0.0), 0.004, cc)
    n0 = st.rb.n_gaps
    for dt in (0.004, 0.004, 2.0, 0.004, 0.3, 0.004, math.nan):
        st, sp, dg = companion_step(st, meas(0.0), dt, cc)
        assert all(math.isfinite(x) for x in sp.quat_d + sp.w_qd) and math.isfinite(sp.thrust_n)
        assert 0.0 <= sp.thrust_n <= cc.thrust_max_n
        assert math.isfinite(st.m_hat)
    assert st.rb.n_gaps == n0 + 2


def test_an_estimators_load_acceleration_is_used_not_its_jumps_differentiated():
    """A state estimator's v_l jumps at each fix: given its model acceleration (``Measurement.a_l``,
    eq 11) the tension-mass/DOB acceleration follows that, not the difference of the jump."""
    m = _mission("paper-mass.yaml", companion__controller="robust")
    cc = companion_const(m)
    z = (0.0, 0.0, 0.0)
    l = m.vehicle.cable_length_m

    def meas(vz, a_l):
        return Measurement((0.0, 0.0, 1.0), (0.3, 0.0, vz), (0.0, 0.0, 1.0), z, (1.0, 0.0, 0.0, 0.0),
                           (0.0, 0.0, 1.0 + l), (0.3, 0.0, vz), 0.085 * 9.81, a_l)

    nan3 = (math.nan, math.nan, math.nan)
    jumps = {}
    for name, a_l in (("differentiated", nan3), ("estimator", z)):
        st = companion_init(meas(0.0, a_l), 0.085, cc)
        assert not cc.ground.enabled and st.auto.loc == 1
        for _ in range(5):
            st, _sp, _dg = companion_step(st, meas(0.0, a_l), 0.004, cc)
        st, _sp, _dg = companion_step(st, meas(0.05, a_l), 0.004, cc)  # a fix's 5 cm/s correction
        jumps[name] = abs(st.rb.acc.d[2])
    assert jumps["differentiated"] > 1.0  # 0.05 / 0.004 through the 30 ms filter: ~1.6 m/s^2
    assert jumps["estimator"] < 1e-9


def test_a_near_empty_load_is_refused_not_flown():
    with pytest.raises(ValueError, match="below the flyable minimum .* robust controller"):
        _mission("paper-mass-realistic.yaml", events=[{"at_load_along_m": 5.0, "mass_change_kg": -0.0849999}])
