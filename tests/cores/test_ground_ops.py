"""Issue 6, controller side: locations 9-14 (lift-off from and landing on real ground), the
extended automaton's 11 M0V-R0F (landing from any cruise speed), blending, the mass-estimate
freeze and anti-windup rules, and the paper-mass mission on the realistic plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion import automaton as am
from companion.blend import blend_init, blend_step
from companion.controller import companion_init, companion_step
from companion.params import Betas
from mission.compile import plan
from longline.records.columns import COLUMNS
from longline.records.summary import summarize
from longline.sim import run as sim
from longline.sim.kernel import measure
from mission.examples import EXAMPLES
from mission.schema import MissionError, PointM, load_mission, parse_mission

C = {n: i for i, n in enumerate(COLUMNS)}
FAST = Betas(cruise_speed_m_s=3.5, forward_accel_m_s2=0.35, forward_decel_m_s2=0.35)


def test_extended_automaton_lands_from_3_5_m_s_above_the_ground():
    paper = plan(FAST, PointM(), PointM(x_m=45.0), False, 400.0, extended=False)
    ext = plan(FAST, PointM(), PointM(x_m=45.0), False, 400.0, extended=True)
    assert paper.min_height_m < -0.3  # the paper's automaton commands the load into the ground
    assert am.M0V_R0F in ext.locations and ext.locations[-1] == am.FA_HLZ
    assert ext.min_height_m >= 0.0
    assert ext.final_along_m == pytest.approx(45.0, abs=1e-9)


@pytest.mark.parametrize("speed", [0.25, 0.35, 0.45])
def test_extended_automaton_is_the_papers_at_the_papers_speeds(speed):
    b = Betas(cruise_speed_m_s=speed)
    a = plan(b, PointM(), PointM(x_m=10.0), False, 300.0, extended=False)
    e = plan(b, PointM(), PointM(x_m=10.0), False, 300.0, extended=True)
    assert a == e  # 11 -> 6 is taken in the same step: same locations, same timing


def test_fast_full_landing_is_valid_only_with_ground_operations():
    base = {"schema": "longline.mission/1", "phases": "full", "landing_point": {"x_m": 45.0},
            "betas": {"cruise_speed_m_s": 3.5, "forward_accel_m_s2": 0.35, "forward_decel_m_s2": 0.35}}
    with pytest.raises(MissionError, match="cruise_speed_m_s"):
        parse_mission(dict(base))
    m = parse_mission(dict(base, plant={"model": "realistic"}))
    assert m.ground_ops


def test_blending_makes_the_acceleration_continuous_with_bounded_jerk():
    dt, w, jmax = 0.004, 2.0, 1.0
    st = blend_init((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    acc, t = [], 0.0
    for _ in range(int(12.0 / dt)):  # a reference that starts accelerating at 0.3 m/s^2
        st = blend_step(st, (0.15 * t * t, 0.0, 0.0), (0.3 * t, 0.0, 0.0), (0.3, 0.0, 0.0), dt, w, jmax)
        t += dt
        acc.append(st.a[0])
    jerk = np.abs(np.diff(acc)) / dt
    assert jerk.max() <= jmax + 1e-9
    assert st.a[0] == pytest.approx(0.3, abs=1e-4)  # constant acceleration is followed exactly
    assert st.p[0] == pytest.approx(0.15 * t * t, abs=1e-4)
    assert st.v[0] == pytest.approx(0.3 * t, abs=1e-5)


def test_the_blend_converges_from_far_starts_where_a_clipped_jerk_diverged():
    """Session 18 (companion/blend.py): with the jerk clipped at 1 m/s^3 (ω 2 rad/s) the filter
    diverged from a velocity error of 1.5 m/s; the bandwidth that keeps the jerk within the limit
    converges from every start here, far ones included, and never exceeds the limit."""
    dt, w, jmax = 0.01, 2.0, 1.0
    zero = (0.0, 0.0, 0.0)
    for p0, v0, a0 in ((0.0, 1.5, 0.0), (0.0, 3.0, 0.0), (0.0, -10.0, 5.0), (20.0, 3.0, -5.0),
                       (-3.0, 1.0, 1.0), (0.3, -0.2, 0.35)):
        st = blend_init((p0, 0.0, 0.0), (v0, 0.0, 0.0), (a0, 0.0, 0.0))
        a_prev, worst = st.a[0], 0.0
        for _ in range(int(150.0 / dt)):
            st = blend_step(st, zero, zero, zero, dt, w, jmax)
            worst = max(worst, abs(st.a[0] - a_prev) / dt)
            a_prev = st.a[0]
        assert abs(st.p[0]) + abs(st.v[0]) + abs(st.a[0]) < 1e-3, (p0, v0, a0, st)
        assert worst <= jmax * (1.0 + 1e-9)


def test_the_lift_off_starts_from_the_resting_load_not_a_swinging_estimate():
    """Session 18: point 56 of the seed-9 grid (0.022 kg, calm). In LT the quad hovers 0.735 m
    over the resting load on a 0.75 m cable; the EKF's taut-cable model swung 0.75 m away from
    the fixes, which its gate refused, and LO started there at over 2 m/s (the blend then
    diverged: the load landed 165 m away). Now a refused fix on the ground re-initialises the
    filter (docs/estimator.md): in LT the estimate stays within 0.1 m of the load, and the
    flight succeeds."""
    from longline.tools import robustness as R

    base = load_mission(EXAMPLES / "robustness.yaml")
    p = R.points("default", 80, 9)[56]
    assert p.values["load_mass_kg"] < 0.025 and p.values["wind_m_s"] < 0.1
    m, r = _fly_point(base, p)
    log = r.log
    lt = log[:, C["location"]] == 10
    est = log[lt][:, [C["ref_x_m"], C["ref_y_m"], C["ref_z_m"]]]  # in 9-14 the reference is p_l measured
    true = log[lt][:, [C["load_x_m"], C["load_y_m"], C["load_z_m"]]]
    assert lt.any() and float(np.max(np.linalg.norm(est - true, axis=1))) < 0.1
    assert R.success(summarize(r), m)


def _paper_state(mission="paper-mass.yaml", **cc_changes):
    m = load_mission(EXAMPLES / mission)
    su = sim.build(m)
    cc = su.cc._replace(**cc_changes)
    meas = measure(su.s0, su.pc)
    return cc, meas, companion_init(meas, 0.05, cc)


def test_estimator_integrates_without_a_thrust_limit():
    cc, meas, st = _paper_state()
    for _ in range(50):  # the reference climbs away from the resting load: eq (34) raises m̂
        st, sp, dg = companion_step(st, meas, 0.004, cc)
    assert st.m_hat > 0.05 and not dg.frozen


def test_anti_windup_freezes_the_estimate_while_the_thrust_is_clipped():
    cc, meas, st = _paper_state(thrust_max_n=1.0)
    for _ in range(50):
        st, sp, dg = companion_step(st, meas, 0.004, cc)
        assert sp.thrust_n <= 1.0
    assert st.m_hat == 0.05 and dg.frozen


@pytest.fixture(scope="module")
def realistic():
    m = load_mission(EXAMPLES / "paper-mass-realistic.yaml")
    r = sim.run(m)
    return m, r, summarize(r)


def test_realistic_paper_mass_starts_landed_with_a_slack_cable(realistic):
    _, r, _ = realistic
    row = r.log[0]
    assert row[C["location"]] == 9
    assert row[C["quad_on_ground"]] == 1.0 and row[C["load_on_ground"]] == 1.0
    assert row[C["cable_taut"]] == 0.0 and row[C["tension_n"]] == 0.0


def test_realistic_paper_mass_lands_within_5_cm_with_everything_inside_limits(realistic):
    m, r, s = realistic
    assert s["status"] == "completed" and s["stable"]
    assert s["locations_visited"] == [9, 10, 1, 2, 4, 5, 6, 7, 8, 12, 13, 14]
    assert s["landing_error_m"] < 0.05
    assert s["min_body_z_m"] >= -1e-9  # no body below the ground, ever
    assert s["rotors_within_limits"]
    assert s["min_tension_n"] >= 0.0  # the cable only pulls
    assert s["quad_landed_disarmed"]
    assert s["mass_cruise_mean_error_pct"] < 5.0
    assert m.plant.wind.mean_speed_m_s == 1.0 and m.plant.wind.turbulence_sigma_m_s > 0
    assert m.plant.sensors.latency_s > 0 and m.plant.rotors.motor_time_constant_s > 0


def test_mass_estimate_is_frozen_on_the_ground_and_seeded_at_lift_off(realistic):
    m, r, _ = realistic
    loc, m_hat, frozen = r.log[:, C["location"]], r.log[:, C["mass_est_kg"]], r.log[:, C["mass_frozen"]]
    ground = np.isin(loc, (9, 10))
    assert np.all(m_hat[ground] == m.companion.estimator.initial_mass_kg)
    assert np.all(frozen[np.isin(loc, (9, 10, 12, 13, 14))] == 1.0)
    first_lo = int(np.argmax(loc == 1))
    # the lift ramp at lift-off is the load's weight: the first estimate is within 30 % of it
    assert m_hat[first_lo + 10] == pytest.approx(m.vehicle.load_mass_kg, rel=0.3)  # next control step


def test_lift_off_waits_for_a_taut_cable_and_the_load_leaving_the_ground(realistic):
    _, r, _ = realistic
    loc = r.log[:, C["location"]]
    i10, i1 = int(np.argmax(loc == 10)), int(np.argmax(loc == 1))
    d = np.linalg.norm(r.log[:, C["quad_x_m"]:C["quad_z_m"] + 1] - r.log[:, C["load_x_m"]:C["load_z_m"] + 1], axis=1)
    assert d[i10] >= 0.75 - 0.02 - 0.005  # 10 starts at the taut tolerance (with sensor noise) ...
    assert np.any(r.log[i10:i1, C["cable_taut"]] == 1.0)  # ... the plant's cable goes taut in 10
    assert np.all(r.log[:i10, C["load_z_m"]] == 0.0)  # ... and the load is untouched until then
    assert r.log[i1, C["load_on_ground"]] == 0.0 and r.log[i1, C["load_z_m"]] > 0.0


def test_paper_results_are_unchanged():
    """The paper plant and the paper's automaton reproduce the core issue's numbers exactly."""
    s = summarize(sim.run(load_mission(EXAMPLES / "paper-mass.yaml")))
    assert s["mass_settle_s"] == [2.192, 1.219]
    assert s["landing_error_m"] == pytest.approx(0.0006038619429702408, rel=1e-9)
    assert s["peak_thrust_n"] == pytest.approx(5.849051660938236, rel=1e-9)
    assert s["max_psi_r"] == pytest.approx(0.06384297972921514, rel=1e-9)
    assert s["locations_visited"] == [1, 2, 4, 5, 6, 7, 8]
    assert "plant_model" not in s and math.isfinite(s["peak_moment_n_m"])


def test_lift_off_needs_the_height_for_liftoff_confirm_s():
    """10 LT -> 1 LO: one fix above ``liftoff_detect`` is not a lift when ``liftoff_confirm_s`` > 0;
    the height held that long is."""
    from companion import ground_ops as go
    from mission.compile import companion_const

    m = load_mission(EXAMPLES / "robustness.yaml")
    gc = companion_const(m).ground
    assert gc.liftoff_confirm_s == 0.15 and gc.liftoff_detect_m == 0.04
    l, dt = m.vehicle.cable_length_m, 0.004
    st = go.GroundState((0.0, 0.0, l), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0, 0.0, 0.0, (0.0, 0.0, 0.0))

    def step(st, z_l, n=1):
        loc = go.LT
        for _ in range(n):
            st, loc, _f = go.ground_step(st, go.LT, (0.0, 0.0, z_l), (0.0, 0.0, l + z_l), (0.0, 0.0, 0.0), 0.0,
                                         (1.0, 0.0, 0.0), 0.42, l, 9.80665, dt, gc)
            if loc != go.LT:
                break
        return st, loc

    st, loc = step(st, 0.03, 50)  # under liftoff_detect for 0.2 s: still lifting
    assert loc == go.LT and st.calm_s == 0.0
    st, loc = step(st, 0.05, 25)  # a noisy fix held 0.1 s (a 10 Hz source) ...
    assert loc == go.LT
    st, loc = step(st, 0.0)  # ... and the next one back on the ground: still lifting
    assert loc == go.LT and st.calm_s == 0.0
    st, loc = step(st, 0.05, 40)  # above for 0.16 s: lift-off
    assert loc == 1


def _fly_point(base, p, robust=None, blend=None, **ground):
    """Fly robustness grid point ``p`` by ``robust`` with ``companion.ground`` (and
    ``companion.robust``, ``companion.blend``) overrides: the mission and its flight record."""
    from longline.tools import robustness as R

    d = R.mission_of(base, p, "robust").model_dump(by_alias=False)
    d.pop("schema_", None)
    d["companion"]["ground"].update(ground)
    d["companion"]["robust"].update(robust or {})
    d["companion"]["blend"].update(blend or {})
    m = parse_mission(d, d["name"])
    return m, sim.run(m)


def _fly_to_lift_off(base, p, robust=None, **ground):
    """``_fly_point``'s log and the row at which LO (1) starts."""
    log = _fly_point(base, p, robust, **ground)[1].log
    return log, int(np.argmax(log[:, C["location"]] == 1))


def test_a_noisy_slow_fix_no_longer_starts_the_load_law_on_a_resting_load():
    """The robustness grid's point 6 (10 Hz, 1 cm, 50 ms load fixes through the EKF): with
    ``liftoff_confirm_s`` 0 a fix 2 cm up (2 sigma) started LO while the load still rested; at
    0.15 s (robustness.yaml) LO starts on a load in the air (both with the 1 cm
    ``liftoff_detect_m`` of then)."""
    from longline.tools import robustness as R

    base = load_mission(EXAMPLES / "robustness.yaml")
    assert base.companion.ground.liftoff_confirm_s == 0.15
    p = R.points()[6]
    lifted = {}
    for confirm in (0.0, 0.15):
        log, i1 = _fly_to_lift_off(base, p, liftoff_confirm_s=confirm, liftoff_detect_m=0.01)
        lifted[confirm] = (log[i1, C["load_on_ground"]], log[i1, C["load_z_m"]])
    assert lifted[0.0][0] == 1.0  # LO on a resting load
    assert lifted[0.15][0] == 0.0 and lifted[0.15][1] > 0.0


def test_the_lift_off_height_keeps_the_ekf_from_lifting_a_resting_load():
    """Session 15: with the 1 cm ``liftoff_detect_m`` the EKF's load height (10 Hz, 1 cm, 50 ms
    fixes) stayed above it for 0.15 s while the load rested in 15 of the 80 lift-offs of the seed-5
    grid; point 58 (0.135 kg, 1.8 m/s wind) is one: LO started on a resting load, the desired tilt
    jumped to 57 deg and the quad turned over (the load law's: the light-load mode off). At 4 cm
    (robustness.yaml: 4 sigma of the fix) LO starts on a load in the air and the attitude error
    stays small. Session 16: with the light-load mode (the default) the resting load's low tension
    at 1 cm starts it, and the quad keeps its attitude even on the resting load."""
    from longline.tools import robustness as R

    base = load_mission(EXAMPLES / "robustness.yaml")
    assert base.companion.ground.liftoff_detect_m == 0.04
    p = R.points("default", 80, 5)[58]
    at_lo = {}
    for detect, light in ((0.01, None), (0.04, None), (0.01, 0.05)):
        log, i1 = _fly_to_lift_off(base, p, {"light_mass_kg": light}, liftoff_detect_m=detect)
        j = int(np.searchsorted(log[:, C["t_s"]], log[i1, C["t_s"]] + 0.3))
        at_lo[detect, light] = (log[i1:j, C["load_on_ground"]].mean(), log[i1:j, C["psi_r"]].max())
    assert at_lo[0.01, None][0] > 0.9 and at_lo[0.01, None][1] > 1.0  # LO on a resting load, the attitude lost
    assert at_lo[0.04, None][0] == 0.0 and at_lo[0.04, None][1] < 0.2
    assert at_lo[0.01, 0.05][0] > 0.9 and at_lo[0.01, 0.05][1] < 0.2  # resting, but the light-load mode flies


def test_a_short_settle_sets_the_load_down_where_it_touched():
    """Session 16: in 8 FA-HLZ the load hangs at the touchdown height (3 cm) until the set-down;
    over the default 1 s it drifted 5-9 cm on a fifth of the seed-5 grid's landings, and
    robustness.yaml sets 0.3 s. Re-measured in session 18 (the quad's observer, the blend's
    bandwidth): the three grids give 220 of 240 at 1 s and 223 at 0.3 s. Point 22 of seed 5
    (3.7 m/s of wind) shows it: at 1 s the load drifts 7 cm in 8 and rests 0.105 m off (a miss);
    at 0.3 s it drifts 2.5 cm and rests 0.066 m off."""
    from longline.tools import robustness as R

    base = load_mission(EXAMPLES / "robustness.yaml")
    assert base.companion.ground.settle_time_s == 0.3
    p = R.points("default", 80, 5)[22]
    drift, ok = {}, {}
    for settle in (1.0, 0.3):
        m, r = _fly_point(base, p, settle_time_s=settle)
        log = r.log
        i8 = int(np.argmax(log[:, C["location"]] == 8))
        xy = [C["load_x_m"], C["load_y_m"]]
        drift[settle] = float(np.hypot(*(log[-1, xy] - log[i8, xy])))
        ok[settle] = R.success(summarize(r), m)
    assert drift[1.0] > 0.05 and not ok[1.0]
    assert drift[0.3] < 0.5 * drift[1.0] and ok[0.3]


def test_the_light_load_mode_flies_a_light_load_in_wind():
    """Session 16 (docs/robust-control.md §9): point 32 of the seed-5 grid, 0.025 kg in 3.7 m/s of
    wind. The load law turns the quad over after the lift-off (its cable direction follows the
    EKF's noise at a 0.25 N weight); the light-load mode flies the quad and lands the load."""
    from longline.tools import robustness as R

    base = load_mission(EXAMPLES / "robustness.yaml")
    assert base.companion.robust.light_mass_kg == 0.05
    p = R.points("default", 80, 5)[32]
    assert p.values["load_mass_kg"] < 0.03 and p.values["wind_m_s"] > 3.5
    ok = {}
    for light in (None, 0.05):
        m, r = _fly_point(base, p, {"light_mass_kg": light})
        ok[light] = R.success(summarize(r), m)
    assert ok == {None: False, 0.05: True}
