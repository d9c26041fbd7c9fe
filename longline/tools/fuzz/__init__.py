"""Structure-aware MAVLink fuzzing of the plant and the companion (docs/fuzzing.md).

The core is pure: :func:`plant_datagram` and :func:`companion_datagram` turn a source of choices
(a :class:`Draw`) into one UDP datagram and a label of what it is. Messages are real messages of
the common dialect (every one of its ~210, and the ones each side handles with fields aimed at
their checks: NaN/inf, float32 extremes, the edges of the plant's ranges, targets of other
systems), encoded as MAVLink 2 or MAVLink 1, then possibly damaged: truncated, bits flipped,
CRC broken, a length that disagrees with the bytes, unknown incompatibility flags, a bogus
signature block, unknown message ids, random bytes, empty and oversized datagrams, several
frames in one datagram. ``invalid_only`` restricts the plant's datagrams to what it must refuse
or ignore without any change of state (damaged frames, frames for other systems, out-of-range
setpoints, refused commands and parameters, messages it does not act on).

The same generator serves two drivers: :class:`RandomDraw` (a seeded ``random.Random``, the
``longline fuzz`` command) and the hypothesis tests (``tests/tools/test_fuzz.py``), which implement
:class:`Draw` with ``st.data()`` so that hypothesis searches and shrinks the very same structure.

The adapters run it against real processes on loopback UDP: :func:`fuzz_plant` (a ``longline
plant`` child process; after every chunk a separate client checks that the vehicle answers, and
with ``invalid_only`` that its state is unchanged) and :func:`fuzz_companion` (a real plant
process, and a companion — link and state machine — in this process, flown by its own loop,
with the fuzz arriving on its MAVLink socket next to the plant's telemetry).

Modules: ``generators`` (the draw, field values, each side's messages), ``payloads`` (missions
and Zenoh payloads), ``framing`` (encoding, damage, junk, datagrams), ``targets`` (the plant
process and its probe), ``campaign`` (the two campaigns and their report). This package never
imports the CLI; ``longline fuzz`` (longline/cli/) drives it.
"""
# ruff: noqa: F401

from longline.tools.fuzz.campaign import FILLER, FuzzReport, _drain, _kind_group, fuzz_companion, fuzz_plant
from longline.tools.fuzz.framing import (_ENC, _split, assemble, companion_datagram, crc16, damage, decodes_to_known,
                                         encode, junk, plant_datagram)
from longline.tools.fuzz.generators import (
    ALL_CLASSES, COMMAND_PARAMS, COMPANION_HANDLED, COMPANION_ID, COMPANION_NV_NAMES, COMPANION_PARAM_NAMES,
    COMPANION_SOURCES, F32_MAX, F32_MIN_NORMAL, F32_MIN_SUBNORMAL, INF, INT_RANGES, INTERESTING_F32, INTERESTING_F64,
    NAN, PLANT_COMMANDS, PLANT_HANDLED, PLANT_MODES, PLANT_STREAMS, PX4_MODES, UNKNOWN_IDS, Draw, M, PlantParamTable,
    RandomDraw, _cls, _cmd_params, _target, companion_message, decoded_param_id, f32, field_value, harmless_message,
    param_id, plant_command, plant_message, plant_param_table, plant_setpoint, random_message, refused_command,
    refused_param_set, unit_quat)
from longline.tools.fuzz.payloads import command_payload, junk_value, load_payload, mission_variant
from longline.tools.fuzz.targets import PlantProbe, PlantProcess, _msgid, wait_for_vehicle
from longline.tools.harness import free_udp_port

__all__ = [n for n in dir() if not n.startswith("__")]


def __getattr__(name: str):  # PLANT_PARAMS, PLANT_PARAM_RANGES: from the plant's own table
    from longline.tools.fuzz import generators

    return getattr(generators, name)
