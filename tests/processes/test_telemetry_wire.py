"""``sitl_plant.server.telemetry``: the messages the plant packs by ``struct`` (``CODECS``,
``NAMED_VALUE``) are, byte for byte, pymavlink's packing of what ``make`` / ``named_values``
build, for any reading (docs/performance.md)."""

from __future__ import annotations

import dataclasses
import os
import random

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from longline.tools.harness import free_udp_port  # noqa: E402
from sitl_plant.params import PlantConfig  # noqa: E402
from sitl_plant.realistic import SensorReading  # noqa: E402
from sitl_plant.server import telemetry as tm  # noqa: E402
from sitl_plant.server.plant_server import Clock, PlantServer  # noqa: E402


def _readings(n: int):
    rnd = random.Random(7)
    vec = lambda s: tuple(rnd.uniform(-s, s) for _ in range(3))  # noqa: E731
    for k in range(n):
        q = (rnd.uniform(-1, 1), rnd.uniform(-1, 1), rnd.uniform(-1, 1), rnd.uniform(-1, 1))
        nq = sum(x * x for x in q) ** 0.5
        yield k, SensorReading(vec(50.0), vec(5.0), tuple(x / nq for x in q), vec(3.0), vec(20.0), vec(50.0),
                               vec(5.0), rnd.uniform(0.0, 5.0) if k % 4 else 0.0)


def test_struct_packed_telemetry_is_pymavlink_bytes():
    srv = PlantServer(PlantConfig(), [f"udpin://127.0.0.1:{free_udp_port()}"], Clock.parse("lockstep"), log=lambda s: None)
    try:
        enc = {c: mav.MAVLink(None, srcSystem=tm.SYSID, srcComponent=c) for c in (tm.AUTOPILOT_COMP, tm.LOAD_COMP)}
        assert set(tm.CODECS) >= {mav.MAVLINK_MSG_ID_ATTITUDE, mav.MAVLINK_MSG_ID_HIGHRES_IMU, *tm.LOCKSTEP_BUNDLE}
        for k, rd in _readings(40):
            st = dataclasses.replace(srv.st, t_us=123_456_789 + 4000 * k, m_l=0.01 * k, released_kg=0.001 * k)
            for mid, codec in tm.CODECS.items():
                comp, msg = tm.make(mid, st, rd, srv.cfg, srv.start_unix_us)
                comp2, values = tm.wire_values(mid, st, rd)
                enc[comp].seq = k
                assert comp2 == comp and codec.frame(tm.SYSID, comp, k, *values) == msg.pack(enc[comp]), \
                    (codec.name, k)
            for name, val in tm.named_values(st, rd):
                enc[tm.LOAD_COMP].seq = k
                ref = mav.MAVLink_named_value_float_message(st.t_us // 1000, name, val).pack(enc[tm.LOAD_COMP])
                assert tm.NAMED_VALUE.frame(tm.SYSID, tm.LOAD_COMP, k, st.t_us // 1000, val, name) == ref, name
    finally:
        srv.close()
