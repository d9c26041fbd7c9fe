"""The robustness grid (issue 12 item 4; longline/tools/robustness.py) and the in-process
degraded observations and setpoint link it flies with (longline/sim/plants.py, kernel.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from longline.records import columns as C
from longline.records.summary import summarize
from longline.sim.run import build, link_schedule, run
from longline.tools import robustness as R
from longline.tools import sweep as S
from longline.tools.sweeps import run_sweep
from mission.examples import EXAMPLES
from mission.schema import MissionError, load_mission, parse_mission

COL = {n: i for i, n in enumerate(C.COLUMNS)}


def _mission(name: str, **over):
    m = load_mission(EXAMPLES / name)
    d = m.model_dump(by_alias=False)
    d.pop("schema_", None)
    for k, val in over.items():
        node, parts = d, k.split("__")
        for p in parts[:-1]:
            node = node[p]
        node[parts[-1]] = val
    return parse_mission(d, m.name)


def test_latin_hypercube_is_seeded_and_stratified():
    a, b = R.points("default"), R.points("default")
    assert [p.values for p in a] == [p.values for p in b]  # seeded
    n = len(a)
    for d in R.DIMS:
        xs = sorted(p.values[d.key] for p in a)
        assert d.lo <= xs[0] and xs[-1] <= d.hi
        u = [(np.log(x / d.lo) / np.log(d.hi / d.lo)) if d.log else (x - d.lo) / (d.hi - d.lo) for x in xs]
        # one point per stratum (up to the rounding of the printed value)
        assert sorted(min(int(x * n + 1e-6), n - 1) for x in u) == list(range(n)) or len(set(xs)) >= n - 2
    with pytest.raises(ValueError, match="default or full"):
        R.points("most")


def test_mission_of_applies_every_dimension():
    base = S.base_mission(S.SWEEPS["robustness"])
    p = R.GridPoint(3, {"load_mass_kg": 0.1, "mass_guess": 1.5, "cruise_speed_m_s": 2.0, "wind_m_s": 5.0,
                        "mismatch": 1.2, "latency_ms": 80.0, "loss": 0.1}, 1003)
    m = R.mission_of(base, p, "paper")
    assert m.companion.controller == "paper" and m.name == "robustness-0003-paper"
    assert m.vehicle.load_mass_kg == 0.1 and m.companion.estimator.initial_mass_kg == pytest.approx(0.15)
    assert m.betas.cruise_speed_m_s == 2.0
    assert m.landing.x_m == pytest.approx(R.track_m(2.0, 0.35, 0.35))
    assert m.plant.wind.mean_speed_m_s == 5.0 and m.plant.wind.turbulence_sigma_m_s == pytest.approx(1.0)
    assert m.vehicle.quad_mass_kg == pytest.approx(1.2 * base.vehicle.quad_mass_kg)
    assert m.companion.model.quad_mass_kg == base.companion.model.quad_mass_kg  # the model stays nominal
    assert m.plant.link.latency_ms == 80.0 and m.plant.link.loss_probability == 0.1
    assert m.plant.sensors.load_rate_hz == 10.0 and m.plant.sensors.load_latency_s == 0.05
    q = R.mission_of(base, p, "robust")
    assert q.plant.wind.seed == m.plant.wind.seed and q.plant.link.seed == m.plant.link.seed  # same seeds


def test_success_and_verdicts():
    calm = _mission("robustness.yaml", plant__wind__mean_speed_m_s=0.0)
    windy = _mission("robustness.yaml", plant__wind__mean_speed_m_s=2.0)
    ok = {"status": "completed", "stable": True, "landing_error_m": 0.07, "min_body_z_m": 0.0,
          "rotors_within_limits": True}
    assert R.success(ok, windy) and not R.success(ok, calm)  # 0.10 m with wind, 0.05 m without
    assert R.success({**ok, "landing_error_m": 0.04}, calm)
    assert not R.success({**ok, "stable": False}, windy)
    assert not R.success({**ok, "rotors_within_limits": False}, windy)
    assert not R.success({**ok, "min_body_z_m": -0.05}, windy)
    assert not R.success({**ok, "status": "diverged"}, windy)
    rows = [{"controller": "robust", "success": True, "status": "completed"}] * 19 + \
           [{"controller": "robust", "success": False, "status": "timeout"}] + \
           [{"controller": "paper", "success": False, "status": "diverged"}] * 20
    v = R.verdicts(rows)
    assert v["robust"].startswith("robust: 19/20") and "meets" in v["robust"]
    assert v["paper"].startswith("paper: 0/20") and "below" in v["paper"] and "diverged 20" in v["paper"]


def test_link_schedule_draws_from_the_fault_model():
    m = _mission("paper-mass-realistic.yaml", plant__link={"latency_ms": 40.0, "jitter_ms": 0.0,
                                                         "loss_probability": 0.1, "seed": 5})
    su = build(m)
    due = link_schedule(m, su.ratio, su.dt_s, su.n_max)
    sent = np.arange(len(due)) * su.ratio
    kept = due >= 0
    assert 0.05 < 1.0 - kept.mean() < 0.15  # ~10 % lost
    assert np.all(due[kept] - sent[kept] == int(round(0.040 / su.dt_s)))  # 40 ms late
    assert np.array_equal(due, link_schedule(m, su.ratio, su.dt_s, su.n_max))  # seeded
    assert len(link_schedule(_mission("paper-mass-realistic.yaml"), su.ratio, su.dt_s, su.n_max)) == 0


def test_bad_link_and_fix_parameters_are_refused():
    with pytest.raises(MissionError, match="jitter_ms"):
        _mission("paper-mass-realistic.yaml", plant__link={"latency_ms": 10.0, "jitter_ms": 20.0})
    with pytest.raises(MissionError, match="load_latency_s"):
        _mission("paper-mass-realistic.yaml", plant__sensors__load_rate_hz=10.0, plant__sensors__load_latency_s=0.5)


@pytest.mark.slow
def test_degraded_observations_and_lossy_link_fly_the_paper_mass_mission():
    """10 Hz, 2 cm, 50 ms-late load fixes through the EKF, and a 50 ms / 5 % lossy setpoint link:
    robust completes and lands; the companion's load state is the EKF's (not the truth)."""
    m = _mission("paper-mass-realistic.yaml", plant__sensors__load_rate_hz=10.0,
                 plant__sensors__load_latency_s=0.05, plant__sensors__load_position_noise_std_m=0.02,
                 plant__sensors__load_velocity_noise_std_m_s=0.05,
                 plant__link={"latency_ms": 50.0, "jitter_ms": 0.0, "loss_probability": 0.05, "seed": 1})
    r = run(m)
    s = summarize(r)
    assert s["status"] == "completed" and s["stable"], s
    assert s["landing_error_m"] < 0.10 and s["rotors_within_limits"]
    assert s["max_load_pos_err_m"] < 0.3, s["max_load_pos_err_m"]  # 0.15 m; the lift-off bounce was 1.5 m
    assert abs(s["mass_final_estimate_kg"] - 0.065) < 0.1 * 0.065


@pytest.mark.slow
def test_cli_sweep_robustness_small_grid(tmp_path, monkeypatch):
    """Two points, both controllers, on the local pool: sweep.json, two heat maps, two verdicts."""
    monkeypatch.setattr(R, "DEFAULT_POINTS", 2)
    table = run_sweep("robustness", tmp_path / "out", jobs=2, progress=False)
    saved = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert saved["points"] == 2 and len(saved["runs"]) == 4
    assert {r["controller"] for r in saved["runs"]} == {"paper", "robust"}
    assert set(table["verdict"]) == {"paper", "robust"}
    for c in R.CONTROLLERS:
        assert (tmp_path / "out" / f"heatmap-{c}.png").stat().st_size > 1000
    with pytest.raises(S.SweepError, match="grid"):
        S.run_sweep("paper-fast", tmp_path / "x", grid="full", progress=False)
