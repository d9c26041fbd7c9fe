"""Framing for the fuzz (docs/fuzzing.md): messages encoded as MAVLink 2 or 1, frames built from
their parts, damaged (truncated, bits flipped, CRC or length broken, unknown flags, a bogus
signature, garbage before), junk datagrams, and one datagram for the plant or the companion. Pure."""

from __future__ import annotations

import struct
from typing import Any

from longline.tools.fuzz.generators import (UNKNOWN_IDS, Draw, M, companion_message, plant_message)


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


