"""MAVLink 2 frames of a few fixed-layout messages, packed and unpacked with ``struct`` directly
(docs/performance.md).

pymavlink builds a message object field by field and packs or decodes it in the interpreter
(≈ 25 µs to pack an ODOMETRY, ≈ 40 µs to parse one); the lockstep loop moves three such
messages and a setpoint every 4 ms of simulated time. :class:`WireCodec` takes the wire layout
(field order, array lengths, ``struct`` format, CRC extra) from pymavlink's own dialect class, so
the bytes are those pymavlink writes (``tests/foundation/test_mavwire.py``), and does only the packing:

- :meth:`WireCodec.frame`: an unsigned MAVLink 2 frame from the values in wire order (arrays
  flattened, a char[] as one ``bytes``): the payload's trailing zeros trimmed, X.25 CRC with the
  message's extra byte;
- :func:`split`: the frames of a datagram, each ``(msgid, sysid, compid, payload, frame)``, the
  payload zero-extended to the message's full length; a frame that does not check out (bad
  CRC, truncated, MAVLink 1, signed) or bytes between frames come back as ``msgid = -1`` with
  the raw bytes, for pymavlink's parser to judge;
- :meth:`WireCodec.decode`: a light message (a named tuple with pymavlink's ``get_type``,
  ``get_srcSystem``, ``get_srcComponent``) from a payload; a char[] field a ``str``, as pymavlink
  gives it.

Signed frames are never made or taken here: signing stays with pymavlink and
``longline.base.signing``.
"""

from __future__ import annotations

import struct
from collections import namedtuple
from typing import Any

try:  # the C CRC pymavlink itself uses when present
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except Exception:  # noqa: BLE001 - fall back to pymavlink's own (slower) implementation
    _mcrf4xx = None

MAGIC_V2 = 0xFD
_HDR = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sysid, compid, msgid lo16, msgid hi8
_CRC = struct.Struct("<H")
IFLAG_SIGNED = 0x01


def x25crc(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX, MAVLink's checksum."""
    if _mcrf4xx is not None:
        return _mcrf4xx(data, crc)
    for b in data:
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = (crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)
    return crc


class _LightMessage(tuple):
    """Base of the decoded light messages: pymavlink's accessors over a named tuple."""

    __slots__ = ()
    _type = ""

    def get_type(self) -> str:
        return self._type

    def get_srcSystem(self) -> int:  # noqa: N802 - pymavlink's name
        return self.mw_src[0]

    def get_srcComponent(self) -> int:  # noqa: N802 - pymavlink's name
        return self.mw_src[1]


class WireCodec:
    """Pack / unpack one message type; the layout from the pymavlink dialect class ``cls``."""

    def __init__(self, cls: Any):
        self.cls = cls
        self.id = cls.id
        self.name = cls.msgname
        self.crc_extra = bytes((cls.crc_extra,))
        self.struct = cls.unpacker
        self.size = cls.unpacker.size
        self.names = tuple(cls.ordered_fieldnames)
        types = dict(zip(cls.fieldnames, cls.fieldtypes))
        layout, i = [], 0  # per field in wire order: (first struct item, 0 scalar / n array / -1 text)
        for name, n, items in zip(self.names, cls.array_lengths, cls.lengths):
            layout.append((i, -1 if types[name] == "char" and n else n))
            i += items  # a char[] is one struct item ("10s"), an array n of them
        self.layout = tuple(layout)
        self.plain = all(n == 0 for _, n in layout)
        base = namedtuple(f"{self.name}_light", self.names + ("mw_src",))
        self.msg_cls = type(f"Light{self.name}", (_LightMessage, base), {"__slots__": (), "_type": self.name})

    def frame(self, sysid: int, compid: int, seq: int, *values: Any) -> bytes:
        """An unsigned MAVLink 2 frame of ``values`` (wire order, arrays flattened)."""
        payload = self.struct.pack(*values)
        p = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 trims trailing zeros, keeps one byte
        head = _HDR.pack(MAGIC_V2, len(p), 0, 0, seq & 0xFF, sysid, compid, self.id & 0xFFFF, self.id >> 16)
        body = head + p
        return body + _CRC.pack(x25crc(self.crc_extra, x25crc(body[1:])))

    def decode(self, payload: bytes, sysid: int, compid: int) -> Any:
        """The light message of a (full-length) payload."""
        flat = self.struct.unpack(payload)
        if self.plain:
            return self.msg_cls(*flat, (sysid, compid))
        return self.msg_cls(*self._fields(flat, _text), (sysid, compid))

    def message(self, *values: Any) -> Any:
        """pymavlink's message of ``values`` (wire order, arrays flattened, as ``frame`` takes
        them): for a caller that needs pymavlink's object (a signed link) from the same values."""
        fields = list(values) if self.plain else self._fields(values, bytes)
        return self.cls(**dict(zip(self.names, fields)))

    def _fields(self, flat: Any, text: Any) -> list:
        """The flat struct items grouped into fields (``text`` applied to a char[])."""
        return [flat[i] if n == 0 else text(flat[i]) if n < 0 else list(flat[i:i + n]) for i, n in self.layout]


def _text(raw: bytes) -> str:
    """A char[] field as pymavlink gives it: up to the first NUL, ASCII, bad bytes replaced."""
    return raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")


def split(data: bytes, crc_extra: dict[int, bytes], sizes: dict[int, int]) -> list[tuple]:
    """The frames of a datagram for the message ids in ``crc_extra`` (their full payload sizes
    in ``sizes``): ``(msgid, sysid, compid, payload, frame)``; anything else, including a frame of
    another id, comes back as ``(-1, 0, 0, None, raw bytes)`` (pymavlink's parser judges it)."""
    out: list[tuple] = []
    i, n = 0, len(data)
    while i < n:
        if data[i] != MAGIC_V2 or i + 12 > n:
            out.append((-1, 0, 0, None, data[i:]))
            break
        ln, incompat = data[i + 1], data[i + 2]
        end = i + 12 + ln + (13 if incompat & IFLAG_SIGNED else 0)
        if end > n:
            out.append((-1, 0, 0, None, data[i:]))
            break
        frame = data[i:end]
        msgid = frame[7] | frame[8] << 8 | frame[9] << 16
        extra = crc_extra.get(msgid)
        if (extra is None or incompat != 0 or ln > sizes[msgid]
                or x25crc(extra, x25crc(frame[1:10 + ln])) != (frame[10 + ln] | frame[11 + ln] << 8)):
            out.append((-1, 0, 0, None, frame))
        else:
            payload = frame[10:10 + ln]
            if ln < sizes[msgid]:
                payload += bytes(sizes[msgid] - ln)
            out.append((msgid, frame[5], frame[6], payload, frame))
        i = end
    return out


def frame_id(frame: bytes, sysid: int, compid: int) -> int:
    """The message id of ``frame`` if it is one whole unsigned MAVLink 2 frame from ``sysid`` /
    ``compid``; else -1."""
    if (len(frame) < 12 or frame[0] != MAGIC_V2 or frame[2] != 0 or len(frame) != 12 + frame[1]
            or frame[5] != sysid or frame[6] != compid):
        return -1
    return frame[7] | frame[8] << 8 | frame[9] << 16
