"""Kill -9 campaign: the companion SIGKILLed at seeded random instants of a flight.

Each run starts a plant and a companion as separate processes (as ``longline fly`` does: loopback
UDP, ``python -P``; no Zenoh), starts the mission, waits until the companion's own log
(``log.csv``, written as the flight goes, ``companion/node/journal.py``) reaches the run's kill time,
sends SIGKILL, and checks what is left:

- the plant lands and disarms by itself (failsafe: offboard lost -> hold -> land, or its own
  AUTO.LAND if the companion had already commanded the landing), the vehicle is back on its
  stand, and no load was released after the kill (the load stays attached: the plant's
  ``final.load_mass_kg`` and its last NAMED_VALUE_FLOAT ``LOAD_KG`` are the mass before the kill);
- the plant's tlog parses with pymavlink to its end with no bad frame, and it holds the
  companion's last setpoint and the disarm;
- the companion's ``log.csv`` has its header and only complete rows, in time order, and its
  last row is within ``LOG_LAG_MAX_S`` of the companion's last setpoint (the instant it died);
- the companion's text log ends with a complete line.

The kill instant of run ``i`` is uniform in ``[KILL_FROM_S, planned duration]`` of the flight
clock, drawn from ``random.Random("longline-chaos:<seed>:<i>")``. The pure parts
(``kill_time_s``, ``read_csv_log``, ``read_tlog``, ``check_run``) take files and numbers; the
process handling is in ``run_one``.
"""

from __future__ import annotations

import json
import math
import os
import random
import re
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any, Callable

KILL_FROM_S = 0.5
LOG_LAG_MAX_S = 1.0
RELEASE_GRACE_S = 0.1  # vehicle time after the last setpoint in which a release is still the companion's
START_TIMEOUT_S = 180.0  # wall: process start (numba cache) to the mission clock
FLIGHT_TIMEOUT_S = 300.0  # wall: mission clock to the kill time
LANDING_TIMEOUT_S = 90.0  # wall: kill to the plant's disarm

_PLANT_EVENT = re.compile(r"\[plant t=(\d+\.\d+)s\] (.*)")
_CLOCK_START = re.compile(r"mission clock started \(vehicle t = (\d+\.\d+) s\)")


class ChaosError(RuntimeError):
    """A run could not be carried out (a process did not start, a wait timed out)."""


# --------------------------------------------------------------------------- pure parts

def kill_time_s(seed: int, run: int, duration_s: float) -> float:
    """The flight-clock instant of run ``run``'s kill: uniform in [KILL_FROM_S, duration_s]."""
    return random.Random(f"longline-chaos:{seed}:{run}").uniform(KILL_FROM_S, max(KILL_FROM_S, duration_s))


def plant_events(log_text: str) -> list[tuple[float, str]]:
    """``(simulated time [s], text)`` of every ``[plant t=...s] text`` line."""
    return [(float(m.group(1)), m.group(2).strip()) for m in _PLANT_EVENT.finditer(log_text)]


def read_csv_log(path: Path, columns: tuple[str, ...]) -> dict[str, Any]:
    """Check a companion log.csv: header, complete rows of floats, t_s increasing."""
    res: dict[str, Any] = {"exists": path.exists(), "rows": 0, "bad_rows": 0, "last_t_s": None,
                           "header_ok": False, "ends_with_newline": False, "t_increasing": True}
    if not path.exists():
        return res
    data = path.read_bytes()
    res["ends_with_newline"] = data.endswith(b"\n")
    lines = data.decode(errors="replace").split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    if not lines:
        return res
    res["header_ok"] = lines[0] == ",".join(columns)
    last = -math.inf
    for ln in lines[1:]:
        parts = ln.split(",")
        try:
            vals = [float(x) for x in parts]
        except ValueError:
            vals = []
        if len(vals) != len(columns):
            res["bad_rows"] += 1
            continue
        res["rows"] += 1
        if vals[0] <= last:
            res["t_increasing"] = False
        last = vals[0]
    res["last_t_s"] = None if last == -math.inf else last
    return res


def read_tlog(path: Path) -> dict[str, Any]:
    """Parse a tlog with pymavlink to its end: counts, bad frames, the companion's last setpoint
    stamp, the last LOAD_KG the plant reported, and whether a disarmed heartbeat follows it."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    res: dict[str, Any] = {"exists": path.exists(), "messages": 0, "bad": 0, "last_setpoint_ms": None,
                           "last_load_kg": None, "disarmed_after_last_setpoint": False, "bytes": 0,
                           "last_timestamp_s": None}
    if not path.exists():
        return res
    res["bytes"] = path.stat().st_size
    mlog = mavutil.mavlink_connection(str(path))  # no dialect=: it would switch the process-wide one
    try:
        while True:
            m = mlog.recv_match(blocking=False)
            if m is None:
                break
            t = m.get_type()
            if t == "BAD_DATA":
                res["bad"] += 1
                continue
            res["messages"] += 1
            res["last_timestamp_s"] = getattr(m, "_timestamp", None)
            if t == "SET_ATTITUDE_TARGET" and m.get_srcComponent() == mavutil.mavlink.MAV_COMP_ID_ONBOARD_COMPUTER:
                res["last_setpoint_ms"] = int(m.time_boot_ms)
                res["disarmed_after_last_setpoint"] = False
            elif t == "NAMED_VALUE_FLOAT":
                name = m.name.decode() if isinstance(m.name, bytes) else m.name
                if name.rstrip("\x00") == "LOAD_KG":
                    res["last_load_kg"] = float(m.value)
            elif t == "HEARTBEAT" and m.get_srcSystem() == 1 and m.get_srcComponent() == 1:
                if not m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                    res["disarmed_after_last_setpoint"] = res["last_setpoint_ms"] is not None
    finally:
        mlog.close()
    return res


def check_run(r: dict[str, Any]) -> list[str]:
    """What is wrong with a finished run (empty: it passed)."""
    bad: list[str] = []
    fin = r.get("plant_final") or {}
    if fin.get("armed") is not False or fin.get("pinned") is not True:
        bad.append(f"plant not landed and disarmed: {fin}")
    if r.get("released_after_kill"):
        bad.append(f"released after the kill: {r['released_after_kill']}")
    if not (fin.get("load_mass_kg") or 0) > 0 or r.get("load_kg_before_kill") is None or \
            abs(fin.get("load_mass_kg", math.nan) - r["load_kg_before_kill"]) > 1e-6:
        bad.append(f"load mass changed: {r.get('load_kg_before_kill')} -> {fin.get('load_mass_kg')} kg")
    tl = r.get("tlog") or {}
    if not tl.get("messages") or tl.get("bad"):
        bad.append(f"tlog: {tl.get('messages')} messages, {tl.get('bad')} bad")
    if not tl.get("disarmed_after_last_setpoint"):
        bad.append("tlog: no disarmed heartbeat after the companion's last setpoint")
    if tl.get("last_load_kg") is None or abs(tl["last_load_kg"] - fin.get("load_mass_kg", math.nan)) > 1e-6:
        bad.append(f"tlog: last LOAD_KG {tl.get('last_load_kg')} != final {fin.get('load_mass_kg')}")
    cs = r.get("csv") or {}
    if not (cs.get("header_ok") and cs.get("rows") and cs.get("bad_rows") == 0 and cs.get("t_increasing")
            and cs.get("ends_with_newline")):
        bad.append(f"companion log.csv not intact: {cs}")
    lag = r.get("csv_lag_s")
    if lag is None or not lag <= LOG_LAG_MAX_S:
        bad.append(f"companion log.csv ends {lag} s before the kill (limit {LOG_LAG_MAX_S} s)")
    if not r.get("companion_log_complete"):
        bad.append("companion text log does not end with a complete line")
    return bad


# --------------------------------------------------------------------------- processes

def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _last_csv_t(path: Path) -> float | None:
    """t_s of the last complete row of a log.csv being written (reads its tail only)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            n = fh.tell()
            fh.seek(max(0, n - 8192))
            tail = fh.read()
    except OSError:
        return None
    lines = tail.split(b"\n")
    for ln in reversed(lines[:-1]):  # the part after the last newline may be incomplete
        head = ln.split(b",", 1)[0]
        try:
            return float(head)
        except ValueError:
            continue
    return None


def _wait(pred: Callable[[], Any], timeout: float, what: str, alive: Callable[[], bool]) -> Any:
    t_end = time.monotonic() + timeout
    while True:
        x = pred()
        if x:
            return x
        if not alive():
            raise ChaosError(f"{what}: a process exited early")
        if time.monotonic() > t_end:
            raise ChaosError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.02)


def run_one(mission_path: Path, run_dir: Path, kill_at_s: float, clock: str = "lockstep",
            log: Callable[[str], None] = lambda s: None) -> dict[str, Any]:
    """One run: fly, kill the companion when its log reaches ``kill_at_s``, check the leftovers."""
    from companion.node.main import plant_config_for
    from longline.records.columns import COLUMNS
    from mission.schema import load_mission

    m = load_mission(mission_path)
    run_dir.mkdir(parents=True, exist_ok=True)
    port = _free_port()
    (run_dir / "plant-config.json").write_text(json.dumps(plant_config_for(m), indent=2) + "\n")
    env = dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1")
    comp_out = run_dir / "companion"
    plant_log, comp_log = run_dir / "plant.log", run_dir / "companion.log"
    r: dict[str, Any] = {"run_dir": str(run_dir), "kill_at_s": round(kill_at_s, 6), "port": port, "clock": clock}
    with open(plant_log, "w") as pf, open(comp_log, "w") as cf:
        plant = subprocess.Popen(
            [sys.executable, "-P", "-m", "longline", "plant", "--mavlink", f"udpin://127.0.0.1:{port}",
             "--clock", clock, "--config", str(run_dir / "plant-config.json"), "--tlog", str(run_dir / "plant.tlog"),
             "--stats", str(run_dir / "plant-stats.json")], env=env, stdout=pf, stderr=subprocess.STDOUT)
        comp = subprocess.Popen(
            [sys.executable, "-P", "-m", "longline", "companion", "--mavlink", f"udpout://127.0.0.1:{port}",
             "--vehicle", f"chaos-{uuid.uuid4().hex[:8]}", "--no-zenoh", "--mission", str(mission_path),
             "--start", "--exit-when-done", "--out", str(comp_out)], env=env, stdout=cf, stderr=subprocess.STDOUT)
        try:
            both = lambda: plant.poll() is None and comp.poll() is None  # noqa: E731
            t0 = float(_wait(lambda: (lambda mm: mm and mm.group(1))(_CLOCK_START.search(comp_log.read_text())),
                             START_TIMEOUT_S, "the mission clock", both))
            r["t0_vehicle_s"] = t0
            _wait(lambda: (_last_csv_t(comp_out / "log.csv") or -1.0) >= kill_at_s, FLIGHT_TIMEOUT_S,
                  f"the companion's log to reach t = {kill_at_s:.2f} s", both)
            comp.send_signal(signal.SIGKILL)
            t_kill_wall = time.monotonic()
            comp.wait(10)
            r["companion_exit"] = comp.returncode
            n0 = len(plant_log.read_text())
            _wait(lambda: "disarmed after landing" in plant_log.read_text()[n0:], LANDING_TIMEOUT_S,
                  "the plant's landing", lambda: plant.poll() is None)
            r["wall_kill_to_disarm_s"] = round(time.monotonic() - t_kill_wall, 3)
        finally:
            for p in (comp, plant):
                if p.poll() is None:
                    p.send_signal(signal.SIGTERM if p is plant else signal.SIGKILL)
                    try:
                        p.wait(20)
                    except subprocess.TimeoutExpired:
                        p.kill()
                        p.wait(5)
    stats = json.loads((run_dir / "plant-stats.json").read_text())
    r["plant_final"] = stats["final"]
    tl = read_tlog(run_dir / "plant.tlog")
    r["tlog"] = tl
    kill_v = None if tl["last_setpoint_ms"] is None else tl["last_setpoint_ms"] / 1e3
    r["kill_vehicle_t_s"] = kill_v
    r["kill_flight_t_s"] = None if kill_v is None else round(kill_v - t0, 6)
    ev = plant_events(plant_log.read_text())
    after = [(t, e) for t, e in ev if kill_v is not None and t >= kill_v]
    r["plant_events_after_kill"] = [f"{t:.3f} {e}" for t, e in after]
    r["failsafe"] = any(e.startswith("failsafe: offboard lost") for _, e in after)
    # a release the companion commanded just before it died reaches the plant up to a few
    # control periods after its last setpoint: only later ones would be the failsafe's
    cut = math.inf if kill_v is None else kill_v + RELEASE_GRACE_S
    r["released_after_kill"] = [f"{t:.3f} {e}" for t, e in ev if t > cut and e.startswith("released")]
    released_before = sum(float(x) for t, e in ev if t <= cut for x in re.findall(r"released (\d+\.\d+) kg", e))
    r["load_kg_before_kill"] = round(m.vehicle.load_mass_kg - released_before, 9)
    touch = next((t for t, e in after if e.startswith("touchdown")), None)
    disarm = next((t for t, e in after if e.startswith("disarmed after landing")), None)
    r["touchdown_vehicle_t_s"], r["disarm_vehicle_t_s"] = touch, disarm
    r["kill_to_touchdown_s"] = None if touch is None or kill_v is None else round(touch - kill_v, 3)
    r["kill_to_disarm_s"] = None if disarm is None or kill_v is None else round(disarm - kill_v, 3)
    cs = read_csv_log(comp_out / "log.csv", tuple(COLUMNS))
    r["csv"] = cs
    r["csv_lag_s"] = (None if cs["last_t_s"] is None or r["kill_flight_t_s"] is None
                      else round(r["kill_flight_t_s"] - cs["last_t_s"], 6))
    text = comp_log.read_bytes()
    r["companion_log_complete"] = bool(text) and text.endswith(b"\n")
    r["failures"] = check_run(r)
    r["ok"] = not r["failures"]
    log(f"run {run_dir.name}: kill at flight t = {r['kill_flight_t_s']} s -> disarmed {r['kill_to_disarm_s']} s "
        f"later ({'failsafe' if r['failsafe'] else 'landing in progress'}); {'ok' if r['ok'] else r['failures']}")
    return r


def kill_campaign(mission_path: Path, runs: int, seed: int, out: Path, clock: str = "lockstep",
                  progress: Callable[[int, dict[str, Any]], None] = lambda i, r: None,
                  log: Callable[[str], None] = lambda s: None, jobs: int = 1) -> dict[str, Any]:
    """``runs`` runs of ``run_one`` (``jobs`` at a time: each run has its own processes and port);
    ``out/chaos.json`` holds every run and the totals."""
    from concurrent.futures import ThreadPoolExecutor

    from mission.compile import plan
    from mission.schema import load_mission

    m = load_mission(mission_path)
    duration = plan(m.betas, m.start, m.landing, m.phases == "transit", m.sim.max_duration_s).duration_s
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()

    def one(i: int) -> dict[str, Any]:
        t_k = kill_time_s(seed, i, duration)
        try:
            r = run_one(mission_path, out / f"run-{i:02d}", t_k, clock, log)
        except (ChaosError, OSError, ValueError, KeyError) as e:  # a run that could not be carried out
            r = {"run_dir": str(out / f"run-{i:02d}"), "kill_at_s": round(t_k, 6), "ok": False,
                 "failures": [f"not carried out: {type(e).__name__}: {e}"]}
            log(f"run {i:02d}: {e}")
        r["run"] = i
        progress(i, r)
        return r

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        results = list(pool.map(one, range(runs)))
    report = {"schema": "longline.tools.chaos-kill/1", "mission": m.name, "seed": seed, "runs": runs, "clock": clock,
              "jobs": jobs, "planned_duration_s": duration, "passed": sum(r["ok"] for r in results),
              "wall_time_s": round(time.monotonic() - t_start, 1), "results": results}
    (out / "chaos.json").write_text(json.dumps(report, indent=2) + "\n")
    return report
