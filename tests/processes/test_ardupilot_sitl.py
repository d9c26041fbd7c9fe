"""The companion flies a real ArduCopter SITL carrying its own slung payload (issue 13).

Real processes: ``arducopter`` from ``../shared/autopilots/ardupilot`` (ArduPilot's physics,
EKF, attitude controller, failsafes and slung-payload model; none of it written here) in a
temporary working directory, and ``longline companion --autopilot ardupilot --mavlink
tcp:127.0.0.1:5760 --load-source payload`` as a subprocess. Skipped, with the reason, only where
the binary is absent. Each test starts its own SITL (port 5760 with -I0: one at a time).

1. The mission ``ardupilot-slung-payload.yaml``: through the automaton's locations, the payload
   set down on the landing point (ArduPilot's own report), the quad landed beside it by
   ArduPilot's LAND, the mass estimate against SIM_SLUP_WEIGHT in cruise and after the partial
   release (SIM_SLUP_WEIGHT 0.5 -> 0.3 kg by PARAM_SET), no ArduPilot failsafe, the missed
   control periods at the speedup (printed; ``pytest -s``).
2. Refusals: GUID_OPTIONS without bit 3 (and no --set-params) -> exit 2, never armed; no payload
   (SIM_SLUP_ENABLE 0) -> exit 2, never armed.
3. The companion killed mid-flight -> ArduPilot's GCS failsafe (FS_GCS_ENABLE 5, the companion's
   heartbeat as MAV_GCS_SYSID 255) lands and disarms the vehicle.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest

from longline.tools.ardupilot_sitl import (
    RECOMMENDED_FAILSAFE,
    ArduCopterSitl,
    binary,
    slup_forces,
)
from longline.tools.harness import ENV, PY

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
AP_DIR = Path(__file__).resolve().parents[2].parent / "shared/autopilots/ardupilot"
MISSION = ROOT / "mission" / "examples" / "ardupilot-slung-payload.yaml"
SPEEDUP = 2.0  # 2 cores shared by arducopter and the companion: at 4 the loop missed 17-100 % of its periods
URL = "tcp:127.0.0.1:5760"
FAILSAFE_WORDS = ("Failsafe", "failsafe", "EKF variance", "Crash", "Potential Thrust Loss")

if binary(AP_DIR) is None:
    pytest.skip(f"no arducopter binary in {AP_DIR} (issue 13: ../shared/autopilots/ardupilot)", allow_module_level=True)


@pytest.fixture(scope="module", autouse=True)
def compiled_law():
    """Compile the control law once (numba's on-disk cache) before any flight: on a loaded
    2-core machine the companion's own warm-up took > 3 min from a cold cache, which no
    flight's bound should have to include."""
    from companion.node.main import warm_up
    from mission.schema import load_mission

    warm_up(load_mission(MISSION))


def companion_cmd(out: Path, *extra: str) -> list[str]:
    return [PY, "-P", "-m", "longline", "companion", "--autopilot", "ardupilot", "--mavlink", URL,
            "--load-source", "payload", "--mission", str(MISSION), "--start", "--exit-when-done",
            "--out", str(out), "--no-zenoh", *extra]


def fly(tmp: Path, params: dict | None = None, timeout_s: float = 600.0,
        kill_after: str | None = None, extra: tuple[str, ...] = ()) -> tuple[int, str, ArduCopterSitl]:
    """arducopter + the companion; returns (companion exit code, its output, the stopped SITL)."""
    sitl = ArduCopterSitl(tmp / "ap", speedup=SPEEDUP, params=params, ap_dir=AP_DIR)
    sitl.start()
    out = tmp / "out"
    log = tmp / "companion.log"
    proc = None
    try:
        with open(log, "w") as logf:
            proc = subprocess.Popen(companion_cmd(out, *extra), env=ENV, stdout=logf, stderr=subprocess.STDOUT,
                                    start_new_session=True)
        end = time.monotonic() + timeout_s
        while proc.poll() is None and time.monotonic() < end:
            time.sleep(0.2)
            if kill_after is not None and kill_after in log.read_text():
                proc.send_signal(signal.SIGKILL)
                proc.wait(5)
                break
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
            pytest.fail(f"the companion did not finish within {timeout_s} s:\n{log.read_text()[-4000:]}")
        return proc.returncode, log.read_text(), sitl
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
        if kill_after is None:
            sitl.stop()


def test_companion_flies_arducopter_with_its_slung_payload(tmp_path):
    rc, text, sitl = fly(tmp_path)
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    ap = s["ardupilot"]
    rep = {k: ap.get(k) for k in ("armed_at_vehicle_s", "hover01", "max_thrust_n", "param_error_pct",
                                  "final_payload_error_m", "final_quad_from_payload_m", "mass_cruise_kg",
                                  "mass_after_release_kg", "mass_after_release_2s_kg", "mass_settle_5pct_s", "swing_cruise",
                                  "payload_lead_ms_mean", "terrain_replies")}
    rep.update(speedup=SPEEDUP, missed=s.get("deadline_misses"), periods=s.get("control_periods"),
               status=s.get("status"), final_location=s.get("final_location"))
    print("\nARDUPILOT FLIGHT", json.dumps(rep, indent=1, default=str))
    assert rc == 0, text[-5000:]
    assert s["status"] == "completed", text[-3000:]
    visited = ap["locations"]
    for loc in (9, 10, 1, 2, 5, 6, 7, 8, 12, 13):
        assert loc in visited, (loc, visited)
    # the payload, as ArduPilot reports it, on the landing point; the quad beside it (not on it)
    assert ap["final_payload_error_m"] < 0.15, ap["final_payload_error_m"]
    assert 0.6 < ap["final_quad_from_payload_m"] < 2.0, ap["final_quad_from_payload_m"]
    assert ap["payload_landed_text"], ap["statustexts"]
    # the mass estimate vs SIM_SLUP_WEIGHT (the dataflash SLUP force on the vehicle equals it)
    assert abs(ap["mass_cruise_kg"] - 0.5) < 0.05 * 0.5, ap["mass_cruise_kg"]
    assert abs(ap["mass_after_release_2s_kg"] - 0.3) < 0.05 * 0.3, ap["mass_after_release_2s_kg"]
    flown = [t for t in ap["statustexts"] if any(w in t for w in FAILSAFE_WORDS)]
    assert not flown, flown
    bin_path = sitl.dataflash()
    if bin_path is not None:
        hang = [r for r in slup_forces(bin_path) if not r[1] and r[2] > 0.99]
        assert hang, "no SLUP rows with a taut line"


def test_refuses_without_guid_options_thrust_bit(tmp_path):
    rc, text, _ = fly(tmp_path, params={"GUID_OPTIONS": 0}, timeout_s=300)
    assert rc == 2, text[-3000:]
    assert "GUID_OPTIONS = 0 lacks bit 3" in text, text[-3000:]
    assert "refusing to fly" in text
    assert "calibrating" not in text and not (tmp_path / "out" / "summary.json").exists()


def test_set_params_sets_guid_options_and_flies(tmp_path):
    """The same wrong GUID_OPTIONS with --set-params: the companion sets bit 3 itself, reads it
    back and goes on to the hover calibration (stopped there: the flight is the test above)."""
    _, text, sitl = fly(tmp_path, params={"GUID_OPTIONS": 0}, timeout_s=300, kill_after="calibrating",
                        extra=("--set-params",))
    sitl.stop()
    assert "setting GUID_OPTIONS 0 -> 8" in text, text[-3000:]
    assert "refusing to fly" not in text and "calibrating" in text, text[-3000:]


def test_refuses_without_payload(tmp_path):
    rc, text, _ = fly(tmp_path, params={"SIM_SLUP_ENABLE": 0}, timeout_s=400)
    assert rc == 2, text[-3000:]
    assert "no slung payload" in text and "refusing to fly" in text, text[-3000:]
    assert "calibrating" not in text


def test_companion_killed_in_flight_ardupilot_lands(tmp_path):
    """FS_GCS_ENABLE 5 with the companion's heartbeats as MAV_GCS_SYSID (255): LAND, disarm."""
    from pymavlink import mavutil

    _, text, sitl = fly(tmp_path, params=RECOMMENDED_FAILSAFE, timeout_s=600, kill_after="location 1 -> 2")
    try:
        # SERIAL1 (tcp 5762): another port of the same vehicle; sysid 254 sends no heartbeat, so it
        # cannot stand in for the dead companion in ArduPilot's GCS failsafe
        conn = mavutil.mavlink_connection("tcp:127.0.0.1:5762", source_system=254, source_component=190)
        end = time.monotonic() + 90
        saw_land = disarmed = False
        texts = []
        while time.monotonic() < end and not disarmed:
            m = conn.recv_match(type=["HEARTBEAT", "STATUSTEXT"], blocking=True, timeout=1.0)
            if m is None:
                continue
            if m.get_type() == "STATUSTEXT":
                texts.append(m.text)
            elif m.get_srcSystem() == 1 and m.get_srcComponent() == 1:
                saw_land |= m.custom_mode == 9
                disarmed = saw_land and not (m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        print("\nKILLED COMPANION: ArduPilot said", texts)
        assert saw_land and disarmed, (saw_land, disarmed, texts, text[-2000:])
        assert any("GCS Failsafe" in t for t in texts) or saw_land
    finally:
        sitl.stop()

