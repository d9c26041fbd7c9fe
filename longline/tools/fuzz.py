"""Structure-aware MAVLink fuzzing of the plant and the companion (docs/fuzzing.md).

The core is pure: :func:`plant_datagram` and :func:`companion_datagram` turn a source of choices
(a :class:`Draw`) into one UDP datagram and a label of what it is. Messages are real messages of
the common dialect (every one of its ~210, and the ones each side handles with fields aimed at
their checks: NaN/inf, float32 extremes, the edges of the plant's ranges, targets of other
systems), encoded as MAVLink 2 or MAVLink 1, then possibly damaged: truncated, bits flipped,
CRC broken, a length that disagrees with the bytes, unknown incompatibility flags, a bogus
signature block, unknown message ids, random bytes, empty and oversized datagrams, several
frames in one datagram. ``invalid_only`` restricts the plant's datagrams to what it must refuse
or ignore without any change of state (damaged frames, frames for other systems, out-of-range
setpoints, refused commands and parameters, messages it does not act on).

The same generator serves two drivers: :class:`RandomDraw` (a seeded ``random.Random``, the
``longline fuzz`` command) and the hypothesis tests (``tests/test_fuzz.py``), which implement
:class:`Draw` with ``st.data()`` so that hypothesis searches and shrinks the very same structure.

The adapters run it against real processes on loopback UDP: :func:`fuzz_plant` (a ``longline
plant`` child process; after every chunk a separate client checks that the vehicle answers, and
with ``invalid_only`` that its state is unchanged) and :func:`fuzz_companion` (a real plant
process, and a companion — link and state machine — in this process, flown by its own loop,
with the fuzz arriving on its MAVLink socket next to the plant's telemetry).
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol, Sequence

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as M  # noqa: E402

NAN, INF = float("nan"), float("inf")
F32_MAX = 3.4028234663852886e38
F32_MIN_NORMAL = 1.1754943508222875e-38
F32_MIN_SUBNORMAL = 1.401298464324817e-45

#: float values that sit on the edges of what the plant and the companion check
INTERESTING_F32 = (0.0, -0.0, 1.0, -1.0, 0.5, 2.0, NAN, INF, -INF, F32_MAX, -F32_MAX, F32_MIN_NORMAL,
                   F32_MIN_SUBNORMAL, -F32_MIN_SUBNORMAL, 1e-7, 0.9, 1.1, 0.89999, 1.10001, 49.999, 50.0, 50.001,
                   -50.001, 0.085, 0.0849999, 0.05, 0.01, 10.0, 1e4, 1e9, 21196.0, 3.0, 4.0, 6.0, 129.0, 0.75)
INTERESTING_F64 = INTERESTING_F32 + (1.7976931348623157e308, -1.7976931348623157e308, 5e-324, 1e300)
INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767), "uint16_t": (0, 65535),
              "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1), "int64_t": (-2**63, 2**63 - 1),
              "uint64_t": (0, 2**64 - 1)}

ALL_CLASSES: tuple[type, ...] = tuple(M.mavlink_map[k] for k in sorted(M.mavlink_map))
UNKNOWN_IDS = tuple(i for i in range(0, 2**24, 4099) if i not in M.mavlink_map)

# what the plant acts on (sitl_plant/server/plant_server.py, PlantServer._handle)
PLANT_HANDLED = ("SET_ATTITUDE_TARGET", "COMMAND_LONG", "COMMAND_INT", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ",
                 "PARAM_SET", "TIMESYNC")
PLANT_COMMANDS = (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF,
                  M.MAV_CMD_DO_GRIPPER, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE,
                  M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES)
PLANT_PARAMS = ("ATT_K5", "ATT_K6", "ATT_EPS", "ATT_RFF_TAU", "COM_OF_LOSS_T", "LL_FS_HOLD_S", "MPC_LAND_SPEED",
                "COM_DISARM_LAND", "LL_GRIP_REL_KG", "LL_THR_MAX_N", "MPC_THR_HOVER")
#: writable parameters and their ranges (docs/mavlink.md); the rest is read-only
PLANT_PARAM_RANGES = {"ATT_K5": (1e-9, 1.0), "ATT_K6": (1e-9, 1.0), "ATT_EPS": (1e-6, 1.0),
                      "ATT_RFF_TAU": (0.0, 1.0), "COM_OF_LOSS_T": (0.01, 60.0), "LL_FS_HOLD_S": (0.0, 600.0),
                      "MPC_LAND_SPEED": (0.01, 5.0), "COM_DISARM_LAND": (0.0, 60.0),
                      "LL_GRIP_REL_KG": (0.0, 100.0)}
PLANT_MODES = {(3, 0), (4, 3), (4, 6), (6, 0)}  # POSCTL, AUTO.LOITER, AUTO.LAND, OFFBOARD (main, sub)
PLANT_STREAMS = (0, 1, 2, 30, 31, 32, 33, 242, 245, 147, 105, 331, 251)
COMMAND_PARAMS = (0.0, 1.0, -1.0, 2.0, 21196.0, 1.0 + 128.0, 3.0, 4.0, 6.0, 0.02, 0.085, 0.0849999, 1000.0, 4000.0,
                  1e6, 148.0, NAN, INF, -INF, F32_MAX, -F32_MAX, 0.5) + tuple(float(s) for s in PLANT_STREAMS)

# what the companion digests (companion/node/mavlink_link.py, MavlinkLink._digest)
COMPANION_HANDLED = ("HEARTBEAT", "SYS_STATUS", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "HOME_POSITION",
                     "EXTENDED_SYS_STATE", "COMMAND_ACK", "PARAM_VALUE", "STATUSTEXT", "ODOMETRY",
                     "NAMED_VALUE_FLOAT", "GLOBAL_POSITION_INT")
COMPANION_SOURCES = ((1, 1), (1, 1), (1, 158), (2, 35))  # autopilot, load tracker, slung payload
COMPANION_ID = (1, M.MAV_COMP_ID_ONBOARD_COMPUTER)
COMPANION_PARAM_NAMES = ("LL_THR_MAX_N", "MPC_THR_HOVER", "MOT_THST_HOVER", "GUID_OPTIONS", "ATT_K5")
COMPANION_NV_NAMES = ("LOAD_KG", "TENSION_N", "RELEASE_KG")
PX4_MODES = (3 << 16, 4 << 16 | 3 << 24, 4 << 16 | 6 << 24, 6 << 16, 0)


class Draw(Protocol):
    """The choices a generator makes; implemented by a seeded RNG and by hypothesis."""

    def integer(self, lo: int, hi: int) -> int: ...
    def pick(self, seq: Sequence[Any]) -> Any: ...
    def f32(self) -> float: ...  # any float32 value, NaN and infinities included
    def f64(self) -> float: ...
    def blob(self, max_len: int) -> bytes: ...
    def chance(self, p: float) -> bool: ...


class RandomDraw:
    """:class:`Draw` from ``random.Random(seed)``: edges and special values often, uniform otherwise."""

    def __init__(self, seed: int | random.Random):
        self.rng = seed if isinstance(seed, random.Random) else random.Random(seed)

    def integer(self, lo: int, hi: int) -> int:
        r = self.rng.random()
        if r < 0.12:
            return lo
        if r < 0.24:
            return hi
        if r < 0.32 and lo <= 0 <= hi:
            return 0
        if r < 0.45:  # small magnitudes, where the meaningful values live
            return max(lo, min(hi, self.rng.randint(-300, 300)))
        return self.rng.randint(lo, hi)

    def pick(self, seq: Sequence[Any]) -> Any:
        return seq[self.rng.randrange(len(seq))]

    def _float(self, special: Sequence[float], fmt: str, nbytes: int) -> float:
        r = self.rng.random()
        if r < 0.35:
            return self.rng.choice(special)
        if r < 0.55:
            return struct.unpack(fmt, self.rng.randbytes(nbytes))[0]  # any bit pattern
        return self.rng.uniform(-1.0, 1.0) * 10.0 ** self.rng.randint(-8, 12)

    def f32(self) -> float:
        return f32(self._float(INTERESTING_F32, "<f", 4))

    def f64(self) -> float:
        return self._float(INTERESTING_F64, "<d", 8)

    def blob(self, max_len: int) -> bytes:
        return self.rng.randbytes(self.rng.randint(0, max_len))

    def chance(self, p: float) -> bool:
        return self.rng.random() < p


def f32(x: float) -> float:
    """``x`` as it arrives in a float32 field (overflow becomes ±inf, like a C cast)."""
    if math.isfinite(x) and abs(x) > F32_MAX:
        x = math.copysign(INF, x)
    return struct.unpack("<f", struct.pack("<f", x))[0]


# --------------------------------------------------------------------------- messages

def _array_lengths(cls: type) -> dict[str, int]:
    return dict(zip(cls.ordered_fieldnames, cls.array_lengths))


def _one(d: Draw, ftype: str) -> Any:
    if ftype == "float":
        return d.f32()
    if ftype == "double":
        return d.f64()
    lo, hi = INT_RANGES[ftype]
    return d.integer(lo, hi)


def field_value(d: Draw, ftype: str, alen: int) -> Any:
    """A random value of a field of the given MAVLink type (``alen`` > 0: an array)."""
    if ftype == "char":
        return d.blob(alen)
    if alen and ftype in ("uint8_t", "int8_t"):  # byte arrays: one draw
        raw = d.blob(alen).ljust(alen, b"\0")
        return list(raw) if ftype == "uint8_t" else [b - 256 if b > 127 else b for b in raw]
    if alen:
        return [_one(d, ftype) for _ in range(alen)]
    return _one(d, ftype)


def random_message(d: Draw, cls: type, **fixed: Callable[[], Any] | Any) -> Any:
    """An instance of ``cls`` with every field random except those in ``fixed`` (a value or a
    zero-argument function giving one)."""
    lengths = _array_lengths(cls)
    args = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        if name in fixed:
            x = fixed[name]
            args.append(x() if callable(x) else x)
        else:
            args.append(field_value(d, ftype, lengths[name]))
    return cls(*args)


def _cls(name: str) -> type:
    return M.mavlink_map[getattr(M, f"MAVLINK_MSG_ID_{name}")]


def unit_quat(d: Draw) -> list[float]:
    q = [d.integer(-1000, 1000) / 1000.0 for _ in range(4)]
    n = math.sqrt(sum(x * x for x in q))
    return [1.0, 0.0, 0.0, 0.0] if n < 1e-3 else [x / n for x in q]


def param_id(name: str) -> bytes:
    return name.encode()


def decoded_param_id(raw: bytes) -> str:
    """What pymavlink makes of a 16-byte char field (``param_id.split(b"\\0")[0]``, ASCII)."""
    return raw[:16].split(b"\x00", 1)[0].decode("ascii", errors="replace")


# ---- the plant's inputs

def _target(d: Draw, wrong: bool, comps: Sequence[int] = (0, 1)) -> tuple[int, int]:
    if wrong:
        if d.chance(0.5):
            return d.integer(2, 255), d.pick((0, 1, d.integer(0, 255)))
        return d.pick((0, 1)), d.pick([c for c in (2, 190, 191, 255, 100) if c not in comps])
    return d.pick(((1, 1), (1, 1), (0, 0), (1, 0), (0, 1))) if d.chance(0.8) else (d.integer(0, 255),
                                                                                     d.integer(0, 255))


def plant_setpoint(d: Draw, defect: str | None = None, target: tuple[int, int] | None = None) -> Any:
    """SET_ATTITUDE_TARGET; ``defect`` makes it one the plant must refuse (``nonfinite``,
    ``norm``, ``rate``, ``thrust``)."""
    ts, tc = target if target is not None else _target(d, False)
    mask = d.pick((0, 7, 7, 128, 128 | 7, 64, 64 | 7)) if d.chance(0.8) else d.integer(0, 255)
    q = unit_quat(d) if d.chance(0.6) else [d.f32() for _ in range(4)]
    rates = [d.pick((0.0, 0.1, -0.5, 49.999, -49.999)) if d.chance(0.7) else d.f32() for _ in range(3)]
    thrust = d.pick((0.0, 0.5, 0.505, 1.0)) if d.chance(0.6) else d.f32()
    if defect == "nonfinite":
        vals = q + rates + [thrust]
        vals[d.integer(0, 7)] = d.pick((NAN, INF, -INF))
        q, rates, thrust = vals[:4], vals[4:7], vals[7]
    elif defect == "norm":
        mask &= ~M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
        k = d.pick((0.0, 0.5, 0.85, 1.15, 2.0, 1e6))
        q = [f32(k * x) for x in unit_quat(d)]
    elif defect == "rate":
        rates[d.integer(0, 2)] = d.pick((1.0, -1.0)) * d.pick((50.01, 60.0, 1e3, 1e20, F32_MAX))
    elif defect == "thrust":
        mask &= ~M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
        thrust = d.pick((-1e-6, -0.5, -1.0, 1.0001, 5.0, 1e9, -F32_MAX, F32_MAX))
    if defect in ("norm", "rate", "thrust"):  # keep the other fields valid: one defect only
        q = q if defect == "norm" else unit_quat(d)
        rates = rates if defect == "rate" else [0.0, 0.0, 0.0]
        thrust = thrust if defect == "thrust" else 0.5
    return _cls("SET_ATTITUDE_TARGET")(d.integer(0, 2**32 - 1), ts, tc, mask, [f32(x) for x in q],
                                       *(f32(x) for x in rates), f32(thrust))


def _cmd_params(d: Draw) -> list[float]:
    return [f32(d.pick(COMMAND_PARAMS)) if d.chance(0.7) else d.f32() for _ in range(7)]


def plant_command(d: Draw, cmd: int, params: list[float], target: tuple[int, int]) -> Any:
    p = [f32(x) for x in params]
    if d.chance(0.7):
        return _cls("COMMAND_LONG")(target[0], target[1], cmd, d.integer(0, 255), *p)
    x, y = d.integer(-2**31, 2**31 - 1), d.integer(-2**31, 2**31 - 1)
    return _cls("COMMAND_INT")(target[0], target[1], d.integer(0, 255), cmd, d.integer(0, 255),
                               d.integer(0, 255), p[0], p[1], p[2], p[3], x, y, p[6])


def refused_command(d: Draw) -> Any:
    """A command for this vehicle that the plant must answer DENIED or UNSUPPORTED, changing nothing."""
    p = _cmd_params(d)
    kind = d.pick(("unsupported", "takeoff", "arm", "set_mode_base", "set_mode_unknown", "gripper", "interval",
                   "request", "land"))
    target = d.pick(((1, 1), (0, 0), (1, 0), (0, 1), (1, 158)))
    if kind == "unsupported":
        cmd = d.integer(0, 65535)
        while cmd in PLANT_COMMANDS:
            cmd = d.integer(0, 65535)
        return plant_command(d, cmd, p, target)
    if kind == "takeoff":
        return plant_command(d, M.MAV_CMD_NAV_TAKEOFF, p, target)
    if kind == "land":  # disarmed: denied
        return plant_command(d, M.MAV_CMD_NAV_LAND, p, target)
    if kind == "arm":
        p[0] = f32(d.pick((NAN, INF, -INF, 0.5, 2.0, -1.0, 1.0001, F32_MAX)))
        return plant_command(d, M.MAV_CMD_COMPONENT_ARM_DISARM, p, target)
    if kind == "set_mode_base":
        p[0] = f32(d.pick((0.0, 2.0, 4.0, 128.0, 0.5, NAN, INF, -2.0)))
        return plant_command(d, M.MAV_CMD_DO_SET_MODE, p, target)
    if kind == "set_mode_unknown":
        p[0] = f32(d.pick((1.0, 129.0, 1.5)))
        while math.isfinite(p[1]) and math.isfinite(p[2]) and \
                (int(p[1]) << 16 | int(p[2]) << 24) in {m << 16 | s << 24 for m, s in PLANT_MODES}:
            p[1], p[2] = f32(d.pick((2.0, 5.0, 7.0, 100.0))), f32(d.pick((0.0, 1.0, 9.0)))
        return plant_command(d, M.MAV_CMD_DO_SET_MODE, p, target)
    if kind == "gripper":
        p[1] = f32(d.pick((1.0, 2.0, -1.0, 1e9, NAN, INF, -INF)))  # not GRIPPER_ACTION_RELEASE (0)
        return plant_command(d, M.MAV_CMD_DO_GRIPPER, p, target)
    if kind == "interval":
        if d.chance(0.5):
            p[0] = f32(d.pick((3.0, 4.0, 77.0, 999.0, -1.0, NAN, INF, 1e9)))  # not a stream
        else:
            p[0] = float(d.pick(PLANT_STREAMS))
            p[1] = f32(d.pick((-2.0, -1000.0, -F32_MAX, NAN, INF, -INF)))  # refused interval
        return plant_command(d, M.MAV_CMD_SET_MESSAGE_INTERVAL, p, target)
    p[0] = f32(d.pick((3.0, 77.0, 999.0, -1.0, NAN, INF, 65536.0)))  # request of a message it cannot send
    return plant_command(d, M.MAV_CMD_REQUEST_MESSAGE, p, target)


def refused_param_set(d: Draw) -> Any:
    """A PARAM_SET the plant must refuse: unknown name, read-only, out of range or not finite."""
    target = d.pick(((1, 1), (0, 0), (1, 158)))
    kind = d.pick(("unknown", "read_only", "range"))
    ptype = d.integer(0, 255)
    if kind == "unknown":
        raw = d.blob(16)
        if decoded_param_id(raw) in PLANT_PARAMS:
            raw = b"NO_SUCH_PARAM"
        return _cls("PARAM_SET")(target[0], target[1], raw, d.f32(), ptype)
    if kind == "read_only":
        return _cls("PARAM_SET")(target[0], target[1], param_id(d.pick(("LL_THR_MAX_N", "MPC_THR_HOVER"))),
                                 d.f32(), ptype)
    name = d.pick(tuple(PLANT_PARAM_RANGES))
    lo, hi = PLANT_PARAM_RANGES[name]
    value = f32(d.pick((NAN, INF, -INF, lo - 1.0, -1e-3 if lo == 0.0 else lo / 2.0, hi * 1.01 + 1e-6, F32_MAX)))
    if math.isfinite(value) and lo <= value <= hi:
        value = NAN
    return _cls("PARAM_SET")(target[0], target[1], param_id(name), value, ptype)


def harmless_message(d: Draw) -> Any:
    """A well-formed message the plant answers or ignores without any change of state."""
    kind = d.pick(("other", "other", "param_request", "timesync", "request_message"))
    if kind == "param_request":
        t = _target(d, False)
        if d.chance(0.5):
            return _cls("PARAM_REQUEST_LIST")(*t)
        name = param_id(d.pick(PLANT_PARAMS)) if d.chance(0.5) else d.blob(16)
        return _cls("PARAM_REQUEST_READ")(t[0], t[1], name, d.integer(-32768, 32767))
    if kind == "timesync":
        return random_message(d, _cls("TIMESYNC"), tc1=lambda: d.pick((0, 0, d.integer(-2**63, 2**63 - 1))))
    if kind == "request_message":
        p = _cmd_params(d)
        p[0] = float(d.pick(PLANT_STREAMS + (148,)))
        return plant_command(d, M.MAV_CMD_REQUEST_MESSAGE, p, _target(d, False))
    cls = d.pick(ALL_CLASSES)
    while cls.msgname in PLANT_HANDLED:
        cls = d.pick(ALL_CLASSES)
    return random_message(d, cls)


def plant_message(d: Draw, invalid_only: bool = False) -> tuple[str, Any]:
    """A well-formed message for the plant and its label. ``invalid_only``: one the plant must
    refuse or ignore without a change of state."""
    if invalid_only:
        kind = d.pick(("wrong_target", "bad_setpoint", "refused_command", "refused_param", "harmless"))
        if kind == "wrong_target":
            which = d.pick(("setpoint", "command", "param_set"))
            if which == "setpoint":
                return kind, plant_setpoint(d, target=_target(d, True, (0, 1)))
            t = _target(d, True, (0, 1, 158))
            if which == "command":
                return kind, plant_command(d, d.pick(PLANT_COMMANDS), _cmd_params(d), t)
            return kind, _cls("PARAM_SET")(t[0], t[1], param_id(d.pick(PLANT_PARAMS)), d.f32(), 9)
        if kind == "bad_setpoint":
            return kind, plant_setpoint(d, d.pick(("nonfinite", "norm", "rate", "thrust")), (1, 1))
        if kind == "refused_command":
            return kind, refused_command(d)
        if kind == "refused_param":
            return kind, refused_param_set(d)
        return kind, harmless_message(d)
    kind = d.pick(("setpoint", "setpoint", "command", "command", "param", "harmless", "any"))
    if kind == "setpoint":
        return kind, plant_setpoint(d)
    if kind == "command":
        cmd = d.pick(PLANT_COMMANDS) if d.chance(0.85) else d.integer(0, 65535)
        return kind, plant_command(d, cmd, _cmd_params(d), _target(d, False))
    if kind == "param":
        t = _target(d, False)
        name = param_id(d.pick(PLANT_PARAMS)) if d.chance(0.8) else d.blob(16)
        return kind, _cls("PARAM_SET")(t[0], t[1], name, d.f32(), d.integer(0, 255))
    if kind == "harmless":
        return kind, harmless_message(d)
    return kind, random_message(d, d.pick(ALL_CLASSES))


# ---- the companion's inputs

def companion_message(d: Draw) -> tuple[tuple[int, int], Any]:
    """A well-formed message the companion digests (or any other), from the autopilot's, the load
    tracker's, the slung payload's or a random system/component id."""
    src = d.pick(COMPANION_SOURCES) if d.chance(0.85) else (d.integer(0, 255), d.integer(0, 255))
    if d.chance(0.1):
        return src, random_message(d, d.pick(ALL_CLASSES))
    name = d.pick(COMPANION_HANDLED)
    cls = _cls(name)
    near = d.chance(0.5)  # plausible values (near the stand), else anything
    small = (lambda: f32(d.integer(-2000, 2000) / 1000.0)) if near else d.f32
    if name == "HEARTBEAT":
        return src, random_message(d, cls, type=lambda: d.pick((2, 0, d.integer(0, 255))),
                                   autopilot=lambda: d.pick((12, 8, 3, d.integer(0, 255))),
                                   base_mode=lambda: d.pick((1, 129, d.integer(0, 255))),
                                   custom_mode=lambda: d.pick(PX4_MODES) if d.chance(0.7) else d.integer(0, 2**32 - 1))
    if name == "SYS_STATUS":
        return src, random_message(d, cls, onboard_control_sensors_health=lambda: d.pick(
            (0xFFFFFFFF, 0x10000000, 0)) if d.chance(0.5) else d.integer(0, 2**32 - 1))
    if name == "ATTITUDE_QUATERNION":
        q = unit_quat(d) if near else [d.f32() for _ in range(4)]
        return src, random_message(d, cls, q1=q[0], q2=q[1], q3=q[2], q4=q[3], rollspeed=small, pitchspeed=small,
                                   yawspeed=small)
    if name == "LOCAL_POSITION_NED":
        return src, random_message(d, cls, x=small, y=small, z=small, vx=small, vy=small, vz=small)
    if name == "ODOMETRY":
        return src, random_message(d, cls, frame_id=lambda: d.pick((1, 1, d.integer(0, 255))), x=small, y=small,
                                   z=small, vx=small, vy=small, vz=small)
    if name == "NAMED_VALUE_FLOAT":
        return src, random_message(d, cls, name=lambda: d.pick(COMPANION_NV_NAMES).encode() if d.chance(0.7)
                                   else d.blob(10))
    if name == "PARAM_VALUE":
        return src, random_message(d, cls, param_id=lambda: d.pick(COMPANION_PARAM_NAMES).encode()
                                   if d.chance(0.7) else d.blob(16),
                                   param_value=lambda: d.pick((10.0, 0.5, 8.0)) if d.chance(0.3) else d.f32())
    if name == "COMMAND_ACK":
        return src, random_message(d, cls, command=lambda: d.pick((400, 176, 21, 211, 511, d.integer(0, 65535))),
                                   result=lambda: d.pick((0, 0, 1, 2, 3, 4, 5, d.integer(0, 255))),
                                   target_system=lambda: d.pick((1, 0, d.integer(0, 255))),
                                   target_component=lambda: d.pick((191, 0, d.integer(0, 255))))
    return src, random_message(d, cls)


# ---- mission documents and Zenoh payloads

def junk_value(d: Draw, depth: int = 0) -> Any:
    """A JSON/YAML-representable value of any shape: numbers at the edges, strings, lists, maps."""
    kind = d.pick(("float", "int", "bool", "none", "str", "list", "dict") if depth < 3 else
                  ("float", "int", "bool", "none", "str"))
    if kind == "float":
        return d.f64()
    if kind == "int":
        return d.pick((0, 1, -1, 2**31, 2**63, -(2**64), 10**30, d.integer(-10**6, 10**6)))
    if kind == "bool":
        return d.chance(0.5)
    if kind == "none":
        return None
    if kind == "str":
        return d.blob(20).decode("utf-8", errors="replace")
    if kind == "list":
        return [junk_value(d, depth + 1) for _ in range(d.integer(0, 4))]
    return {d.blob(8).decode("utf-8", errors="replace"): junk_value(d, depth + 1) for _ in range(d.integer(0, 4))}


def mission_variant(d: Draw, base: dict) -> dict:
    """A mission near ``base`` (a valid mission as a mapping): a few of its leaves replaced by
    edge values or junk, sometimes a key dropped, added or renamed."""
    def paths(x: Any, pre: tuple = ()) -> list[tuple]:
        if isinstance(x, dict):
            out = [pre] if pre else []
            for k, v in x.items():
                out += paths(v, pre + (k,))
            return out
        if isinstance(x, list):
            return [pre] + [p for i, v in enumerate(x) for p in paths(v, pre + (i,))]
        return [pre]

    doc = json.loads(json.dumps(base))  # a deep copy
    for _ in range(d.integer(1, 5)):
        ps = paths(doc)
        if not ps:
            break
        path = d.pick(ps)
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        old = parent[key]
        what = d.pick(("edge", "edge", "junk", "drop", "add"))
        if what == "edge" and isinstance(old, (int, float)) and not isinstance(old, bool):
            parent[key] = d.pick((0.0, -0.0, -1.0, 1e-300, 1e300, NAN, INF, -INF, -old, old * 1e6, old / 1e6,
                                  old + 1e-9, 36000.0, 1e5, -1e5, 2**63, d.f64()))
        elif what == "drop" and isinstance(parent, dict):
            del parent[key]
        elif what == "add" and isinstance(parent, dict):
            parent[d.pick((str(key) + "_x", "colour", "schema", "events", "beta12"))] = junk_value(d)
        else:
            parent[key] = junk_value(d)
    return doc


def command_payload(d: Draw) -> bytes:
    """A payload for the ``cmd`` queryable: the commands, their argument, and junk."""
    kind = d.pick(("json", "json", "bare", "junk", "bytes", "deep"))
    if kind == "json":
        doc: dict[str, Any] = {"cmd": d.pick(("start", "status", "abort", "land", "release-load", "jump"))
                               if d.chance(0.8) else junk_value(d)}
        if d.chance(0.5):
            doc["amount_kg"] = d.pick((0.01, 0.02, -0.01, 0.0, NAN, INF, "0.01", True, None, 10**400, 1e30))
        if d.chance(0.2):
            doc[d.pick(("schema", "t_us", "speed", "cmd"))] = junk_value(d)
        return json.dumps(doc).encode()
    if kind == "bare":
        return d.pick((b"start", b"status", b" land ", b"abort", b"release-load", b"jump", b"\x00"))
    if kind == "junk":
        return json.dumps(junk_value(d)).encode()
    if kind == "deep":
        n = d.integer(100, 5000)
        return (b'{"cmd": ' if d.chance(0.5) else b"") + d.pick((b"[", b'{"a":')) * n
    return d.blob(200)


def load_payload(d: Draw) -> bytes:
    """A payload for the Zenoh load key (``longline.load/1``) and junk."""
    def num() -> Any:
        return d.pick((0.0, 1.5, -2.0, NAN, INF, True, "1", None, 10**400, 1e308)) if d.chance(0.3) else d.f64()
    kind = d.pick(("doc", "doc", "doc", "junk", "bytes", "deep"))
    if kind == "doc":
        doc = {"t_us": d.pick((0, 1_000_000, -1, 2**64, 1.5e7, NAN, "12", True, None)) if d.chance(0.6) else num(),
               "p_ned_m": [num() for _ in range(d.pick((3, 3, 3, 2, 4)))],
               "v_ned_m_s": [num() for _ in range(d.pick((3, 3, 3, 0)))]}
        for k in list(doc):
            if d.chance(0.1):
                del doc[k]
        if d.chance(0.1):
            doc["schema"] = "longline.load/1"
        return json.dumps(doc).encode()
    if kind == "junk":
        return json.dumps(junk_value(d)).encode()
    if kind == "deep":
        return b'{"t_us": 1, "p_ned_m": ' + b"[" * d.integer(100, 5000)
    return d.blob(200)


# --------------------------------------------------------------------------- framing

_ENC = M.MAVLink(None, srcSystem=255, srcComponent=190)


def crc16(frame_without_crc: bytes, crc_extra: int) -> int:
    c = M.x25crc(bytes(frame_without_crc[1:]))
    c.accumulate(bytes([crc_extra]))
    return c.crc


def encode(d: Draw, msg: Any, src: tuple[int, int] | None = None, allow_v1: bool = True) -> bytes:
    """The message as MAVLink 2 (or 1, for ids below 256), with a random sequence number."""
    s = src if src is not None else (d.pick((255, 255, 1, 0, d.integer(0, 255))), d.pick((190, 0, 1, 191)))
    _ENC.srcSystem, _ENC.srcComponent, _ENC.seq = s[0], s[1], d.integer(0, 255)
    v1 = allow_v1 and type(msg).id < 256 and type(msg).unpacker.size <= 255 and d.chance(0.15)
    return bytes(msg.pack(_ENC, force_mavlink1=v1))


def assemble(msgid: int, payload: bytes, *, seq: int = 0, sysid: int = 255, compid: int = 190,
             incompat: int = 0, compat: int = 0, crc_extra: int | None = None, signature: bytes = b"",
             crc: int | None = None) -> bytes:
    """A MAVLink 2 frame from its parts; the CRC is right unless ``crc`` is given."""
    head = struct.pack("<BBBBBBB", 0xFD, len(payload) & 0xFF, incompat, compat, seq, sysid, compid) \
        + struct.pack("<I", msgid)[:3]
    body = head + payload
    if crc is None:
        extra = crc_extra if crc_extra is not None else (M.mavlink_map[msgid].crc_extra if msgid in M.mavlink_map
                                                         else 0)
        crc = crc16(body, extra)
    return body + struct.pack("<H", crc & 0xFFFF) + signature


def _split(frame: bytes) -> tuple[int, bytes, bytes, bytes] | None:
    """(msgid, header, payload, rest) of a MAVLink 2 frame, or None."""
    if len(frame) < 12 or frame[0] != 0xFD:
        return None
    n = frame[1]
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16
    return msgid, frame[:10], frame[10:10 + n], frame[10 + n:]


def damage(d: Draw, frame: bytes, allow_valid: bool) -> tuple[str, bytes]:
    """A damaged copy of an encoded frame. With ``allow_valid`` also changes that leave it
    decodable (a re-computed CRC after a new length; a bogus signature block, which an unsigned
    link accepts; garbage before the frame)."""
    kinds = ["truncated", "bitflip", "bad_crc", "bad_length", "bad_incompat"]
    if allow_valid:
        kinds += ["relength", "signed", "prefixed"]
    kind = d.pick(kinds)
    b = bytearray(frame)
    parts = _split(frame)
    if kind == "truncated":
        return kind, bytes(b[:d.integer(1, len(b) - 1)])
    if kind == "bitflip":
        for _ in range(d.integer(1, 4)):
            b[d.integer(0, len(b) - 1)] ^= 1 << d.integer(0, 7)
        return kind, bytes(b)
    if kind == "bad_crc":
        b[-1] ^= d.integer(1, 255)
        return kind, bytes(b)
    if kind == "bad_length":
        b[1] = (b[1] + d.integer(1, 255)) & 0xFF
        return kind, bytes(b)
    if parts is None:  # MAVLink 1: the remaining kinds are MAVLink 2 only
        b[-2] ^= 0x5A
        return "bad_crc", bytes(b)
    msgid, head, payload, _ = parts
    seq, sysid, compid = head[4], head[5], head[6]
    if kind == "bad_incompat":
        return kind, assemble(msgid, payload, seq=seq, sysid=sysid, compid=compid,
                              incompat=d.integer(1, 127) << 1 | d.integer(0, 1))
    if kind == "relength":
        n = d.integer(0, 255)
        new = (payload + d.blob(255))[:n].ljust(n, b"\0") if n > len(payload) else payload[:n]
        return kind, assemble(msgid, new, seq=seq, sysid=sysid, compid=compid)
    if kind == "signed":
        return kind, assemble(msgid, payload, seq=seq, sysid=sysid, compid=compid, incompat=1,
                              signature=d.blob(13).ljust(13, b"\0"))
    return kind, d.blob(40).replace(b"\xfd", b"\0").replace(b"\xfe", b"\0") + frame  # prefixed


def junk(d: Draw) -> tuple[str, bytes]:
    """Datagrams that are not a frame of a known message."""
    kind = d.pick(("random", "random", "unknown_id", "empty", "magic_only", "oversize"))
    if kind == "random":
        b = bytearray(d.blob(280))
        if b and d.chance(0.6):
            b[0] = d.pick((0xFD, 0xFE))
        return kind, bytes(b)
    if kind == "unknown_id":
        return kind, assemble(d.pick(UNKNOWN_IDS), d.blob(255), seq=d.integer(0, 255), sysid=d.integer(0, 255),
                              compid=d.integer(0, 255), crc=d.integer(0, 65535) if d.chance(0.5) else None)
    if kind == "empty":
        return kind, b""
    if kind == "magic_only":
        return kind, bytes([d.pick((0xFD, 0xFE))]) * d.integer(1, 40)
    n = d.integer(600, 6000)
    b = bytearray(d.blob(64)) * (n // 64 + 1)
    for _ in range(d.integer(0, 20)):
        if b:
            b[d.integer(0, len(b) - 1)] = d.pick((0xFD, 0xFE))
    return kind, bytes(b[:n])


def decodes_to_known(datagram: bytes) -> bool:
    """Whether a datagram holds a frame of a known message that passes its CRC (a damaged frame or
    random bytes can, by a 1-in-65536 CRC collision)."""
    p = M.MAVLink(None)
    p.robust_parsing = True
    try:
        msgs = p.parse_buffer(datagram) or []
    except Exception:  # noqa: BLE001
        return False
    return any(m.get_type() != "BAD_DATA" and not m.get_type().startswith("UNKNOWN") for m in msgs)


def plant_datagram(d: Draw, invalid_only: bool = False, depth: int = 0) -> tuple[str, bytes]:
    """One datagram for the plant and what it is (``frame:<kind>``, ``damaged:<how>``,
    ``junk:<what>``, ``multi``). With ``invalid_only`` several frames in one datagram are intact
    refusable frames, and a damaged frame or junk that would still decode (a CRC collision) is
    replaced by an empty datagram."""
    what = d.pick(("frame", "frame", "frame", "damaged", "damaged", "junk", "multi" if depth == 0 else "junk"))
    if what == "multi":
        if invalid_only:
            return "multi", b"".join(encode(d, plant_message(d, True)[1]) for _ in range(d.integer(2, 4)))
        return "multi", b"".join(plant_datagram(d, False, 1)[1] for _ in range(d.integer(2, 4)))
    if what == "junk":
        k, b = junk(d)
        label = f"junk:{k}"
    else:
        kind, msg = plant_message(d, invalid_only)
        frame = encode(d, msg)
        if what == "frame":
            return f"frame:{kind}", frame
        how, b = damage(d, frame, allow_valid=not invalid_only)
        label = f"damaged:{how}"
    if invalid_only and decodes_to_known(b):
        return "junk:empty", b""
    return label, b


def companion_datagram(d: Draw, depth: int = 0) -> tuple[str, bytes]:
    """One datagram for the companion's MAVLink socket and what it is."""
    what = d.pick(("frame", "frame", "frame", "damaged", "damaged", "junk", "multi" if depth == 0 else "junk"))
    if what == "junk":
        k, b = junk(d)
        return f"junk:{k}", b
    if what == "multi":
        return "multi", b"".join(companion_datagram(d, 1)[1] for _ in range(d.integer(2, 4)))
    src, msg = companion_message(d)
    frame = encode(d, msg, src)
    if what == "frame":
        return f"frame:{msg.msgname}", frame
    how, b = damage(d, frame, allow_valid=True)
    return f"damaged:{how}", b


# --------------------------------------------------------------------------- adapters

def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _msgid(datagram: bytes) -> int:
    """Message id of a datagram the plant sent (one MAVLink 2 frame each), or -1."""
    if len(datagram) >= 12 and datagram[0] == 0xFD:
        return datagram[7] | datagram[8] << 8 | datagram[9] << 16
    if len(datagram) >= 8 and datagram[0] == 0xFE:
        return datagram[5]
    return -1


class PlantProbe:
    """A client of a plant on its own UDP socket: checks that the vehicle answers and reads its
    state. Its acknowledgements are its own (the plant answers a command to its sender only), so
    a fuzzer on another socket cannot fake them; a command from this socket is processed after
    every datagram that reached the plant before it (one receive queue), which makes it a barrier."""

    BARRIER_CMD = 31000  # MAV_CMD_WAYPOINT_USER_1: the plant answers UNSUPPORTED

    def __init__(self, port: int, sysid: int = 254, compid: int = 190):
        self.dest = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.enc = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True
        self.n_barrier = 0

    def close(self) -> None:
        self.sock.close()

    def send(self, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.enc), self.dest)

    def recv_until(self, want: Callable[[Any], bool], ids: set[int], timeout: float) -> Any | None:
        """The first message with an id in ``ids`` for which ``want`` holds (others are skipped
        without decoding: the plant may be streaming at 1 kHz)."""
        end = time.monotonic() + timeout
        while (left := end - time.monotonic()) > 0:
            self.sock.settimeout(min(left, 0.2))
            try:
                data = self.sock.recv(65535)
            except (TimeoutError, socket.timeout):
                continue
            if _msgid(data) not in ids:
                continue
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA" and m.get_srcSystem() == 1 and want(m):
                    return m
        return None

    def command(self, cmd: int, *params: float, timeout: float = 5.0, tries: int = 3) -> int | None:
        """The result of a COMMAND_LONG to the autopilot (None: no answer)."""
        p = list(params) + [0.0] * (7 - len(params))
        for i in range(tries):
            self.send(self.enc.command_long_encode(1, 1, cmd, i, *p))
            ack = self.recv_until(lambda m: m.command == cmd, {M.MAVLINK_MSG_ID_COMMAND_ACK}, timeout / tries)
            if ack is not None:
                return ack.result
        return None

    def barrier(self, timeout: float = 10.0) -> bool:
        """Whether the vehicle answers a command sent now (after everything sent before it)."""
        self.n_barrier += 1
        return self.command(self.BARRIER_CMD, float(self.n_barrier), timeout=timeout) == M.MAV_RESULT_UNSUPPORTED

    def request(self, msgid: int, want: Callable[[Any], bool] = lambda m: True, timeout: float = 5.0) -> Any | None:
        for _ in range(3):
            self.send(self.enc.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, msgid, 0, 0, 0, 0, 0, 0))
            m = self.recv_until(lambda m: m.get_msgId() == msgid and want(m), {msgid}, timeout / 3)
            if m is not None:
                return m
        return None

    def params(self, timeout: float = 5.0) -> dict[str, float] | None:
        out: dict[str, float] = {}
        self.send(self.enc.param_request_list_encode(1, 1))
        end = time.monotonic() + timeout
        while len(out) < len(PLANT_PARAMS) and time.monotonic() < end:
            m = self.recv_until(lambda m: True, {M.MAVLINK_MSG_ID_PARAM_VALUE}, end - time.monotonic())
            if m is not None:
                out[m.param_id] = m.param_value
        return out if len(out) == len(PLANT_PARAMS) else None

    def snapshot(self, timeout: float = 5.0) -> dict[str, Any]:
        """The vehicle's observable state: mode, arming, status, pose and rates (exact floats),
        load mass and released mass, every parameter; None for what did not arrive."""
        hb = self.request(M.MAVLINK_MSG_ID_HEARTBEAT, lambda m: m.get_srcComponent() == 1, timeout)
        lpn = self.request(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, timeout=timeout)
        att = self.request(M.MAVLINK_MSG_ID_ATTITUDE, timeout=timeout)
        nv: dict[str, float] = {}
        for name in ("LOAD_KG", "RELEASE_KG"):
            m = self.request(M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, lambda m, n=name: m.name == n, timeout)
            nv[name] = None if m is None else m.value
        return {
            "heartbeat": None if hb is None else (hb.custom_mode, hb.base_mode, hb.system_status),
            "local_position_ned": None if lpn is None else (lpn.x, lpn.y, lpn.z, lpn.vx, lpn.vy, lpn.vz),
            "attitude": None if att is None else (att.roll, att.pitch, att.yaw, att.rollspeed, att.pitchspeed,
                                                  att.yawspeed),
            **nv, "params": self.params(timeout)}

    def offboard_refused(self) -> bool:
        """OFFBOARD needs a setpoint stream: DENIED proves no setpoint was taken (in the last second)."""
        return self.command(M.MAV_CMD_DO_SET_MODE, 1.0, 6.0, 0.0) == M.MAV_RESULT_DENIED


class PlantProcess:
    """``longline plant`` as a child process on a free loopback port, with ``--stats``."""

    def __init__(self, workdir: Path, clock: str = "realtime", extra: Sequence[str] = ()):
        self.port = free_udp_port()
        self.url = f"udpin://127.0.0.1:{self.port}"
        self.stats_path = workdir / f"plant-{self.port}.json"
        self.log_path = workdir / f"plant-{self.port}.log"
        self._log = open(self.log_path, "w")
        env = dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen([sys.executable, "-m", "longline", "plant", "--mavlink", self.url,
                                      "--clock", clock, "--stats", str(self.stats_path), *extra],
                                     stdout=self._log, stderr=subprocess.STDOUT, env=env)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode

    def stats(self) -> dict | None:
        try:
            return json.loads(self.stats_path.read_text())
        except (OSError, ValueError):
            return None

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def handler_errors(self) -> list[str]:
        """Exceptions the plant's catch-all turned into ``rx_bad`` (each one is a bug)."""
        return [ln for ln in self.log_text().splitlines() if "error handling" in ln or "Traceback" in ln]


def wait_for_vehicle(probe: PlantProbe, plant: PlantProcess, timeout: float = 120.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end and plant.alive():
        if probe.request(M.MAVLINK_MSG_ID_HEARTBEAT, lambda m: m.get_srcComponent() == 1, 1.0) is not None:
            return True
    return False


@dataclass
class FuzzReport:
    target: str
    frames: int
    seed: int
    invalid_only: bool
    seconds: float = 0.0
    kinds: dict[str, int] = field(default_factory=dict)
    crashes: int = 0
    crash_details: list[str] = field(default_factory=list)
    counters: dict[str, Any] = field(default_factory=dict)
    checks: int = 0  # answered-checks made during the run
    checks_failed: int = 0
    still_answers: bool = False
    state_unchanged: bool | None = None  # invalid_only runs
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return (self.crashes == 0 and self.still_answers and self.checks_failed == 0
                and self.state_unchanged is not False)

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "ok": self.ok}


def _kind_group(k: str) -> str:
    return k.split(":")[0] + (":" + k.split(":")[1] if k.startswith(("damaged", "junk")) else "")


def fuzz_plant(frames: int, seed: int = 1, invalid_only: bool = False, chunk: int = 200,
               progress: Callable[[int], None] | None = None, workdir: Path | None = None,
               clock: str = "realtime") -> FuzzReport:
    """Send ``frames`` fuzzed datagrams to a fresh plant process and report (see module doc)."""
    rep = FuzzReport("plant", frames, seed, invalid_only)
    tmp = tempfile.TemporaryDirectory(prefix="longline-fuzz-") if workdir is None else None
    wd = Path(tmp.name) if tmp else workdir
    plant = PlantProcess(wd, clock)
    probe = PlantProbe(plant.port)
    fz = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fz.bind(("127.0.0.1", 0))
    fz.setblocking(False)
    d = RandomDraw(seed)
    try:
        if not wait_for_vehicle(probe, plant):
            rep.notes.append(f"the plant did not come up:\n{plant.log_text()[-2000:]}")
            return rep
        before = probe.snapshot() if invalid_only else None
        t0 = time.perf_counter()
        sent = 0
        while sent < frames and plant.alive():
            n = min(chunk, frames - sent)
            for _ in range(n):
                kind, b = plant_datagram(d, invalid_only)
                g = _kind_group(kind)
                rep.kinds[g] = rep.kinds.get(g, 0) + 1
                fz.sendto(b, probe.dest)
            sent += n
            _drain(fz)
            rep.checks += 1
            if not probe.barrier():
                rep.checks_failed += 1
            if progress:
                progress(n)
        rep.seconds = round(time.perf_counter() - t0, 2)
        if plant.alive():
            hb = probe.request(M.MAVLINK_MSG_ID_HEARTBEAT, lambda m: m.get_srcComponent() == 1, 10.0)
            rep.still_answers = hb is not None and probe.barrier()
        if invalid_only and rep.still_answers:
            after = probe.snapshot()
            rep.state_unchanged = after == before and probe.offboard_refused()
            if not rep.state_unchanged:
                rep.notes.append(f"state before {before}\nstate after  {after}")
    finally:
        fz.close()
        probe.close()
        alive = plant.alive()
        code = plant.stop()
        if not alive:
            rep.crashes += 1
            rep.crash_details.append(f"plant exited with {code}:\n{plant.log_text()[-3000:]}")
        errs = plant.handler_errors()
        rep.crashes += len(errs)
        rep.crash_details += errs[:20]
        st = plant.stats() or {}
        rep.counters = {k: st.get(k) for k in ("rx_frames", "rx_bad", "rx_unknown", "rx_rejected", "rx_setpoints",
                                                "tx_frames", "realtime_overruns")}
        rep.counters["final"] = st.get("final")
        if tmp:
            tmp.cleanup()
    return rep


def _drain(sock: socket.socket) -> None:
    while True:
        try:
            sock.recv(65535)
        except (BlockingIOError, InterruptedError, OSError):
            return


#: a datagram that completes (as BAD_DATA) any partial frame left in a stream parser: pymavlink's
#: UDP link parses datagrams as one byte stream, so a truncated frame swallows what comes next
FILLER = b"\0" * 300


def fuzz_companion(frames: int, seed: int = 1, chunk: int = 100, progress: Callable[[int], None] | None = None,
                   workdir: Path | None = None, mission_path: Path | None = None) -> FuzzReport:
    """Fuzz a companion (its MAVLink link and state machine, in this process, on its own loop)
    while it is connected to a real plant process; then check it still follows the plant."""
    from companion.node.flight import Companion, Request
    from companion.node.main import warm_up
    from companion.node.mavlink_link import MavlinkLink
    from longline.base import frames as fr
    from mission.examples import EXAMPLES
    from mission.schema import load_mission

    rep = FuzzReport("companion", frames, seed, False)
    tmp = tempfile.TemporaryDirectory(prefix="longline-fuzz-") if workdir is None else None
    wd = Path(tmp.name) if tmp else workdir
    warm_up()
    mission = load_mission(mission_path or EXAMPLES / "paper-mass.yaml")
    plant = PlantProcess(wd, "realtime")
    probe = PlantProbe(plant.port)
    logs: list[str] = []
    link = MavlinkLink(f"udpout://127.0.0.1:{plant.port}")
    comp = Companion(link, "fuzz", log=logs.append)
    comp.requests.put(Request("mission", mission))
    barrier = {"n": 0, "seen": 0}

    def hook(_conn: Any, m: Any) -> None:
        if m.get_type() == "NAMED_VALUE_FLOAT" and m.get_srcSystem() == 77 and m.name == "FZBARRIER":
            barrier["seen"] = max(barrier["seen"], int(m.value))

    link.conn.message_hooks.append(hook)
    fz = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fz.bind(("127.0.0.1", 0))
    enc = M.MAVLink(None, srcSystem=77, srcComponent=77)
    d = RandomDraw(seed)

    def step(timeout: float = 0.005) -> None:
        try:
            comp.step(timeout)
        except Exception:  # noqa: BLE001 - what the fuzz is looking for; counted, the loop goes on
            rep.crashes += 1
            if len(rep.crash_details) < 20:
                rep.crash_details.append(traceback.format_exc())

    def run_until(pred: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            step()
            if pred():
                return True
        return pred()

    def status() -> str | None:
        r = Request("cmd", ("status", {}))
        comp.requests.put(r)
        if not run_until(lambda: not r.done.empty(), 5.0):
            return None
        ok, msg = r.done.get()
        return msg if ok else None

    try:
        if not wait_for_vehicle(probe, plant):
            rep.notes.append(f"the plant did not come up:\n{plant.log_text()[-2000:]}")
            return rep
        ready = run_until(lambda: comp.phase == "idle" and comp.max_thrust_n is not None and comp.mission is not None
                          and link.view.sensors_ok and link.view.p_l is not None, 60.0)
        if not ready:
            rep.notes.append(f"the companion did not get ready: phase {comp.phase}; log {logs[-10:]}")
            return rep
        local = link.conn.port.getsockname()
        t0 = time.perf_counter()
        sent = 0
        while sent < frames:
            n = min(chunk, frames - sent)
            batch = [companion_datagram(d) for _ in range(n)]  # made first: then sent back to back
            for kind, b in batch:
                g = _kind_group(kind) if not kind.startswith("frame") else "frame"
                rep.kinds[g] = rep.kinds.get(g, 0) + 1
                fz.sendto(b, local)
            sent += n
            barrier["n"] += 1
            fz.sendto(FILLER, local)  # completes a partial frame the fuzz left in pymavlink's stream parser
            fz.sendto(enc.named_value_float_encode(0, b"FZBARRIER", float(barrier["n"])).pack(enc), local)
            rep.checks += 1
            if not run_until(lambda: barrier["seen"] >= barrier["n"], 10.0):
                rep.checks_failed += 1
            if progress:
                progress(n)
        rep.seconds = round(time.perf_counter() - t0, 2)
        # the plant's telemetry puts the view back: disarmed, POSCTL, on the stand
        truth = probe.request(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
        p_truth = None if truth is None else fr.world_from_ned((truth.x, truth.y, truth.z))
        view = link.view
        back = run_until(lambda: view.custom_mode == 3 << 16 and not view.armed and view.p_q == p_truth
                         and time.monotonic() - view.heartbeat_wall < 1.5, 10.0)
        st = status()
        rep.still_answers = bool(back and st is not None and st.startswith("phase=idle") and plant.alive()
                                 and probe.barrier())
        if not rep.still_answers:
            rep.notes.append(f"after the fuzz: back={back} status={st!r} phase={comp.phase} plant alive "
                             f"{plant.alive()}")
        rep.notes.append(f"status after the fuzz: {st}")
    finally:
        rep.counters = {"rx_bad": link.rx_bad, "rx_unknown": getattr(link, "rx_unknown", None),
                        "rx_rejected": getattr(link, "rx_rejected", None),
                        "rx_messages": getattr(link.conn, "mav_count", None), "phase": comp.phase}
        fz.close()
        link.close()
        probe.close()
        alive = plant.alive()
        code = plant.stop()
        if not alive:
            rep.notes.append(f"plant exited with {code}")
        if tmp:
            tmp.cleanup()
    return rep


def main(argv: list[str] | None = None) -> None:
    """``python -m longline.tools.fuzz ...`` is ``longline fuzz ...``."""
    from longline.cli.app import app

    app(["fuzz", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    main()
