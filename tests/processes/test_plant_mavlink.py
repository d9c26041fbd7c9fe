"""The SITL plant on the wire: real ``longline plant`` processes, real loopback UDP, pymavlink
clients, no mocks.

What is covered: a 250 Hz SET_ATTITUDE_TARGET stream in real time (reception, physics rate,
setpoint latency), the offboard-loss failsafe (hold, land, touchdown, auto-disarm), DO_GRIPPER
release, the command / message-interval / request-message / parameter protocols, lockstep
repeatability (two runs, identical state telemetry in the tlogs), the tlog (mavlogdump, what
survives ``kill -9``) and bad input (10,000 random and mutated frames, rejected setpoints).

Every wait is bounded. Behaviour tests run on ``speedup`` clocks to stay short; timing figures
(the 250 Hz test, the lockstep speed) are printed (``pytest -s``) and only checked against
generous sanity bounds: the machine is shared.
"""

from __future__ import annotations

import math
import os
import random
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any, Callable

import pytest

from longline.tools.harness import PlantProcess
from longline.tools.harness import connect_plant as connect

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink

LEVEL = (1.0, 0.0, 0.0, 0.0)
RATES_IGNORED = (M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                 | M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                 | M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
HOVER = (0.42 + 0.085) * 9.81 / 10.0  # normalised thrust that carries quad + load (max 10 N)
QUAD_HOVER = 0.42 * 9.81 / 10.0  # MPC_THR_HOVER: the airframe's (quad alone), as the px4 profile reads it
LOAD_KG = 0.085

POSCTL = 3 << 16
LOITER = (4 << 16) | (3 << 24)
LAND = (4 << 16) | (6 << 24)
OFFBOARD = 6 << 16
ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED

ACCEPTED, DENIED, UNSUPPORTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED
ARM_CMD = M.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = M.MAV_CMD_DO_SET_MODE
CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

# telemetry the behaviour tests do not read: switched off so that a client parsing in Python
# keeps up with a speedup clock (and so that SET_MESSAGE_INTERVAL -1 is exercised everywhere)
NOISY = (M.MAVLINK_MSG_ID_HIGHRES_IMU, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_ODOMETRY,
         M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_SYS_STATUS)

REPORT: dict[str, Any] = {}  # the measured figures, printed per test


def report(key: str, value: Any) -> None:
    REPORT[key] = value
    print(f"[plant-mavlink] {key} = {value}", flush=True)


# --------------------------------------------------------------------------- clients

class Client:
    """A pymavlink client of the plant that keeps the latest of each message, the STATUSTEXTs
    and a wall-to-simulated-time map (from the stamped telemetry)."""

    def __init__(self, plant: PlantProcess, speed: float = 1.0, compid: int = 190):
        self.plant = plant
        self.speed = speed
        self.m = self._connect(plant, compid)
        self.m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.dest = ("127.0.0.1", plant.port)
        self.latest: dict[str, Any] = {}
        self.texts: list[tuple[float, str]] = []
        self.clock: deque[tuple[float, float]] = deque(maxlen=100)  # (wall rx, sim s)

    @staticmethod
    def _connect(plant: PlantProcess, compid: int, timeout: float = 60.0) -> Any:
        """``plant_helpers.connect`` that gives up at once (with the plant's log) if it died."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            assert plant.proc.poll() is None, \
                f"plant exited with {plant.proc.returncode}:\n{plant.log_text()[-3000:]}"
            try:
                return connect(plant.port, timeout=2.0, compid=compid)
            except TimeoutError:
                continue
        raise AssertionError(f"no heartbeat from the plant in {timeout} s:\n{plant.log_text()[-3000:]}")

    def close(self) -> None:
        self.m.close()

    def recv(self, timeout: float) -> Any | None:
        msg = self.m.recv_match(blocking=True, timeout=timeout)
        if msg is None or msg.get_srcSystem() != 1:
            return None
        rx = time.perf_counter()
        msg._rx = rx
        t = msg.get_type()
        if t == "NAMED_VALUE_FLOAT":
            self.latest[f"NVF:{msg.name}"] = msg
        elif t == "HEARTBEAT":
            if msg.get_srcComponent() == 1:
                self.latest[t] = msg
        else:
            self.latest[t] = msg
        if t in ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "SYSTEM_TIME"):
            self.clock.append((rx, msg.time_boot_ms / 1e3))
        elif t == "ODOMETRY":
            self.clock.append((rx, msg.time_usec / 1e6))
        elif t == "STATUSTEXT":
            self.texts.append((rx, msg.text))
        return msg

    def wait(self, pred: Callable[[Any], bool], timeout: float, what: str) -> Any:
        end = time.perf_counter() + timeout
        while (left := end - time.perf_counter()) > 0:
            msg = self.recv(min(left, 0.1))
            if msg is not None and pred(msg):
                return msg
        hb = self.latest.get("HEARTBEAT")
        raise AssertionError(
            f"timed out after {timeout} s waiting for {what}; last heartbeat "
            f"{None if hb is None else (hex(hb.custom_mode), hb.base_mode)}; "
            f"statustexts {[t for _, t in self.texts[-8:]]}; plant alive {self.plant.proc.poll() is None}\n"
            f"plant log:\n{self.plant.log_text()[-3000:]}")

    def collect(self, seconds: float, pred: Callable[[Any], bool] = lambda m: True) -> list[Any]:
        out, end = [], time.perf_counter() + seconds
        while (left := end - time.perf_counter()) > 0:
            msg = self.recv(min(left, 0.05))
            if msg is not None and pred(msg):
                out.append(msg)
        return out

    def command(self, cmd: int, *params: float, timeout: float = 3.0, use_int: bool = False) -> int:
        p = (list(params) + [0.0] * 7)[:7]
        if use_int:
            self.m.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL, cmd, 0, 0, p[0], p[1], p[2], p[3],
                                        int(p[4]), int(p[5]), p[6])
        else:
            self.m.mav.command_long_send(1, 1, cmd, 0, *p)
        ack = self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, timeout,
                        f"COMMAND_ACK of command {cmd} {p}")
        return ack.result

    def quiet(self, mids: tuple[int, ...] = NOISY) -> None:
        for mid in mids:
            assert self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, -1) == ACCEPTED

    def sim_now(self) -> float:
        """Simulated time [s] now, from the latest stamped telemetry (a close estimate that only
        decides when to act; what is asserted is timed from the tlog, see ``setpoint_times``)."""
        assert self.clock, "no stamped telemetry seen"
        rx, sim = self.clock[-1]
        return sim + (time.perf_counter() - rx) * self.speed

    def param_set(self, name: str, value: float, timeout: float = 2.0) -> float:
        self.m.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
        pv = self.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, timeout,
                       f"PARAM_VALUE {name}")
        return pv.param_value


def is_hb(m: Any) -> bool:
    return m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1


def nvf(name: str) -> Callable[[Any], bool]:
    return lambda m: m.get_type() == "NAMED_VALUE_FLOAT" and m.name == name


class Streamer(threading.Thread):
    """SET_ATTITUDE_TARGET at a fixed rate on the client's socket (own encoder, component 191),
    paced by perf_counter deadlines: sleep to just before the deadline, then spin to it."""

    def __init__(self, client: Client, rate_hz: float, thrust: float, q: tuple = LEVEL):
        super().__init__(daemon=True)
        self.sock, self.dest = client.m.port, client.dest
        self.enc = M.MAVLink(None, srcSystem=255, srcComponent=191)
        self.period = 1.0 / rate_hz
        self.thrust, self.q = thrust, q
        self.sent: list[float] = []  # perf_counter of every send
        self._halt = threading.Event()

    def run(self) -> None:
        deadline = time.perf_counter()
        while not self._halt.is_set():
            now = time.perf_counter()
            if now < deadline:
                if deadline - now > 0.0007:
                    time.sleep(deadline - now - 0.0005)
                continue
            msg = self.enc.set_attitude_target_encode(0, 1, 1, RATES_IGNORED, list(self.q), 0.0, 0.0, 0.0,
                                                      self.thrust)
            self.sock.sendto(msg.pack(self.enc), self.dest)
            self.sent.append(now)
            deadline += self.period
            if now - deadline > 0.25:  # stalled for a long time: restart the schedule, no burst
                deadline = now

    def stop(self) -> None:
        self._halt.set()
        self.join(5.0)
        assert not self.is_alive()

    def wait_sent(self, n: int, timeout: float = 5.0) -> None:
        end = time.perf_counter() + timeout
        while len(self.sent) < n and time.perf_counter() < end:
            time.sleep(0.005)
        assert len(self.sent) >= n, f"streamer sent only {len(self.sent)} setpoints"


def arm_offboard(c: Client) -> float:
    """Arm, switch to OFFBOARD (a setpoint stream must be running); returns the simulated time
    of the switch. The heartbeat confirming it comes with the next 1 Hz (simulated) beat."""
    assert c.command(ARM_CMD, 1) == ACCEPTED
    assert c.command(SET_MODE, CUSTOM, 6, 0) == ACCEPTED
    t = c.sim_now()
    c.wait(lambda m: is_hb(m) and m.custom_mode == OFFBOARD and m.base_mode & ARMED, 3.0, "armed OFFBOARD")
    return t


def setpoint_times(tlog: Path, compid: int = 191) -> list[float]:
    """Simulated time [s] at which the plant took each SET_ATTITUDE_TARGET of component
    ``compid`` (the Streamer's): the stamp of the last state message it sent before it, in tlog
    order; exact to one telemetry period (20 ms), whatever the wall clock did."""
    log = mavutil.mavlink_connection(str(tlog))
    sim, out = 0.0, []
    while (m := log.recv_match()) is not None:
        t = m.get_type()
        if m.get_srcSystem() == 1 and t in ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "HIGHRES_IMU",
                                            "ODOMETRY"):
            sim = (m.time_usec / 1e6) if t in ("ODOMETRY", "HIGHRES_IMU") else m.time_boot_ms / 1e3
        elif t == "SET_ATTITUDE_TARGET" and m.get_srcSystem() == 255 and m.get_srcComponent() == compid:
            out.append(sim)
    log.close()
    return out


def event_time(stats: dict, prefix: str) -> float:
    for e in stats["events"]:
        t, _, text = e.partition(" ")
        if text.startswith(prefix):
            return float(t)
    raise AssertionError(f"no event {prefix!r} in {stats['events']}")


@pytest.fixture
def plants(tmp_path):
    """Start plants with ``plants(clock, extra)``; all are stopped at teardown."""
    started: list[PlantProcess] = []

    def start(clock: str = "realtime", extra: list[str] | None = None) -> PlantProcess:
        p = PlantProcess(tmp_path, clock, extra)
        started.append(p)
        return p

    yield start
    for p in started:
        p.stop()


def stop_plant(p: PlantProcess) -> dict:
    assert p.proc.poll() is None, f"plant died early (rc {p.proc.returncode}):\n{p.log_text()[-3000:]}"
    rc = p.stop()
    assert rc == 0, f"plant exit code {rc}:\n{p.log_text()[-3000:]}"
    return p.stats()


# --------------------------------------------------------------------------- 1. 250 Hz

def test_250hz_setpoint_stream_realtime(plants):
    p = plants("realtime")
    c = Client(p)
    s = Streamer(c, 250.0, HOVER)
    s.start()
    try:
        s.wait_sent(25)
        arm_offboard(c)
        # the measured window: 10 s of the stream to an armed OFFBOARD vehicle
        n0 = len(s.sent)
        samples = [(m._rx, m.time_boot_ms) for m in
                   c.collect(10.0, lambda m: m.get_type() == "LOCAL_POSITION_NED")]
        w1 = time.perf_counter()
        window = [t for t in s.sent[n0:] if t <= w1]
        hb = c.latest["HEARTBEAT"]
    finally:
        s.stop()
    time.sleep(0.3)  # let the plant read what is in flight
    stats = stop_plant(p)
    c.close()

    sent = len(s.sent)
    rate = (len(window) - 1) / (window[-1] - window[0])
    gaps = sorted(b - a for a, b in zip(window, window[1:]))
    (r0, b0), (r1, b1) = samples[0], samples[-1]
    sim_per_wall = (b1 - b0) / 1e3 / (r1 - r0)
    steps_per_wall = sim_per_wall * 1000.0  # physics_rate_hz 1000: one step per simulated ms
    report("250Hz.sent_total", sent)
    report("250Hz.send_rate_hz", round(rate, 2))
    report("250Hz.send_gap_ms_p50/p99/max", (round(gaps[len(gaps) // 2] * 1e3, 3),
                                            round(gaps[int(len(gaps) * 0.99)] * 1e3, 3),
                                            round(gaps[-1] * 1e3, 3)))
    report("250Hz.rx_setpoints", stats["rx_setpoints"])
    report("250Hz.rx_ratio", round(stats["rx_setpoints"] / sent, 5))
    report("250Hz.latency_us_p50", round(stats["setpoint_latency_us_p50"], 1))
    report("250Hz.latency_us_p99", round(stats["setpoint_latency_us_p99"], 1))
    report("250Hz.physics_steps_per_wall_s", round(steps_per_wall, 1))
    report("250Hz.realtime_overruns", stats["realtime_overruns"])

    assert hb.custom_mode == OFFBOARD and hb.base_mode & ARMED  # still flying offboard at the end
    assert stats["final"]["mode"] == "OFFBOARD" and stats["final"]["armed"] and not stats["final"]["pinned"]
    assert 9.5 <= window[-1] - window[0] <= 10.5
    assert 200.0 <= rate <= 300.0, rate  # sanity only: the pacing keeps the mean, the machine is shared
    assert stats["rx_setpoints"] <= sent
    assert stats["rx_setpoints"] >= 0.99 * sent, (stats["rx_setpoints"], sent)
    assert stats["rx_rejected"] == 0 and stats["rx_bad"] == 0
    assert 850.0 <= steps_per_wall <= 1150.0, steps_per_wall
    assert abs(stats["physics_steps"] - stats["sim_time_s"] * 1000.0) <= 2
    assert stats["setpoint_latency_us_p50"] < 5_000.0
    assert stats["setpoint_latency_us_p99"] < 100_000.0


# --------------------------------------------------------------------------- 2. failsafe

def test_offboard_loss_failsafe_holds_lands_and_disarms(plants):
    speed = 4.0
    p = plants(f"speedup={speed:g}")
    c = Client(p, speed)
    c.quiet()
    # land at 1 m/s (the hold/land loop's velocity limit) instead of 0.3 to keep the test short
    assert c.param_set("MPC_LAND_SPEED", 1.0) == 1.0
    s = Streamer(c, 50.0, 0.6)
    s.start()
    try:
        s.wait_sent(3)
        t_off = arm_offboard(c)
        c.wait(lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.time_boot_ms / 1e3 >= t_off + 2.0,
               2.0 / speed + 2.0, "2 s of climb")
    finally:
        s.stop()
    z_climb = c.latest["LOCAL_POSITION_NED"].z
    assert z_climb < -1.0, z_climb  # climbed (NED: z down)
    c.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE", 2.0, "EXTENDED_SYS_STATE")
    assert c.latest["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_IN_AIR

    # stream stopped: AUTO.LOITER and a "failsafe" STATUSTEXT within ~1.5 s
    w_stop = time.perf_counter()
    c.wait(lambda m: is_hb(m) and m.custom_mode == LOITER, 1.5, "AUTO.LOITER after the stream stopped")
    assert time.perf_counter() - w_stop <= 1.5
    c.wait(lambda m: m.get_type() == "STATUSTEXT" and m.text.startswith("failsafe"), 1.0, "failsafe STATUSTEXT")
    assert c.latest["HEARTBEAT"].base_mode & ARMED
    assert c.latest["HEARTBEAT"].system_status == M.MAV_STATE_CRITICAL
    c.wait(lambda m: is_hb(m) and m.custom_mode == LAND, 2.0 / speed + 2.0, "AUTO.LAND after the hold")
    # land (1 m/s from at most ~3 x the height at the stop), touch down, disarm 2 s later
    budget = 3.0 * -z_climb / 1.0 / speed + 5.0
    c.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE" and m.landed_state == M.MAV_LANDED_STATE_LANDING,
           3.0, "landed_state LANDING")
    c.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE" and m.landed_state == M.MAV_LANDED_STATE_ON_GROUND,
           budget, "landed_state ON_GROUND")
    c.wait(lambda m: is_hb(m) and not m.base_mode & ARMED, 2.0 / speed + 2.0, "disarm after landing")
    load = c.wait(nvf("LOAD_KG"), 2.0, "LOAD_KG")
    assert load.value == pytest.approx(LOAD_KG, abs=1e-6)  # the load stayed attached
    assert c.wait(nvf("RELEASE_KG"), 2.0, "RELEASE_KG").value == 0.0
    lpn = c.wait(lambda m: m.get_type() == "LOCAL_POSITION_NED", 2.0, "LOCAL_POSITION_NED")
    assert abs(lpn.vz) < 1e-9 and abs(lpn.z + 0.75) < 1e-6  # resting on its stand, the cable's length up
    stats = stop_plant(p)
    c.close()

    t_fs = event_time(stats, "failsafe: offboard lost")
    t_last = setpoint_times(p.tlog)[-1]
    t_land = event_time(stats, "failsafe: landing")
    t_down = event_time(stats, "touchdown")
    t_disarm = event_time(stats, "disarmed after landing")
    report("failsafe.loss_to_hold_s(sim)", round(t_fs - t_last, 3))
    report("failsafe.climb_s(sim)", round(t_last - event_time(stats, "takeoff"), 3))
    report("failsafe.realtime_overruns", stats["realtime_overruns"])
    report("failsafe.climb_height_m", round(-z_climb, 2))
    report("failsafe.events", stats["events"])
    report("failsafe.land_to_touchdown_s(sim)", round(t_down - t_land, 3))
    assert 0.99 <= t_fs - t_last <= 1.05, (t_fs, t_last)  # COM_OF_LOSS_T = 1 s (simulated)
    assert t_land - t_fs == pytest.approx(2.0, abs=0.0015)  # LL_FS_HOLD_S
    assert t_disarm - t_down == pytest.approx(2.0, abs=0.0015)  # COM_DISARM_LAND
    assert stats["final"] == {"armed": False, "mode": "AUTO.LAND", "pinned": True, "load_mass_kg": LOAD_KG,
                              "released_kg": 0.0}


# --------------------------------------------------------------------------- 3. gripper

def gripper(c: Client, action: int, amount: float = 0.0) -> int:
    return c.command(M.MAV_CMD_DO_GRIPPER, 1, action, amount)


def load_values(c: Client) -> tuple[float, float]:
    """The next LOAD_KG and RELEASE_KG the load tracker sends."""
    load = c.wait(nvf("LOAD_KG"), 2.0, "LOAD_KG").value
    rel = c.wait(nvf("RELEASE_KG"), 2.0, "RELEASE_KG").value
    return load, rel


def test_gripper_release_in_flight(plants):
    speed = 4.0
    p = plants(f"speedup={speed:g}")
    c = Client(p, speed)
    c.quiet()
    s = Streamer(c, 50.0, 0.6)
    s.start()
    try:
        s.wait_sent(3)
        t0 = arm_offboard(c)
        c.wait(lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.time_boot_ms / 1e3 >= t0 + 0.7, 3.0, "climb")
        s.thrust = HOVER
        c.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE" and m.landed_state == M.MAV_LANDED_STATE_IN_AIR,
               2.0, "in the air")
        assert load_values(c) == (pytest.approx(LOAD_KG, abs=1e-6), 0.0)

        assert gripper(c, M.GRIPPER_ACTION_RELEASE, 0.02) == ACCEPTED
        load, rel = load_values(c)
        assert load == pytest.approx(0.065, abs=1e-6) and rel == pytest.approx(0.02, abs=1e-6)

        assert gripper(c, M.GRIPPER_ACTION_GRAB) == DENIED  # only release is supported
        assert load_values(c) == (pytest.approx(0.065, abs=1e-6), pytest.approx(0.02, abs=1e-6))

        # no amount: LL_GRIP_REL_KG 0 = all of it, which the paper plant's taut-cable model refuses
        # (issue 12: a full release needs realism.model: realistic); nothing changes
        assert gripper(c, M.GRIPPER_ACTION_RELEASE) == DENIED
        assert load_values(c) == (pytest.approx(0.065, abs=1e-6), pytest.approx(0.02, abs=1e-6))
        att = c.wait(lambda m: m.get_type() == "ATTITUDE", 1.0, "ATTITUDE")
        assert all(math.isfinite(x) for x in (att.roll, att.pitch, att.yaw))
        assert c.latest["HEARTBEAT"].custom_mode == OFFBOARD and c.latest["HEARTBEAT"].base_mode & ARMED
    finally:
        s.stop()
    stats = stop_plant(p)
    c.close()
    assert stats["final"]["load_mass_kg"] == pytest.approx(0.065, abs=1e-6)
    assert stats["final"]["released_kg"] == pytest.approx(0.02, abs=1e-6)
    texts = [e.partition(" ")[2] for e in stats["events"]]
    assert "released 0.020 kg" in texts
    assert any(x.startswith("release denied: a full release") for x in texts), texts


# --------------------------------------------------------------------------- 4. commands

def test_commands_intervals_requests_and_params(plants):
    from sitl_plant.server.plant_server import PARAMS

    p = plants("realtime")
    c = Client(p)
    nan = float("nan")

    # every command is answered
    assert c.command(ARM_CMD, 1) == ACCEPTED  # on the ground
    c.wait(lambda m: is_hb(m) and m.base_mode & ARMED, 2.0, "armed heartbeat")
    assert c.command(SET_MODE, CUSTOM, 6, 0) == DENIED  # OFFBOARD without a setpoint stream
    assert c.command(SET_MODE, CUSTOM, 9, 0) == DENIED  # unknown main mode
    assert c.command(SET_MODE, CUSTOM, 4, 9) == DENIED  # unknown sub mode
    assert c.command(SET_MODE, 0, 4, 3) == DENIED  # no custom-mode flag
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, 5.0) == DENIED
    assert c.command(31000) == UNSUPPORTED
    assert c.command(31000, use_int=True) == UNSUPPORTED
    hb = c.wait(is_hb, 2.0, "heartbeat")
    assert hb.custom_mode == POSCTL and hb.base_mode & ARMED

    # SET_MESSAGE_INTERVAL: ODOMETRY 100 Hz -> 50 Hz, HOME_POSITION off, an unsupported id
    odo = lambda m: m.get_type() == "ODOMETRY" and m.get_srcComponent() == 158  # noqa: E731
    before = [m.time_usec for m in c.collect(0.5, odo)]
    assert len(before) > 20 and {b - a for a, b in zip(before, before[1:])} == {10_000}
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ODOMETRY, 20_000) == ACCEPTED
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HOME_POSITION, -1) == ACCEPTED
    got = c.collect(2.5, lambda m: odo(m) or m.get_type() == "HOME_POSITION")
    odos = [m for m in got if m.get_type() == "ODOMETRY"]
    assert not [m for m in got if m.get_type() == "HOME_POSITION"]  # its 0.5 Hz stream is off
    rate = (len(odos) - 1) / (odos[-1]._rx - odos[0]._rx)
    # (the first one after the change comes one physics step after it, the grid starts there)
    d = [b.time_usec - a.time_usec for a, b in zip(odos[1:], odos[2:])]
    report("commands.odometry_rate_hz", round(rate, 2))
    assert 45.0 <= rate <= 55.0, rate
    assert all(x > 0 and x % 20_000 == 0 for x in d), d
    assert sum(x == 20_000 for x in d) >= 0.95 * len(d), d
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_RAW_IMU, 10_000) == UNSUPPORTED
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 31000, 10_000) == UNSUPPORTED

    # REQUEST_MESSAGE
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == ACCEPTED
    home = c.wait(lambda m: m.get_type() == "HOME_POSITION", 1.0, "requested HOME_POSITION")
    assert (home.latitude, home.longitude, home.altitude) == (473977420, 85455940, 488000)
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
    av = c.wait(lambda m: m.get_type() == "AUTOPILOT_VERSION", 1.0, "requested AUTOPILOT_VERSION")
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_RAW_IMU) == UNSUPPORTED

    # PARAM_REQUEST_LIST: every parameter, consistent count and indices
    c.m.mav.param_request_list_send(1, 1)
    values: dict[int, Any] = {}
    end = time.perf_counter() + 3.0
    while time.perf_counter() < end and (not values or len(values) < next(iter(values.values())).param_count):
        m = c.recv(0.1)
        if m is not None and m.get_type() == "PARAM_VALUE":
            assert m.param_index not in values, f"index {m.param_index} twice"
            values[m.param_index] = m
    n = len(PARAMS)
    assert sorted(values) == list(range(n))
    assert {m.param_count for m in values.values()} == {n}
    by_name = {m.param_id: m.param_value for m in values.values()}
    assert len(by_name) == n and set(by_name) == {pd.name for pd in PARAMS}
    assert all(m.param_type == M.MAV_PARAM_TYPE_REAL32 for m in values.values())
    assert by_name["COM_OF_LOSS_T"] == 1.0 and by_name["LL_THR_MAX_N"] == 10.0
    assert by_name["MPC_THR_HOVER"] == pytest.approx(QUAD_HOVER, rel=1e-6)

    # PARAM_SET: accepted, out of range, not finite, read-only, unknown
    assert c.param_set("COM_OF_LOSS_T", 0.5) == 0.5
    assert c.param_set("COM_OF_LOSS_T", 100.0) == 0.5  # above its 60 s maximum: unchanged value back
    assert c.param_set("COM_OF_LOSS_T", 0.0) == 0.5  # below its minimum
    assert c.param_set("COM_OF_LOSS_T", nan) == 0.5
    assert c.param_set("LL_THR_MAX_N", 20.0) == 10.0  # read-only
    assert c.param_set("MPC_THR_HOVER", 0.3) == pytest.approx(QUAD_HOVER, rel=1e-6)  # read-only
    c.m.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
    assert not c.collect(0.3, lambda m: m.get_type() == "PARAM_VALUE")  # PX4 ignores an unknown name
    c.m.mav.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1)
    assert c.wait(lambda m: m.get_type() == "PARAM_VALUE", 1.0, "PARAM_VALUE").param_value == 0.5

    # the new COM_OF_LOSS_T flies: offboard, hover, stop the stream -> failsafe after ~0.5 s
    s = Streamer(c, 50.0, HOVER)
    s.start()
    try:
        s.wait_sent(5)
        assert c.command(SET_MODE, CUSTOM, 6, 0) == ACCEPTED
        c.wait(lambda m: is_hb(m) and m.custom_mode == OFFBOARD, 2.0, "OFFBOARD")
        c.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE" and m.landed_state == M.MAV_LANDED_STATE_IN_AIR,
               2.0, "in the air")
        c.collect(0.5)
        assert c.command(ARM_CMD, 0) == DENIED  # disarm in the air without force
    finally:
        s.stop()
    c.wait(lambda m: is_hb(m) and m.custom_mode == LOITER, 1.5, "failsafe AUTO.LOITER")
    assert c.command(M.MAV_CMD_NAV_LAND) == ACCEPTED
    c.wait(lambda m: is_hb(m) and m.custom_mode == LAND, 1.0, "AUTO.LAND")
    stats = stop_plant(p)
    c.close()
    t_fs = event_time(stats, "failsafe: offboard lost")
    t_last = setpoint_times(p.tlog)[-1]
    report("commands.loss_to_failsafe_s(COM_OF_LOSS_T=0.5)", round(t_fs - t_last, 3))
    assert 0.49 <= t_fs - t_last <= 0.55, (t_fs, t_last)  # simulated
    assert stats["rx_rejected"] >= 6  # five refused PARAM_SETs and the unknown one


# --------------------------------------------------------------------------- 5. lockstep

LS_STEP_US = 4000
LS_END_US = 5_000_000
STATE_TYPES = ("ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "ODOMETRY")


def fly_lockstep(p: PlantProcess) -> float:
    """The deterministic client: answer every state bundle with the schedule's setpoint for that
    simulated time; arm at 0.1 s, OFFBOARD at 0.2 s. Returns the wall time of the flight."""
    c = Client(p)
    m = c.m

    def answer(t_us: int) -> None:
        thrust = 0.6 if t_us < 2_000_000 else 0.49
        m.mav.set_attitude_target_send(t_us // 1000, 1, 1, RATES_IGNORED, list(LEVEL), 0.0, 0.0, 0.0, thrust)

    t_us = 0
    w0 = time.perf_counter()
    answer(0)
    last_progress = w0
    while t_us < LS_END_US:
        msg = m.recv_match(blocking=True, timeout=0.5)
        now = time.perf_counter()
        assert now - last_progress < 10.0, f"lockstep stalled at t = {t_us / 1e6} s:\n{p.log_text()[-2000:]}"
        if msg is None:
            answer(t_us)  # our answer was lost: the plant still waits for it (a repeat is stale otherwise)
            continue
        if msg.get_type() != "ODOMETRY" or msg.time_usec != t_us + LS_STEP_US:
            continue
        t_us += LS_STEP_US
        last_progress = now
        if t_us == 100_000:
            m.mav.command_long_send(1, 1, ARM_CMD, 0, 1, 0, 0, 0, 0, 0, 0)
        elif t_us == 200_000:
            m.mav.command_long_send(1, 1, SET_MODE, 0, CUSTOM, 6, 0, 0, 0, 0, 0)
        answer(t_us)
    wall = time.perf_counter() - w0
    c.close()
    return wall


def _fields(msg: Any) -> tuple:
    """A message's fields, NaN made comparable."""
    def norm(x: Any) -> Any:
        if isinstance(x, float) and math.isnan(x):
            return "nan"
        if isinstance(x, list):
            return tuple(norm(y) for y in x)
        return x
    return tuple((k, norm(v)) for k, v in msg.to_dict().items())


def state_sequence(tlog: Path, t_end_us: int) -> list[tuple[tuple, bytes, tuple]]:
    """The plant's state messages in tlog order as (type, component, stamp), payload, fields;
    each key once (the plant re-sends a bundle while it waits: a re-sent copy must equal the
    first), up to ``t_end_us``."""
    log = mavutil.mavlink_connection(str(tlog))
    seq: list[tuple[tuple, bytes, tuple]] = []
    seen: dict[tuple, bytes] = {}
    while (msg := log.recv_match(type=list(STATE_TYPES))) is not None:
        if msg.get_srcSystem() != 1:
            continue
        t = msg.get_type()
        stamp = msg.time_usec if t == "ODOMETRY" else msg.time_boot_ms * 1000
        if stamp > t_end_us:
            continue
        key = (t, msg.get_srcComponent(), stamp)
        payload = bytes(msg.get_payload())
        if key in seen:
            assert seen[key] == payload, f"{key}: a re-sent state differs from the first"
            continue
        seen[key] = payload
        seq.append((key, payload, _fields(msg)))
    log.close()
    return seq


def sequence_gaps(tlog: Path) -> dict[int, tuple[int, int]]:
    """Per component of the plant: (frames, frames whose sequence number is not the one after
    the previous frame's) in tlog order."""
    log = mavutil.mavlink_connection(str(tlog))
    last: dict[int, int] = {}
    out: dict[int, list[int]] = {}
    while (msg := log.recv_match()) is not None:
        if msg.get_srcSystem() != 1:
            continue
        comp, seq = msg.get_srcComponent(), msg.get_seq()
        n = out.setdefault(comp, [0, 0])
        n[0] += 1
        if comp in last and seq != (last[comp] + 1) % 256:
            n[1] += 1
        last[comp] = seq
    log.close()
    return {k: (a, b) for k, (a, b) in out.items()}


def test_lockstep_runs_are_identical(plants):
    # start both at once: their start-ups overlap; the second polls for each setpoint before it
    # sleeps (--spin-us, docs/performance.md "Spinning"): the same states, only sooner
    runs = [plants("lockstep"), plants("lockstep", ["--spin-us", "2000"])]
    walls = [fly_lockstep(p) for p in runs]
    stats = [stop_plant(p) for p in runs]
    speeds = [LS_END_US / 1e6 / w for w in walls]
    report("lockstep.speed_sim_s_per_wall_s", [round(x, 2) for x in speeds])
    seqs = [state_sequence(p.tlog, LS_END_US) for p in runs]
    a, b = seqs
    n_steps = LS_END_US // LS_STEP_US
    for s in stats:
        assert s["lockstep_steps"] == n_steps + 1  # the answer at 5 s advanced once more
        assert [e for e in s["events"] if float(e.split()[0]) <= 5.0] == \
            ["0.100 armed", "0.200 mode OFFBOARD", "0.201 takeoff"]
    every_step = list(range(0, LS_END_US + 1, LS_STEP_US))
    for seq in seqs:
        stamps = [k[2] for k, _, _ in seq if k[0] == "ODOMETRY"]
        assert stamps == sorted(stamps) and set(every_step) <= set(stamps)  # a state per step, in order
    report("lockstep.state_messages_compared", len(a))
    # each component numbers its frames (MAVLink's loss detection: a GCS counts the gaps); a
    # frame unicast to a new peer inside a batch enters the tlog ahead of the batch
    for p in runs:
        for comp, (n, gaps) in sequence_gaps(p.tlog).items():
            assert n > 256 and gaps <= 0.01 * n, f"component {comp}: {gaps} of {n} frames out of sequence"
    for i, (x, y) in enumerate(zip(a, b)):
        assert x == y, f"state message {i} differs:\n{x[0]} {x[2]}\n{y[0]} {y[2]}"
    assert len(a) == len(b)
    # and it flew: the quad climbed while thrust 0.6 > hover, then kept going
    z = [dict(f)["z"] for k, _, f in a if k[0] == "LOCAL_POSITION_NED"]
    assert z[0] == pytest.approx(-0.75) and z[-1] < -2.0, (z[0], z[-1])


# --------------------------------------------------------------------------- 6. tlog

def mavlogdump(tlog: Path) -> str:
    script = Path(sys.executable).parent / "mavlogdump.py"
    if not script.exists():
        found = shutil.which("mavlogdump.py")
        assert found, "pymavlink's mavlogdump.py is not installed"
        script = Path(found)
    r = subprocess.run([sys.executable, str(script), str(tlog)], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "MAVLINK20": "1"})
    assert r.returncode == 0, f"mavlogdump exit {r.returncode}:\n{r.stderr[-2000:]}"
    return r.stdout


def test_tlog_readable_and_survives_kill_9(plants):
    clean, killed = plants("realtime"), plants("realtime")

    # a cleanly stopped session: setpoints in, heartbeats out
    c = Client(clean)
    s = Streamer(c, 50.0, 0.0)
    s.start()
    s.wait_sent(25)
    s.stop()
    time.sleep(0.1)
    stop_plant(clean)
    c.close()
    out = mavlogdump(clean.tlog)
    assert "SET_ATTITUDE_TARGET {" in out and "HEARTBEAT {" in out

    # mid-flight kill -9: the tlog holds frames up to at most ~1 s before the kill
    c = Client(killed)
    s = Streamer(c, 50.0, HOVER)
    s.start()
    try:
        s.wait_sent(5)
        arm_offboard(c)
        c.collect(1.5)
        assert c.latest["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_IN_AIR
        t_kill = time.time()
        killed.proc.kill()
        killed.proc.wait(5)
    finally:
        s.stop()
    c.close()
    log = mavutil.mavlink_connection(str(killed.tlog))
    msgs = []
    while (m := log.recv_match()) is not None:
        msgs.append(m)
    log.close()
    last = msgs[-1]._timestamp
    report("tlog.kill9_last_frame_before_kill_s", round(t_kill - last, 3))
    assert t_kill - 1.0 <= last <= t_kill + 0.05, (t_kill, last)
    sp = [m for m in msgs if m.get_type() == "SET_ATTITUDE_TARGET"]
    assert sp and sp[-1]._timestamp >= t_kill - 1.0
    assert any(is_hb(m) and m.custom_mode == OFFBOARD for m in msgs)
    out = mavlogdump(killed.tlog)
    assert "SET_ATTITUDE_TARGET {" in out and "HEARTBEAT {" in out


# --------------------------------------------------------------------------- 7. bad input

def bad_setpoints(enc: Any) -> list[bytes]:
    nan, inf = float("nan"), float("inf")
    cases = [  # (q, rates, thrust)
        ((nan, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), HOVER),  # NaN quaternion
        (LEVEL, (0.0, 0.0, 0.0), nan),  # NaN thrust
        (LEVEL, (0.0, 0.0, 0.0), 5.0),  # thrust outside 0..1
        ((0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), HOVER),  # |q| = 0
        ((2.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), HOVER),  # |q| = 2
        (LEVEL, (inf, 0.0, 0.0), HOVER),  # infinite rate
        (LEVEL, (0.0, 100.0, 0.0), HOVER),  # rate out of range
        (LEVEL, (0.0, 0.0, 0.0), -0.5),  # negative thrust
    ]
    out = []
    for q, w, thr in cases:
        mask = 0 if w != (0.0, 0.0, 0.0) else RATES_IGNORED
        out.append(enc.set_attitude_target_encode(0, 1, 1, mask, list(q), *w, thr).pack(enc))
    return out


def fuzz_frames(rng: random.Random, n: int) -> tuple[list[bytes], dict[str, int]]:
    enc = M.MAVLink(None, srcSystem=255, srcComponent=192)
    valid = [m.pack(enc) for m in (
        enc.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0),
        enc.set_attitude_target_encode(0, 1, 1, RATES_IGNORED, list(LEVEL), 0.0, 0.0, 0.0, 0.7),
        enc.command_long_encode(1, 1, 31000, 0, 1, 2, 3, 4, 5, 6, 7),
        enc.param_request_read_encode(1, 1, b"ATT_K5", -1),
        enc.system_time_encode(1_700_000_000_000_000, 1234),
        enc.timesync_encode(0, 12345),
    )]
    bad = bad_setpoints(enc)
    unknown_ids = [i for i in range(20_000, 60_000) if i not in M.mavlink_map]
    frames, kinds = [], {"random": 0, "truncated": 0, "flipped": 0, "unknown_id": 0, "bad_setpoint": 0}
    for _ in range(n):
        r = rng.random()
        if r < 0.25:
            k, b = "random", bytearray(rng.randbytes(rng.randint(1, 280)))
            if rng.random() < 0.5:
                b[0] = rng.choice((0xFD, 0xFE))
        elif r < 0.45:
            f = rng.choice(valid + bad)
            k, b = "truncated", f[:rng.randrange(1, len(f))]
        elif r < 0.70:
            k, b = "flipped", bytearray(rng.choice(valid + bad))
            for _ in range(rng.randint(1, 3)):
                b[rng.randrange(len(b))] ^= rng.randrange(1, 256)
        elif r < 0.85:
            mid = rng.choice(unknown_ids)
            payload = rng.randbytes(rng.randint(1, 60))
            k = "unknown_id"
            b = struct.pack("<BBBBBBB", 0xFD, len(payload), 0, 0, rng.randrange(256), 255, 192) \
                + struct.pack("<I", mid)[:3] + payload + rng.randbytes(2)
        else:
            k, b = "bad_setpoint", rng.choice(bad)
        kinds[k] += 1
        frames.append(bytes(b))
    return frames, kinds


def test_bad_input_fuzz(plants):
    speed = 4.0
    p = plants(f"speedup={speed:g}")
    c = Client(p, speed)
    c.quiet()
    lpn0 = c.wait(lambda m: m.get_type() == "LOCAL_POSITION_NED", 2.0, "LOCAL_POSITION_NED")
    att0 = c.wait(lambda m: m.get_type() == "ATTITUDE", 2.0, "ATTITUDE")

    # 10,000 random and mutated frames from another peer, to a disarmed vehicle on the ground
    frames, kinds = fuzz_frames(random.Random(20240611), 10_000)
    report("fuzz.kinds", kinds)
    fz = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fz.bind(("127.0.0.1", 0))
    fz.settimeout(0.05)
    dest = ("127.0.0.1", p.port)
    try:
        w0 = time.perf_counter()
        for i in range(0, len(frames), 50):
            for f in frames[i:i + 50]:
                fz.sendto(f, dest)
            time.sleep(0.003)
            c.collect(0.0)
        report("fuzz.send_s", round(time.perf_counter() - w0, 2))
        time.sleep(0.3)
        assert p.proc.poll() is None, f"plant died:\n{p.log_text()[-3000:]}"

        # still serving: a fresh heartbeat and an answered command
        hb = c.wait(is_hb, 3.0, "heartbeat after the fuzz")
        assert hb.custom_mode == POSCTL and not hb.base_mode & ARMED
        # no setpoint was applied: OFFBOARD still has no setpoint stream to follow
        assert c.command(SET_MODE, CUSTOM, 6, 0) == DENIED
        assert c.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE", 2.0, "EXTENDED_SYS_STATE").landed_state \
            == M.MAV_LANDED_STATE_ON_GROUND
        lpn1 = c.wait(lambda m: m.get_type() == "LOCAL_POSITION_NED", 2.0, "LOCAL_POSITION_NED")
        att1 = c.wait(lambda m: m.get_type() == "ATTITUDE", 2.0, "ATTITUDE")
        fields = ("x", "y", "z", "vx", "vy", "vz")
        assert [getattr(lpn1, f) for f in fields] == [getattr(lpn0, f) for f in fields]
        fields = ("roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed")
        assert [getattr(att1, f) for f in fields] == [getattr(att0, f) for f in fields]

        # the garbage peer is understood again once it sends valid frames
        enc = M.MAVLink(None, srcSystem=255, srcComponent=192)
        parser = M.MAVLink(None)
        parser.robust_parsing = True
        acked = False
        for _ in range(30):
            fz.sendto(enc.command_long_encode(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0).pack(enc), dest)
            end = time.perf_counter() + 0.1
            while not acked and time.perf_counter() < end:
                try:
                    data = fz.recv(65535)
                except (TimeoutError, socket.timeout):
                    continue
                for m in parser.parse_buffer(data) or []:
                    if m.get_type() == "COMMAND_ACK" and m.command == 31000:
                        assert m.result == UNSUPPORTED
                        acked = True
            if acked:
                break
        assert acked, "the fuzzing peer's valid command was never answered"

        # bad setpoints to a vehicle hovering in OFFBOARD: rejected, the attitude stays level
        # the offboard-loss timeout 4 s of vehicle time (1 s wall at speedup 4) while this test's own
        # streamer thread feeds the hover: a stall of that thread (once in CI, late in the suite)
        # must not pass for a failsafe the bad setpoints caused; 1 s again below
        assert c.param_set("COM_OF_LOSS_T", 4.0) == 4.0
        s = Streamer(c, 100.0, HOVER)
        s.start()
        try:
            s.wait_sent(3)
            arm_offboard(c)
            c.collect(0.5)
            bad = bad_setpoints(enc)
            n_bad, atts, lpns, hbs = 0, [], [], []
            end = time.perf_counter() + 1.0
            while time.perf_counter() < end:
                fz.sendto(bad[n_bad % len(bad)], dest)
                n_bad += 1
                for m in c.collect(0.004):
                    t = m.get_type()
                    (atts if t == "ATTITUDE" else lpns if t == "LOCAL_POSITION_NED" else hbs if is_hb(m)
                     else []).append(m)
        finally:
            s.stop()
        assert n_bad > 100 and len(atts) > 50 and len(lpns) > 50 and hbs
        assert all(h.custom_mode == OFFBOARD for h in hbs)
        assert all(math.isfinite(x) for a in atts
                   for x in (a.roll, a.pitch, a.yaw, a.rollspeed, a.pitchspeed, a.yawspeed))
        assert all(math.isfinite(x) for m in lpns for x in (m.x, m.y, m.z, m.vx, m.vy, m.vz))
        tilt = max(max(abs(a.roll), abs(a.pitch)) for a in atts)
        rate = max(max(abs(a.rollspeed), abs(a.pitchspeed), abs(a.yawspeed)) for a in atts)
        vz = max(abs(m.vz) for m in lpns)
        report("fuzz.under_bad_setpoints(max tilt rad, max rate rad/s, max |vz| m/s)", (tilt, rate, vz))
        assert tilt < 0.02 and rate < 0.05  # level: no bad attitude or body rate was applied
        assert vz < 0.3  # hovering: no thrust 5.0 (50 N) or -0.5 was applied

        # only bad setpoints now: they do not keep the offboard stream alive -> failsafe
        assert c.param_set("COM_OF_LOSS_T", 1.0) == 1.0
        loiter = None
        end = time.perf_counter() + 1.5
        while loiter is None and time.perf_counter() < end:
            fz.sendto(bad[n_bad % len(bad)], dest)
            n_bad += 1
            for m in c.collect(0.004):
                if is_hb(m) and m.custom_mode == LOITER:
                    loiter = m
        assert loiter is not None, "no failsafe while only rejected setpoints arrived"
        att = c.wait(lambda m: m.get_type() == "ATTITUDE", 1.0, "ATTITUDE")
        assert all(math.isfinite(x) for x in (att.roll, att.pitch, att.yaw))
    finally:
        fz.close()
    stats = stop_plant(p)
    c.close()
    t_fs = event_time(stats, "failsafe: offboard lost")
    t_last = setpoint_times(p.tlog)[-1]
    report("fuzz.stats", {k: stats[k] for k in ("rx_frames", "rx_bad", "rx_unknown", "rx_rejected", "rx_setpoints")})
    assert stats["rx_bad"] > 0 and stats["rx_unknown"] > 0 and stats["rx_rejected"] > 0
    assert stats["rx_rejected"] >= n_bad  # every bad setpoint after the peer recovered was refused
    assert 0.99 <= t_fs - t_last <= 1.05, (t_fs, t_last)  # from the last valid one


# --------------------------------------------------------------------------- non-finite command params

def test_non_finite_command_params_are_answered(plants):
    """Every command is answered whatever its params, and a non-finite param that selects an
    action is refused, never read as 0 (GRIPPER_ACTION_RELEASE, disarm)."""
    nan, inf = float("nan"), float("inf")
    p = plants("realtime")
    c = Client(p)
    results: dict[str, int | None] = {}

    def run(name: str, cmd: int, *params: float) -> None:
        try:
            results[name] = c.command(cmd, *params, timeout=1.0)
        except AssertionError:
            results[name] = None

    run("ARM force=NaN", ARM_CMD, 1, nan)  # force is optional: a plain arm on the ground
    run("ARM force=inf", ARM_CMD, 1, inf)
    armed = bool(c.wait(is_hb, 2.0, "heartbeat").base_mode & ARMED)
    run("ARM param1=NaN", ARM_CMD, nan)
    armed_after = bool(c.wait(is_hb, 2.0, "heartbeat").base_mode & ARMED)
    run("SET_MODE base=NaN", SET_MODE, nan, 6, 0)
    run("SET_MODE base=inf", SET_MODE, inf, 6, 0)
    run("GRIPPER action=NaN", M.MAV_CMD_DO_GRIPPER, 1, nan, 0.02)
    run("GRIPPER action=-inf", M.MAV_CMD_DO_GRIPPER, 1, -inf, 0.02)
    run("SET_MESSAGE_INTERVAL id=NaN", M.MAV_CMD_SET_MESSAGE_INTERVAL, nan, 1000)
    run("REQUEST_MESSAGE id=inf", M.MAV_CMD_REQUEST_MESSAGE, inf)
    load = c.wait(nvf("LOAD_KG"), 2.0, "LOAD_KG").value
    stats = stop_plant(p)
    c.close()
    report("non_finite.results", results)

    violations = {f"no COMMAND_ACK: {k}" for k, r in results.items() if r is None}
    if results["ARM force=NaN"] not in (ACCEPTED, DENIED, None) or armed != (results["ARM force=NaN"] == ACCEPTED
                                                                          or results["ARM force=inf"] == ACCEPTED):
        violations.add("ARM with a non-finite force param: result and state disagree")
    if results["ARM param1=NaN"] not in (DENIED, None) or armed_after != armed:
        violations.add("ARM param1=NaN not denied")
    if any(results[k] not in (DENIED, None) for k in ("SET_MODE base=NaN", "SET_MODE base=inf")):
        violations.add("DO_SET_MODE with a non-finite base mode not denied")
    if any(results[k] not in (DENIED, None) for k in ("GRIPPER action=NaN", "GRIPPER action=-inf")) \
            or load != pytest.approx(LOAD_KG, abs=1e-6) or stats["final"]["released_kg"] != 0.0:
        violations.add("DO_GRIPPER with a non-finite action released the load")
    if results["SET_MESSAGE_INTERVAL id=NaN"] not in (UNSUPPORTED, None) \
            or results["REQUEST_MESSAGE id=inf"] not in (UNSUPPORTED, None):
        violations.add("a non-finite message id not UNSUPPORTED")
    assert not violations, (sorted(violations), results)


def test_rearming_after_a_landing_is_not_undone_by_the_auto_disarm():
    """A second flight: arming after a touchdown must not trip the old touchdown's auto-disarm."""
    from sitl_plant import autopilot as ap
    from sitl_plant.params import AutopilotParams, VehicleModeParams, VehicleParams, attitude_const, plant_const

    vp = VehicleParams()
    c = ap.Consts(plant_const(vp), attitude_const(AutopilotParams(), vp), VehicleModeParams(), 1000)
    st = ap.initial(c, 0.085)
    st, _, _ = ap.arm(st, True)
    st = ap.set_setpoint(st, ap.Setpoint((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 6.0, st.t_us))
    st, _, _ = ap.set_mode(st, ap.MODE_OFFBOARD, c)
    for _ in range(500):
        st = ap.set_setpoint(st, ap.Setpoint((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 6.0, st.t_us))
        st, _ = ap.step(st, c)
    st, ok, _ = ap.land(st, c)
    for _ in range(60000):
        st, _ = ap.step(st, c)
        if not st.armed:
            break
    assert not st.armed and st.pinned
    st, ok, _ = ap.arm(st, True)
    assert ok
    for _ in range(100):
        st, ev = ap.step(st, c)
        assert "disarmed after landing" not in ev
    assert st.armed


pytestmark = pytest.mark.slow  # flies processes (tests/conftest.py: the quick subset is -m "not slow")


def test_a_plant_whose_port_was_taken_before_it_bound_starts_again_on_a_fresh_one(tmp_path, monkeypatch):
    """The harness picks a free port, and the plant binds it a second later: another process
    (any client's ``udpout`` takes an ephemeral port) may bind it in between. The plant then exits
    with EADDRINUSE, and ``PlantProcess`` starts it again on a fresh port instead of failing the test."""
    from longline.tools import harness

    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    picks = iter([taken.getsockname()[1]])
    real = harness.free_udp_port
    monkeypatch.setattr(harness, "free_udp_port", lambda: next(picks, None) or real())
    p = None
    try:
        p = PlantProcess(tmp_path, "lockstep")
        assert p.port != taken.getsockname()[1]
        first = (tmp_path / f"plant-{taken.getsockname()[1]}.log").read_text()
        assert "Address already in use" in first, first
        assert p.alive() and "[plant] serving" in p.text(), p.text()
        c = connect(p.port)
        c.close()
    finally:
        taken.close()
        if p is not None:
            p.stop()
