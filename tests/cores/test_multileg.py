"""Multi-leg routes (issue 14 item 3; docs/automaton.md, "Multi-leg routes"): the leg table, the
stop-and-go guards 15-18, the mission's ``route:`` block, and the three-leg example flown in
process on both plant models."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from companion import automaton as am
from companion import route_follow as rf
from companion.params import Betas
from longline.records.columns import INDEX as C
from longline.records.summary import summarize
from longline.sim.run import run
from mission.compile import plan, traj_const
from mission.schema import MissionError, PointM, load_mission, parse_mission

B = Betas()
DT = 0.004
EX = Path(__file__).resolve().parents[2] / "mission" / "examples"
WPS = [(5.0, 0.0), (5.0, 5.0)]
LAND = (10.0, 5.0)


def route_tc(speeds=(0.35, 0.3, 0.4), holds=(2.0, 3.0), places=(False, False), rests=(0.0, 1.0),
             releases=(False, False)):
    legs = rf.leg_table((0.0, 0.0), WPS + [LAND], list(speeds), list(holds) + [0.0],
                        list(places) + [False], list(rests) + [0.0], list(releases) + [False])
    return traj_const(B, PointM(), PointM(x_m=LAND[0], y_m=LAND[1]), False, False, legs)


def fly(tc, seconds, until=None):
    """Step the automaton with a load that tracks its reference; the states visited."""
    st = am.initial_state(tc)
    out = [st]
    for _ in range(int(round(seconds / DT))):
        st = am.step(st, DT, st.s, st.h, tc)
        out.append(st)
        if until is not None and st.loc == until:
            break
    return out


def test_leg_table_has_one_row_per_leg_and_refuses_a_short_leg():
    tc = route_tc()
    assert tc.legs.shape == (3, rf.N_LEG_COLS)
    assert tc.legs[1, rf.L_X0] == 5.0 and tc.legs[1, rf.L_TY] == 1.0 and tc.legs[2, rf.L_D] == 5.0
    assert tc.distance_m == pytest.approx(15.0)
    with pytest.raises(ValueError, match="leg 1"):
        rf.leg_table((0.0, 0.0), [(5.0, 0.0), (5.01, 0.0)], [0.3, 0.3], [0.0, 0.0], [False] * 2, [0.0] * 2)


def test_without_a_route_the_lookups_are_the_papers_fields():
    tc = traj_const(B, PointM(), PointM(x_m=10.0), False)
    assert tc.legs.shape[0] == 0 and rf.n_legs(tc) == 1 and rf.is_last(tc, 0)
    assert rf.origin(tc, 0) is tc.start or rf.origin(tc, 0) == tc.start
    assert rf.direction(tc, 0) == tc.t and rf.length(tc, 0) == tc.distance_m
    assert rf.speed(tc, 0) == tc.cruise_speed_m_s


def test_stop_and_go_visits_the_locations_in_order_and_stops_on_each_waypoint():
    tc = route_tc()
    states = fly(tc, 200.0, until=am.FA_HLZ)
    locs = [states[0].loc] + [b.loc for a, b in zip(states[:-1], states[1:]) if a.loc != b.loc]
    assert locs == [1, 2, 4, 5, 15, 16, 3, 5, 15, 16, 3, 5, 6, 7, 8]
    for leg, (x, y) in enumerate(WPS):
        hold = [s for s in states if s.loc == am.WH and s.leg == leg]
        ref = am.reference(hold[0], tc)
        assert ref.p[0] == pytest.approx(x, abs=1e-9) and ref.p[1] == pytest.approx(y, abs=1e-9)
        assert ref.v == (0.0, 0.0, 0.0) and ref.a == (0.0, 0.0, 0.0)  # the corner is taken at rest
        assert len(hold) * DT == pytest.approx(tc.legs[leg, rf.L_HOLD], abs=2 * DT)
    for leg in range(3):  # each leg cruises at its own speed
        cruise = [s.ds for s in states if s.loc == am.M0V_MCF and s.leg == leg]
        assert cruise and max(cruise) == pytest.approx(tc.legs[leg, rf.L_V])
    last = am.reference(states[-1], tc)
    assert (last.p[0], last.p[1]) == (pytest.approx(LAND[0], abs=1e-6), pytest.approx(LAND[1], abs=1e-6))


def test_a_release_hovers_its_settle_time_on_the_next_legs_origin_before_it_accelerates():
    tc = route_tc(releases=(False, True), rests=(0.0, 2.5))
    states = fly(tc, 200.0, until=am.FA_HLZ)
    locs = [states[0].loc] + [b.loc for a, b in zip(states[:-1], states[1:]) if a.loc != b.loc]
    assert locs == [1, 2, 4, 5, 15, 16, 3, 5, 15, 16, 19, 3, 5, 6, 7, 8]
    settle = [s for s in states if s.loc == am.WR]
    assert all(s.leg == 2 for s in settle)  # the harness fires the release when leg 2 begins
    assert len(settle) * DT == pytest.approx(2.5, abs=2 * DT)
    p = am.reference(settle[0], tc)
    assert math.dist(p.p[:2], WPS[1]) < 1e-9 and p.v == (0.0, 0.0, 0.0)


def test_reference_is_continuous_in_position_and_velocity_across_the_corners():
    tc = route_tc()
    states = fly(tc, 200.0, until=am.FA_HLZ)
    for a, b in zip(states[:-1], states[1:]):
        if a.leg != b.leg:
            ra, rb = am.reference(a, tc), am.reference(b, tc)
            assert math.dist(ra.p, rb.p) < 1e-9 and ra.v == rb.v == (0.0, 0.0, 0.0)


def test_payload_place_descends_rests_at_beta7_then_lifts_off_on_the_next_leg():
    tc = route_tc(places=(False, True), rests=(1.0, 1.5))
    states = fly(tc, 250.0, until=am.FA_HLZ)
    locs = [states[0].loc] + [b.loc for a, b in zip(states[:-1], states[1:]) if a.loc != b.loc]
    assert locs == [1, 2, 4, 5, 15, 16, 3, 5, 15, 16, 17, 18, 1, 2, 4, 5, 6, 7, 8]
    rest = [s for s in states if s.loc == am.PR]
    assert all(s.h == B.final_height_m and s.leg == 1 for s in rest)
    assert len(rest) * DT == pytest.approx(1.5, abs=2 * DT)
    climb = next(s for s in states if s.loc == am.LO and s.leg == 2)
    assert climb.dh == B.climb_rate_m_s
    p = am.reference(climb, tc).p
    assert (p[0], p[1]) == (pytest.approx(5.0), pytest.approx(5.0))


def _yaml(route: str, extra: str = "") -> dict:
    import yaml

    return yaml.safe_load(f"schema: longline.mission/1\nlanding_point: {{x_m: 10.0, y_m: 5.0}}\n"
                          f"route:\n{route}\n{extra}")


def test_a_mission_without_route_means_what_it_did():
    m = load_mission(EX / "paper-mass.yaml")
    assert m.route is None and m.route_legs.shape[0] == 0 and m.route_releases == []
    assert m.distance_m == pytest.approx(10.0)


def test_route_block_errors_name_the_field():
    ok = "  waypoints:\n    - {x_m: 5.0, y_m: 0.0, release_kg: 0.02}\n"
    m = parse_mission(_yaml(ok))
    assert m.route_releases == [(1, -0.02)] and m.distance_m == pytest.approx(5.0 + math.hypot(5.0, 5.0))
    cases = {
        "route: a multi-leg route needs phases: full": _yaml(ok, "phases: transit\nbetas: {transit_end_m: 1.0}"),
        "route.waypoints: leg 1": _yaml("  waypoints:\n    - {x_m: 10.0, y_m: 5.01}\n"),
        "route.waypoints.0.release_kg: all": _yaml("  waypoints:\n    - {x_m: 5.0, release_kg: all}\n"),
        "route.waypoints.0.release_kg: the drops can leave": _yaml(
            "  waypoints:\n    - {x_m: 5.0, release_kg: 0.09}\n"),
        "release_kg: a mass": _yaml("  waypoints:\n    - {x_m: 5.0, release_kg: -1}\n"),
        "waypoints": _yaml("  waypoints: []\n"),
    }
    for needle, data in cases.items():
        with pytest.raises(MissionError, match=needle.replace(".", r"\.").replace("(", r"\(")):
            parse_mission(data)


def test_planned_three_leg_route_visits_both_waypoints():
    m = load_mission(EX / "three-leg-drops.yaml")
    p = plan(m.betas, m.start, m.landing, False, 300.0, legs=m.route_legs)
    assert p.locations.count(am.WH) == 2 and p.locations[-1] == am.FA_HLZ and math.isfinite(p.duration_s)


def _corner_errors(r):
    L = r.log
    loc, ep, t = L[:, C["location"]].astype(int), L[:, C["load_pos_err_m"]], L[:, C["t_s"]]
    wd = np.flatnonzero((loc[1:] == am.WD) & (loc[:-1] != am.WD)) + 1
    out = np.flatnonzero((loc[:-1] == am.WH) & (loc[1:] != am.WH)) + 1
    return [float(ep[a:np.searchsorted(t, t[b] + 5.0)].max()) for a, b in zip(wd, out)]


@pytest.mark.parametrize("name, land_tol, corner_tol", [("three-leg-drops", 0.03, 0.1),
                                                        ("three-leg-drops-realistic", 0.1, 0.3)])
def test_three_leg_route_with_a_partial_drop_flies_on_both_plants(name, land_tol, corner_tol):
    m = load_mission(EX / f"{name}.yaml")
    r = run(m)
    s = summarize(r)
    assert r.status == "completed" and s["landing_error_m"] < land_tol
    assert len(_corner_errors(r)) == 2 and max(_corner_errors(r)) < corner_tol
    (k,) = r.event_steps  # the release fired when the automaton left the second waypoint's hold
    L = r.log
    assert int(L[k, C["location"]]) == am.WR and L[k + 1, C["mass_true_kg"]] == pytest.approx(0.065)
    assert s["mass_final_estimate_kg"] == pytest.approx(0.065, rel=0.1)
