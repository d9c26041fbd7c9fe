"""``longline log`` (longline/cli/log_cmds.py, longline/records/flight_log.py, docs/logs.md) on a
real flight: ``longline sim paper-mass`` (with its plots, so the MCAP is written by the child
process beside them) leaves ``flight.mcap`` beside ``log.csv``; ``longline log`` sums up either
file the same way, converts MCAP -> CSV losslessly and CSV -> MCAP, re-draws the plots from
either, and refuses a file that is not a flight log (exit 2)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from longline.tools.harness import detail, run_longline

pytest.importorskip("mcap")

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("logcmd") / "run"
    res = run_longline("sim", str(ROOT / "mission" / "examples" / "paper-mass.yaml"), "--out", str(out), timeout=900)
    assert res.returncode == 0, detail(res)
    assert {"log.csv", "summary.json", "flight.mcap", "plots.png"} <= {p.name for p in out.iterdir()}
    return out


def summary(path: Path) -> dict:
    res = run_longline("log", str(path), "--json", timeout=300)
    assert res.returncode == 0, detail(res)
    return json.loads(res.stdout)


def test_summary_of_the_mcap_and_of_the_csv_agree(flight):
    s_m, s_c = summary(flight / "flight.mcap"), summary(flight / "log.csv")
    side = json.loads((flight / "summary.json").read_text())
    for s in (s_m, s_c):
        assert s["mission"] == "paper-mass" and s["status"] == side["status"] == "completed"
        assert s["final_location"] == side["final_location"] and s["final_location_name"] == "FA-HLZ"
        assert s["duration_s"] == pytest.approx(side["sim_time_s"], abs=0.02)
        assert s["mass_est_kg"]["last"] == pytest.approx(side["mass_final_estimate_kg"], rel=1e-6)
    for k in ("rows", "duration_s", "final_location", "locations_visited", "mass_est_kg", "mass_true_kg"):
        assert s_m[k] == s_c[k], k
    assert s_m["format"] == "mcap" and s_m["harness"] == "sim"
    ch = s_m["channels"]
    assert ch["/longline/row"]["messages"] == s_m["rows"] and ch["/quad/pose"]["schema"] == "foxglove.PoseInFrame"
    assert 0 < ch["/scene"]["messages"] < ch["/longline/mass"]["messages"] < ch["/longline/row"]["messages"]
    res = run_longline("log", str(flight / "flight.mcap"), timeout=300)  # the table
    assert res.returncode == 0 and "paper-mass" in res.stdout and "/longline/row" in res.stdout, detail(res)


def test_conversions_and_plots(flight, tmp_path, check_png):
    from longline.records import mcap_log as ml

    res = run_longline("log", str(flight / "flight.mcap"), "--to-csv", str(tmp_path / "back.csv"),
                       "--plots", str(tmp_path / "from-mcap.png"), timeout=600)
    assert res.returncode == 0, detail(res)
    cols, rows = ml.read_csv(flight / "log.csv")
    cols2, rows2 = ml.read_csv(tmp_path / "back.csv")
    assert cols2 == cols and np.array_equal(rows2, rows, equal_nan=True)
    check_png(tmp_path / "from-mcap.png")

    res = run_longline("log", str(flight / "log.csv"), "--to-mcap", str(tmp_path / "again.mcap"),
                       "--plots", str(tmp_path / "from-csv.png"), timeout=600)
    assert res.returncode == 0, detail(res)
    again, orig = ml.read_mcap(tmp_path / "again.mcap"), ml.read_mcap(flight / "flight.mcap")
    assert np.array_equal(again.rows, orig.rows, equal_nan=True) and again.counts == orig.counts
    assert again.meta["mission"] == "paper-mass" and json.loads(again.meta["landing"]) == [10.0, 0.0, 0.0]
    assert [e for e in again.events if e["kind"] == "location"] == [e for e in orig.events if e["kind"] == "location"]
    check_png(tmp_path / "from-csv.png")


def test_not_a_flight_log_is_refused(tmp_path):
    bad = tmp_path / "notes.txt"
    bad.write_text("hello\n")
    for path in (bad, tmp_path / "missing.mcap"):
        res = run_longline("log", str(path), timeout=120)
        assert res.returncode == 2 and "error" in res.stderr, detail(res)
