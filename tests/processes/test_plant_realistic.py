"""The realistic plant on the wire: a real ``longline plant --model realistic`` process, real
loopback UDP, a pymavlink client in lockstep (deterministic: the plant advances only on the
client's stamped setpoints), no mocks.

1. Lift-off from the ground and the failsafe: the vehicle starts landed, the load on the ground
   beside it; armed in OFFBOARD the client climbs the quad slowly (its own altitude loop on
   LOCAL_POSITION_NED) — it leaves its skids with a slack cable, the cable goes taut, the load
   stays on the ground until the reported tension reaches its weight, then it lifts. The client
   stops streaming: the plant runs in real time, the offboard-loss failsafe holds, lands the
   quad on its skids (load attached, on the ground) and disarms. No body is ever below ground.
2. The sensor model: noise, bias and latency of the reports (two lockstep runs with the same
   schedule, one with a latency: its reports are the other's, delayed).
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

from longline.tools.harness import PlantProcess
from longline.tools.harness import connect_plant as connect

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
LEVEL = [1.0, 0.0, 0.0, 0.0]
RATES_IGNORED = (M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE | M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                 | M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
STEP_US = 4000  # lockstep_period_ms default
M_Q, M_L, G, SKID = 0.42, 0.085, 9.81, 0.1
MAX_THRUST_N = 10.0
LOITER, LAND, OFFBOARD = (4 << 16) | (3 << 24), (4 << 16) | (6 << 24), 6 << 16
# the realistic plant needs more rate damping than the paper's k6 = 2e-4 with 30 ms motor lag
BASE = {"realism": {"model": "realistic"}, "autopilot": {"k6": 6e-4},
        "modes": {"failsafe_hold_s": 1.0, "land_speed_m_s": 0.5, "disarm_after_land_s": 1.0}}


def _config(tmp: Path, name: str, extra: dict | None = None) -> Path:
    cfg = json.loads(json.dumps(BASE))
    for k, val in (extra or {}).items():
        cfg.setdefault(k, {}).update(val) if isinstance(val, dict) else cfg.__setitem__(k, val)
    path = tmp / f"{name}.json"
    path.write_text(json.dumps(cfg))
    return path


class Lockstep:
    """Answers every state bundle (stamped ``t``) with ``control(t, latest) -> thrust | None``;
    None stops the stream. Keeps the latest of each message and a per-step record."""

    def __init__(self, plant: PlantProcess):
        self.p = plant
        self.m = connect(plant.port, timeout=120.0)
        self.latest: dict[str, Any] = {}
        self.rows: list[dict[str, float]] = []
        self.texts: list[str] = []

    def recv(self, timeout: float) -> Any | None:
        msg = self.m.recv_match(blocking=True, timeout=timeout)
        if msg is None or msg.get_srcSystem() != 1:
            return None
        t = msg.get_type()
        if t == "NAMED_VALUE_FLOAT":
            self.latest[msg.name] = msg.value
        elif t == "STATUSTEXT":
            self.texts.append(msg.text)
        elif t != "HEARTBEAT" or msg.get_srcComponent() == 1:
            self.latest[t] = msg
        return msg

    def command(self, cmd: int, *params: float, timeout: float = 10.0) -> int:
        p = (list(params) + [0.0] * 7)[:7]
        self.m.mav.command_long_send(1, 1, cmd, 0, *p)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = self.recv(0.2)
            if msg is not None and msg.get_type() == "COMMAND_ACK" and msg.command == cmd:
                return msg.result
        raise AssertionError(f"no COMMAND_ACK for {cmd}:\n{self.p.log_text()[-2000:]}")

    def record(self, t_us: int) -> dict[str, float]:
        lp, od = self.latest["LOCAL_POSITION_NED"], self.latest["ODOMETRY"]
        row = {"t": t_us / 1e6, "zq": -lp.z, "vzq": -lp.vz, "xq": lp.x, "xl": od.x, "zl": -od.z,
               "T": self.latest.get("TENSION_N", math.nan), "taut": self.latest.get("CABLE_TAUT", math.nan),
               "lg": self.latest.get("LOAD_GND", math.nan)}
        self.rows.append(row)
        return row

    def fly(self, control: Callable[[int, dict], float | None], end_us: int) -> int:
        t_us = 0
        self.send(0, control(0, {}))
        last = time.monotonic()
        while t_us < end_us:
            msg = self.recv(0.5)
            assert time.monotonic() - last < 20.0, f"lockstep stalled at {t_us}:\n{self.p.log_text()[-2000:]}"
            if msg is None:
                self.send(t_us, control(t_us, self.rows[-1] if self.rows else {}))
                continue
            if msg.get_type() != "ODOMETRY" or msg.time_usec != t_us + STEP_US:
                continue
            t_us += STEP_US
            last = time.monotonic()
            thrust = control(t_us, self.record(t_us))
            if thrust is None:
                return t_us
            self.send(t_us, thrust)
        return t_us

    def send(self, t_us: int, thrust: float | None) -> None:
        if thrust is not None:
            self.m.mav.set_attitude_target_send(t_us // 1000, 1, 1, RATES_IGNORED, LEVEL, 0.0, 0.0, 0.0,
                                                max(0.0, min(1.0, thrust)))


def _stop(p: PlantProcess) -> dict:
    assert p.proc.poll() is None, f"plant died (rc {p.proc.returncode}):\n{p.log_text()[-3000:]}"
    assert p.stop() == 0, p.log_text()[-3000:]
    return p.stats()


@pytest.fixture
def plants(tmp_path):
    started: list[PlantProcess] = []

    def start(cfg: Path, clock: str = "lockstep") -> PlantProcess:
        p = PlantProcess(tmp_path, clock, ["--config", str(cfg)])
        started.append(p)
        return p

    yield start
    for p in started:
        p.stop()


def _prepare(c: Lockstep) -> None:
    """NAMED_VALUE_FLOAT with every bundle (250 Hz simulated); telemetry we do not read off."""
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, STEP_US) == 0
    for mid in (M.MAVLINK_MSG_ID_HIGHRES_IMU, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_BATTERY_STATUS):
        assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, -1) == 0


# --------------------------------------------------------------------------- 1. lift-off and failsafe

def test_lift_off_from_the_ground_then_failsafe_lands_on_the_skids(plants, tmp_path):
    p = plants(_config(tmp_path, "liftoff"))
    c = Lockstep(p)
    _prepare(c)
    st = {"z_d": SKID, "phase": "climb", "t_lift": None}

    def control(t_us: int, row: dict) -> float | None:
        t = t_us / 1e6
        if t_us == 100_000:
            c.m.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        elif t_us == 200_000:
            c.m.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0, 0, 0, 0, 0)
        if not row or t < 0.3:
            return 0.3
        # the client's altitude loop on the quad (it knows m_q); the target rises slowly
        st["z_d"] += (0.3 if st["z_d"] < 0.45 else 0.15 if row["taut"] != 1.0 else 0.4) * STEP_US * 1e-6
        if st["t_lift"] is None and row["zl"] > 0.05:
            st["t_lift"] = t
        if st["t_lift"] is not None:
            st["z_d"] = min(st["z_d"], row["zq"] + 0.3)
            if t > st["t_lift"] + 1.5:
                return None  # stop the stream: offboard lost
        f = M_Q * G + M_Q * (4.0 * (st["z_d"] - row["zq"]) + 3.0 * (0.0 - row["vzq"]))
        return min(0.6, f / MAX_THRUST_N)

    t_end = c.fly(control, 20_000_000)
    assert st["t_lift"] is not None, f"the load never lifted; last {c.rows[-1]}"
    rows = c.rows
    # the quad left its skids with a slack cable, the load on the ground
    slack_flight = [r for r in rows if r["zq"] > SKID + 0.05 and r["taut"] == 0.0 and r["lg"] == 1.0]
    assert slack_flight, "no flight with a slack cable seen"
    # taut with the load still resting, then it lifts once the tension reaches its weight
    taut_resting = [r for r in rows if r["taut"] == 1.0 and r["lg"] == 1.0]
    assert taut_resting, "the cable never pulled on the resting load"
    before = [r for r in rows if r["t"] < st["t_lift"]]
    t_first_weight = next(r["t"] for r in before if r["T"] >= 0.98 * M_L * G)
    assert all(r["zl"] < 0.01 for r in before if r["t"] < t_first_weight)
    t_max_resting = max(r["T"] for r in taut_resting)
    print(f"\nrealistic lift-off: quad off its skids at {slack_flight[0]['t']:.3f} s, taut at "
          f"{taut_resting[0]['t']:.3f} s, tension reached the weight ({M_L * G:.3f} N) at {t_first_weight:.3f} s, "
          f"load above 5 cm at {st['t_lift']:.3f} s; max tension while resting {t_max_resting:.3f} N")
    assert t_max_resting < 1.05 * M_L * G + 0.05
    # the failsafe (real time now): hold, land on the skids, disarm
    end = time.monotonic() + 60.0
    low = {"zq": math.inf, "zl": math.inf}
    disarmed = False
    while time.monotonic() < end and not disarmed:
        msg = c.recv(0.5)
        if msg is None:
            continue
        t = msg.get_type()
        if t == "LOCAL_POSITION_NED":
            low["zq"] = min(low["zq"], -msg.z)
        elif t == "ODOMETRY":
            low["zl"] = min(low["zl"], -msg.z)
        elif t == "HEARTBEAT" and msg.get_srcComponent() == 1 and not msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
            disarmed = True
    assert disarmed, f"not disarmed after the failsafe; texts {c.texts[-10:]}\n{p.log_text()[-2000:]}"
    ext = c.latest.get("EXTENDED_SYS_STATE")
    c.m.close()
    stats = _stop(p)
    events = [e.partition(" ")[2] for e in stats["events"]]
    for e in ("takeoff", "failsafe: offboard lost", "failsafe: landing", "touchdown", "disarmed after landing"):
        assert any(x.startswith(e) for x in events), f"no {e!r} in {events}"
    fin = stats["final"]
    assert fin["model"] == "realistic" and fin["quad_on_ground"] and fin["load_on_ground"] and not fin["armed"]
    assert abs(fin["quad_z_m"] - SKID) < 1e-12 and fin["load_z_m"] == 0.0
    assert fin["load_mass_kg"] == M_L  # the load is still attached
    assert ext is not None and ext.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    assert min(r["zq"] for r in rows) >= SKID - 1e-6 and min(r["zl"] for r in rows) >= 0.0
    assert low["zq"] >= SKID - 1e-6 and low["zl"] >= 0.0  # float32 on the wire
    print(f"failsafe: {events}; lockstep part {t_end / 1e6:.2f} s simulated")


# --------------------------------------------------------------------------- 2. sensors

def _fly_fixed(p: PlantProcess, n_steps: int) -> list[dict]:
    c = Lockstep(p)
    _prepare(c)

    def control(t_us: int, row: dict) -> float | None:
        if t_us == 100_000:
            c.m.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        elif t_us == 200_000:
            c.m.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0, 0, 0, 0, 0)
        return 0.3 if t_us < 400_000 else 0.46  # quad up with a slack cable, then taut

    c.fly(control, n_steps * STEP_US)
    c.m.close()
    return c.rows


def test_sensor_noise_bias_and_latency_on_the_reports(plants, tmp_path):
    exact = plants(_config(tmp_path, "exact"))
    late = plants(_config(tmp_path, "late", {"realism": {"model": "realistic", "sensors": {
        "latency_s": 0.1, "load_position_bias_m": [0.1, 0.0, 0.0], "load_position_noise_std_m": 0.01}}}))
    n = 300  # 1.2 s simulated
    a, b = _fly_fixed(exact, n), _fly_fixed(late, n)
    for pr in (exact, late):
        _stop(pr)
    lag = int(round(0.1e6 / STEP_US))
    za, zb = np.array([r["zq"] for r in a]), np.array([r["zq"] for r in b])
    assert za[-1] > SKID + 0.05  # it flew
    assert np.array_equal(zb[lag:], za[:-lag])  # the same quad reports (no noise on them), 0.1 s later
    # the load rests on the ground at x = 0 all along: what varies is the tracker's noise
    xa, xb = np.array([r["xl"] for r in a]), np.array([r["xl"] for r in b])
    assert np.all(xa == 0.0)
    print(f"\nsensor model on the wire: load x mean {xb.mean():.4f} m (bias 0.1), std {xb.std():.4f} m (0.01); "
          f"quad reports delayed by {lag} lockstep periods")
    assert abs(xb.mean() - 0.1) < 0.003 and abs(xb.std() / 0.01 - 1.0) < 0.2


pytestmark = pytest.mark.slow  # flies processes (tests/conftest.py: the quick subset is -m "not slow")
