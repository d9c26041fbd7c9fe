"""An operator's day (issue 16 items 3, 4, 8): many flights per stack, outcomes that are true,
unfired events reported as such.

Quick tests: the summary of the in-process simulator and the companion's pure parts
(``companion.node.lifecycle``, ``companion.node.record``). Slow ones (``-m slow``) fly real
``longline plant`` and ``longline companion`` processes over MAVLink and Zenoh: several flights
on one stack, a return flight from the landing point, a land command mid-transit, a plant
restarted under an idle and under a flying companion, and a companion that cannot keep up.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import re
import time
from pathlib import Path

import pytest
import yaml

from longline.tools.harness import Observer, Rig, run_longline, tail, wait_until

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "mission" / "examples"


def write_mission(path: Path, **fields) -> Path:
    data = {"schema": "longline.mission/1", "name": path.stem, "phases": "full",
            "start": {"x_m": 0.0, "y_m": 0.0, "z_m": 0.0}, "landing_point": {"x_m": 3.0, "y_m": 0.0, "z_m": 0.0},
            "vehicle": {"load_mass_kg": 0.085}, "sim": {"hold_after_touchdown_s": 2.0}}
    data.update(fields)
    path.write_text(yaml.safe_dump(data))
    return path


# ------------------------------------------------------------------------------ item 8: the summary

def test_an_event_that_never_fires_is_reported_not_fired(tmp_path):
    """Its x lies past the landing point: not an event at t = 0, and the start's settling time
    stays the start's (it was filed under the event: ``[0.0, 0.0]``, ``[None, 2.18]``)."""
    from longline.records.summary import summarize
    from longline.sim.run import run
    from mission.schema import load_mission

    m = load_mission(write_mission(tmp_path / "late-drop.yaml",
                                   events=[{"at_load_along_m": 20.0, "mass_change_kg": -0.02}]))
    s = summarize(run(m))
    print("\n", {k: s[k] for k in ("mass_event_times_s", "mass_true_kg", "mass_settle_s", "mass_events_fired")})
    assert s["status"] == "completed"
    assert s["mass_event_times_s"] == [0.0, None]
    assert s["mass_true_kg"] == [0.085, None]
    assert s["mass_settle_s"][0] is not None and s["mass_settle_s"][1] is None
    assert s["mass_overshoot_kg"][1] is None
    assert s["mass_events_fired"] == [False]


def test_an_event_that_fires_keeps_its_figures(tmp_path):
    from longline.records.summary import summarize
    from longline.sim.run import run
    from mission.schema import load_mission

    m = load_mission(write_mission(tmp_path / "drops.yaml", events=[
        {"at_load_along_m": 20.0, "mass_change_kg": -0.01}, {"at_load_along_m": 1.5, "mass_change_kg": -0.02}]))
    s = summarize(run(m))
    t = s["mass_event_times_s"]
    assert t[0] == 0.0 and t[1] is None and t[2] > 5.0, t
    assert s["mass_true_kg"][2] == pytest.approx(0.065)
    assert all(x is not None for x in (s["mass_settle_s"][0], s["mass_settle_s"][2])), s["mass_settle_s"]
    assert s["mass_events_fired"] == [False, True]


def test_an_event_without_mass_change_is_refused(tmp_path):
    """It took 0.02 kg silently."""
    from mission.schema import MissionError, load_mission

    with pytest.raises(MissionError, match=r"events\.0\.mass_change_kg: Field required"):
        load_mission(write_mission(tmp_path / "no-change.yaml", events=[{"at_time_s": 5.0}]))
    res = run_longline("validate", str(tmp_path / "no-change.yaml"), timeout=300)
    assert res.returncode == 2 and "events.0.mass_change_kg" in res.stdout + res.stderr, res


# ------------------------------------------------------------------------------ item 4: outcomes

def test_summary_figures_only_where_they_mean_something(tmp_path):
    """A flight cut short has no landing error and no stability verdict; one flown to the end has."""
    from longline.records.summary import summarize
    from longline.sim.run import run
    from mission.schema import load_mission

    r = run(load_mission(write_mission(tmp_path / "hop.yaml")))
    done = summarize(r)
    assert done["status"] == "completed" and done["stable"] is True and done["landing_error_m"] < 0.01
    for status in ("landed-early", "aborted", "link-lost"):
        s = summarize(dataclasses.replace(r, status=status))
        assert s["status"] == status and s["stable"] is None and s["landing_error_m"] is None, s
    for status in ("diverged", "timeout", "landing-timeout"):
        s = summarize(dataclasses.replace(r, status=status))
        assert s["stable"] is False and s["landing_error_m"] is None, s
    s = summarize(dataclasses.replace(r, status="overran"))
    assert s["stable"] is True and s["landing_error_m"] == done["landing_error_m"]


def test_overrun_monitor_counts_warns_and_rate_limits():
    from companion.node.lifecycle import OVERRUN_STATUS_FRACTION, OverrunMonitor

    mon = OverrunMonitor(0.004)
    mon.start(0, 100.0)
    t, wall, warnings = 0, 100.0, []
    for k in range(2000):  # 8 s of vehicle time at 250 Hz, every 4th step 3 periods late
        dt = 0.016 if k % 4 == 3 else 0.004
        t += int(dt * 1e6)
        wall += dt * 2.0  # the vehicle clock at 0.5x the wall clock
        w = mon.step(dt, t, wall, 4 if k % 4 == 3 else 1)  # the late ones: 3 reports superseded
        if w is not None:
            warnings.append((wall, w))
    f = mon.figures()
    print("\n", f, warnings[0][1])
    assert f["deadline_misses"] == f["reports_skipped"] == 3 * 500 and f["control_periods"] == 2000
    assert f["late_fraction"] == pytest.approx(1500 / 3500, rel=1e-5)
    assert f["late_fraction"] > OVERRUN_STATUS_FRACTION
    assert f["worst_late_ms"] == pytest.approx(12.0)
    assert f["vehicle_clock_rate"] == pytest.approx(0.5, rel=1e-3)
    assert mon.overran()
    assert warnings and "control periods skipped" in warnings[0][1] and "0.50x" in warnings[0][1]
    gaps = [b[0] - a[0] for a, b in zip(warnings, warnings[1:])]
    assert all(g >= 5.0 for g in gaps), gaps  # at most one warning per 5 s of wall time
    ok = OverrunMonitor(0.004)
    ok.start(0, 0.0)
    for k in range(1, 1000):
        assert ok.step(0.004, k * 4000, k * 0.004) is None
    assert not ok.overran() and ok.figures()["late_fraction"] == 0.0
    lossy = OverrunMonitor(0.004)  # a lossy link: periods lost, their reports never came: no overrun
    lossy.start(0, 0.0)
    for k in range(1, 1000):
        assert lossy.step(0.008 if k % 5 == 0 else 0.004, k * 4000, k * 0.004, 1) is None
    assert lossy.figures()["deadline_misses"] > 0 and not lossy.overran()


def test_boot_watch_sees_the_clock_go_back_not_reordering():
    from companion.node.lifecycle import BootWatch

    w = BootWatch()
    assert w.seen("attitude", 50_000_000) is None
    assert w.seen("attitude", 49_900_000) is None  # a late datagram: not a boot
    why = w.seen("attitude", 12_000)
    assert why is not None and "50.000 s" in why and "0.012 s" in why
    assert w.seen("attitude", 16_000) is None


# ------------------------------------------------------------------------------ item 3: placement, folders

def test_a_mission_is_flown_from_where_the_load_rests():
    from companion.node.lifecycle import PlacementError, place_mission
    from mission.schema import load_mission

    m = load_mission(EXAMPLES / "paper-mass.yaml")
    assert place_mission(m, (0.3, -0.2, 0.0)) == (m, None)  # within 0.5 m: as written
    moved, off = place_mission(m, (10.0, 0.0, 0.0))  # where the last flight landed
    assert off == (10.0, 0.0)
    assert (moved.start.x_m, moved.landing.x_m, moved.landing.y_m) == (10.0, 20.0, 0.0)
    assert moved.events == m.events  # along-track triggers are relative to the start already
    route = load_mission(EXAMPLES / "three-leg-drops.yaml")
    moved, off = place_mission(route, (2.0, -1.0, 0.0))
    assert [(w.x_m - v.x_m, w.y_m - v.y_m) for w, v in zip(moved.route.waypoints, route.route.waypoints)] == \
        [(2.0, -1.0)] * len(route.route.waypoints)
    with pytest.raises(PlacementError, match="placement: absolute"):
        place_mission(m.model_copy(update={"placement": "absolute"}), (10.0, 0.0, 0.0))


def test_validate_says_where_a_companion_flies_the_mission_from(tmp_path):
    def said(res) -> str:  # rich wraps long lines at 80 columns
        assert res.returncode == 0, res
        return " ".join(res.stdout.split())

    rel = run_longline("validate", str(write_mission(tmp_path / "rel.yaml")), timeout=300)
    assert "placement: relative — a companion flies it from where the load rests" in said(rel)
    ab = run_longline("validate", str(write_mission(tmp_path / "abs.yaml", placement="absolute")), timeout=300)
    assert "placement: absolute — a companion flies it only with the load within 0.5 m of start (0, 0)" in said(ab)


def test_each_flight_gets_its_own_folder_and_a_row_in_the_index(tmp_path):
    from companion.node.record import INDEX_COLUMNS, FlightRecorder
    from longline.sim.run import run
    from mission.schema import load_mission

    m = load_mission(write_mission(tmp_path / "hop.yaml"))
    r = run(m)
    rows = r.log[::4].tolist()  # the companion's rows come at the control rate
    out = tmp_path / "runs"
    rec = FlightRecorder(out, on_error=lambda s: pytest.fail(s), per_flight=True)
    t0 = 1_797_584_472.0  # 2026-12-18T09:01:12Z
    for k in range(2):  # the same mission, the same second: never the same folder
        rec.clear(m, t0)
        rec.open(m, 0.004)
        for row in rows:
            rec.add(row)
        rec.finish("completed" if k == 0 else "landed-early", 1.0, {"reason": None if k == 0 else "land command"})
    folders = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert folders == ["20261218T090112Z-hop", "20261218T090112Z-hop-2"]
    for f in folders:
        assert (out / f / "log.csv").stat().st_size > 1000 and (out / f / "summary.json").is_file()
    with open(out / "flights.csv") as fh:
        index = list(csv.DictReader(fh))
    assert tuple(index[0]) == INDEX_COLUMNS
    assert [(x["folder"], x["status"], x["mission"]) for x in index] == [
        ("20261218T090112Z-hop", "completed", "hop"), ("20261218T090112Z-hop-2", "landed-early", "hop")]
    assert index[0]["started_utc"] == "2026-12-18T09:01:12Z" and index[1]["reason"] == "land command"
    one = FlightRecorder(tmp_path / "one", on_error=lambda s: pytest.fail(s))  # --exit-when-done: OUT itself
    one.clear(m, t0)
    one.open(m, 0.004)
    for row in rows:
        one.add(row)
    one.finish("completed", 1.0, {})
    assert (tmp_path / "one" / "summary.json").is_file() and not (tmp_path / "one" / "flights.csv").exists()


# ------------------------------------------------------------------------------ real processes

def ok(res, rig: Rig) -> str:
    assert res.returncode == 0, f"{res.args[-4:]}: exit {res.returncode}\n{res.stdout}\n{res.stderr}\n{rig.diag()}"
    return res.stdout


def cli(*args: str):
    """``longline ARGS``; asked again while the companion answers "busy" (its loop took over 5 s
    to serve the request on a loaded machine: the request is still served)."""
    for _ in range(5):
        res = run_longline(*args, timeout=300)
        if "companion busy" not in res.stderr + res.stdout:
            return res
        time.sleep(2.0)
        if args[:2] == ("cmd", "start"):  # served late: flying (or done) is the answer
            st = run_longline("cmd", "status", *args[2:], timeout=300)
            if any(f"phase={p}" in st.stdout for p in ("starting", "flying", "landing")):
                return st
    return res


def finished(obs, n: int) -> list[str]:
    """The texts of the first ``n`` "flight finished" events (waits for them)."""
    return [t for t in obs.texts() if "flight finished" in t][:n]


def wait_finished(rig: Rig, obs, n: int, timeout: float = 900.0) -> str:
    wait_until(lambda: len(finished(obs, n)) >= n, timeout, f"flight {n} to finish", rig.diag, period=0.3)
    return finished(obs, n)[n - 1]


def wait_idle(rig: Rig, timeout: float = 600.0) -> None:
    wait_until(lambda: "phase=idle" in cli("cmd", "status", "--vehicle", rig.vehicle).stdout, timeout,
               "the companion to be idle", rig.diag, period=0.5)


def observer(rig: Rig) -> Observer:
    """A Zenoh observer that lasts the whole test (the rig's stops after 240 s)."""
    o = Observer(rig.vehicle, rig.tmp, None, duration_s=3600.0)
    rig.procs.append(o)
    return o


def flight_summaries(runs: Path) -> list[dict]:
    with open(runs / "flights.csv") as fh:
        index = list(csv.DictReader(fh))
    return [dict(row, summary=json.loads((runs / row["folder"] / "summary.json").read_text())) for row in index]


def first_flight(rig, mission: Path, runs: Path):
    """Plant and a long-running companion (``--out runs``), an observer; upload ``mission``,
    start it, and wait for it to complete. Returns the observer and the vehicle name."""
    rig.start_plant(mission)
    rig.start_companion("--out", str(runs))
    obs = observer(rig)
    obs.wait_ready(timeout=600)  # a loaded machine: the companion's start-up takes minutes
    v = rig.vehicle
    ok(cli("mission", "upload", str(mission), "--vehicle", v), rig)
    wait_idle(rig)
    ok(cli("cmd", "start", "--vehicle", v), rig)
    assert "flight finished: completed" in wait_finished(rig, obs, 1)
    return obs, v


@pytest.mark.slow
def test_many_flights_from_where_the_vehicle_rests(rig, tmp_path):
    """One stack, four flights: a hop; the same mission again from where it landed (translated);
    a return mission from that landing point back to the start (it diverged 0.7 s in); a hop
    landed on command mid-transit (landed-early, no landing error, no stability verdict). Each
    flight has its own folder under --out and a row in flights.csv."""
    hop = write_mission(tmp_path / "hop.yaml")
    back = write_mission(tmp_path / "back.yaml", start={"x_m": 6.0, "y_m": 0.0, "z_m": 0.0},
                         landing_point={"x_m": 0.0, "y_m": 0.0, "z_m": 0.0})
    runs = tmp_path / "runs"
    obs, v = first_flight(rig, hop, runs)
    wait_idle(rig)
    ok(cli("cmd", "start", "--vehicle", v), rig)  # the load rests 3 m from the start: flown from there
    assert "flight finished: completed" in wait_finished(rig, obs, 2)
    placed = obs.event("placed where the load rests: translated by")  # (3.00, 0.00) m or (3.00, -0.00) m
    assert placed is not None and re.search(r"translated by \((2\.9\d|3\.0\d), -?0\.0\d\) m", placed["text"]), \
        obs.texts()
    wait_idle(rig)
    ok(cli("mission", "upload", str(back), "--vehicle", v), rig)
    ok(cli("cmd", "start", "--vehicle", v), rig)
    assert "flight finished: completed" in wait_finished(rig, obs, 3)
    wait_idle(rig)
    ok(cli("mission", "upload", str(hop), "--vehicle", v), rig)
    ok(cli("cmd", "start", "--vehicle", v), rig)

    def in_transit() -> bool:
        s = obs.last_state()
        return s is not None and s.get("phase") == "flying" and s.get("location") == 5

    wait_until(in_transit, 120, "the transit of flight 4", rig.diag, period=0.2)
    ok(cli("cmd", "land", "--vehicle", v), rig)
    assert "flight finished: landed-early" in wait_finished(rig, obs, 4)

    flights = flight_summaries(runs)
    for f in flights:
        s = f["summary"]
        print(f"\n{f['folder']}: {s['status']} stable={s['stable']} landing_error_m={s['landing_error_m']} "
              f"max_psi_q={s['max_psi_q']:.4f} max_load_pos_err_m={s['max_load_pos_err_m']:.3f} "
              f"late={s['late_fraction']} reason={s['reason']}")
    assert [f["status"] for f in flights] == ["completed", "completed", "completed", "landed-early"]
    assert len({f["folder"] for f in flights}) == 4 and all(f["folder"].endswith(("-hop", "-back")) for f in flights)
    for f in flights[:3]:
        s = f["summary"]
        assert s["stable"] is True and s["landing_error_m"] < 0.02 and s["max_psi_q"] < 0.05, s
    s = flights[3]["summary"]
    assert s["stable"] is None and s["landing_error_m"] is None, s
    # sent in the transit (5); the CLI's start-up (1-2 s of wall time, several seconds of lockstep
    # vehicle time) may bring it into the approach (6): either way before the landing point
    assert s["final_location"] in (5, 6) and s["reason"] == f"land command in location {s['final_location']}", s


@pytest.mark.slow
@pytest.mark.soak
def test_a_restarted_plant_is_a_new_vehicle_and_the_companion_is_ready_for_it(rig, tmp_path):
    """Restarting only the plant left the companion stuck ("flight finished: None", "land denied:
    disarmed"): restarted under an idle companion, the next start flies; restarted mid-flight,
    the flight ends link-lost (its record written) and the companion is idle again."""
    hop = write_mission(tmp_path / "hop.yaml")
    runs = tmp_path / "runs"
    obs, v = first_flight(rig, hop, runs)
    wait_idle(rig)
    rig.plant.stop()  # the vehicle's clock was at ~20 s; the new plant's starts at 0
    rig.start_plant(hop)
    wait_until(lambda: obs.has_event("the autopilot rebooted"), 120, "the reboot to be seen", rig.diag)
    wait_idle(rig)
    ok(cli("cmd", "start", "--vehicle", v), rig)  # the new vehicle rests at the start again: as written
    assert "flight finished: completed" in wait_finished(rig, obs, 2)
    wait_idle(rig)
    ok(cli("cmd", "start", "--vehicle", v), rig)
    wait_until(lambda: (s := obs.last_state()) is not None and s.get("location") == 5, 120, "the transit",
               rig.diag, period=0.2)
    rig.plant.stop()
    rig.start_plant(hop)
    text = wait_finished(rig, obs, 3, timeout=120)
    assert "flight finished: link-lost" in text, obs.texts()
    wait_idle(rig)
    assert not any("flight finished before" in t or "land denied" in t for t in obs.texts()), obs.texts()
    flights = flight_summaries(runs)
    assert [f["status"] for f in flights] == ["completed", "completed", "link-lost"]
    # a plant that takes over 5 s to start again is first a lost heartbeat, then a new boot
    assert ("rebooted in flight" in flights[2]["reason"] or "heartbeat lost in flight" in flights[2]["reason"]), flights
    assert flights[2]["summary"]["stable"] is None and obs.has_event("the autopilot rebooted")
    ok(cli("cmd", "start", "--vehicle", v), rig)  # and flies again
    wait_until(lambda: (s := obs.last_state()) is not None and s.get("phase") == "flying", 120, "flying",
               rig.diag, period=0.2)


@pytest.mark.slow
def test_a_companion_that_cannot_keep_up_warns_live_and_the_summary_says_overran(rig, tmp_path):
    """The plant runs 20x faster than real time: the companion loses control periods. It warns
    (a Zenoh event of kind overrun, a line on stderr) and the summary records the late fraction,
    the worst lateness and the vehicle clock's rate; the status is not "completed"."""
    hop = write_mission(tmp_path / "hop.yaml", phases="transit", betas={"transit_end_m": 2.0})
    out = tmp_path / "out"
    # 20x: 0.2 ms of wall time per 4 ms period, below the companion's ~0.28 ms of CPU a period
    # (docs/performance.md). On session 6's machine it kept up with 94-96 % of the periods at 8x,
    # skipped 29-52 % at 12x (overran) and 95 % at 20x (diverged); on session 8's it lost 3.6-11 %
    # at 12x (CI once 3.6 %: under the 5 % limit, not overran), so 12x no longer proves an overrun
    rig.start_plant(hop, clock="speedup=20")
    comp = rig.start_companion("--exit-when-done", "--out", str(out))
    obs = observer(rig)
    obs.wait_ready(timeout=600)  # a loaded machine: the companion's start-up takes minutes
    ok(cli("mission", "upload", str(hop), "--vehicle", rig.vehicle), rig)
    wait_idle(rig)
    ok(cli("cmd", "start", "--vehicle", rig.vehicle), rig)
    try:
        comp.wait(300)
    except Exception:  # noqa: BLE001
        raise AssertionError(f"the companion did not finish\n{rig.diag()}") from None
    s = json.loads((out / "summary.json").read_text())
    print(f"\nstatus {s['status']} ({s['reason']}), {s['deadline_misses']} of "
          f"{s['deadline_misses'] + s['control_periods']} periods lost, late fraction {s['late_fraction']}, worst "
          f"{s['worst_late_ms']} ms, vehicle clock {s['vehicle_clock_rate']}x, {s['overrun_warnings']} warnings")
    assert s["late_fraction"] > s["overrun_limit_fraction"] and s["worst_late_ms"] > 4.0
    assert s["vehicle_clock_rate"] is not None and s["vehicle_clock_rate"] > 0
    # what happened, not "completed": overran if it still flew to the end; on a loaded machine the
    # law may diverge, or the heartbeat be lost (the plant itself falling behind)
    assert s["status"] in ("overran", "diverged", "aborted", "link-lost"), s["status"]
    if s["status"] == "overran":
        assert "control periods skipped" in s["reason"]
    assert "WARNING overrun:" in comp.text(), tail(comp.log)
    obs.poll()
    assert any(e.get("kind") == "overrun" and "control periods skipped" in e["text"] for e in obs.events), \
        obs.events[-5:]
