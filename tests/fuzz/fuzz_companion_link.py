"""atheris: bytes into the companion's MAVLink link — pymavlink's parser and ``post_message``
(what ``recv_match`` runs), then ``MavlinkLink._digest`` — in process.

A finding: an exception, or a vehicle view that holds what the core must never see (a
non-finite number, a quaternion that is not unit, a non-finite parameter).
"""

from common import AtherisDraw, F, instrument, main  # noqa: I001

import math

import atheris
from pymavlink.dialects.v20 import common as M

from companion.node.mavlink_link import MavlinkLink

LINK = MavlinkLink(f"udpin://127.0.0.1:{F.free_udp_port()}")
instrument(MavlinkLink._digest, MavlinkLink._acceptable, MavlinkLink._payload_report, M.MAVLink.parse_char,
           M.MAVLink.decode)


def check_view(v) -> None:
    for name in ("quat", "w_body", "p_q", "v_q", "p_l", "v_l", "origin"):
        x = getattr(v, name)
        if x is not None and not all(isinstance(c, float) and math.isfinite(c) for c in x):
            raise AssertionError(f"view.{name} = {x}")
    if v.quat is not None and abs(math.sqrt(sum(c * c for c in v.quat)) - 1.0) > 2e-6:
        raise AssertionError(f"view.quat = {v.quat} is not unit")
    for k, x in v.params.items():
        if not math.isfinite(x):
            raise AssertionError(f"view.params[{k!r}] = {x}")


def TestOneInput(data: bytes) -> None:  # noqa: N802
    fdp = atheris.FuzzedDataProvider(data)
    datagram = fdp.ConsumeBytes(fdp.remaining_bytes()) if fdp.ConsumeBool() else \
        F.companion_datagram(AtherisDraw(fdp))[1]
    mav = LINK.conn.mav
    for msg in mav.parse_buffer(datagram) or []:
        LINK.conn.post_message(msg)
        LINK._digest(msg)
    mav.buf, mav.buf_index, mav.expected_length = bytearray(), 0, M.HEADER_LEN_V1 + 2  # one datagram each
    check_view(LINK.view)


if __name__ == "__main__":
    main(TestOneInput)
