"""The hybrid automaton (Sec. 5.4, Table 1): each location's activity and each guard."""

from __future__ import annotations

import math

import pytest

from companion import automaton as am
from companion.params import Betas
from mission.compile import plan, traj_const
from mission.schema import PointM

B = Betas()
DT = 0.004


def tc_for(distance=10.0, transit_only=False, betas=B, start=(0.0, 0.0, 0.0), direction=(1.0, 0.0)):
    s = PointM(x_m=start[0], y_m=start[1], z_m=start[2])
    n = math.hypot(*direction)
    land = PointM(x_m=start[0] + distance * direction[0] / n, y_m=start[1] + distance * direction[1] / n,
                  z_m=start[2])
    return traj_const(betas, s, land, transit_only)


def fly(st, tc, seconds, track=True, load_h=None):
    """Step for ``seconds``; the measured load follows the reference unless ``load_h`` is given."""
    for _ in range(int(round(seconds / DT))):
        st = am.step(st, DT, st.s, st.h if load_h is None else load_h, tc)
    return st


def test_initial_state_is_liftoff_climbing_at_beta8():
    tc = tc_for()
    st = am.initial_state(tc)
    assert st.loc == am.LO
    ref = am.reference(st, tc)
    assert ref.v == (0.0, 0.0, B.climb_rate_m_s)
    assert ref.a == (0.0, 0.0, 0.0)


def test_liftoff_climbs_at_constant_rate_and_holds_x():
    tc = tc_for()
    st = fly(am.initial_state(tc), tc, 2.0, load_h=0.0)  # the load has not risen: stay in LO
    assert st.loc == am.LO
    assert st.h == pytest.approx(2.0 * B.climb_rate_m_s, abs=1e-12)
    assert st.s == 0.0 and st.ds == 0.0


def test_liftoff_guard_uses_the_measured_load_height():
    tc = tc_for()
    st = am.initial_state(tc)
    st = am.step(st, DT, 0.0, B.liftoff_height_m - 1e-6, tc)
    assert st.loc == am.LO
    st = am.step(st, DT, 0.0, B.liftoff_height_m, tc)
    assert st.loc == am.R0V_RCF


def test_r0v_rcf_decelerates_vertically_and_accelerates_forward():
    tc = tc_for()
    st = am.AutomatonState(am.R0V_RCF, 0.0, 0.0, 0.0, 0.5, B.climb_rate_m_s)
    ref = am.reference(st, tc)
    assert ref.a == pytest.approx((B.forward_accel_m_s2, 0.0, -B.vertical_decel_m_s2))
    st = am.step(st, DT, 0.0, 0.5, tc)
    assert st.dh == pytest.approx(B.climb_rate_m_s - B.vertical_decel_m_s2 * DT)
    assert st.ds == pytest.approx(B.forward_accel_m_s2 * DT)


def test_paper_sequence_2_then_4_then_5_with_exact_jump_values():
    """With Table 4, cruise (1.17 s at β10) is reached before the climb stops (3.75 s at β9)."""
    tc = tc_for()
    st = am.AutomatonState(am.R0V_RCF, 0.0, 0.0, 0.0, 0.5, B.climb_rate_m_s)
    seen = [st.loc]
    for _ in range(2000):
        st = am.step(st, DT, st.s, st.h, tc)
        if st.loc != seen[-1]:
            seen.append(st.loc)
            if st.loc == am.R0V_MCF:
                assert st.ds == B.cruise_speed_m_s  # jump sets the cruise speed exactly
            if st.loc == am.M0V_MCF:
                assert st.dh == 0.0
                break
    assert seen == [am.R0V_RCF, am.R0V_MCF, am.M0V_MCF]
    ref = am.reference(st, tc)
    assert ref.v == pytest.approx((B.cruise_speed_m_s, 0.0, 0.0))
    assert ref.a == (0.0, 0.0, 0.0)


def test_sequence_2_then_3_when_the_climb_stops_first():
    betas = B.model_copy(update={"climb_rate_m_s": 0.02, "cruise_speed_m_s": 1.0})
    tc = tc_for(distance=50.0, betas=betas)
    st = am.AutomatonState(am.R0V_RCF, 0.0, 0.0, 0.0, 0.5, 0.02)
    seen = [st.loc]
    while st.loc != am.M0V_MCF:
        st = am.step(st, DT, st.s, st.h, tc)
        if st.loc != seen[-1]:
            seen.append(st.loc)
            if st.loc == am.M0V_RCF:
                assert st.dh == 0.0
                assert am.reference(st, tc).a == pytest.approx((betas.forward_accel_m_s2, 0.0, 0.0))
    assert seen == [am.R0V_RCF, am.M0V_RCF, am.M0V_MCF]
    assert st.ds == 1.0


def test_2_to_5_when_both_guards_hold_in_one_step():
    tc = tc_for()
    st = am.AutomatonState(am.R0V_RCF, 0.0, B.cruise_speed_m_s - 1e-6, 0.0, 0.6, 1e-6)
    st = am.step(st, DT, 0.0, 0.6, tc)
    assert st.loc == am.M0V_MCF


def test_5_to_6_starts_landing_where_the_reference_stops_on_the_landing_point():
    tc = tc_for(distance=10.0)
    st = am.AutomatonState(am.M0V_MCF, 5.0, B.cruise_speed_m_s, 0.0, 0.8, 0.0)
    while st.loc == am.M0V_MCF:
        st = am.step(st, DT, st.s, st.h, tc)
    assert st.loc == am.L_R0F
    stop = B.cruise_speed_m_s**2 / (2 * B.forward_decel_m_s2)
    assert 10.0 - st.s == pytest.approx(stop, abs=B.cruise_speed_m_s * DT)
    assert st.dh == -B.descent_speed_m_s
    assert st.dds == pytest.approx(-B.forward_decel_m_s2, rel=1e-2)  # a_stop ≈ β11
    while st.loc == am.L_R0F:
        st = am.step(st, DT, st.s, st.h, tc)
    assert st.loc == am.L_HLZ
    assert st.s == pytest.approx(10.0, abs=1e-9)  # stops exactly on the landing point
    assert st.ds == 0.0


def test_7_descends_at_beta4_holds_x_and_jumps_to_8_on_measured_touchdown():
    tc = tc_for()
    st = am.AutomatonState(am.L_HLZ, 10.0, 0.0, 0.0, 0.5, -B.descent_speed_m_s)
    st = am.step(st, DT, 10.0, B.touchdown_height_m + 0.01, tc)
    assert st.loc == am.L_HLZ
    assert st.h == pytest.approx(0.5 - B.descent_speed_m_s * DT)
    assert st.s == 10.0
    st = am.step(st, DT, 10.0, B.touchdown_height_m, tc)
    assert st.loc == am.FA_HLZ
    assert st.h == B.final_height_m and st.dh == 0.0


def test_8_holds_height_and_position():
    tc = tc_for()
    st = am.AutomatonState(am.FA_HLZ, 10.0, 0.0, 0.0, 0.0, 0.0)
    st2 = fly(st, tc, 5.0)
    assert st2 == st
    ref = am.reference(st2, tc)
    assert ref.p == (10.0, 0.0, 0.0) and ref.v == (0.0, 0.0, 0.0) and ref.a == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("loc", [am.R0V_RCF, am.M0V_RCF, am.R0V_MCF])
def test_early_jump_to_6_from_transit_locations_when_the_landing_zone_is_close(loc):
    """The paper: 2, 3 and 4 can go to L-R0F when the landing zone is very close."""
    tc = tc_for(distance=0.4)
    dh = 0.0 if loc == am.M0V_RCF else 0.1
    ds = B.cruise_speed_m_s if loc == am.R0V_MCF else 0.2
    st = am.AutomatonState(loc, 0.0, ds, 0.0, 0.5, dh)
    seen = [loc]
    for _ in range(5000):
        st = am.step(st, DT, st.s, st.h, tc)
        if st.loc != seen[-1]:
            seen.append(st.loc)
        if st.loc == am.L_HLZ:
            break
    assert am.M0V_MCF not in seen, seen
    assert am.L_R0F in seen
    assert st.s == pytest.approx(0.4, abs=1e-9)


def test_transit_only_never_lands():
    tc = tc_for(distance=3.0, transit_only=True)
    st = fly(am.AutomatonState(am.M0V_MCF, 0.0, B.cruise_speed_m_s, 0.0, 0.8, 0.0), tc, 20.0)
    assert st.loc == am.M0V_MCF
    assert st.s == pytest.approx(20.0 * B.cruise_speed_m_s)


def test_reference_on_a_diagonal_track_faces_along_it():
    tc = tc_for(distance=5.0, start=(1.0, 2.0, 0.0), direction=(3.0, 4.0))
    assert tc.t == pytest.approx((0.6, 0.8, 0.0))
    st = am.AutomatonState(am.M0V_MCF, 2.0, 0.3, 0.0, 0.7, 0.0)
    ref = am.reference(st, tc)
    assert ref.p == pytest.approx((1.0 + 1.2, 2.0 + 1.6, 0.7))
    assert ref.v == pytest.approx((0.18, 0.24, 0.0))


def test_planned_paper_mission_visits_the_papers_locations():
    p = plan(B, PointM(), PointM(x_m=10.0), False, 300.0)
    assert p.locations == (1, 2, 4, 5, 6, 7, 8)
    assert p.final_along_m == pytest.approx(10.0, abs=1e-9)
    assert 30.0 < p.duration_s < 45.0


def test_plan_at_3_5_m_s_commands_the_load_below_ground():
    """The paper's automaton cannot land from 3.5 m/s (no location stops the descent)."""
    fast = B.model_copy(update={"cruise_speed_m_s": 3.5})
    p = plan(fast, PointM(), PointM(x_m=200.0), False, 600.0)
    assert p.min_height_m < 0.0
