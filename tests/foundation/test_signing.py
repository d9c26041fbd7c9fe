"""MAVLink 2 signing between the companion and the plant (docs/security.md).

Real parts only: the plant as a process on loopback UDP, stock pymavlink connections as the
legitimate sender (``setup_signing``, as a ground station script would) and as the attacker,
the companion's ``MavlinkLink`` on a real socket, ``longline fly`` end to end, the command line
as subprocesses. Attacks tried, each with exact counts of what was refused and a check that
nothing forged was applied: unsigned frames (setpoints, an arm command, heartbeats) carrying
the legitimate sender's ids; frames signed with a wrong key; replay of captured legitimate
frames; the forged-future-timestamp frame (a legitimate stream's link/system/component ids,
a timestamp a year ahead, a bad signature) followed by valid frames, which must still be
accepted; a correctly signed frame from a key holder whose clock is a day ahead (refused as
``future``, later frames still accepted); a key-less client that tries to get telemetry.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import stat
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from longline.base import signing as sg  # noqa: E402
from longline.tools.harness import PlantProcess, free_udp_port  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "mission" / "examples"
PY = sys.executable
ENV = {k: v for k, v in os.environ.items() if k not in (sg.ENV_KEY, sg.ENV_KEY_FILE)} | {"MAVLINK20": "1"}
M = mavlink
GCS_SYS, GCS_COMP, GCS_LINK = 255, 190, 7
LOCKSTEP_MS = 4  # the plant's default lockstep_period_ms
YEAR_TICKS = 365 * 86400 * sg.TICKS_PER_S
REPORT: dict[str, object] = {}
SHORT_MISSION = """schema: longline.mission/1
name: signed-short
phases: transit
start: {x_m: 0.0, y_m: 0.0, z_m: 0.0}
landing_point: {x_m: 4.0, y_m: 0.0, z_m: 0.0}
betas: {beta2: 0.35, transit_end_m: 3.0}
vehicle: {load_mass_kg: 0.085}
events: [{at_load_along_m: 2.0, mass_change_kg: -0.02}]
"""


def crc16(b: bytes) -> int:
    return M.x25crc(b).crc


def now_ts() -> int:
    return sg.timestamp_from_unix(time.time())


def cli(*args: str, env: dict | None = None, timeout: float = 120.0, stdin: str | None = None):
    return subprocess.run([PY, "-m", "longline", *args], capture_output=True, text=True, cwd=ROOT,
                          env=ENV if env is None else env, timeout=timeout, input=stdin)


def flat(text: str) -> str:
    return " ".join(text.split())


def setpoint(t_ms: int, thrust: float = 0.5) -> M.MAVLink_set_attitude_target_message:
    """A setpoint the plant would apply (valid content) and that would advance its lockstep
    clock (stamped with the plant's current time)."""
    return M.MAVLink_set_attitude_target_message(t_ms, 1, 1, 0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, thrust)


def unsigned_frame(msg, sysid: int = GCS_SYS, compid: int = GCS_COMP) -> bytes:
    return msg.pack(M.MAVLink(None, srcSystem=sysid, srcComponent=compid))


def signed_frame(msg, secret: bytes, ts: int, link_id: int = GCS_LINK, sysid: int = GCS_SYS,
                 compid: int = GCS_COMP) -> bytes:
    return sg.sign_frame(secret, unsigned_frame(msg, sysid, compid), link_id, ts, crc16, msg.crc_extra)


def forged_future(msg, ts: int, link_id: int = GCS_LINK, sysid: int = GCS_SYS, compid: int = GCS_COMP) -> bytes:
    """THE attack: the legitimate stream's ids, a timestamp far ahead, a signature that is not one."""
    return signed_frame(msg, os.urandom(32), ts, link_id, sysid, compid)


def write_key(path: Path, secret: bytes, mode: int = 0o600) -> Path:
    path.write_text(secret.hex() + "\n")
    path.chmod(mode)
    return path


# ------------------------------------------------------------------------------ pure parts

def test_key_text_file_and_environment_rules(tmp_path):
    secret = os.urandom(32)
    good = write_key(tmp_path / "k", secret)
    assert sg.resolve_key(good, {}).secret == secret
    assert sg.resolve_key(None, {sg.ENV_KEY_FILE: str(good)}).secret == secret
    assert sg.resolve_key(None, {sg.ENV_KEY: secret.hex().upper()}).secret == secret
    assert sg.resolve_key(None, {}) is None and sg.resolve_key(None, {sg.ENV_KEY: ""}) is None
    other = os.urandom(32)
    assert sg.resolve_key(good, {sg.ENV_KEY: other.hex()}).secret == secret  # the option wins
    k = sg.resolve_key(good, {})
    assert secret.hex() not in repr(k) and len(k.key_id) == 8
    cases = {
        "no such file": (tmp_path / "missing", {}),
        "chmod 600": (write_key(tmp_path / "open", secret, 0o644), {}),
        "exactly 64 hexadecimal": (write_key(tmp_path / "short", secret[:31]), {}),
        "not hexadecimal": (tmp_path / "nothex", {}),
        "empty": (tmp_path / "empty", {}),
        "not a regular file": (tmp_path, {}),
    }
    (tmp_path / "nothex").write_text("z" * 64)
    (tmp_path / "nothex").chmod(0o600)
    (tmp_path / "empty").write_text("\n")
    (tmp_path / "empty").chmod(0o600)
    for why, (p, env) in cases.items():
        with pytest.raises(sg.SigningKeyError) as e:
            sg.resolve_key(p, env)
        assert why in str(e.value), (why, str(e.value))
        assert secret.hex() not in str(e.value)
    with pytest.raises(sg.SigningKeyError, match="set only one"):
        sg.resolve_key(None, {sg.ENV_KEY: secret.hex(), sg.ENV_KEY_FILE: str(good)})
    with pytest.raises(sg.SigningKeyError, match="exactly 64"):
        sg.resolve_key(None, {sg.ENV_KEY: "passphrase"})
    # a passphrase becomes a key the way MAVProxy's `signing setup` makes it
    assert sg.key_from_passphrase("correct horse") == hashlib.sha256(b"correct horse").digest()
    with pytest.raises(sg.SigningKeyError):
        sg.key_from_passphrase("")


def test_frames_split_strip_and_sign_like_pymavlink():
    secret = os.urandom(32)
    mav = M.MAVLink(None, srcSystem=GCS_SYS, srcComponent=GCS_COMP)
    t0 = now_ts()
    sg.pymavlink_sign_outgoing(mav, secret, GCS_LINK, t0)
    f1 = setpoint(0).pack(mav)
    mav.seq += 1
    f2 = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav)
    assert len(f1) == len(unsigned_frame(setpoint(0))) + 13
    info = sg.frame_info(f1)
    assert info.signed and (info.link_id, info.sysid, info.compid, info.msgid) == (GCS_LINK, GCS_SYS, GCS_COMP, 82)
    assert info.timestamp == t0
    # our signer and pymavlink's agree byte for byte
    again = M.MAVLink(None, srcSystem=GCS_SYS, srcComponent=GCS_COMP)
    assert signed_frame(setpoint(0), secret, t0) == f1 == sg.sign_frame(
        secret, setpoint(0).pack(again), GCS_LINK, t0, crc16, setpoint(0).crc_extra)
    # a datagram: junk, two frames, a truncated third
    frames, junk = sg.split_frames(b"\x00\x01" + f1 + f2 + f1[:20])
    assert frames == [f1, f2] and junk == 2
    assert sg.split_frames(b"")[0] == [] and sg.split_frames(f1[:2]) == ([], 1)
    # what a tlog gets: no signature block, flag cleared, a CRC pymavlink accepts
    plain = sg.unsigned_copy(f1, crc16, setpoint(0).crc_extra)
    assert plain == unsigned_frame(setpoint(0))
    msgs = M.MAVLink(None).parse_buffer(plain)
    assert msgs and msgs[0].get_type() == "SET_ATTITUDE_TARGET"
    # a parser without the key reads signed frames: signing authenticates, it does not hide
    msgs = M.MAVLink(None).parse_buffer(f1)
    assert msgs and msgs[0].get_type() == "SET_ATTITUDE_TARGET" and msgs[0].thrust == 0.5


def test_verifier_checks_the_signature_before_it_trusts_a_timestamp():
    secret, wrong = os.urandom(32), os.urandom(32)
    v = sg.Verifier(secret)
    t = now_ts()
    legit = [signed_frame(setpoint(i), secret, t + i) for i in range(6)]
    assert v.check(legit[0], t) == "ok"
    assert v.check(unsigned_frame(setpoint(1)), t) == "unsigned"
    v1 = setpoint(1).pack(M.MAVLink(None, GCS_SYS, GCS_COMP), force_mavlink1=True)
    assert v1[0] == 0xFE and v.check(v1, t) == "unsigned"
    assert v.check(signed_frame(setpoint(1), wrong, t + 1), t) == "bad_signature"
    tampered = bytearray(legit[1])
    tampered[12] ^= 0x40  # a payload byte
    assert v.check(bytes(tampered), t) == "bad_signature"
    assert v.check(legit[0], t) == "replayed"
    # THE attack: same link/system/component, a year ahead, bad signature; then valid frames
    assert v.check(forged_future(setpoint(9), t + YEAR_TICKS), t) == "bad_signature"
    assert v.check(legit[1], t) == "ok" and v.check(legit[2], t) == "ok"
    # a key holder with a clock a day ahead: refused, and it locks nobody out either
    assert v.check(signed_frame(setpoint(9), secret, t + 86400 * sg.TICKS_PER_S), t) == "future"
    assert v.check(legit[3], t) == "ok"
    # reordered: an older frame after a newer one of the same stream is a replay
    assert v.check(legit[5], t) == "ok" and v.check(legit[4], t) == "replayed"
    # another stream is judged on its own; a new stream an hour old is a replay
    assert v.check(signed_frame(setpoint(0), secret, t, link_id=8), t) == "ok"
    assert v.check(signed_frame(setpoint(0), secret, t - 3600 * sg.TICKS_PER_S, link_id=9), t) == "replayed"
    assert v.counters.as_dict() == {"rx_signed_ok": 6, "rx_unsigned": 2, "rx_bad_signature": 3, "rx_future": 1,
                                    "rx_replayed": 3, "rx_malformed": 0}
    assert v.streams[(GCS_LINK, GCS_SYS, GCS_COMP)] == t + 5
    with pytest.raises(ValueError):
        sg.SigningParams(future_window_s=0.0)


def test_no_corrupted_frame_and_no_random_datagram_is_ever_accepted():
    from hypothesis import given, settings
    from hypothesis import strategies as hs

    secret = os.urandom(32)
    t = now_ts()
    frame = signed_frame(setpoint(0), secret, t)
    v = sg.Verifier(secret)
    for i in range(len(frame)):  # every single-bit corruption of a valid frame
        for bit in range(8):
            f = bytearray(frame)
            f[i] ^= 1 << bit
            assert v.filter_datagram(bytes(f), t) == b"", (i, bit)
    assert v.counters.rx_signed_ok == 0 and v.check(frame, t) == "ok"

    @settings(max_examples=300, deadline=None)
    @given(hs.binary(max_size=600), hs.integers(0, len(frame)))
    def fuzz(junk: bytes, cut: int) -> None:
        w = sg.Verifier(secret)
        for data in (junk, junk + frame[:cut], frame[:cut] + junk):
            out = w.filter_datagram(data, t)
            assert out == b"" or (frame in data and out == frame)

    fuzz()


def test_stock_pymavlink_receiver_is_locked_out_by_the_forged_frame_ours_is_not():
    """The measured pitfall, reproduced on the same frames: pymavlink stores the forged
    timestamp before it checks the signature. Printed, not asserted (a fact about a library)."""
    secret = os.urandom(32)
    t = now_ts()
    forged = forged_future(setpoint(0), t + YEAR_TICKS)
    valid = [signed_frame(setpoint(i), secret, t + 1 + i) for i in range(5)]
    rx = M.MAVLink(None)
    rx.robust_parsing = True
    rx.signing.secret_key, rx.signing.timestamp = secret, t
    got = [m.get_type() for m in rx.parse_buffer(forged + b"".join(valid)) or []]
    stock_accepted = got.count("SET_ATTITUDE_TARGET")
    v = sg.Verifier(secret)
    ours = [v.check(f, t) for f in (forged, *valid)]
    assert ours == ["bad_signature"] + ["ok"] * 5
    REPORT["stock_pymavlink_valid_accepted_after_forged"] = f"{stock_accepted}/5"
    print(f"\nforged-future frame then 5 valid frames: stock pymavlink accepted {stock_accepted}/5, "
          f"longline's verifier 5/5")


# ------------------------------------------------------------------------------ the plant

class Gcs:
    """A legitimate client with stock pymavlink signing (as a ground-station script has it)."""

    def __init__(self, port: int, secret: bytes):
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=GCS_SYS,
                                               source_component=GCS_COMP)
        self.conn.setup_signing(secret, sign_outgoing=True, link_id=GCS_LINK)
        self.t_ms = -1
        self.sent_setpoints = 0

    def connect(self, timeout: float = 90.0) -> None:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            m = self.conn.recv_match(type="ATTITUDE_QUATERNION", blocking=True, timeout=0.5)
            if m is not None:
                assert m.get_signed(), "the plant's telemetry must be signed"
                self.t_ms = m.time_boot_ms
                return
        raise TimeoutError("no signed telemetry from the plant")

    def step(self, timeout: float = 30.0) -> int:
        """One valid setpoint for the current state; returns the plant's new time (it must advance)."""
        self.conn.mav.send(setpoint(self.t_ms))
        self.sent_setpoints += 1
        return self.advanced(timeout)

    def advanced(self, timeout: float = 30.0) -> int:
        """Wait for the state bundle one lockstep period on (its ODOMETRY comes last)."""
        t0 = self.t_ms
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            m = self.conn.recv_match(type="ODOMETRY", blocking=True, timeout=0.5)
            if m is not None and m.time_usec >= (t0 + LOCKSTEP_MS) * 1000:
                self.t_ms = m.time_usec // 1000
                return self.t_ms
        raise AssertionError(f"the plant did not advance from t = {t0} ms after a valid setpoint")

    def capture(self) -> bytes:
        """A valid signed setpoint for the current state, sent, and its bytes kept (what a
        sniffer on the link records)."""
        buf = self.conn.mav.set_attitude_target_encode(self.t_ms, 1, 1, 0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                                       0.5).pack(self.conn.mav)
        self.conn.mav.seq = (self.conn.mav.seq + 1) % 256
        self.conn.write(buf)
        self.sent_setpoints += 1
        return buf

    def close(self) -> None:
        self.conn.close()


class Attacker:
    """A plain UDP socket: sends whatever bytes it is given, records what comes back."""

    def __init__(self, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.dest = ("127.0.0.1", port)

    def send(self, *frames: bytes) -> None:
        for f in frames:
            self.sock.sendto(f, self.dest)

    def received(self, wait_s: float) -> int:
        """Datagrams that reached this socket within ``wait_s``."""
        self.sock.settimeout(0.1)
        n, t_end = 0, time.monotonic() + wait_s
        while time.monotonic() < t_end:
            try:
                self.sock.recvfrom(65535)
                n += 1
            except TimeoutError:
                pass
        return n

    def close(self) -> None:
        self.sock.close()


def test_plant_refuses_every_attack_and_applies_no_forged_setpoint(tmp_path):
    secret = os.urandom(32)
    key = write_key(tmp_path / "key", secret)
    plant = PlantProcess(tmp_path, "lockstep", ["--signing-key-file", str(key)])
    gcs = attacker = None
    counts: dict[str, int] = {}
    try:
        gcs = Gcs(plant.port, secret)
        gcs.connect()
        attacker = Attacker(plant.port)
        gcs.step()

        # 1. unsigned: setpoints, an arm command and heartbeats, with the GCS's own ids
        unsigned = [unsigned_frame(setpoint(gcs.t_ms, thrust=0.9)) for _ in range(10)]
        unsigned.append(unsigned_frame(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                                      1, 0, 0, 0, 0, 0, 0)))
        unsigned += [unsigned_frame(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)) for _ in range(3)]
        attacker.send(*unsigned)
        counts["unsigned"] = len(unsigned)
        # a key-less sender is no telemetry peer: nothing comes back (a peer gets a heartbeat
        # at least once a second, and in lockstep the state at once)
        assert attacker.received(2.5) == 0
        gcs.step()

        # 2. signed with a wrong key (fresh timestamps, the GCS's ids)
        wrong = os.urandom(32)
        attacker.send(*[signed_frame(setpoint(gcs.t_ms), wrong, now_ts() + i) for i in range(10)])
        counts["wrong_key"] = 10
        gcs.step()

        # 3. replay of captured legitimate frames, from another address and from the same stream
        captured = gcs.capture()
        gcs.advanced()
        attacker.send(*[captured] * 5)
        gcs.conn.write(captured)  # replayed on the legitimate sender's own address too
        counts["replayed"] = 6
        gcs.step()

        # 4. THE forged-future-timestamp frame, with the GCS's link/system/component ids, then
        #    valid frames that must all be accepted (each one advances the lockstep clock)
        attacker.send(forged_future(setpoint(gcs.t_ms, thrust=1.0), now_ts() + YEAR_TICKS))
        counts["forged_future"] = 1
        for _ in range(5):
            gcs.step()

        # 5. a correctly signed frame from a clock a day ahead (a key holder's clock jump):
        #    refused as future, and the stream goes on
        attacker.send(signed_frame(setpoint(gcs.t_ms), secret, now_ts() + 86400 * sg.TICKS_PER_S))
        counts["future"] = 1
        for _ in range(3):
            gcs.step()
        # stop on the legitimate stream's last frame: the counters then hold everything sent
        gcs.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        gcs.step()
    finally:
        if attacker is not None:
            attacker.close()
        if gcs is not None:
            gcs.close()
        rc = plant.stop()
    st = plant.stats()
    log = plant.log_text()
    assert rc == 0, log[-3000:]
    assert st["signing"] is True
    # every attack frame refused, each in its own counter
    assert st["rx_unsigned"] == counts["unsigned"], st
    assert st["rx_bad_signature"] == counts["wrong_key"] + counts["forged_future"], st
    assert st["rx_replayed"] == counts["replayed"], st
    assert st["rx_future"] == counts["future"], st
    assert st["rx_malformed"] == 0
    # 0 forged setpoints applied: every applied setpoint is one of the GCS's, and each advanced
    # the clock (a forged one stamped with the current time would have added a step or a stale)
    assert st["rx_setpoints"] == gcs.sent_setpoints, (st["rx_setpoints"], gcs.sent_setpoints)
    assert st["lockstep_steps"] == gcs.sent_setpoints and st["lockstep_stale"] == 0, json.dumps(st)
    assert st["rx_rejected"] == 0
    assert st["final"]["armed"] is False and not any("armed" in e for e in st["events"]), st["events"]
    assert "signing counters" in log and "MAVLink signing on" in log
    # the tlog holds no signature: every frame in it is unsigned and passes its CRC
    raw = plant.tlog.read_bytes()
    i, n_frames = 0, 0
    while i < len(raw):
        frame_len = sg.frame_length(raw, i + 8)
        f = raw[i + 8:i + 8 + frame_len]
        assert f[0] == 0xFD and not f[2] & 1
        assert M.MAVLink(None).parse_buffer(f)[0].get_type() != "BAD_DATA"
        i += 8 + frame_len
        n_frames += 1
    assert n_frames > 20
    REPORT["plant_attacks"] = {"sent": counts, "counters": {k: st[k] for k in (
        "rx_signed_ok", "rx_unsigned", "rx_bad_signature", "rx_future", "rx_replayed")},
        "setpoints_applied": st["rx_setpoints"], "legit_setpoints": gcs.sent_setpoints}
    print("\nplant under attack:", json.dumps(REPORT["plant_attacks"]))


def test_a_ground_station_sees_the_vehicle_only_with_the_key(tmp_path):
    """``longline ping`` as the ground station: with the key it gets the heartbeat; without a
    key, or with another key, it never becomes a peer and gets nothing at all."""
    secret = os.urandom(32)
    key = write_key(tmp_path / "key", secret)
    other = write_key(tmp_path / "other", os.urandom(32))
    plant = PlantProcess(tmp_path, "lockstep", ["--signing-key-file", str(key)])
    url = f"udpout://127.0.0.1:{plant.port}"
    try:
        gcs = Gcs(plant.port, secret)
        gcs.connect()  # the plant is serving before the key-less clients try
        gcs.close()
        runs = [["ping", "--mavlink", url, "--signing-key-file", str(key), "--timeout-s", "60"],
                ["ping", "--mavlink", url, "--timeout-s", "5"],
                ["ping", "--mavlink", url, "--signing-key-file", str(other), "--timeout-s", "5"]]
        with ThreadPoolExecutor(3) as ex:
            with_key, no_key, wrong_key = ex.map(lambda a: cli(*a), runs)
    finally:
        plant.stop()
    st = plant.stats()
    assert with_key.returncode == 0 and "heartbeat: armed=False" in with_key.stdout, with_key.stderr[-2000:]
    for r in (no_key, wrong_key):
        assert r.returncode == 1 and "no heartbeat" in flat(r.stderr), (r.returncode, r.stderr[-2000:])
    assert st["rx_unsigned"] > 0 and st["rx_bad_signature"] > 0 and st["rx_setpoints"] == 0


# ------------------------------------------------------------------------------ the companion

def test_companion_link_ignores_forged_telemetry_and_survives_the_forged_future_frame():
    from companion.node.mavlink_link import MavlinkLink

    secret = os.urandom(32)
    port = free_udp_port()
    link = MavlinkLink(f"udpin://127.0.0.1:{port}", signing_key=secret)
    vehicle = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    vehicle.setup_signing(secret, sign_outgoing=True, link_id=1)
    attacker = Attacker(port)
    armed_offboard = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED

    def hb(custom_mode: int, base_mode: int = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base_mode, custom_mode, 3, 3)

    def settle(pred, what: str, timeout: float = 30.0) -> None:
        t_end = time.monotonic() + timeout
        while not pred():
            assert time.monotonic() < t_end, f"timed out waiting for {what}"
            link.poll(0.05)

    def drain() -> None:
        """Poll until the link has judged everything sent so far (a marker heartbeat came)."""
        marker = 1000 + drain.n
        drain.n += 1
        vehicle.mav.send(hb(marker))
        settle(lambda: link.view.custom_mode == marker, f"marker {marker}")
    drain.n = 0

    try:
        vehicle.mav.send(hb(3 << 16))
        settle(lambda: link.view.heartbeat_wall > 0, "the vehicle's heartbeat")
        assert not link.view.armed
        # a sniffed armed heartbeat of the real vehicle, replayed later
        captured = hb(6 << 16, armed_offboard).pack(vehicle.mav)
        vehicle.mav.seq += 1
        vehicle.write(captured)
        settle(lambda: link.view.armed, "the armed heartbeat")
        vehicle.mav.send(hb(3 << 16))  # disarmed again
        settle(lambda: not link.view.armed, "disarmed")
        attacker.send(captured, captured)
        # unsigned and wrong-key frames with the vehicle's ids: armed heartbeats, a position
        pos = M.MAVLink_local_position_ned_message(1000, 100.0, 100.0, -50.0, 0, 0, 0)
        attacker.send(unsigned_frame(hb(6 << 16, armed_offboard), 1, 1), unsigned_frame(pos, 1, 1))
        attacker.send(signed_frame(hb(6 << 16, armed_offboard), os.urandom(32), now_ts(), 1, 1, 1))
        # THE forged-future frame on the vehicle's own stream (link 1, system 1, component 1)
        attacker.send(forged_future(hb(6 << 16, armed_offboard), now_ts() + YEAR_TICKS, 1, 1, 1))
        drain()
        assert not link.view.armed and link.view.p_q is None
        # the vehicle's later frames are all still accepted
        for _ in range(3):
            drain()
        vehicle.mav.send(pos)
        settle(lambda: link.view.p_q is not None, "the vehicle's position")
    finally:
        attacker.close()
        vehicle.close()
        link.close()
    c = link.verifier.counters
    assert (c.rx_replayed, c.rx_unsigned, c.rx_bad_signature, c.rx_future) == (2, 2, 2, 0), c.as_dict()
    assert c.rx_signed_ok == 3 + drain.n + 1 and link.rx_bad == 0
    REPORT["companion_attacks"] = c.as_dict()
    print("\ncompanion under attack:", json.dumps(c.as_dict()))


# ------------------------------------------------------------------------------ a signed flight

def test_signed_lockstep_flight_completes_and_nothing_is_refused(tmp_path):
    key = tmp_path / "flight.key"
    r = cli("keygen", str(key))
    assert r.returncode == 0, r.stderr
    assert stat.S_IMODE(key.stat().st_mode) == 0o600 and len(key.read_text().strip()) == 64
    mission = tmp_path / "short.yaml"  # paper-velocity over 4 m (12.5 s): lift-off, transit, a release
    mission.write_text(SHORT_MISSION)
    out = tmp_path / "fly"
    t0 = time.monotonic()
    r = cli("fly", str(mission), "--out", str(out), "--port", str(free_udp_port()),
            "--signing-key-file", str(key), timeout=300)
    wall = time.monotonic() - t0
    plant_log = (out / "plant.log").read_text() if (out / "plant.log").exists() else ""
    assert r.returncode in (0, 1), r.stderr[-3000:] + plant_log[-3000:]  # 1: flown, judged unstable
    s = json.loads((out / "summary.json").read_text())
    # the flight ran end to end over signed links (how well it flew is test_companion_sitl's)
    assert s["status"] == "completed", s["status"]
    st = json.loads((out / "plant-stats.json").read_text())
    assert st["signing"] is True
    assert (st["rx_unsigned"], st["rx_bad_signature"], st["rx_replayed"], st["rx_future"]) == (0, 0, 0, 0), st
    assert st["rx_signed_ok"] >= st["rx_setpoints"] > 1000
    assert st["final"]["released_kg"] > 0  # the release command (COMMAND_LONG, signed) was applied
    assert "MAVLink signing on" in plant_log
    assert "[companion] signing counters" in r.stderr
    comp = json.loads(r.stderr.split("[companion] signing counters:", 1)[1].splitlines()[0].replace("'", '"'))
    assert comp["rx_signed_ok"] > 1000 and comp["rx_bad_signature"] == comp["rx_unsigned"] == 0
    # the key never appeared on a command line
    assert key.read_text().strip() not in r.stderr + plant_log
    REPORT["signed_fly"] = {"wall_s": round(wall, 1), "sim_time_s": s["sim_time_s"],
                            "plant_rx_signed_ok": st["rx_signed_ok"], "companion_rx_signed_ok": comp["rx_signed_ok"]}
    print("\nsigned fly:", json.dumps(REPORT["signed_fly"]))


# ------------------------------------------------------------------------------ the command line

def test_command_line_key_handling(tmp_path):
    secret = os.urandom(32)
    good = write_key(tmp_path / "good", secret)
    loose = write_key(tmp_path / "loose", secret, 0o644)
    short = write_key(tmp_path / "short", secret[:20])
    mission = str(EXAMPLES / "paper-velocity.yaml")
    no_env = dict(ENV)
    cases = [
        # (argv, env, exit code, text in stderr)
        (["plant", "--signing-key", secret.hex()], no_env, 2, "No such option"),
        (["fly", mission, "--out", str(tmp_path / "f1"), "--key", secret.hex()], no_env, 2, "No such option"),
        (["plant", "--signing-key-file", str(tmp_path / "missing")], no_env, 2, "no such file"),
        (["plant", "--signing-key-file", str(loose)], no_env, 2, "chmod 600"),
        (["companion", "--signing-key-file", str(short)], no_env, 2, "exactly 64 hexadecimal"),
        (["plant"], no_env | {sg.ENV_KEY: "not-a-key"}, 2, "LONGLINE_MAVLINK_KEY"),
        (["plant"], no_env | {sg.ENV_KEY: secret.hex(), sg.ENV_KEY_FILE: str(good)}, 2, "set only one"),
        (["fly", mission, "--out", str(tmp_path / "f2"), "--signing-key-file", str(loose)], no_env, 2, "chmod 600"),
        (["keygen", str(good)], no_env, 2, "exists: not overwritten"),
        (["keygen", str(tmp_path / "p.key"), "--passphrase-stdin"], no_env, 0, "signing key id"),
    ]
    helps = ["plant", "companion", "fly"]  # ping's option is used in the ground-station test
    with ThreadPoolExecutor(2) as ex:
        results = list(ex.map(lambda c: cli(*c[0], env=c[1], timeout=120, stdin="correct horse battery staple\n"),
                              cases + [([cmd, "--help"], no_env, 0, "") for cmd in helps]))
    for (argv, _, code, text), r in zip(cases, results):
        assert r.returncode == code, (argv, r.returncode, r.stderr[-2000:])
        assert text in flat(r.stderr), (argv, r.stderr[-2000:])
        assert secret.hex() not in r.stderr + r.stdout
    assert not (tmp_path / "f1").exists() and not (tmp_path / "f2").exists()  # nothing was flown
    assert good.read_text() == secret.hex() + "\n"  # untouched
    p = tmp_path / "p.key"
    assert bytes.fromhex(p.read_text().strip()) == hashlib.sha256(b"correct horse battery staple").digest()
    assert stat.S_IMODE(p.stat().st_mode) == 0o600
    for cmd, h in zip(helps, results[len(cases):]):
        assert h.returncode == 0 and "--signing-key-file" in h.stdout and "LONGLINE_MAVLINK_KEY" in flat(h.stdout), cmd
