"""atheris: Zenoh payloads into the companion's parsers (``companion.node.bus``): ``parse_command``
(only ``ValueError``), ``parse_mission_payload`` (only ``MissionError``) and
``parse_load_sample`` (only ``ValueError``; what it returns is finite).

Inputs: raw bytes, or the generator's payloads (``longline.tools.fuzz.command_payload``,
``load_payload``, a mission variant as JSON/YAML).
"""

from common import AtherisDraw, F, main  # noqa: I001

import json
import math

import atheris
import yaml

from companion.node import bus
from mission.examples import EXAMPLES
from mission.schema import MissionError

BASE = yaml.safe_load((EXAMPLES / "paper-mass.yaml").read_text())
for f in (bus.parse_command, bus.parse_mission_payload, bus.parse_load_sample, bus._json, bus._finite):
    atheris.instrument_func(f)


def TestOneInput(data: bytes) -> None:  # noqa: N802
    fdp = atheris.FuzzedDataProvider(data)
    which = fdp.ConsumeIntInRange(0, 2)
    if fdp.ConsumeBool():
        payload = fdp.ConsumeBytes(fdp.remaining_bytes())
    else:
        d = AtherisDraw(fdp)
        if which == 0:
            payload = F.command_payload(d)
        elif which == 1:
            doc = F.mission_variant(d, BASE)
            payload = (json.dumps(doc) if d.chance(0.5) else yaml.safe_dump(doc)).encode()
        else:
            payload = F.load_payload(d)
    if which == 0:
        try:
            cmd, args = bus.parse_command(payload)
        except ValueError:
            return
        assert isinstance(cmd, str) and set(args) <= {"amount_kg"}
    elif which == 1:
        try:
            bus.parse_mission_payload(payload)
        except MissionError:
            pass
    else:
        try:
            t_us, p, v = bus.parse_load_sample(payload)
        except ValueError:
            return
        assert isinstance(t_us, int) and t_us >= 0 and len(p) == len(v) == 3
        assert all(isinstance(x, float) and math.isfinite(x) for x in (*p, *v))


if __name__ == "__main__":
    main(TestOneInput)
