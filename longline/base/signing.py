"""MAVLink 2 message signing: the key, our own verification of incoming frames, frame helpers.

Pure (no sockets, no clock): time comes in as a signing timestamp argument; the only I/O is
:func:`resolve_key`, which reads the key file named on the command line or in the environment.
The adapters (``sitl_plant.server.plant_server``, ``companion.node.mavlink_link``) call it. Spec followed:
https://mavlink.io/en/guide/message_signing.html; what differs from pymavlink and why is in
``docs/security.md``.

**Key.** 32 bytes, written as exactly 64 hexadecimal characters (whitespace around them is
ignored), in a file (``--signing-key-file PATH`` or ``LONGLINE_MAVLINK_KEY_FILE``)
or in the environment variable ``LONGLINE_MAVLINK_KEY``. Never on the command line. A key file
that group or others may read or write is refused (as ssh refuses a private key). A passphrase
is not read directly: ``longline keygen --passphrase-stdin`` turns one into a key file with the
rule MAVProxy's ``signing setup`` and QGroundControl use, SHA-256 of the passphrase's bytes.

**Verification** (:class:`Verifier`), per frame, in this order:

1. not MAVLink 2 or no signature flag: ``unsigned``;
2. SHA-256(key + header + payload + CRC + link id + timestamp), first 48 bits, compared in
   constant time with the frame's signature: ``bad_signature`` otherwise. **Nothing is
   recorded before this check passes** (pymavlink stores the timestamp first, so one forged
   frame with a future timestamp locks a stream out);
3. timestamp more than ``future_window_s`` ahead of the receiver's estimate of the signing
   clock (its wall clock, or the newest accepted timestamp if later): ``future``;
4. timestamp not greater than the last one accepted for its stream (link id, system,
   component), or, for a stream not seen before, more than ``new_stream_max_age_s`` behind the
   receiver's estimate: ``replayed``;
5. otherwise ``ok``: the stream's timestamp and the estimate are updated.

Signing timestamps are wall-clock time, 10 µs units since 2015-01-01 00:00 UTC — never a
simulated clock (a lockstep plant's simulated time runs at any speed).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

from longline.base.params import Params, param

ENV_KEY_FILE = "LONGLINE_MAVLINK_KEY_FILE"
ENV_KEY = "LONGLINE_MAVLINK_KEY"
KEY_LEN = 32
KEY_FILE_MAX_BYTES = 4096

MAGIC_V1, MAGIC_V2 = 0xFE, 0xFD
HEADER_LEN_V1, HEADER_LEN_V2 = 6, 10
CRC_LEN = 2
SIGNATURE_BLOCK_LEN = 13  # link id (1) + timestamp (6) + signature (6)
IFLAG_SIGNED = 0x01

EPOCH_2015_UNIX_S = 1_420_070_400
TICKS_PER_S = 100_000  # signing timestamps count 10 µs

REASONS = ("ok", "unsigned", "bad_signature", "future", "replayed")


class SigningKeyError(ValueError):
    """The key could not be read or is not a valid key (the message never contains the key)."""


# --------------------------------------------------------------------------- the key

@dataclass(frozen=True, slots=True)
class SigningKey:
    secret: bytes = field(repr=False)
    origin: str  # where it came from, for messages ("file /path", "environment LONGLINE_MAVLINK_KEY")

    def __post_init__(self) -> None:
        if len(self.secret) != KEY_LEN:
            raise SigningKeyError(f"signing key from {self.origin}: must be {KEY_LEN} bytes")

    @property
    def key_id(self) -> str:
        """A short public name of the key (8 hex digits of a hash), to check both ends hold the same."""
        return hashlib.sha256(b"longline signing key id\0" + self.secret).hexdigest()[:8]


def parse_key_text(text: str, origin: str) -> SigningKey:
    """64 hexadecimal characters (surrounding whitespace ignored) → the key."""
    t = text.strip()
    if not t:
        raise SigningKeyError(f"signing key from {origin}: empty; expected 64 hexadecimal characters")
    if len(t) != 2 * KEY_LEN or any(c not in "0123456789abcdefABCDEF" for c in t):
        what = "not hexadecimal" if any(c not in "0123456789abcdefABCDEF" for c in t) else f"{len(t)} characters"
        raise SigningKeyError(f"signing key from {origin}: {what}; expected exactly 64 hexadecimal characters "
                              "(make one with `longline keygen`)")
    return SigningKey(bytes.fromhex(t), origin)


def key_from_passphrase(passphrase: str) -> bytes:
    """SHA-256 of the passphrase's UTF-8 bytes: MAVProxy's ``signing setup`` / QGC's rule (they
    agree for ASCII passphrases)."""
    if not passphrase:
        raise SigningKeyError("empty passphrase")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def key_file_text(secret: bytes) -> str:
    return secret.hex() + "\n"


def file_mode_problem(mode: int) -> str | None:
    """Why a file with this ``st_mode`` may not hold a secret (a MAVLink key, Zenoh credentials),
    or None: as ssh judges a private key."""
    if not stat.S_ISREG(mode):
        return "is not a regular file"
    if mode & 0o077:
        return (f"is accessible by group or others (mode {stat.S_IMODE(mode):04o}); "
                "make it private with chmod 600")
    return None


def read_key_file(path: Path, origin: str) -> SigningKey:
    """Read and check a key file (the mode is checked on the opened file, not on its name)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))  # a FIFO must not block the start
    except FileNotFoundError:
        raise SigningKeyError(f"signing key file {path} ({origin}): no such file") from None
    except OSError as e:
        raise SigningKeyError(f"signing key file {path} ({origin}): {e.strerror}") from None
    why = file_mode_problem(os.fstat(fd).st_mode)
    if why:
        os.close(fd)
        raise SigningKeyError(f"signing key file {path} ({origin}) {why}")
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        if st.st_size > KEY_FILE_MAX_BYTES:
            raise SigningKeyError(f"signing key file {path} ({origin}): {st.st_size} bytes; a key file holds "
                                  "64 hexadecimal characters")
        try:
            raw = fh.read(KEY_FILE_MAX_BYTES + 1)
        except OSError as e:
            raise SigningKeyError(f"signing key file {path} ({origin}): {e.strerror}") from None
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError:
        raise SigningKeyError(f"signing key file {path} ({origin}): not text; expected 64 hexadecimal "
                              "characters") from None
    return parse_key_text(text, f"file {path}")


def resolve_key(path: Path | None, env: Mapping[str, str]) -> SigningKey | None:
    """The signing key, or None for signing off.

    ``path`` (``--signing-key-file``) wins; else ``LONGLINE_MAVLINK_KEY_FILE``; else
    ``LONGLINE_MAVLINK_KEY`` (64 hex characters). Both variables set (and no ``path``) is an
    error: which one was meant cannot be guessed. An empty variable counts as unset."""
    if path is not None:
        return read_key_file(Path(path), "--signing-key-file")
    env_file, env_key = env.get(ENV_KEY_FILE) or None, env.get(ENV_KEY) or None
    if env_file and env_key:
        raise SigningKeyError(f"both {ENV_KEY_FILE} and {ENV_KEY} are set: set only one")
    if env_file:
        return read_key_file(Path(env_file), ENV_KEY_FILE)
    if env_key:
        return parse_key_text(env_key, f"environment {ENV_KEY}")
    return None


# --------------------------------------------------------------------------- timestamps

def timestamp_from_unix(unix_s: float) -> int:
    """Signing timestamp (10 µs since 2015-01-01 UTC) of a Unix time [s]."""
    return max(0, int((unix_s - EPOCH_2015_UNIX_S) * TICKS_PER_S))


# --------------------------------------------------------------------------- frames

@dataclass(frozen=True, slots=True)
class FrameInfo:
    version: int  # 1 or 2
    signed: bool
    sysid: int
    compid: int
    msgid: int
    link_id: int  # -1 when unsigned
    timestamp: int  # -1 when unsigned


def frame_length(buf: bytes | bytearray, i: int = 0) -> int | None:
    """Length of the frame starting at ``buf[i]`` (a magic byte) from its header, or None if
    the header is not all there."""
    n = len(buf) - i
    if buf[i] == MAGIC_V2:
        if n < 3:
            return None
        return HEADER_LEN_V2 + buf[i + 1] + CRC_LEN + (SIGNATURE_BLOCK_LEN if buf[i + 2] & IFLAG_SIGNED else 0)
    if buf[i] == MAGIC_V1:
        if n < 2:
            return None
        return HEADER_LEN_V1 + buf[i + 1] + CRC_LEN
    raise ValueError("not at a MAVLink magic byte")


def frame_info(frame: bytes | bytearray) -> FrameInfo | None:
    """Header fields of one whole frame, or None if it is not a whole MAVLink frame."""
    if not frame or frame[0] not in (MAGIC_V1, MAGIC_V2):
        return None
    n = frame_length(frame)
    if n is None or n != len(frame) or len(frame) < (HEADER_LEN_V2 if frame[0] == MAGIC_V2 else HEADER_LEN_V1):
        return None
    if frame[0] == MAGIC_V1:
        return FrameInfo(1, False, frame[3], frame[4], frame[5], -1, -1)
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16
    if not frame[2] & IFLAG_SIGNED:
        return FrameInfo(2, False, frame[5], frame[6], msgid, -1, -1)
    return FrameInfo(2, True, frame[5], frame[6], msgid, frame[-13], int.from_bytes(frame[-12:-6], "little"))


def split_frames(data: bytes | bytearray) -> tuple[list[bytes], int]:
    """A datagram → its whole frames, and the number of stretches that were not one (bytes
    before a magic byte, a truncated last frame). Nothing is checked beyond the length."""
    frames: list[bytes] = []
    junk = 0
    i, n = 0, len(data)
    while i < n:
        if data[i] not in (MAGIC_V1, MAGIC_V2):
            j = i + 1
            while j < n and data[j] not in (MAGIC_V1, MAGIC_V2):
                j += 1
            junk += 1
            i = j
            continue
        length = frame_length(data, i)
        if length is None or i + length > n:
            junk += 1
            break
        frames.append(bytes(data[i:i + length]))
        i += length
    return frames, junk


def signature(secret: bytes, signed_part: bytes | bytearray) -> bytes:
    """The 48-bit signature of a frame whose bytes up to (and including) the timestamp are
    ``signed_part``."""
    return hashlib.sha256(secret + bytes(signed_part)).digest()[:6]


def sign_frame(secret: bytes, unsigned_frame: bytes | bytearray, link_id: int, timestamp: int,
               crc16: Callable[[bytes], int], crc_extra: int) -> bytes:
    """Sign a MAVLink 2 frame built without the signature flag (the flag is covered by the CRC,
    so the CRC is recomputed: ``crc16`` is MAVLink's X.25 CRC, ``crc_extra`` the message's)."""
    f = bytearray(unsigned_frame)
    if f[0] != MAGIC_V2 or f[2] & IFLAG_SIGNED:
        raise ValueError("sign_frame needs an unsigned MAVLink 2 frame")
    f[2] |= IFLAG_SIGNED
    body = bytes(f[1:len(f) - CRC_LEN]) + bytes([crc_extra])
    f[-2:] = crc16(body).to_bytes(2, "little")
    f += bytes([link_id]) + timestamp.to_bytes(6, "little")
    return bytes(f + signature(secret, f))


def unsigned_copy(frame: bytes | bytearray, crc16: Callable[[bytes], int], crc_extra: int) -> bytes:
    """The frame with its signature block removed and the flag cleared (CRC recomputed): what
    goes into a telemetry log, as the signing spec asks (no signatures to attack offline)."""
    if not frame or frame[0] != MAGIC_V2 or not frame[2] & IFLAG_SIGNED:
        return bytes(frame)
    f = bytearray(frame[:-SIGNATURE_BLOCK_LEN])
    f[2] &= ~IFLAG_SIGNED & 0xFF
    body = bytes(f[1:len(f) - CRC_LEN]) + bytes([crc_extra])
    f[-2:] = crc16(body).to_bytes(2, "little")
    return bytes(f)


# --------------------------------------------------------------------------- verification

class SigningParams(Params):
    """How incoming signed frames are judged (the MAVLink spec's rules plus a future window)."""

    future_window_s: float = param(
        60.0, "s", ge=1.0, le=86400.0,
        doc="reject a signed frame whose timestamp is this far ahead of the receiver's signing clock "
            "(its wall clock, or the newest accepted timestamp if later); the ends' clocks must agree "
            "this well")
    new_stream_max_age_s: float = param(
        60.0, "s", ge=1.0, le=86400.0,
        doc="a stream (link id, system, component) not seen before is accepted only if its timestamp is "
            "at most this far behind the receiver's signing clock (the MAVLink spec's one minute)")


@dataclass
class SigningCounters:
    rx_signed_ok: int = 0
    rx_unsigned: int = 0
    rx_bad_signature: int = 0
    rx_future: int = 0
    rx_replayed: int = 0
    rx_malformed: int = 0  # datagram bytes that were not a whole frame (never parsed)

    def as_dict(self) -> dict[str, int]:
        return {k: getattr(self, k) for k in ("rx_signed_ok", "rx_unsigned", "rx_bad_signature", "rx_future",
                                              "rx_replayed", "rx_malformed")}

    @property
    def rejected(self) -> int:
        return self.rx_unsigned + self.rx_bad_signature + self.rx_future + self.rx_replayed + self.rx_malformed


class Verifier:
    """Judges incoming frames with one key; keeps the per-stream timestamps and the counters.

    Not thread-safe (one per receiving loop). ``now_ts`` is the receiver's wall clock as a
    signing timestamp (:func:`timestamp_from_unix`)."""

    def __init__(self, secret: bytes, params: SigningParams | None = None):
        if len(secret) != KEY_LEN:
            raise SigningKeyError(f"signing key must be {KEY_LEN} bytes")
        self._secret = bytes(secret)
        self.params = params or SigningParams()
        self._future = int(self.params.future_window_s * TICKS_PER_S)
        self._max_age = int(self.params.new_stream_max_age_s * TICKS_PER_S)
        self.streams: dict[tuple[int, int, int], int] = {}  # (link id, sysid, compid) -> last timestamp
        self.newest_ts = 0  # newest accepted timestamp on any stream
        self.counters = SigningCounters()

    def __repr__(self) -> str:  # never show the key
        return f"Verifier(streams={len(self.streams)}, {self.counters.as_dict()})"

    def judge(self, frame: bytes | bytearray, now_ts: int) -> str:
        """One of :data:`REASONS` for a whole frame; records the timestamp only for ``ok``."""
        if len(frame) < 3 or frame[0] != MAGIC_V2 or not frame[2] & IFLAG_SIGNED:
            return "unsigned"
        if len(frame) < HEADER_LEN_V2 + CRC_LEN + SIGNATURE_BLOCK_LEN:
            return "bad_signature"  # flagged as signed, too short to hold a signature
        if not hmac.compare_digest(signature(self._secret, frame[:-6]), bytes(frame[-6:])):
            return "bad_signature"
        # from here on the frame is authentic: its timestamp may be trusted to judge freshness
        ts = int.from_bytes(frame[-12:-6], "little")
        clock = max(now_ts, self.newest_ts)
        if ts > clock + self._future:
            return "future"
        stream = (frame[-13], frame[5], frame[6])
        last = self.streams.get(stream)
        if (last is not None and ts <= last) or (last is None and ts < clock - self._max_age):
            return "replayed"
        self.streams[stream] = ts
        if ts > self.newest_ts:
            self.newest_ts = ts
        return "ok"

    def check(self, frame: bytes | bytearray, now_ts: int) -> str:
        """:meth:`judge`, counted."""
        r = self.judge(frame, now_ts)
        if r == "ok":
            self.counters.rx_signed_ok += 1
        else:
            setattr(self.counters, f"rx_{r}", getattr(self.counters, f"rx_{r}") + 1)
        return r

    def filter_datagram(self, data: bytes | bytearray, now_ts: int) -> bytes:
        """The frames of a datagram that pass, concatenated (b"" if none); the rest is counted.
        Bytes that are not whole frames are dropped too: a parser must never resynchronise on
        something inside them."""
        frames, junk = split_frames(data)
        self.counters.rx_malformed += junk
        return b"".join(f for f in frames if self.check(f, now_ts) == "ok")


def outgoing_timestamp(previous: int, now_ts: int) -> int:
    """The next outgoing timestamp: the wall clock, but never back (strictly increasing is
    ensured by the sender adding one per frame)."""
    return max(previous, now_ts)


def pymavlink_sign_outgoing(mav: object, secret: bytes, link_id: int, now_ts: int) -> None:
    """Make a pymavlink ``MAVLink`` object sign every frame it packs (duck-typed: this module
    does not import pymavlink). Its own check of incoming frames is not used here (see
    ``docs/security.md``): a receiver verifies with :class:`Verifier` instead."""
    if not 0 <= link_id <= 255:
        raise ValueError(f"link id {link_id}: must be 0..255")
    s = mav.signing  # type: ignore[attr-defined]
    s.secret_key = bytes(secret)
    s.sign_outgoing = True
    s.link_id = link_id
    s.allow_unsigned_callback = None
    s.timestamp = outgoing_timestamp(s.timestamp, now_ts)


__all__ = ["SigningKey", "SigningKeyError", "SigningParams", "SigningCounters", "Verifier", "resolve_key",
           "parse_key_text", "key_from_passphrase", "key_file_text", "timestamp_from_unix", "split_frames",
           "frame_info", "sign_frame", "unsigned_copy", "outgoing_timestamp", "pymavlink_sign_outgoing", "ENV_KEY",
           "ENV_KEY_FILE"]
