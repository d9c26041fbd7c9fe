"""Low-rate load sources: the companion estimates the cable between load reports.

Real processes: the plant in real time, the companion at 250 Hz, the load reported at 20 Hz
(the plant's ODOMETRY asked for at that rate) or at 10 Hz over a Zenoh key by a relay process.
"""

from __future__ import annotations

import pytest

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from longline.tools.harness import PlantProcess

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "mission" / "examples" / "paper-velocity.yaml"


def _companion(port: int, vehicle: str, out: Path, *extra: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "longline", "companion", "--mavlink", f"udpout://127.0.0.1:{port}",
           "--vehicle", vehicle, "--mission", str(MISSION), "--start", "--exit-when-done", "--out", str(out),
           *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=dict(os.environ, MAVLINK20="1"))


def _check(out: Path, proc: subprocess.CompletedProcess) -> dict:
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    # a real-time flight on a shared machine may honestly end "overran" (late periods): the low-rate
    # estimate is what this checks
    assert s["status"] in ("completed", "overran") and s["stable"], s
    assert s["final_location"] == 5
    assert all(x is not None and x <= 2.5 for x in s["mass_settle_s"]), s["mass_settle_s"]
    assert s["max_load_pos_err_m_by_location"]["5"] < 0.15, s["max_load_pos_err_m_by_location"]
    return s


@pytest.mark.parametrize("estimator", ["bridge", "ekf"])
def test_odometry_at_20_hz_is_estimated_between_reports(tmp_path, estimator):
    """Both estimators between reports: eq (12) forward (the default) and the cable-state EKF."""
    plant = PlantProcess(tmp_path, "realtime")
    try:
        time.sleep(1.0)
        proc = _companion(plant.port, f"lowrate-{os.getpid()}", tmp_path / "out", "--no-zenoh", "--load-rate-hz", "20",
                          "--cable-estimator", estimator)
    finally:
        plant.stop()
    s = _check(tmp_path / "out", proc)
    print(f"20 Hz load, {estimator}:", s["mass_settle_s"], s["max_load_pos_err_m_by_location"],
          "landing error", s["landing_error_m"])


RELAY = textwrap.dedent("""
    import json, os, sys, time
    os.environ["MAVLINK20"] = "1"
    import zenoh
    from pymavlink import mavutil
    port, key, rate = int(sys.argv[1]), sys.argv[2], float(sys.argv[3])
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=250, source_component=1)
    with zenoh.open(zenoh.Config()) as s:
        pub = s.declare_publisher(key)
        last = -1e12
        t_end = time.monotonic() + 150
        while time.monotonic() < t_end:
            m.mav.heartbeat_send(6, 8, 0, 0, 0)
            msg = m.recv_match(type="ODOMETRY", blocking=True, timeout=0.5)
            if msg is None or msg.get_srcComponent() != 158:
                continue
            if msg.time_usec - last >= 1e6 / rate - 500:
                last = msg.time_usec
                pub.put(json.dumps({"schema": "longline.load/1", "t_us": msg.time_usec,
                                    "p_ned_m": [msg.x, msg.y, msg.z], "v_ned_m_s": [msg.vx, msg.vy, msg.vz]}))
""")


def test_zenoh_load_source_at_10_hz(tmp_path):
    vehicle = f"zload-{os.getpid()}"
    plant = PlantProcess(tmp_path, "realtime")
    relay = subprocess.Popen([sys.executable, "-c", RELAY, str(plant.port), f"longline/{vehicle}/load", "10"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        time.sleep(2.0)
        proc = _companion(plant.port, vehicle, tmp_path / "out", "--load-source", "zenoh")
    finally:
        relay.kill()
        relay.wait(5)
        plant.stop()
    assert "load source: zenoh key" in proc.stdout, proc.stdout[-2000:]
    s = _check(tmp_path / "out", proc)
    print("10 Hz zenoh load:", s["mass_settle_s"], s["max_load_pos_err_m_by_location"])


pytestmark = pytest.mark.slow  # flies processes (tests/conftest.py: the quick subset is -m "not slow")
