"""atheris: datagrams into the plant's receive path (``PlantServer._receive`` → ``_handle`` →
``_on_setpoint`` / ``_on_command`` / ``_on_param_set``), in process, on a lockstep clock (so an
accepted setpoint also runs the physics and the telemetry).

A finding: an exception out of ``_receive``, an exception its catch-all turned into ``rx_bad``
(logged as "error handling"), or a change of state by a datagram of the ``invalid_only`` kind.
Inputs: raw bytes (libFuzzer's own mutations) or the structure-aware generator
(``longline.tools.fuzz.plant_datagram``) driven by the bytes.
"""

from common import AtherisDraw, F, instrument, main  # noqa: I001

import atheris
from pymavlink.dialects.v20 import common as M

from sitl_plant.params import PlantConfig
from sitl_plant.server.plant_server import Clock, PlantServer

ADDR = ("127.0.0.1", 9)  # the discard port: replies go nowhere


def log(line: str) -> None:
    if "error handling" in line:
        raise AssertionError(f"the plant's catch-all caught: {line}")


def server() -> PlantServer:
    return PlantServer(PlantConfig(), [f"udpin://127.0.0.1:{F.free_udp_port()}"], Clock.parse("lockstep"), log=log)


ANY, INVALID = server(), server()  # INVALID only ever gets what it must refuse: it stays on the ground
instrument(PlantServer._receive, PlantServer._handle, PlantServer._on_setpoint, PlantServer._on_command,
           PlantServer._on_param_set, PlantServer._param_index, M.MAVLink.parse_char, M.MAVLink.decode,
           M.MAVLink._MAVLink__parse_char_legacy)


def state(s: PlantServer):
    return s.st, s.cfg, dict(s.interval_us)


def TestOneInput(data: bytes) -> None:  # noqa: N802 - atheris' name
    fdp = atheris.FuzzedDataProvider(data)
    mode = fdp.ConsumeIntInRange(0, 2)
    if mode == 0:
        ANY._receive(ANY.links[0], ADDR, fdp.ConsumeBytes(fdp.remaining_bytes()))
    elif mode == 1:
        ANY._receive(ANY.links[0], ADDR, F.plant_datagram(AtherisDraw(fdp))[1])
    else:
        kind, datagram = F.plant_datagram(AtherisDraw(fdp), invalid_only=True)
        before = state(INVALID)
        INVALID._receive(INVALID.links[0], ADDR, datagram)
        if state(INVALID) != before:
            raise AssertionError(f"{kind} changed the plant's state: {datagram.hex()}")


if __name__ == "__main__":
    main(TestOneInput)
