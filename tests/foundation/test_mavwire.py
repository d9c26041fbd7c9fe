"""longline.base.mavwire: the struct-packed frames are pymavlink's bytes, and the fast receive
path of the companion's link (one datagram of several frames, over real UDP) gives what
pymavlink's parser gives (docs/performance.md)."""

from __future__ import annotations

import math
import os
import socket
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from longline.base import mavwire as mw  # noqa: E402

NAN = float("nan")
COV = [NAN] + [0.0] * 20


def _samples():
    return [
        (mav.MAVLink_attitude_quaternion_message, (1234, 0.99, 0.01, -0.02, 0.1, 0.3, -0.2, 0.1, [0.0] * 4)),
        (mav.MAVLink_local_position_ned_message, (1234, 1.5, -2.25, -3.0, 0.125, 0.0, 0.0)),  # trailing zeros trimmed
        (mav.MAVLink_odometry_message, (1234000, 1, 1, 1.0, 2.0, -2.0, [NAN] * 4, 0.1, 0.2, 0.3, NAN, NAN, NAN,
                                        COV, COV, 0, 0, 100)),
        (mav.MAVLink_set_attitude_target_message, (4, 1, 1, 0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0)),
        (mav.MAVLink_attitude_message, (1234, 0.1, -0.2, 3.0, 0.01, 0.0, 0.0)),
        (mav.MAVLink_highres_imu_message, (1234000, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0.2, 0.0, 0.4, 1013.0, 0.0,
                                           1.5, 25.0, 6719, 0)),
        (mav.MAVLink_named_value_float_message, (1234, b"TENSION_N", 2.5)),
        (mav.MAVLink_named_value_float_message, (1234, b"A", 0.0)),  # a short name, the value's zeros trimmed
        (mav.MAVLink_named_value_float_message, (1234, b"\xffBAD\x00X", -1.0)),  # as pymavlink: "\ufffdBAD"
        (mav.MAVLink_statustext_message, (4, b"text before a number", 7, 1)),  # char[] between numbers
    ]


def _wire(cls, args):
    """The constructor's arguments in wire order, arrays flattened."""
    named = dict(zip(cls.fieldnames, args))
    out = []
    for name in cls.ordered_fieldnames:
        x = named[name]
        out.extend(x if isinstance(x, list) else [x])
    return out


def _same(a, b) -> bool:
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, str):
        return a == b
    return (math.isnan(a) and math.isnan(b)) or a == b


def test_frames_are_pymavlink_bytes_and_decode_alike():
    tx = mav.MAVLink(None, srcSystem=1, srcComponent=191)
    for seq, (cls, args) in enumerate(_samples()):
        tx.seq = seq
        ref = cls(*args).pack(tx)
        codec = mw.WireCodec(cls)
        mine = codec.frame(1, 191, seq, *_wire(cls, args))
        assert mine == ref, cls.msgname
        parts = mw.split(ref, {codec.id: codec.crc_extra}, {codec.id: codec.size})
        assert len(parts) == 1 and parts[0][:3] == (codec.id, 1, 191)
        light = codec.decode(parts[0][3], 1, 191)
        full = mav.MAVLink(None).parse_buffer(ref)[0]
        assert light.get_type() == full.get_type() and light.get_srcComponent() == 191
        for name in cls.fieldnames:
            assert _same(getattr(light, name), getattr(full, name)), name


def test_split_hands_everything_else_to_the_full_parser():
    codec = mw.WireCodec(mav.MAVLink_local_position_ned_message)
    extra, size = {codec.id: codec.crc_extra}, {codec.id: codec.size}
    tx = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    good = codec.frame(1, 1, 0, 10, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    other = mav.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(tx)
    bad = bytearray(good)
    bad[-1] ^= 0xFF  # CRC broken
    parts = mw.split(good + other + bytes(bad) + good[:7], extra, size)
    assert [p[0] for p in parts] == [codec.id, -1, -1, -1]
    assert parts[1][4] == other and parts[2][4] == bytes(bad) and parts[3][4] == good[:7]
    assert mw.frame_id(other, 1, 1) == 0 and mw.frame_id(other, 1, 2) == -1 and mw.frame_id(good[:7], 1, 1) == -1


def test_companion_fast_receive_over_udp():
    from companion.node.mavlink_link import MavlinkLink

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as plant:
        plant.bind(("127.0.0.1", 0))
        link = MavlinkLink(f"udpout://127.0.0.1:{plant.getsockname()[1]}")
        try:
            assert link._fast
            link.heartbeat()  # the plant learns the companion's address
            _, addr = plant.recvfrom(1024)
            ap, tracker = mav.MAVLink(None, 1, 1), mav.MAVLink(None, 1, 158)
            bundle = b"".join([
                mav.MAVLink_heartbeat_message(2, 12, 129, 6 << 16, 4, 3).pack(ap),
                mav.MAVLink_highres_imu_message(8000, *([0.0] * 13), 0).pack(ap),  # not read: dropped unparsed
                mav.MAVLink_attitude_quaternion_message(8, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3, [0.0] * 4).pack(ap),
                mav.MAVLink_local_position_ned_message(8, 1.0, 2.0, -3.0, 0.5, 0.0, 0.0).pack(ap),
                mav.MAVLink_odometry_message(8000, 1, 1, 1.0, 2.0, -2.0, [NAN] * 4, 0.1, 0.2, 0.3, NAN, NAN, NAN,
                                             COV, COV, 0, 0, 100).pack(tracker),
                mav.MAVLink_named_value_float_message(8, b"TENSION_N", 2.5).pack(tracker),
            ])
            plant.sendto(bundle, addr)
            got, t_end = [], time.monotonic() + 5.0
            while len(got) < 5 and time.monotonic() < t_end:
                got += link.poll(0.1)
            assert [m.get_type() for m in got] == ["HEARTBEAT", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED",
                                                   "ODOMETRY", "NAMED_VALUE_FLOAT"]
            assert link.view.tension_n == 2.5
            v = link.view
            assert v.armed and v.att_t_us == 8000 and v.pos_t_us == 8000 and v.load_t_us == 8000
            assert v.p_q == (1.0, -2.0, 3.0) and v.p_l == (1.0, -2.0, 2.0)  # NED -> z up
            assert link.new_load
            link.send_setpoint(8, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5)
            data, _ = plant.recvfrom(1024)
            sp = mav.MAVLink(None).parse_buffer(data)[0]
            assert sp.get_type() == "SET_ATTITUDE_TARGET" and sp.time_boot_ms == 8 and sp.thrust == 0.5
        finally:
            link.close()
