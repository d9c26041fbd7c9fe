"""atheris: mission files into ``mission.schema.load_mission`` (read, YAML/JSON, validation).

A finding: any exception other than ``MissionError``. Inputs: raw bytes as a ``.yaml`` or
``.json`` file, or a variant of an example mission (``longline.tools.fuzz.mission_variant``) written as
JSON or YAML.
"""

from common import AtherisDraw, F, main  # noqa: I001

import json
import tempfile
from pathlib import Path

import atheris
import yaml

from mission import schema
from mission.examples import EXAMPLES

BASES = [yaml.safe_load(p.read_text()) for p in sorted(EXAMPLES.glob("*.yaml"))]
DIR = Path(tempfile.mkdtemp(prefix="fuzz-mission-"))
atheris.instrument_func(schema.read_mapping)
atheris.instrument_func(schema.parse_text)
atheris.instrument_func(schema.parse_mission)
atheris.instrument_func(schema._mapping)


def TestOneInput(data: bytes) -> None:  # noqa: N802
    fdp = atheris.FuzzedDataProvider(data)
    suffix = fdp.PickValueInList([".yaml", ".json", ".yml"])
    if fdp.ConsumeBool():
        body = fdp.ConsumeBytes(fdp.remaining_bytes())
    else:
        d = AtherisDraw(fdp)
        doc = F.mission_variant(d, d.pick(BASES))
        body = (json.dumps(doc) if suffix == ".json" else yaml.safe_dump(doc)).encode()
    path = DIR / f"m{suffix}"
    path.write_bytes(body)
    try:
        schema.load_mission(path)
    except schema.MissionError:
        pass


if __name__ == "__main__":
    main(TestOneInput)
