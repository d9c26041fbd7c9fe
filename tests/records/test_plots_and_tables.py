"""Issue 16 item 8, the command line and plot parts: sweep tables keep their units, ``longline
params`` lists a mass event's fields, ``longline --version``, and the Figure 5 plots: panel (h)
says why it is empty in a MAVLink run, mass events and a run's abnormal end are marked, a
diverged run's title says so, the location axis has integer ticks.

The plots are checked on the figure object (``longline.records.plots.build_figure5``), not on
pixels; their logs are made here, column by column (the columns of ``longline.records.columns``).
"""

from __future__ import annotations

import io
import json
from importlib.metadata import version
from pathlib import Path

import numpy as np
from rich.console import Console

from longline.records.columns import INDEX, NCOL
from longline.tools.harness import detail, run_longline

ROOT = Path(__file__).resolve().parents[2]


def synthetic_log(n: int = 2001, t_end_s: float = 40.0, drop_at_s: float = 20.0, mavlink: bool = False) -> np.ndarray:
    """A flight log with the shape of the real ones: locations 1..8, a 0.02 kg drop at ``drop_at_s``."""
    log = np.zeros((n, NCOL))
    t = np.linspace(0.0, t_end_s, n)
    log[:, INDEX["t_s"]] = t
    log[:, INDEX["location"]] = np.minimum(8, 1 + np.floor(8 * t / (t_end_s + 1e-9)))
    log[:, INDEX["load_x_m"]] = 10.0 * t / t_end_s
    log[:, INDEX["ref_x_m"]] = 10.0 * t / t_end_s
    log[:, INDEX["mass_true_kg"]] = np.where(t < drop_at_s, 0.085, 0.065)
    log[:, INDEX["mass_est_kg"]] = log[:, INDEX["mass_true_kg"]] * (1 - np.exp(-t))
    log[:, INDEX["thrust_n"]] = 5.0
    log[:, INDEX["tau_y_n_m"]] = np.nan if mavlink else 1e-3 * np.sin(t)
    return log


def texts(ax) -> list[str]:
    return [t.get_text() for t in ax.texts]


def test_panel_h_empty_in_a_mavlink_run_says_why():
    from longline.records.plots import build_figure5

    fig = build_figure5([("paper-mass", synthetic_log(mavlink=True))], "paper-mass (MAVLink)")
    h = fig.axes[7]
    assert h.get_title("left").startswith("(h)")
    note = " ".join(texts(h))
    assert "MAVLink" in note and "moment" in note, note
    fig_sim = build_figure5([("paper-mass", synthetic_log())], "paper-mass")
    assert not [t for t in fig_sim.axes[7].texts if t.get_gid() == "empty-note"], "a sim run has its moment"


def test_mass_events_are_marked_on_every_panel():
    from longline.records.plots import PANELS, build_figure5, mass_events

    log = synthetic_log(drop_at_s=20.0)
    ev = mass_events(log)
    assert len(ev) == 1 and abs(ev[0][0] - 20.0) < 0.05 and abs(ev[0][1] + 0.02) < 1e-9, ev
    fig = build_figure5([("paper-mass", log)], "paper-mass")
    for ax in fig.axes[:len(PANELS)]:
        xs = [ln.get_xdata()[0] for ln in ax.lines if ln.get_gid() == "mass-event"]
        assert xs and abs(xs[0] - ev[0][0]) < 1e-9, (ax.get_title("left"), xs)
    mass_ax = fig.axes[8]
    assert mass_ax.get_title("left").startswith("(i)") and "-20 g" in texts(mass_ax), texts(mass_ax)
    assert "mass events" in fig._suptitle.get_text()


def test_a_diverged_run_says_so_in_the_title_and_marks_its_end():
    from longline.records.plots import build_figure5

    log = synthetic_log(t_end_s=12.3)
    fig = build_figure5([("paper-mass", log)], "paper-mass (MAVLink)", status="diverged")
    title = fig._suptitle.get_text()
    assert "DIVERGED" in title and "12.3 s" in title, title
    ends = [ln for ln in fig.axes[0].lines if ln.get_gid() == "end-mark"]
    assert ends and abs(ends[0].get_xdata()[0] - 12.3) < 1e-9
    assert "diverged" in texts(fig.axes[0])
    ok = build_figure5([("paper-mass", log)], "paper-mass", status="completed")
    assert "DIVERGED" not in ok._suptitle.get_text()
    assert not [ln for ln in ok.axes[0].lines if ln.get_gid() == "end-mark"]
    # overlaid runs (a sweep): the title counts the runs that did not complete
    many = build_figure5([("a", log), ("b", log)], "sweep", status=["completed", "aborted"])
    assert "1 of 2 runs did not complete (aborted)" in many._suptitle.get_text()


def test_location_axis_has_integer_ticks():
    from longline.records.plots import build_figure5

    fig = build_figure5([("paper-mass", synthetic_log())], "paper-mass")
    loc = fig.axes[9]
    assert loc.get_title("left").startswith("(j)")
    fig.canvas.draw()
    lo, hi = loc.get_ylim()
    ticks = [t for t in loc.get_yticks() if lo <= t <= hi]
    assert ticks and all(float(t).is_integer() for t in ticks), ticks


def test_write_outputs_passes_the_status_to_the_plot(tmp_path, check_png):
    """The writer of a flight's files titles its plot with the summary's status."""
    from longline.records.logfile import write_files
    from longline.records.summary import FlightRecord
    from mission.schema import load_mission

    m = load_mission(ROOT / "mission" / "examples" / "paper-mass.yaml")
    r = FlightRecord(mission=m, log=synthetic_log(t_end_s=12.3), status="diverged", event_steps=(),
                     wall_time_s=1.0)
    write_files(r, tmp_path, {"status": "diverged"}, mission_json=False)
    check_png(tmp_path / "plots.png", min_bytes=10_000)


def test_sweep_tables_keep_their_units():
    from longline.cli.sim_cmds import _sweep_tables

    row = {"run": "m=0.075", "status": "completed", "stable": True, "success": True, "final_location": 8,
           "landing_error_m": 0.0006, "mass_settle_s": [2.1, 1.9], "mass_overshoot_kg": [0.001, 0.002],
           "peak_thrust_n": 5.2}
    table = {"sweep": "paper-mass", "figure": "Figure 5 [paper]", "wall_time_s": 3.0, "jobs": 2,
             "backend": "local", "runs": [row], "success": {"succeeded": 1, "of": 1}}
    c = Console(width=160, record=True, file=io.StringIO())
    for t in _sweep_tables(table):
        c.print(t)
    text = c.export_text()
    for unit in ("[mm]", "[s]", "[kg]", "[N]", "Figure 5 [paper]"):
        assert unit in text, text


def test_params_lists_the_fields_of_a_mass_event():
    r = run_longline("params", "--json")
    assert r.returncode == 0, detail(r)
    rows = {x["name"]: x for x in json.loads(r.stdout)}
    for name in ("events[].at_time_s", "events[].at_load_along_m", "events[].mass_change_kg"):
        assert name in rows, sorted(rows)[:40]
    assert rows["events[].mass_change_kg"]["unit"] == "kg"
    assert rows["events[].at_time_s"]["min"] == 0.0
    table = run_longline("params")
    assert table.returncode == 0 and "events[].mass_change_kg" in table.stdout, detail(table)


def test_version():
    r = run_longline("--version")
    assert r.returncode == 0, detail(r)
    assert r.stdout.startswith(f"longline {version('longline')} (Python 3."), r.stdout
