"""Fuzzing the parsers (docs/fuzzing.md): hypothesis drives the structure-aware generator of
``longline.tools.fuzz`` into real processes and sessions, and the atheris harnesses of ``tests/fuzz/``
run for a bounded number of inputs (skipped when atheris is not installed).

(a) MAVLink: batches of datagrams (valid messages of the common dialect with any field values,
    NaN/inf and float32 extremes, wrong targets, MAVLink 1 and 2, truncated, bits flipped, CRC
    broken, lengths that disagree, bogus signatures, unknown ids, junk, several frames in one)
    over loopback UDP into two real plant processes — one gets only what it must refuse, and
    after every batch its whole observable state (mode, arming, pose, load, parameters) must be
    unchanged; the other gets anything, and must go on answering — and into a real companion
    (its pymavlink link on a UDP socket and its state machine, run by its own loop; sometimes
    scripted into ``starting``/``flying`` first, with commands submitted in between).
(b) Mission files: text and structures near the schema (built from the pydantic models) into
    ``load_mission`` / ``parse_mission``: a ``Mission`` or ``MissionError``, nothing else.
(c) Zenoh payloads: ``parse_command`` / ``parse_load_sample`` raise only ``ValueError``,
    ``parse_mission_payload`` only ``MissionError``; and over real Zenoh sessions every query to
    a companion's ``cmd``/``mission`` gets one ``longline.reply/1`` that no catch-all wrote,
    and every load sample is either taken or counted as dropped.

Every crash found became a fix and a plain regression test below (``test_regression_*``).

Budget: hypothesis profile ``fuzz-ci`` (the default; ``LONGLINE_FUZZ_PROFILE=fuzz-long`` runs
20x the examples), atheris ``LONGLINE_ATHERIS_RUNS`` inputs per harness (default 1500).
"""

from __future__ import annotations

import json
import math
import os
import re
import socket
import subprocess
import sys
import threading
import time
import typing
import uuid
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from longline.tools import fuzz as fz
from longline.tools.harness import free_tcp_port, free_udp_port

M = fz.M
ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "mission" / "examples"

settings.register_profile("fuzz-ci", deadline=None, print_blob=True, suppress_health_check=[
    HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.large_base_example, HealthCheck.filter_too_much])
settings.register_profile("fuzz-long", parent=settings.get_profile("fuzz-ci"))
PROFILE = os.environ.get("LONGLINE_FUZZ_PROFILE", "fuzz-ci")
SCALE = 20 if PROFILE == "fuzz-long" else 1


def budget(n: int) -> settings:
    """The profile's settings with ``n`` examples (times the profile's scale)."""
    return settings(settings.get_profile(PROFILE), max_examples=n * SCALE)


F32 = st.one_of(st.sampled_from(fz.INTERESTING_F32), st.floats(width=32))
F64 = st.one_of(st.sampled_from(fz.INTERESTING_F64), st.floats())


class HypoDraw:
    """``longline.tools.fuzz.Draw`` from hypothesis' ``st.data()``: hypothesis searches and shrinks the
    generator's choices."""

    def __init__(self, data: Any):
        self.data = data

    def integer(self, lo: int, hi: int) -> int:
        return self.data.draw(st.integers(lo, hi))

    def pick(self, seq):
        return self.data.draw(st.sampled_from(seq))

    def f32(self) -> float:
        return self.data.draw(F32)

    def f64(self) -> float:
        return self.data.draw(F64)

    def blob(self, max_len: int) -> bytes:
        return self.data.draw(st.binary(max_size=max_len))

    def chance(self, p: float) -> bool:
        return self.data.draw(st.integers(0, 999)) < p * 1000


def finite(xs) -> bool:
    return all(isinstance(x, float) and math.isfinite(x) for x in xs)


# =========================================================================== (a) MAVLink: the plant

@pytest.fixture(scope="module")
def plants(tmp_path_factory):
    """Two plant processes (started together): ``invalid`` with its baseline state, ``any``."""
    wd = tmp_path_factory.mktemp("fuzz-plants")
    procs = {k: fz.PlantProcess(wd, "realtime") for k in ("invalid", "any")}
    probes = {k: fz.PlantProbe(p.port) for k, p in procs.items()}
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    try:
        for k, p in procs.items():
            assert fz.wait_for_vehicle(probes[k], p, 180.0), f"plant {k} did not come up:\n{p.log_text()[-3000:]}"
        baseline = probes["invalid"].snapshot()
        assert None not in baseline.values(), baseline
        yield {"invalid": (procs["invalid"], probes["invalid"], baseline), "any": (procs["any"], probes["any"]),
               "sock": sock}
    finally:
        sock.close()
        for pr in probes.values():
            pr.close()
        for p in procs.values():
            p.stop()


def send_batch(sock: socket.socket, dest, batch: list[bytes]) -> None:
    for b in batch:
        sock.sendto(b, dest)
    fz._drain(sock)


@budget(30)
@given(data=st.data())
def test_plant_invalid_frames_change_nothing(plants, data):
    plant, probe, baseline = plants["invalid"]
    d = HypoDraw(data)
    batch = [fz.plant_datagram(d, invalid_only=True)[1] for _ in range(d.integer(1, 20))]
    send_batch(plants["sock"], probe.dest, batch)
    assert probe.barrier(), f"no answer after the batch; alive {plant.alive()}\n{plant.log_text()[-2000:]}"
    assert probe.snapshot() == baseline
    assert probe.offboard_refused(), "a setpoint was taken (OFFBOARD accepted)"
    assert not plant.handler_errors()


@budget(30)
@given(data=st.data())
def test_plant_any_frames_it_still_answers(plants, data):
    plant, probe = plants["any"]
    d = HypoDraw(data)
    batch = [fz.plant_datagram(d)[1] for _ in range(d.integer(1, 20))]
    send_batch(plants["sock"], probe.dest, batch)
    assert probe.barrier(), f"no answer after the batch; alive {plant.alive()}\n{plant.log_text()[-2000:]}"
    hb = probe.request(M.MAVLINK_MSG_ID_HEARTBEAT, lambda m: m.get_srcComponent() == 1)
    lpn = probe.request(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
    assert hb is not None and lpn is not None
    assert finite((lpn.x, lpn.y, lpn.z, lpn.vx, lpn.vy, lpn.vz))
    assert not plant.handler_errors()


def test_regression_plant_answers_timesync(plants):
    """Found by the fuzz: every TIMESYNC request raised TypeError in the plant (it passed target
    fields this pymavlink's TIMESYNC does not have); the catch-all counted it rx_bad, unanswered."""
    plant, probe = plants["any"]
    probe.send(probe.enc.timesync_encode(0, 123456789))
    m = probe.recv_until(lambda m: m.ts1 == 123456789, {M.MAVLINK_MSG_ID_TIMESYNC}, 10.0)
    assert m is not None and m.tc1 > 0
    assert not plant.handler_errors()


# =========================================================================== (a) MAVLink: the companion

@pytest.fixture(scope="module")
def mission():
    from companion.node.main import warm_up
    from mission.schema import load_mission

    warm_up()
    return load_mission(EXAMPLES / "paper-mass.yaml")


class CompanionRig:
    """A companion (``MavlinkLink`` on ``udpin`` + ``Companion``) in this process and a socket that
    plays its autopilot and the fuzzer. ``sync()`` runs the companion's loop until it has read
    everything sent before (a barrier frame that ``_digest`` ignores, seen by a pymavlink hook)."""

    def __init__(self, mission, load_source: str = "odometry"):
        from companion.node.flight import Companion, Request
        from companion.node.mavlink_link import MavlinkLink

        self.Request = Request
        self.port = free_udp_port()
        self.link = MavlinkLink(f"udpin://127.0.0.1:{self.port}", load_source=load_source)
        self.logs: list[str] = []
        self.comp = Companion(self.link, f"fz-{uuid.uuid4().hex[:8]}", log=self.logs.append)
        self.comp.requests.put(Request("mission", mission))
        self.tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.tx.bind(("127.0.0.1", 0))
        self.dest = ("127.0.0.1", self.port)
        self.ap = M.MAVLink(None, srcSystem=1, srcComponent=1)
        self.lt = M.MAVLink(None, srcSystem=1, srcComponent=158)
        self.bar = M.MAVLink(None, srcSystem=77, srcComponent=77)
        self.n, self.seen = 0, 0
        self.link.conn.message_hooks.append(self._hook)
        self.requests: list[Any] = []
        self.sent_by_companion: list[Any] = []
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True

    def _hook(self, _conn: Any, m: Any) -> None:
        if m.get_type() == "NAMED_VALUE_FLOAT" and m.get_srcSystem() == 77:
            self.seen = max(self.seen, int(m.value))

    def send(self, *datagrams: bytes) -> None:
        for b in datagrams:
            self.tx.sendto(b, self.dest)

    def sync(self, timeout: float = 20.0) -> None:
        self.n += 1
        self.send(fz.FILLER, self.bar.named_value_float_encode(0, b"FZBARRIER", float(self.n)).pack(self.bar))
        end = time.monotonic() + timeout
        while self.seen < self.n:
            assert time.monotonic() < end, "the companion did not read its input"
            self.comp.step(0.002)
        self.comp.step(0.0)
        self._collect()

    def request(self, kind: str, payload: Any) -> None:
        r = self.Request(kind, payload)
        self.requests.append(r)
        self.comp.requests.put(r)

    def state(self, t_ms: int, p_ned=(0.0, 0.0, 0.0)) -> list[bytes]:
        """A consistent autopilot state at ``t_ms``: attitude, quad 0.75 m above the load."""
        ap, lt = self.ap, self.lt
        n, e, dd = p_ned
        return [ap.attitude_quaternion_encode(t_ms, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(ap),
                ap.local_position_ned_encode(t_ms, n, e, dd - 0.75, 0.0, 0.0, 0.0).pack(ap),
                lt.odometry_encode(t_ms * 1000, 1, 1, n, e, dd, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0, 0.0,
                                   0.0, [0.0] * 21, [0.0] * 21, 0, 0, 100).pack(lt)]

    def ready(self, t_ms: int = 1000) -> None:
        """The autopilot connected, healthy, its thrust scale read, the load at the start point."""
        ap = self.ap
        self.send(ap.heartbeat_encode(2, 12, 1, 3 << 16, 3, 3).pack(ap),
                  ap.sys_status_encode(0xFFFFFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 0, 16200, -1, 100, 0, 0, 0, 0, 0,
                                       0).pack(ap),
                  ap.param_value_encode(b"LL_THR_MAX_N", 10.0, 9, 11, 9).pack(ap), *self.state(t_ms))
        self.sync()
        self.sync()

    def fly(self, t_ms: int = 1000) -> int:
        """``start`` and the autopilot's answers (armed, offboard) until the companion flies."""
        ap = self.ap
        self.request("cmd", ("start", {}))
        self.sync()
        for k in range(40):
            t_ms += 4
            self.send(ap.heartbeat_encode(2, 12, 129, 3 << 16 if k < 3 else 6 << 16, 4, 3).pack(ap))
            for c in list(self.link.pending):
                self.send(ap.command_ack_encode(c, 0, 0, 0, 1, 191).pack(ap))
            self.send(*self.state(t_ms))
            self.sync()
            if self.comp.phase == "flying" and self.comp.law is not None:
                break
        return t_ms

    def _collect(self) -> None:
        self.tx.setblocking(False)
        while True:
            try:
                data = self.tx.recv(65535)
            except (BlockingIOError, InterruptedError):
                break
            self.sent_by_companion += [m for m in self.parser.parse_buffer(data) or []
                                       if m.get_type() == "SET_ATTITUDE_TARGET"]
        self.tx.setblocking(True)

    def close(self) -> None:
        self.link.close()
        self.tx.close()


def check_view(v) -> None:
    """What the companion's view of the vehicle may hold, whatever arrived."""
    for name in ("quat", "w_body", "p_q", "v_q", "p_l", "v_l", "origin"):
        x = getattr(v, name)
        assert x is None or finite(x), (name, x)
    if v.quat is not None:
        assert abs(math.sqrt(sum(c * c for c in v.quat)) - 1.0) <= 2e-6, v.quat
    assert all(math.isfinite(x) for x in v.params.values()), v.params
    assert math.isnan(v.load_mass_true_kg) or math.isfinite(v.load_mass_true_kg)
    assert len(v.statustexts) <= 200


def check_companion(rig: CompanionRig) -> None:
    check_view(rig.link.view)
    for r in rig.requests:
        if not r.done.empty():
            ok, msg = r.done.queue[0]
            assert "internal error" not in msg, msg
    for sp in rig.sent_by_companion:
        assert finite((*sp.q, sp.body_roll_rate, sp.body_pitch_rate, sp.body_yaw_rate, sp.thrust)), sp
        assert abs(math.sqrt(sum(x * x for x in sp.q)) - 1.0) < 1e-3 and 0.0 <= sp.thrust <= 1.0, sp


REQUESTS = ("start", "status", "abort", "land", "release-load", "bogus")
AMOUNTS = (0.01, 0.03, -1.0, float("nan"), float("inf"), "x", True, None, 1e300)


@budget(25)
@given(data=st.data())
def test_companion_link_and_state_machine(mission, data):
    d = HypoDraw(data)
    rig = CompanionRig(mission)
    try:
        script = d.pick(("flying", "ready", "none"))
        t_ms = 1000
        if script != "none":
            rig.ready(t_ms)
        if script == "flying":
            t_ms = rig.fly(t_ms)
            assert rig.comp.phase == "flying", (rig.comp.phase, rig.logs[-8:])
        for _ in range(d.integer(1, 6)):
            batch = [fz.companion_datagram(d)[1] for _ in range(d.integer(1, 8))]
            if script == "flying" and d.chance(0.5):  # the flight goes on between the fuzz
                t_ms += 4
                batch += rig.state(t_ms, (d.integer(-20, 20) / 10.0, 0.0, 0.0))
            rig.send(*batch)
            if d.chance(0.3):
                cmd = d.pick(REQUESTS)
                rig.request("cmd", (cmd, {"amount_kg": d.pick(AMOUNTS)} if d.chance(0.5) else {}))
            rig.sync()
            check_companion(rig)
    finally:
        rig.close()


def test_regression_companion_stamp_beyond_uint32_ms(mission):
    """Found by the fuzz: a load report stamped beyond 2**32 ms (an ODOMETRY time_usec in Unix
    time, or garbage) made ``send_setpoint`` raise struct.error out of the loop: the companion
    process died. time_boot_ms now wraps modulo 2**32 as MAVLink's uint32 does."""
    rig = CompanionRig(mission)
    try:
        rig.ready()
        t_ms = rig.fly()
        assert rig.comp.phase == "flying"
        t_big = 2**63 // 1000  # ms
        ap, lt = rig.ap, rig.lt
        rig.send(ap.local_position_ned_encode((t_ms + 4) % 2**32, 0.0, 0.0, -0.75, 0.0, 0.0, 0.0).pack(ap),
                 lt.odometry_encode(t_big * 1000, 1, 1, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0,
                                    0.0, 0.0, [0.0] * 21, [0.0] * 21, 0, 0, 100).pack(lt))
        rig.sync()
        assert any(sp.time_boot_ms == t_big % 2**32 for sp in rig.sent_by_companion)
        check_companion(rig)
    finally:
        rig.close()


def test_regression_companion_refuses_non_finite_telemetry_and_others_acks(mission):
    """Found by the fuzz: NaN/inf attitude, position, parameters and named values from the
    autopilot went into the view (and from there into the control law), and a COMMAND_ACK
    addressed to another system acknowledged the companion's own pending command."""
    from companion.node.mavlink_link import M as LM

    rig = CompanionRig(mission)
    try:
        rig.ready()
        view = rig.link.view
        before = (view.quat, view.p_q, view.v_q, dict(view.params), view.load_mass_true_kg)
        ap, lt, nan, inf = rig.ap, rig.lt, float("nan"), float("inf")
        rig.send(ap.attitude_quaternion_encode(2000, nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(ap),
                 ap.attitude_quaternion_encode(2000, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(ap),
                 ap.attitude_quaternion_encode(2000, 1.0, 0.0, 0.0, 0.0, inf, 0.0, 0.0).pack(ap),
                 ap.local_position_ned_encode(2000, 0.0, inf, 0.0, 0.0, 0.0, 0.0).pack(ap),
                 ap.param_value_encode(b"LL_THR_MAX_N", nan, 9, 11, 9).pack(ap),
                 lt.named_value_float_encode(2000, b"LOAD_KG", inf).pack(lt))
        rig.sync()
        assert (view.quat, view.p_q, view.v_q, dict(view.params), view.load_mass_true_kg) == before
        assert rig.link.rx_rejected == 6
        pc = rig.link.command(LM.MAV_CMD_NAV_LAND)
        rig.send(ap.command_ack_encode(LM.MAV_CMD_NAV_LAND, 0, 0, 0, 255, 190).pack(ap))  # for a GCS
        rig.sync()
        assert pc.result is None and rig.link.rx_rejected == 7
        rig.send(ap.command_ack_encode(LM.MAV_CMD_NAV_LAND, 4, 0, 0, 1, 191).pack(ap))  # for the companion
        rig.sync()
        assert pc.result == 4
        rig.send(ap.attitude_quaternion_encode(2004, 1.05, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(ap))  # near-unit:
        rig.sync()  # taken, normalised
        assert view.quat == (1.0, 0.0, 0.0, 0.0)
    finally:
        rig.close()


# =========================================================================== (b) mission files

def _bounds(field) -> tuple[float | None, float | None]:
    lo = hi = None
    for m in field.metadata:
        for a in ("ge", "gt"):
            if getattr(m, a, None) is not None:
                lo = getattr(m, a)
        for a in ("le", "lt"):
            if getattr(m, a, None) is not None:
                hi = getattr(m, a)
    return lo, hi


JUNK = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=12),
                 st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=5), st.integers(), max_size=2))


def _numbers(lo: float | None, hi: float | None, integer: bool) -> st.SearchStrategy:
    if integer:
        inside = st.integers(int(lo) if lo is not None else None, int(hi) if hi is not None else None)
    else:
        inside = st.floats(lo, hi, allow_nan=False, allow_infinity=False)
    edges = [x for b in (lo, hi) if b is not None
             for x in (b, b - 1e-9 * max(1.0, abs(b)), b + 1e-9 * max(1.0, abs(b)))]
    return st.one_of(inside, st.sampled_from(edges or [0.0]), st.floats(), st.integers(-10**20, 10**20))


def _value(ann: Any, field=None) -> st.SearchStrategy:
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return st.deferred(lambda: model_dicts(ann))
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        return st.one_of(*(_value(a, field) for a in args if a is not type(None)), st.none())
    if origin is typing.Literal:
        return st.one_of(st.sampled_from(args), st.text(max_size=12))
    if origin is list:
        return st.one_of(st.lists(_value(args[0]), max_size=3), JUNK)
    if origin is tuple:
        return st.one_of(st.tuples(*(_value(a) for a in args)).map(list), st.lists(st.floats(), max_size=4), JUNK)
    if origin is typing.Annotated:
        return _value(args[0], field)
    lo, hi = _bounds(field) if field is not None else (None, None)
    if ann is bool:
        return st.one_of(st.booleans(), JUNK)
    if ann is int:
        return st.one_of(_numbers(lo, hi, True), JUNK)
    if ann is float:
        return st.one_of(_numbers(lo, hi, False), JUNK)
    if ann is str:
        return st.one_of(st.text(max_size=20), JUNK)
    return JUNK


def model_dicts(model: type[BaseModel]) -> st.SearchStrategy[dict]:
    """Mappings near ``model``'s schema: any subset of its fields with values in, at and beyond
    their declared ranges, wrong types, nested blocks alike, sometimes an unknown key."""
    optional = {}
    for name, f in model.model_fields.items():
        optional[f.alias or name] = _value(f.annotation, f)
    return st.fixed_dictionaries({}, optional=optional).flatmap(
        lambda d: st.one_of(st.just(d), st.dictionaries(st.sampled_from(["colour", "beta12", "x"]), JUNK,
                                                        max_size=1).map(lambda extra: {**d, **extra})))


class _Dumper(yaml.SafeDumper):
    """Quotes every string the mission loader would read as a number (its YAML 1.2 floats)."""


def _yaml(doc: Any) -> str:
    from mission.schema import _Loader

    _Dumper.yaml_implicit_resolvers = _Loader.yaml_implicit_resolvers
    return yaml.dump(doc, Dumper=_Dumper)


def _mission_model():
    from mission.schema import Mission

    return Mission


def _check_mission_outcome(fn, *args):
    from mission.schema import Mission, MissionError

    try:
        m = fn(*args)
    except MissionError as e:
        assert str(e)
        return None
    assert isinstance(m, Mission)
    return m


@pytest.fixture(scope="module")
def mission_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz-missions")


@budget(60)
@given(doc=st.deferred(lambda: model_dicts(_mission_model())), fmt=st.sampled_from(("json", "yaml")))
def test_mission_structures_near_the_schema_only_mission_error(mission_dir, doc, fmt):
    from companion.node.bus import parse_mission_payload
    from mission.schema import load_mission, parse_mission

    direct = _check_mission_outcome(parse_mission, doc)
    text = json.dumps(doc) if fmt == "json" else _yaml(doc)
    path = mission_dir / f"m.{fmt}"
    path.write_text(text, encoding="utf-8")
    from_file = _check_mission_outcome(load_mission, path)
    over_zenoh = _check_mission_outcome(parse_mission_payload, text.encode())
    # the same document is the same mission whichever way it arrives (YAML 1.2 floats both ways)
    assert (direct is None) == (from_file is None) == (over_zenoh is None), (direct, from_file, over_zenoh)


YAMLISH = st.lists(st.sampled_from(["a", ":", " ", "\n", "- ", "[", "]", "{", "}", ",", "&x", "*x", "!!int", "!!map",
                                    "!!binary", "!!timestamp", "? ", "'", '"', "1e5", ".nan", "<<", "#", "\t",
                                    "name", "start", "x_m", "events"]), max_size=40).map("".join)


@budget(60)
@given(body=st.one_of(st.binary(max_size=300), st.text(max_size=300).map(lambda s: s.encode("utf-8", "surrogatepass")),
                      YAMLISH.map(str.encode)),
       suffix=st.sampled_from((".yaml", ".yml", ".json")))
def test_mission_files_of_any_text_only_mission_error(mission_dir, body, suffix):
    from mission.schema import load_mission

    path = mission_dir / f"t{suffix}"
    path.write_bytes(body)
    _check_mission_outcome(load_mission, path)


CRASHED_LOADER = [  # found by the fuzz: (file name, bytes) that raised something else than MissionError
    ("unhashable-key.yaml", b"? [1, 2]\n: 3\n"),  # TypeError in the duplicate-key check
    ("mapping-key.yaml", b"? {a: 1}\n: 3\n"),
    ("deep.yaml", b"[" * 5000),  # RecursionError
    ("deep.json", b"[" * 5000),
    ("deep-value.json", b'{"name": ' + b"[" * 5000),
    ("deep-block.yaml", b"a:\n" + b"".join(b" " * i + b"b:\n" for i in range(1, 1000))),  # RecursionError
    ("latin1.yaml", b"name: caf\xe9\n"),  # UnicodeDecodeError
    ("bad-timestamp.yaml", b"a: !!timestamp 2001-13-45\n"),  # ValueError from PyYAML's constructors
    ("empty-timestamp.yaml", b"!!timestamp"),  # AttributeError from PyYAML's constructor
    ("bad-int.yaml", b"a: !!int 0x\n"),
    ("bad-float.yaml", b"a: !!float abc\n"),
    ("map-of-seq.yaml", b"a: !!map [1]\n"),  # TypeError from PyYAML
    ("digits.yaml", b"start: {x_m: 1" + b"0" * 5000 + b"}\n"),  # ValueError: int digit limit
    ("digits.json", b'{"start": {"x_m": 1' + b"0" * 5000 + b"}}"),
]


@pytest.mark.parametrize("name,body", CRASHED_LOADER, ids=[c[0] for c in CRASHED_LOADER])
def test_regression_mission_files_that_crashed_the_loader(mission_dir, name, body):
    from mission.schema import MissionError, load_mission

    path = mission_dir / name
    path.write_bytes(body)
    with pytest.raises(MissionError, match=re.escape(str(path))):
        load_mission(path)


def test_regression_long_mission_validates_in_one_pass():
    """Found by the fuzz: validating a mission with ``sim.max_duration_s`` near its 36000 s limit
    ran up to 3.6 million automaton steps in the interpreter (13-40 s on this machine) — in a
    Zenoh callback thread for an uploaded mission. The planning loop is compiled now."""
    from mission.schema import MissionError, parse_mission

    with pytest.raises(MissionError, match="unreachable within sim.max_duration_s"):
        parse_mission({"sim": {"max_duration_s": 36000.0, "hold_after_touchdown_s": 0.0},
                       "landing_point": {"x_m": 1e5, "y_m": 0.0, "z_m": 0.0}})
    m = parse_mission({"sim": {"max_duration_s": 36000.0}})
    assert m.sim.max_duration_s == 36000.0


# =========================================================================== (c) Zenoh payloads

@budget(150)
@given(data=st.data())
def test_parse_command_only_value_error(data):
    from companion.node.bus import parse_command

    payload = fz.command_payload(HypoDraw(data)) if data.draw(st.booleans()) else data.draw(st.binary(max_size=200))
    try:
        cmd, args = parse_command(payload)
    except ValueError:
        return
    assert isinstance(cmd, str) and set(args) <= {"amount_kg"}


@budget(150)
@given(data=st.data())
def test_parse_load_sample_only_value_error(data):
    from companion.node.bus import parse_load_sample

    payload = fz.load_payload(HypoDraw(data)) if data.draw(st.booleans()) else data.draw(st.binary(max_size=200))
    try:
        t_us, p, v = parse_load_sample(payload)
    except ValueError:
        return
    assert isinstance(t_us, int) and t_us >= 0 and len(p) == len(v) == 3 and finite((*p, *v))


@budget(40)
@given(data=st.data())
def test_parse_mission_payload_only_mission_error(data):
    from companion.node.bus import parse_mission_payload

    d = HypoDraw(data)
    kind = d.pick(("variant", "bytes", "text"))
    if kind == "variant":
        doc = fz.mission_variant(d, yaml.safe_load((EXAMPLES / d.pick(("paper-mass.yaml", "firefighting.yaml")))
                                                   .read_text()))
        payload = (json.dumps(doc) if d.chance(0.5) else yaml.safe_dump(doc)).encode()
    elif kind == "bytes":
        payload = d.blob(300)
    else:
        payload = data.draw(YAMLISH).encode()
    _check_mission_outcome(parse_mission_payload, payload)


DEEP = b"[" * 5000
CRASHED_PAYLOADS = [  # found by the fuzz: (parser, payload) that raised an undocumented error
    ("command", b'{"cmd": ' + DEEP),  # RecursionError
    ("command", b'{"cmd": "start", "amount_kg": 1' + b"0" * 5000 + b"}"),  # (ValueError: kept)
    ("mission", DEEP),  # RecursionError (JSON/YAML)
    ("mission", b"a: " + DEEP),
    ("mission", b"? [1, 2]\n: 3\n"),
    ("mission", b"a: !!map [1]\n"),
    ("mission", b"!!timestamp"),  # AttributeError inside PyYAML
    ("load", b'{"t_us": 1, "p_ned_m": ' + DEEP),
    ("load", b'{"t_us": 1e400, "p_ned_m": [0, 0, 0], "v_ned_m_s": [0, 0, 0]}'),  # OverflowError from int(inf)
    ("load", b'{"t_us": 1, "p_ned_m": [1' + b"0" * 400 + b', 0, 0], "v_ned_m_s": [0, 0, 0]}'),  # float(10**400)
    ("load", b'{"t_us": 1, "p_ned_m": [Infinity, 0, 0], "v_ned_m_s": [0, 0, 0]}'),  # inf was taken as finite
    ("load", b'{"t_us": 1, "p_ned_m": [true, 0, 0], "v_ned_m_s": [0, 0, 0]}'),  # a bool was taken as a number
    ("load", b'{"t_us": "12", "p_ned_m": [0, 0, 0], "v_ned_m_s": [0, 0, 0]}'),  # a string was taken as a stamp
]


@pytest.mark.parametrize("which,payload", CRASHED_PAYLOADS,
                         ids=[f"{w}-{i}" for i, (w, _) in enumerate(CRASHED_PAYLOADS)])
def test_regression_payloads_that_crashed_the_parsers(which, payload):
    from companion.node.bus import parse_command, parse_load_sample, parse_mission_payload
    from mission.schema import MissionError

    fn, err = {"command": (parse_command, ValueError), "mission": (parse_mission_payload, MissionError),
               "load": (parse_load_sample, ValueError)}[which]
    with pytest.raises(err):
        fn(payload)


# --------------------------------------------------------------------------- over real Zenoh sessions

@pytest.fixture(scope="module")
def zenoh_rig(mission, tmp_path_factory):
    """A companion with its Zenoh node (peer, listening on a loopback port, no scouting) run by its
    own loop on a thread, a client session connected to it."""
    import zenoh

    from companion.node.bus import ZenohBus

    port = free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    cfg_file = tmp_path_factory.mktemp("fuzz-zenoh") / "node.json5"
    cfg_file.write_text(json.dumps({"mode": "peer", "listen": {"endpoints": [endpoint]},
                                    "scouting": {"multicast": {"enabled": False}}}))
    rig = CompanionRig(mission, load_source="zenoh")
    rig.ready()  # connected (load samples are taken from then on), kept so by a heartbeat thread
    bus = ZenohBus(rig.comp.vehicle, config_file=cfg_file, log=rig.logs.append)
    rig.comp.bus = bus
    bus.attach(rig.comp)
    stop = threading.Event()
    errors: list[str] = []

    def loop() -> None:
        while not stop.is_set():
            try:
                rig.comp.step(0.01)
            except Exception as e:  # noqa: BLE001 - reported by the test
                errors.append(repr(e))
                return

    def heartbeats() -> None:
        hb = rig.ap.heartbeat_encode(2, 12, 1, 3 << 16, 3, 3)
        while not stop.wait(0.5):
            rig.send(hb.pack(rig.ap))

    threads = [threading.Thread(target=f, daemon=True) for f in (loop, heartbeats)]
    for th in threads:
        th.start()
    ccfg = zenoh.Config()
    ccfg.insert_json5("mode", '"peer"')
    ccfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    ccfg.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(ccfg)
    pub = session.declare_publisher(rig.comp.load_key)
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end:
            if any(r.ok is not None for r in session.get(f"longline/{rig.comp.vehicle}/cmd", payload="status",
                                                          timeout=2.0)):
                break
        else:
            pytest.fail(f"the companion's queryable never answered: {rig.logs[-10:]}")
        yield {"rig": rig, "bus": bus, "session": session, "pub": pub, "errors": errors, "marker": [0]}
    finally:
        stop.set()
        for th in threads:
            th.join(10)
        pub.undeclare()
        session.close()
        bus.close()
        rig.close()


CATCH_ALL = re.compile(r"^(mission|command) refused: [A-Za-z]+(Error|Exception)\b|internal error")


def _query(z, what: str, payload: bytes) -> dict:
    replies = list(z["session"].get(f"longline/{z['rig'].comp.vehicle}/{what}", payload=payload, timeout=15.0))
    assert len(replies) == 1, f"{len(replies)} replies to {payload[:80]!r}"
    assert replies[0].ok is not None, replies[0].err.payload.to_string()
    rep = json.loads(replies[0].ok.payload.to_string())
    assert rep["schema"] == "longline.reply/1" and isinstance(rep["ok"], bool) and isinstance(rep["message"], str)
    assert not CATCH_ALL.search(rep["message"]), (payload[:200], rep["message"])
    return rep


@budget(12)
@given(data=st.data())
def test_zenoh_every_payload_gets_a_reply_and_only_documented_errors(zenoh_rig, data):
    from companion.node.bus import parse_load_sample

    z, d = zenoh_rig, HypoDraw(data)
    dropped0 = z["bus"].dropped
    expect_dropped = 0
    for _ in range(d.integer(1, 6)):
        key = d.pick(("cmd", "mission", "load"))
        if key == "cmd":
            _query(z, "cmd", fz.command_payload(d))
        elif key == "mission":
            doc = fz.mission_variant(d, yaml.safe_load((EXAMPLES / "paper-mass.yaml").read_text()))
            body = json.dumps(doc).encode() if d.chance(0.5) else yaml.safe_dump(doc).encode()
            _query(z, "mission", body if d.chance(0.8) else d.blob(200))
        else:
            payload = fz.load_payload(d)
            try:
                parse_load_sample(payload)
            except ValueError:
                expect_dropped += 1
            z["pub"].put(payload)
    z["marker"][0] += 1
    marker_us = 10**12 + z["marker"][0]
    z["pub"].put(json.dumps({"t_us": marker_us, "p_ned_m": [0, 0, 0], "v_ned_m_s": [0, 0, 0]}))
    view = z["rig"].link.view
    end = time.monotonic() + 20
    while view.load_t_us != marker_us:  # in order: every sample before the marker was handled
        assert time.monotonic() < end, "the load marker never arrived"
        time.sleep(0.01)
    # every bad sample is dropped, no good one is; a sample may arrive twice when the two sessions
    # are linked both directly and through the router (seen once in a CI run: 2 drops for 1 bad
    # sample, not reproducible), hence the upper bound of twice the bad ones
    assert expect_dropped <= z["bus"].dropped - dropped0 <= 2 * expect_dropped
    assert not z["errors"], z["errors"]
    check_view(view)


# =========================================================================== atheris

FUZZ_DIR = Path(__file__).resolve().parents[1] / "fuzz"
HARNESSES = ("fuzz_plant_frames", "fuzz_companion_link", "fuzz_bus_payloads", "fuzz_mission_loader")
ATHERIS_RUNS = int(os.environ.get("LONGLINE_ATHERIS_RUNS", "1500"))


@pytest.mark.parametrize("harness", HARNESSES)
def test_atheris_harness(harness, tmp_path):
    pytest.importorskip("atheris")
    runs = ATHERIS_RUNS // 5 if harness == "fuzz_mission_loader" else ATHERIS_RUNS  # ~8 ms a mission
    env = dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1")
    res = subprocess.run([sys.executable, str(FUZZ_DIR / f"{harness}.py"), f"-runs={runs}", "-seed=1",
                          "-len_control=0", "-max_len=2048", f"-max_total_time={max(30, runs // 20)}",
                          f"-artifact_prefix={tmp_path}/"], capture_output=True, text=True, env=env, timeout=600,
                         cwd=tmp_path)
    log = res.stderr[-6000:]
    assert res.returncode == 0, f"{harness} found a crash (inputs in {tmp_path}):\n{log}"
    assert re.search(r"Done \d+ runs", res.stderr), log


# =========================================================================== the command

def test_cli_fuzz_help_and_bad_flags(tmp_path):
    from typer.testing import CliRunner

    from longline.cli.app import app

    runner = CliRunner()
    res = runner.invoke(app, ["fuzz", "--help"])
    assert res.exit_code == 0 and "--frames" in res.output and "--invalid-only" in res.output
    for args in (["--target", "companion", "--invalid-only"], ["--frames", "0"], ["--target", "gcs"],
                 ["--json", str(tmp_path)]):
        res = runner.invoke(app, ["fuzz", *args])
        assert res.exit_code == 2, (args, res.output)
    # the tool is a floor below the CLI: importing it loads no part of the command line
    res = subprocess.run([sys.executable, "-P", "-c", "import sys, longline.tools.fuzz; "
                          "sys.exit(any(m.startswith('longline.cli') for m in sys.modules))"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
