"""Closed loop: the paper's scenarios flown in process (plant + autopilot + companion)."""

from __future__ import annotations

import numpy as np
import pytest

from longline.records.columns import C_ROT, COLUMNS
from longline.records.summary import summarize
from longline.sim import run as sim
from longline.tools.sweep import SWEEPS, base_mission, plan


def missions(sd):
    """The sweep's missions (the paper sweeps have no invalid points)."""
    return [p.mission for p in plan(sd, base_mission(sd))]
from mission.examples import EXAMPLES
from mission.schema import load_mission

C = {n: i for i, n in enumerate(COLUMNS)}


@pytest.fixture(scope="module")
def paper_mass():
    out = []
    for m in missions(SWEEPS["paper-mass"]):
        r = sim.run(m)
        out.append((m, r, summarize(r)))
    return out


def test_every_paper_mass_run_visits_the_papers_locations_and_lands(paper_mass):
    for m, _, s in paper_mass:
        assert s["status"] == "completed", m.name
        assert s["stable"], m.name
        assert s["locations_visited"] == [1, 2, 4, 5, 6, 7, 8], m.name
        assert s["final_location"] == 8
        assert s["landing_error_m"] < 0.01, m.name


def test_mass_estimate_settles_within_2_5_s_of_the_start_and_of_the_drop(paper_mass):
    for m, _, s in paper_mass:
        assert len(s["mass_settle_s"]) == 2, "the start and the drop at x = 5 m"
        assert all(x is not None and x <= 2.5 for x in s["mass_settle_s"]), (m.name, s["mass_settle_s"])
        assert s["mass_true_kg"][1] == pytest.approx(m.vehicle.load_mass_kg - 0.02)


def test_mass_estimate_never_exceeds_the_true_mass_by_more_than_6_percent(paper_mass):
    for m, _, s in paper_mass:
        for over, true in zip(s["mass_overshoot_kg"], s["mass_true_kg"]):
            assert over <= 0.06 * true, (m.name, over / true)


def test_drop_happens_when_the_load_passes_x_5(paper_mass):
    for _, r, _ in paper_mass:
        k = r.event_steps[0]
        assert r.log[k - 1, C["load_x_m"]] < 5.0 <= r.log[k, C["load_x_m"]]  # detected at step k
        assert r.log[k + 1, C["mass_true_kg"]] == pytest.approx(r.log[k, C["mass_true_kg"]] - 0.02)


def test_thrust_peaks_only_at_the_start_and_at_the_drop(paper_mass):
    """Sec. 7: the thrust 'only presents a large peak when the mass change occurs'."""
    for _, r, _ in paper_mass:
        f = r.log[:, C["thrust_n"]]
        t = r.log[:, C["t_s"]]
        t_drop = t[r.event_steps[0] + 1]
        steady = np.median(f[(t > 20) & (t < 30)])
        away = (t > 8.0) & (np.abs(t - t_drop) > 3.0)
        assert np.max(np.abs(f[away] - steady)) < 0.2 * steady


def test_load_sinks_below_the_ground_at_liftoff_as_in_the_paper(paper_mass):
    """The paper's plant has no ground; with m̂ starting at 0 the load sinks ~0.2 m."""
    for _, r, s in paper_mass:
        assert -0.3 < s["min_load_z_m"] < -0.1


def test_paper_velocity_runs_reach_and_hold_their_cruise_speed():
    for m in missions(SWEEPS["paper-velocity"]):
        r = sim.run(m)
        s = summarize(r)
        assert s["stable"] and s["status"] == "completed", m.name
        assert s["final_location"] == 5
        v = m.betas.cruise_speed_m_s
        t, vx = r.log[:, C["t_s"]], r.log[:, C["load_vx_m_s"]]
        late = t > t[-1] - 3.0
        assert np.all(np.abs(vx[late] - v) < 0.02 * v + 0.005), m.name
        assert all(x is not None and x <= 2.5 for x in s["mass_settle_s"]), m.name


def test_paper_fast_transit_reaches_3_5_m_s():
    m = load_mission(EXAMPLES / "paper-fast.yaml")
    r = sim.run(m)
    s = summarize(r)
    assert s["stable"], s
    vx = r.log[:, C["load_vx_m_s"]]
    assert abs(vx[-1] - 3.5) < 0.05
    assert 3 in s["locations_visited"]  # at 3.5 m/s the climb stops before cruise is reached


def test_diagonal_firefighting_mission_lands_on_its_point():
    m = load_mission(EXAMPLES / "firefighting.yaml")
    s = summarize(sim.run(m))
    assert s["stable"] and s["final_location"] == 8
    assert s["landing_error_m"] < 0.01
    assert all(x is not None and x <= 2.5 for x in s["mass_settle_s"])


def test_projection_keeps_the_estimate_inside_its_bounds():
    """True mass above the declared upper bound: the estimate saturates, nothing blows up."""
    base = load_mission(EXAMPLES / "paper-velocity.yaml")
    data = base.model_dump()
    data.pop("schema_")
    data["companion"]["estimator"]["max_mass_kg"] = 0.05
    from mission.schema import Mission

    m = Mission.model_validate(data)
    r = sim.run(m)
    m_hat = r.log[:, C["mass_est_kg"]]
    assert np.all(np.isfinite(r.log[:, :C_ROT]))  # (the paper plant logs no rotors: NaN)
    assert m_hat.min() >= 0.0 and m_hat.max() <= 0.05
    assert m_hat.max() == 0.05  # it did hit the bound


def test_runs_are_deterministic():
    m = load_mission(EXAMPLES / "paper-mass.yaml")
    a, b = sim.run(m), sim.run(m)
    assert np.array_equal(a.log, b.log, equal_nan=True)
