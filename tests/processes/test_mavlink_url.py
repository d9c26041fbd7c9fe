"""``--mavlink`` URLs in the forms the field writes them (companion.node.mavlink_link.pymavlink_device)."""

from __future__ import annotations

import pytest

from companion.node.mavlink_link import LinkUrlError, pymavlink_device


@pytest.mark.parametrize("url, device, kw", [
    ("tcp:127.0.0.1:5760", "tcp:127.0.0.1:5760", {}),            # pymavlink / MAVProxy (ArduPilot SITL)
    ("tcp://127.0.0.1:5760", "tcp:127.0.0.1:5760", {}),          # MAVSDK (deprecated alias of tcpout)
    ("tcpout://127.0.0.1:5760", "tcp:127.0.0.1:5760", {}),
    ("tcpin://0.0.0.0:5760", "tcpin:0.0.0.0:5760", {}),
    ("udp://:14540", "udpin:0.0.0.0:14540", {}),                 # MAVSDK: listen on all interfaces
    ("udp://127.0.0.1:14540", "udpin:127.0.0.1:14540", {}),
    ("udpin://127.0.0.1:14540", "udpin:127.0.0.1:14540", {}),
    ("udpin://:14540", "udpin:0.0.0.0:14540", {}),
    ("udpout://127.0.0.1:14540", "udpout:127.0.0.1:14540", {}),
    ("udpin:0.0.0.0:14550", "udpin:0.0.0.0:14550", {}),          # pymavlink's own forms
    ("udp:127.0.0.1:14550", "udpin:127.0.0.1:14550", {}),
    ("udpout:localhost:14550", "udpout:localhost:14550", {}),
    ("  tcp:localhost:5760 ", "tcp:localhost:5760", {}),
    ("serial:///dev/ttyUSB0:57600", "/dev/ttyUSB0", {"baud": 57600}),
    ("serial:/dev/ttyACM0:115200", "/dev/ttyACM0", {"baud": 115200}),
])
def test_accepted_forms(url, device, kw):
    assert pymavlink_device(url) == (device, kw)


@pytest.mark.parametrize("url, words", [
    ("tcp:127.0.0.1", "no port"),
    ("tcp://:5760", "needs a host"),
    ("udpout://:14540", "needs a host"),
    ("udp://:x", "not a number"),
    ("tcp:127.0.0.1:0", "not a number in 1..65535"),
    ("tcp:127.0.0.1:70000", "not a number in 1..65535"),
    ("tcp:a:b:1", "not a host name"),
    ("http://127.0.0.1:80", "unknown form"),
    ("127.0.0.1:5760", "unknown form"),
    ("", "unknown form"),
    ("serial:///dev/ttyUSB0", "serial:///dev/DEVICE:BAUD"),
    ("serial:///dev/ttyUSB0:fast", "serial:///dev/DEVICE:BAUD"),
])
def test_bad_forms_are_refused_with_the_reason(url, words):
    with pytest.raises(LinkUrlError) as e:
        pymavlink_device(url)
    msg = str(e.value)
    assert words in msg and repr(url.strip()) in msg or words in msg, msg
    if "unknown form" in msg:
        assert "tcp:HOST:PORT" in msg and "udp://[HOST]:PORT" in msg  # the forms, named


def test_cli_refuses_a_bad_url_with_exit_2():
    from longline.tools.harness import run_longline

    res = run_longline("companion", "--mavlink", "tcp://:5760", "--no-zenoh", timeout=60)
    assert res.returncode == 2, res
    assert "needs a host" in res.stderr
