"""The companion against the SITL plant as real processes: loopback UDP (MAVLink 2), real Zenoh
sessions in peer mode, command-line clients in their own processes, no mocks.

What is covered: ``longline fly`` in lockstep agrees with the in-process simulator; a mission
uploaded and started over Zenoh by client processes, with a load release commanded mid-flight
(the plant's true mass drops, the estimate follows within 2.5 s of simulated time, the mission
completes); telemetry/state received by another process at 25 Hz of vehicle time with no gap
from takeoff to landing; the plant's failsafe landing (load kept) when the companion is killed;
bad missions and commands over Zenoh refused with a message and no change of state, and the
command-line exit codes; SIGTERM in flight (hold, land, outputs written); a real-time flight's
deadline misses and setpoint latency (printed, ``pytest -s``; only sanity-checked).

Every wait is bounded; every process started here is stopped in a ``finally``. Each test uses
its own UDP port and its own vehicle name, so that tests (and other runs on the machine) cannot
talk to each other through Zenoh's peer discovery.
"""

from __future__ import annotations

import csv
import json
import math
import re
import signal
import subprocess
import time
import uuid
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
import yaml

from longline.tools.harness import ENV, PY, Observer, Rig, free_udp_port, tail, wait_until
from longline.tools.harness import run_longline as cli

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "mission" / "examples"
REPORT: dict[str, Any] = {}


# ------------------------------------------------------------------------------ helpers

def ok_cli(res: subprocess.CompletedProcess, rig: Rig | None = None) -> str:
    assert res.returncode == 0, (f"exit {res.returncode}\nstdout: {res.stdout}\nstderr: {res.stderr}\n"
                                 + (rig.diag() if rig else ""))
    assert res.stdout.startswith("ok: "), res.stdout
    return res.stdout


def wait_connected(rig: Rig, obs: Observer, timeout: float = 90.0) -> None:
    """Until the companion has its autopilot (a ``start`` before that is refused, rightly)."""
    def connected() -> bool:
        if obs.has_event("autopilot connected"):
            return True
        res = cli("cmd", "status", "--vehicle", rig.vehicle)
        return res.returncode == 0 and "phase=idle" in res.stdout

    wait_until(connected, timeout, "the companion to connect to the plant", rig.diag, period=0.2)


def flying(states: list[dict]) -> list[dict]:
    return [s for s in states if s.get("phase") == "flying" and s.get("t_s") is not None]


def plant_event_time_us(log: str, event: str) -> int:
    """Simulated time of the plant's first event ``event`` (its log line ``[plant t=...s] event``)."""
    m = re.search(r"\[plant t=(\d+\.\d+)s\] " + re.escape(event), log)
    assert m is not None, f"no plant event {event!r} in:\n{log[-3000:]}"
    return int(round(float(m.group(1)) * 1e6))


# ------------------------------------------------------------------------------ 1. longline fly

def test_fly_lockstep_lands_and_agrees_with_the_in_process_simulator(tmp_path):
    from longline.records.columns import COLUMNS
    from longline.records.summary import summarize
    from longline.sim import run as sim
    from mission.schema import load_mission

    path = EXAMPLES / "paper-mass.yaml"
    out = tmp_path / "fly"
    t0 = time.monotonic()
    errf = open(tmp_path / "fly.log", "w")
    p = subprocess.Popen([PY, "-P", "-m", "longline", "fly", str(path), "--out", str(out),
                          "--port", str(free_udp_port()), "--rt-priority", "10"],
                         stdout=errf, stderr=subprocess.STDOUT, env=ENV, cwd=ROOT)
    try:
        m = load_mission(path)
        r = sim.run(m)  # meanwhile, in process
        ref = summarize(r)
        rc = p.wait(150)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(5)
        errf.close()
    wall = time.monotonic() - t0
    log_text = (tmp_path / "fly.log").read_text()
    assert rc == 0, log_text[-3000:] + tail(out / "plant.log")
    s = json.loads((out / "summary.json").read_text())
    REPORT["fly_wall_s"] = wall
    print(f"\nlongline fly paper-mass: {wall:.1f} s wall for {s['sim_time_s']:.1f} s simulated; "
          f"settle {s['mass_settle_s']} (sim {ref['mass_settle_s']}), landing error {s['landing_error_m']:.4f} m")
    assert s["status"] == "completed" and s["stable"]
    # --rt-priority: the loop ran under SCHED_FIFO, or (no privilege here) said why it did not
    assert s["loop_priority"] == "fifo 10" or (s["loop_priority"].startswith("other") and
                                               "--rt-priority 10: SCHED_FIFO refused" in log_text), s["loop_priority"]
    assert s["landing_error_m"] < 0.02
    assert s["locations_visited"] == ref["locations_visited"] == [1, 2, 4, 5, 6, 7, 8]
    assert len(s["mass_settle_s"]) == len(ref["mass_settle_s"]) == 2
    for a, b in zip(s["mass_settle_s"], ref["mass_settle_s"]):
        assert a is not None and b is not None
        assert abs(a - b) <= 0.2, (s["mass_settle_s"], ref["mass_settle_s"])
    with open(out / "log.csv") as fh:
        rows = list(csv.DictReader(fh))
    c = {n: i for i, n in enumerate(COLUMNS)}
    fx, fy = float(rows[-1]["load_x_m"]), float(rows[-1]["load_y_m"])
    sx, sy = float(r.log[-1, c["load_x_m"]]), float(r.log[-1, c["load_y_m"]])
    assert math.hypot(fx - sx, fy - sy) <= 0.01, ((fx, fy), (sx, sy))
    assert math.hypot(fx - m.landing.x_m, fy - m.landing.y_m) < 0.02
    tlog = out / "plant.tlog"
    assert tlog.is_file() and tlog.stat().st_size > 0


def test_fly_spin_changes_nothing_but_the_speed(tmp_path):
    """``longline fly`` spins in lockstep by default (docs/performance.md "Spinning"): the flight
    with ``--spin-us 0`` is the same flight, row for row (but the plant's 5 Hz tension and true
    mass, whose phase against the control periods is set at start-up by wall time)."""
    path = EXAMPLES / "paper-mass.yaml"
    runs = {}
    for name, extra in (("spin", []), ("nospin", ["--spin-us", "0"])):
        out = tmp_path / name
        res = cli("fly", str(path), "--out", str(out), "--port", str(free_udp_port()), *extra, timeout=300)
        assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:] + tail(out / "plant.log")
        with open(out / "log.csv") as fh:
            rows = list(csv.reader(fh))
        runs[name] = (json.loads((out / "summary.json").read_text()), rows)
    (sa, ra), (sb, rb) = runs["spin"], runs["nospin"]
    print(f"\nlockstep real-time factor: spin {sa['vehicle_clock_rate']:.1f}x, no spin {sb['vehicle_clock_rate']:.1f}x")
    REPORT["fly_spin_rtf"] = (sa["vehicle_clock_rate"], sb["vehicle_clock_rate"])
    for k in ("status", "stable", "landing_error_m", "locations_visited", "sim_time_s", "mass_final_estimate_kg",
              "max_load_pos_err_m", "max_psi_q", "peak_thrust_n"):
        assert sa[k] == sb[k], (k, sa[k], sb[k])
    head = ra[0]
    assert head == rb[0] and len(ra) == len(rb) > 5000
    keep = [i for i, n in enumerate(head) if n not in ("tension_n", "mass_true_kg")]
    for i, (x, y) in enumerate(zip(ra, rb)):
        assert [x[j] for j in keep] == [y[j] for j in keep], f"log row {i} differs"


def test_px4_profile_flies_the_plant_in_its_px4_dialect(tmp_path):
    """Issue 13 item 7: no PX4 binary builds here, so ``--autopilot px4`` (OFFBOARD, AUTO.LOITER,
    MAV_CMD_NAV_LAND, the thrust scale ``m_q g / MPC_THR_HOVER`` read from the vehicle) flies
    the plant, which speaks PX4's dialect, in lockstep: the same flight as the ``longline``
    profile's (scale LL_THR_MAX_N). What this does and does not prove about a real PX4:
    docs/companion.md "PX4: what is and is not proven"."""
    path = EXAMPLES / "paper-mass.yaml"
    rig = Rig(tmp_path, f"px4-{uuid.uuid4().hex[:8]}")
    out = tmp_path / "out"
    try:
        rig.start_plant(path, clock="lockstep")
        comp = rig.start_companion("--autopilot", "px4", "--no-zenoh", "--mission", str(path), "--start",
                                   "--exit-when-done", "--out", str(out))
        try:
            rc = comp.wait(240)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"the px4-profile flight did not end within 240 s\n{rig.diag()}") from None
    finally:
        rig.close()
    log = comp.log.read_text()
    assert rc == 0, tail(comp.log, 4000)
    s = json.loads((out / "summary.json").read_text())
    print(f"\npx4 profile, paper-mass: {s['status']}, landing error {s['landing_error_m']:.4f} m, "
          f"settle {s['mass_settle_s']}")
    m = re.search(r"thrust scale: MPC_THR_HOVER = ([0-9.]+) -> ([0-9.]+) N", log)
    assert m is not None, log[-3000:]
    assert float(m.group(2)) == pytest.approx(10.0, rel=1e-4)  # the plant's LL_THR_MAX_N, via float32
    assert s["status"] == "completed" and s["stable"], s
    assert s["landing_error_m"] < 0.02
    assert s["locations_visited"] == [1, 2, 4, 5, 6, 7, 8]
    assert all(x is not None for x in s["mass_settle_s"]), s["mass_settle_s"]


# ------------------------------------------------------------------------------ 2. Zenoh flow

def test_zenoh_upload_start_release_mid_flight_and_complete(rig):
    mission = EXAMPLES / "firefighting.yaml"
    # The bucket in the plant is heavier than the mission's 0.095 kg: 0.095 - 0.04 - 0.02 leaves
    # 0.035 kg, and the load controller diverges with loads below ~0.05 kg (in process too:
    # `longline sim` of firefighting.yaml with load_mass_kg <= 0.045 spins away during the
    # cruise). The companion never sees the true mass (its estimate starts from 0), so the
    # uploaded mission is the example file unchanged.
    m0, dump, t_event = 0.12, 0.04, 20.0
    rig.start_plant(mission, load_mass_kg=m0)
    rig.start_companion()
    obs = rig.start_observer()
    obs.wait_ready()
    ok_cli(cli("mission", "upload", str(mission), "--vehicle", rig.vehicle), rig)
    wait_connected(rig, obs)
    ok_cli(cli("cmd", "start", "--vehicle", rig.vehicle), rig)

    def at_location_5():
        s = obs.last_state()
        return s is not None and s.get("phase") == "flying" and s.get("location") == 5

    wait_until(at_location_5, 90, "location 5", rig.diag)
    t_cmd = obs.last_state()["t_s"]
    out = ok_cli(cli("cmd", "release-load", "--vehicle", rig.vehicle, "--amount-kg", "0.02"), rig)
    assert "release-load accepted" in out
    wait_until(lambda: obs.has_event("flight finished"), 150, "the flight to finish", rig.diag, period=0.2)
    assert any("flight finished: completed" in t for t in obs.event_texts()), obs.event_texts()
    assert any("release-load 0.020 kg (command)" in t for t in obs.event_texts()), obs.event_texts()

    fl = flying(obs.states)
    end = fl[-1]
    assert math.hypot(end["load_x_m"] - 6.4, end["load_y_m"] - 4.8) < 0.05, "landed at the landing point"
    t = np.array([s["t_s"] for s in fl])
    mt = np.array([s["mass_true_kg"] for s in fl], dtype=float)
    mh = np.array([s["mass_est_kg"] for s in fl], dtype=float)
    assert np.all(np.diff(t) > 0)
    assert mt[0] == pytest.approx(m0, abs=1e-6)
    assert mt[-1] == pytest.approx(m0 - dump - 0.02, abs=1e-6), "both releases, nothing else"
    drops = [(k + 1, mt[k] - mt[k + 1]) for k in range(len(mt) - 1) if mt[k + 1] != mt[k]]
    assert len(drops) == 2, drops
    (k_ev, d_ev), = [(k, d) for k, d in drops if abs(d - dump) < 1e-4]
    (k_rel, d_rel), = [(k, d) for k, d in drops if abs(d - 0.02) < 1e-4]
    assert t_event <= t[k_ev] <= t_event + 0.2, "the mission's own event at t = 20 s"
    assert t[k_rel] >= t_cmd, "the release happened after the command was sent"
    t_rel = t[k_rel - 1]  # the last sample before the drop: the strictest start of the window
    m_new = mt[k_rel]
    k_next = next((k for k, _ in drops if k > k_rel), len(t))
    t_next = t[k_next] if k_next < len(t) else math.inf
    assert t_next > t_rel + 2.5, (f"the release (t={t_rel:.2f} s) came too close to the mission's event "
                                  f"(t={t_next:.2f} s) to judge the estimate: the client took too long")
    idx = np.arange(len(t))
    window = (idx >= k_rel) & (t <= t_rel + 2.5)
    inside = window & (np.abs(mh - m_new) <= 0.02 * m_new)
    REPORT["release_t_s"] = float(t_rel)
    assert inside.any(), f"released at t={t_rel:.2f} s: m_hat {mh[window][::5]} never within 2 % of {m_new}"
    settle = float(t[np.argmax(inside)] - t_rel)
    print(f"\nrelease commanded at t={t_cmd:.2f} s, effective t={t_rel:.2f} s; m_hat within 2 % after "
          f"{settle:.2f} s")


# ------------------------------------------------------------------------------ 3. telemetry

def test_telemetry_state_at_25_hz_of_vehicle_time_without_gaps(rig):
    mission = EXAMPLES / "paper-mass.yaml"
    rig.start_plant(mission)
    rig.start_companion()
    obs = rig.start_observer()
    record = rig.tmp / "monitor.csv"
    mon = rig.start_proc("monitor", ["monitor", "--vehicle", rig.vehicle, "--duration-s", "150",
                                     "--record", str(record)])
    obs.wait_ready()
    ok_cli(cli("mission", "upload", str(mission), "--vehicle", rig.vehicle), rig)
    wait_connected(rig, obs)
    ok_cli(cli("cmd", "start", "--vehicle", rig.vehicle), rig)
    wait_until(lambda: obs.has_event("flight finished"), 150, "the flight to finish", rig.diag, period=0.2)
    time.sleep(0.5)
    mon.signal(signal.SIGINT)
    try:
        mon.wait(20)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"longline monitor did not stop on SIGINT\n{tail(mon.log)}") from None
    obs.poll()
    st = obs.states
    phases = [s["phase"] for s in st]
    assert "flying" in phases and "landing" in phases, sorted(set(phases))
    plant = rig.plant_log()
    t_takeoff_us = plant_event_time_us(plant, "takeoff")
    tus = np.array([s["t_us"] for s in st], dtype=np.int64)
    # From the sample of the 40 ms period of takeoff to the last of the flight proper, which ends
    # with the load set down on the landing point and held there (location 8). The companion then
    # commands LAND and stops stepping the plant: the plant's land detector fires ("touchdown"),
    # disarms 2 s later, and that stretch runs on the wall clock (lockstep_timeout_s), so its
    # samples are as regular as the machine is (printed, not checked).
    k0 = int(np.nonzero(tus > t_takeoff_us - 40000)[0][0])
    k1 = len(phases) - 1 - phases[::-1].index("flying")
    assert tus[k0] <= t_takeoff_us + 40000, (t_takeoff_us, tus[:5])
    assert phases[k1 + 1] == "landing" and st[k1]["location"] == 8, (phases[k1 + 1], st[k1])
    assert abs(st[k1]["load_z_m"]) < 0.01, "the load is down"
    d = np.diff(tus[k0:k1 + 1])
    tail_d = np.diff(tus[k1:])
    print(f"\ntelemetry/state: {len(st)} samples; takeoff {t_takeoff_us / 1e6:.3f} s .. load down and held "
          f"{tus[k1] / 1e6:.3f} s: {len(d) + 1} samples, steps {sorted(set(d.tolist()))} us; after LAND "
          f"(wall clock) steps {sorted(set(tail_d.tolist()))} us")
    REPORT["state_samples_takeoff_to_landed"] = len(d) + 1
    assert np.all(d == 40000), sorted(set(d.tolist()))
    fl = flying(st)
    t_s = np.array([s["t_s"] for s in fl])
    assert 0.0 <= t_s[0] < 0.04 and t_s[-1] > 45.0, "from the flight's first 40 ms to its end"
    # t_s (the flight clock of the log row in the sample) against t_us (the sample's stamp): the
    # row may be one control period (4 ms) older than the stamp, because the companion publishes
    # when the autopilot's ATTITUDE_QUATERNION of a step has arrived but the load ODOMETRY of the
    # same step (which runs the control law) has not yet. Strictly they would agree exactly.
    lag_us = np.array([s["t_us"] for s in fl]) - np.round(t_s * 1e6).astype(np.int64)
    t0_us = int(lag_us.min())
    assert set(np.unique(lag_us - t0_us).tolist()) <= {0, 4000}, sorted(set((lag_us - t0_us).tolist()))
    REPORT["state_rows_one_period_stale"] = int(np.sum(lag_us != t0_us))
    # longline monitor, a second subscriber process, recorded the same flight
    with open(record) as fh:
        rec = [r for r in csv.DictReader(fh) if r["phase"] == "flying"]
    t_rec = np.array([float(r["t_s"]) for r in rec])
    print(f"longline monitor recorded {len(rec)} flying samples ({len(fl)} by the observer)")
    assert len(rec) == len(fl) and np.allclose(t_rec, t_s)
    print(f"{REPORT['state_rows_one_period_stale']} of {len(fl)} flying samples carry the previous control "
          "period's row")


# ------------------------------------------------------------------------------ 4. companion killed

def test_companion_killed_in_flight_plant_failsafe_lands_with_the_load(rig):
    mission = EXAMPLES / "paper-mass.yaml"
    plant = rig.start_plant(mission)
    comp = rig.start_companion("--mission", str(mission), "--start")
    # after the mission's own release (0.02 kg at x = 5 m), in the cruise
    wait_until(lambda: "released 0.020 kg" in rig.plant_log(), 90, "the mission's release", rig.diag)
    wait_until(lambda: "location 4 -> 5" in comp.text(), 10, "the cruise", rig.diag)
    time.sleep(0.5)
    assert comp.alive() and "touchdown" not in rig.plant_log()
    n_before = len(rig.plant_log())
    comp.signal(signal.SIGKILL)
    t_kill = time.monotonic()
    comp.wait(10)
    wait_until(lambda: "disarmed after landing" in rig.plant_log()[n_before:], 30,
               "the plant's failsafe landing", rig.diag, period=0.1)
    wall = time.monotonic() - t_kill
    after = rig.plant_log()[n_before:]
    order = ["lockstep: client silent, running in real time", "failsafe: offboard lost", "failsafe: landing",
             "touchdown", "disarmed after landing"]
    pos = [after.find(x) for x in order]
    assert all(p >= 0 for p in pos) and pos == sorted(pos), after
    assert "released" not in after, "nothing released by the failsafe"
    plant.stop()
    st = plant.stats()
    print(f"\ncompanion SIGKILL -> plant disarmed after {wall:.1f} s wall; final {st['final']}")
    REPORT["failsafe_wall_s"] = wall
    assert wall <= 20.0
    assert st["final"]["armed"] is False and st["final"]["pinned"] is True
    assert st["final"]["mode"] == "AUTO.LAND"
    assert st["final"]["released_kg"] == pytest.approx(0.02, abs=1e-9)
    assert st["final"]["load_mass_kg"] == pytest.approx(0.085 - 0.02, abs=1e-9), "the load stays attached"
    assert sum("released" in e for e in st["events"]) == 1
    assert any("failsafe: offboard lost" in e for e in st["events"])


# ------------------------------------------------------------------------------ 5. bad input

def _zsession():
    import zenoh

    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    return zenoh.open(cfg)


def _zquery(s: Any, vehicle: str, what: str, payload: bytes | str, timeout: float = 10.0) -> dict:
    replies = list(s.get(f"longline/{vehicle}/{what}", payload=payload, timeout=timeout))
    assert len(replies) == 1, f"{len(replies)} replies on {what}"
    assert replies[0].ok is not None, replies[0].err.payload.to_string()
    rep = json.loads(replies[0].ok.payload.to_string())
    assert rep["schema"] == "longline.reply/1" and isinstance(rep["ok"], bool) and isinstance(rep["message"], str)
    return rep


def _mission_json(path: Path, **changes: Any) -> str:
    d = yaml.safe_load(path.read_text())
    d.update(changes)
    return json.dumps(d)


def test_bad_missions_and_commands_over_zenoh_are_refused_and_change_nothing(rig):
    from longline.tools.ops import wait_for_vehicle

    ff = EXAMPLES / "firefighting.yaml"
    good = EXAMPLES / "paper-mass.yaml"
    rig.start_plant(good)
    rig.start_companion()
    v = rig.vehicle
    with _zsession() as s:
        wait_for_vehicle(s, v, 60)

        def status() -> str:
            rep = _zquery(s, v, "cmd", '{"cmd": "status"}')
            assert rep["ok"], rep
            return rep["message"]

        wait_until(lambda: "phase=idle" in status(), 90, "the companion to connect", rig.diag, period=0.2)
        ground_nomission = [
            ("cmd", '{"cmd": "start"}', ["start refused", "no mission"]),
            ("cmd", '{"cmd": "release-load", "amount_kg": 0.02}', ["release-load refused", "idle", "not flying"]),
        ]
        bad_missions = [
            ("mission", b'{"schema": "longline.mission/1", "name": ', ["not valid JSON/YAML"]),
            ("mission", b"name: [unclosed\n  - x: {", ["not valid JSON/YAML"]),
            ("mission", b"\xff\xfe\x00", ["not UTF-8"]),
            ("mission", b"", ["empty"]),
            ("mission", b"- 1\n- 2\n", ["mapping"]),
            ("mission", _mission_json(ff, colour="red"), ["colour", "Extra inputs are not permitted"]),
            ("mission", _mission_json(ff, events=[{"at_time_s": 20.0, "mass_change_kg": 0.01}]),
             ["events.0.mass_change_kg", "only releases"]),
        ]
        bad_cmds = [
            ("cmd", b'{"cmd": "start"', ["bad command", "not valid JSON"]),
            ("cmd", b'{"cmd": "jump"}', ["unknown command", "'jump'"]),
            ("cmd", b"jump", ["unknown command", "'jump'"]),
            ("cmd", b'{"cmd": 3}', ['string field "cmd"']),
            ("cmd", b'{"cmd": "status", "speed": 1}', ["unknown command field", "speed"]),
            ("cmd", b"", ["empty command"]),
            ("cmd", '{"cmd": "release-load", "amount_kg": 0.02}', ["release-load refused", "not flying"]),
        ]

        def refused(cases, same: Callable[[str, str], bool] = lambda a, b: a == b) -> None:
            for what, payload, words in cases:
                before = status()
                rep = _zquery(s, v, what, payload)
                after = status()
                assert rep["ok"] is False, (payload, rep)
                for w in words:
                    assert w in rep["message"], (payload, w, rep["message"])
                assert same(before, after), (payload, before, after)

        s0 = status()
        assert s0.startswith("phase=idle mission=None"), s0
        refused(ground_nomission)
        refused(bad_missions)
        assert status() == s0, "no bad mission was taken"
        rep = _zquery(s, v, "mission", _mission_json(good))
        assert rep["ok"], rep
        s1 = status()
        assert "mission=paper-mass" in s1
        refused(bad_missions)  # the uploaded mission stays
        refused(bad_cmds)
        assert status() == s1

        # the command-line client sees the same state
        res = cli("cmd", "status", "--vehicle", v)
        assert res.returncode == 0 and "phase=idle mission=paper-mass" in res.stdout, res

        rep = _zquery(s, v, "cmd", '{"cmd": "start"}')
        assert rep["ok"], rep
        wait_until(lambda: "phase=flying" in status(), 30, "flying", rig.diag, period=0.1)

        def same_flight(a: str, b: str) -> bool:
            return all(x in a and x in b for x in ("phase=flying", "mission=paper-mass", "armed=True"))

        in_flight = [
            ("mission", _mission_json(ff), ["mission refused", "flying", "cannot be replaced in flight"]),
            ("mission", _mission_json(good), ["mission refused", "in flight"]),
            ("cmd", '{"cmd": "start"}', ["start refused", "already flying"]),
            ("cmd", '{"cmd": "release-load", "amount_kg": -0.01}', ["amount_kg must be a positive number"]),
            ("cmd", '{"cmd": "release-load", "amount_kg": "0.01"}', ["amount_kg must be a positive number"]),
            ("cmd", '{"cmd": "release-load", "amount_kg": 0}', ["amount_kg must be a positive number"]),
        ]
        refused(in_flight, same_flight)
        assert "released" not in rig.plant_log(), "no bad request released anything"
        assert "mission=paper-mass" in status()


def test_command_line_exit_codes(tmp_path):
    t0 = time.monotonic()
    res = cli("cmd", "start", "--vehicle", f"nobody-{uuid.uuid4().hex[:8]}", "--timeout-s", "1", timeout=30)
    assert res.returncode == 3, res
    assert "no companion" in res.stderr, res.stderr
    assert time.monotonic() - t0 < 20
    res = cli("companion", "--mavlink", "tcp://x", "--vehicle", f"t-exit-{uuid.uuid4().hex[:8]}", timeout=30)
    assert res.returncode == 2, res
    assert "--mavlink" in res.stderr, res.stderr
    res = cli("companion", "--mavlink", f"udpout://127.0.0.1:{free_udp_port()}", "--zenoh", "notanendpoint",
              "--vehicle", f"t-exit-{uuid.uuid4().hex[:8]}", timeout=30)
    assert res.returncode == 2, res
    assert "notanendpoint" in res.stderr, res.stderr


# ------------------------------------------------------------------------------ 6. SIGTERM

def test_sigterm_in_flight_holds_lands_and_writes_the_outputs(rig, tmp_path):
    mission = EXAMPLES / "paper-mass.yaml"
    out = tmp_path / "out"
    rig.start_plant(mission)
    comp = rig.start_companion("--mission", str(mission), "--start", "--out", str(out))
    wait_until(lambda: "location 4 -> 5" in comp.text(), 90, "the cruise", rig.diag)
    time.sleep(0.5)
    n_before = len(rig.plant_log())
    comp.signal(signal.SIGTERM)
    t0 = time.monotonic()
    try:
        rc = comp.wait(30)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"the companion did not exit within 30 s of SIGTERM\n{rig.diag()}") from None
    exit_wall = time.monotonic() - t0
    wait_until(lambda: "disarmed after landing" in rig.plant_log()[n_before:], 30, "the landing", rig.diag,
               period=0.1)
    after = rig.plant_log()[n_before:]
    pos = [after.find(x) for x in ("mode AUTO.LOITER", "landing", "touchdown", "disarmed after landing")]
    assert all(p >= 0 for p in pos) and pos == sorted(pos), after
    assert "failsafe" not in after, "the companion asked for the landing itself"
    text = comp.text()
    assert "stopped (signal): hold, then land" in text and "landing (stopped (signal))" in text, text[-2000:]
    print(f"\nSIGTERM -> companion exited {rc} after {exit_wall:.1f} s wall")
    assert rc in (0, 1), "exited by itself (1: the flight was aborted), not by the signal"
    # a companion that keeps running writes one folder per flight and an index (docs/companion.md)
    flights = sorted(p for p in out.iterdir() if p.is_dir())
    assert len(flights) == 1 and flights[0].name.endswith("-paper-mass"), flights
    fdir = flights[0]
    assert fdir.name in (out / "flights.csv").read_text()
    s = json.loads((fdir / "summary.json").read_text())
    assert s["status"] == "aborted" and s["harness"] == "mavlink"
    assert 4 in s["locations_visited"] and s["final_location"] == 5
    with open(fdir / "log.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) > 10 and float(rows[-1]["t_s"]) == pytest.approx(s["sim_time_s"], abs=1e-6)
    assert (fdir / "plots.png").stat().st_size > 0


# ------------------------------------------------------------------------------ 7. real time

def test_realtime_flight_deadline_misses_and_setpoint_latency(rig, tmp_path):
    mission = EXAMPLES / "paper-velocity.yaml"
    out = tmp_path / "out"
    plant = rig.start_plant(mission, clock="realtime")
    comp = rig.start_companion("--mission", str(mission), "--start", "--exit-when-done", "--out", str(out))
    try:
        rc = comp.wait(150)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"the real-time flight did not end within 150 s\n{rig.diag()}") from None
    plant.stop()
    st = plant.stats()
    s = json.loads((out / "summary.json").read_text())
    fig = {"deadline_misses": s["deadline_misses"], "control_periods": s["control_periods"],
           "miss_fraction": s["deadline_misses"] / max(1, s["control_periods"]),
           "setpoint_latency_us_p50": st["setpoint_latency_us_p50"],
           "setpoint_latency_us_p99": st["setpoint_latency_us_p99"],
           "realtime_overruns": st["realtime_overruns"], "rx_setpoints": st["rx_setpoints"],
           "sim_time_s": s["sim_time_s"], "status": s["status"], "stable": s["stable"],
           "control_rate_hz": s["control_periods"] / max(1e-9, s["sim_time_s"])}
    REPORT["realtime"] = fig
    print("\nrealtime 250 Hz:", json.dumps(fig))
    assert rc in (0, 1), rig.diag()  # 1: flown but not stable (printed above; the machine is shared)
    assert s["status"] in ("completed", "overran"), s["status"]  # overran: late periods, said truthfully
    assert s["control_periods"] >= 0.5 * 250 * s["sim_time_s"]
    assert fig["miss_fraction"] < 0.2
    assert 0 < st["setpoint_latency_us_p50"] < 20_000 and st["setpoint_latency_us_p99"] < 200_000


pytestmark = pytest.mark.slow  # flies processes (tests/conftest.py: the quick subset is -m "not slow")
