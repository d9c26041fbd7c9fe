"""The fuzz's source of choices and the well-formed messages it builds for the plant and the
companion (docs/fuzzing.md): :class:`Draw` (implemented by :class:`RandomDraw` and by the
hypothesis tests), field values at the edges of float32/the integer types, and per side the
messages it acts on, aimed at its checks. Pure: no sockets, no processes.

The plant's parameter names, which of them are writable and their ranges come from the plant's
own parameter table (``sitl_plant/server/params_table.py``), itself declared from ``sitl_plant/params.py``:
:func:`plant_param_table`.
"""

from __future__ import annotations

import math
import os
import random
import struct
from functools import lru_cache
from typing import Any, Callable, NamedTuple, Protocol, Sequence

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


class PlantParamTable(NamedTuple):
    names: tuple[str, ...]  # every parameter, in the plant's order (PARAM_VALUE index)
    ranges: dict[str, tuple[float, float]]  # the writable ones and their accepted ranges
    read_only: tuple[str, ...]


@lru_cache(maxsize=1)
def plant_param_table() -> PlantParamTable:
    """The plant's parameters as it declares them (imported on first use: the plant's server
    module loads its physics)."""
    from sitl_plant.server.params_table import PARAMS

    def rng(p: Any) -> tuple[float, float]:  # an undeclared bound: unbounded
        return (-INF if p.lo is None else p.lo), (INF if p.hi is None else p.hi)

    return PlantParamTable(tuple(p.name for p in PARAMS), {p.name: rng(p) for p in PARAMS if p.put is not None},
                           tuple(p.name for p in PARAMS if p.put is None))


def __getattr__(name: str) -> Any:  # the old constants, from the plant's table
    if name == "PLANT_PARAMS":
        return plant_param_table().names
    if name == "PLANT_PARAM_RANGES":
        return plant_param_table().ranges
    raise AttributeError(name)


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
        if decoded_param_id(raw) in plant_param_table().names:
            raw = b"NO_SUCH_PARAM"
        return _cls("PARAM_SET")(target[0], target[1], raw, d.f32(), ptype)
    if kind == "read_only":
        return _cls("PARAM_SET")(target[0], target[1], param_id(d.pick(plant_param_table().read_only)),
                                 d.f32(), ptype)
    ranges = plant_param_table().ranges
    name = d.pick(tuple(ranges))
    lo, hi = ranges[name]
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
        name = param_id(d.pick(plant_param_table().names)) if d.chance(0.5) else d.blob(16)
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
            return kind, _cls("PARAM_SET")(t[0], t[1], param_id(d.pick(plant_param_table().names)), d.f32(), 9)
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
        name = param_id(d.pick(plant_param_table().names)) if d.chance(0.8) else d.blob(16)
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


