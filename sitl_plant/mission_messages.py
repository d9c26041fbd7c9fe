"""The MAVLink mission protocol's messages as small typed tuples (fields named as pymavlink's),
the constants of the protocol, and :func:`incoming`, which builds the typed tuple of a received
message. The vehicle-side state machine that answers them is ``sitl_plant.mission_store``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

MISSION, FENCE, RALLY, ALL = 0, 1, 2, 255
TYPES = (MISSION, FENCE, RALLY)
ACCEPTED, ERROR, UNSUPPORTED, NO_SPACE, INVALID_SEQUENCE, DENIED, CANCELLED = 0, 1, 3, 4, 13, 14, 15
SEV_WARNING, SEV_INFO = 4, 6
MISSION_STATE_NO_MISSION, MISSION_STATE_NOT_STARTED = 1, 2

Partner = tuple[int, int]


# --- incoming (fields named as pymavlink's, plus the sender) --------------------------------
class MissionCount(NamedTuple):
    src_system: int
    src_component: int
    target_system: int
    target_component: int
    count: int
    mission_type: int = MISSION


class MissionItemInt(NamedTuple):
    src_system: int
    src_component: int
    target_system: int
    target_component: int
    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MISSION


class MissionRequestList(NamedTuple):
    src_system: int
    src_component: int
    target_system: int
    target_component: int
    mission_type: int = MISSION


class MissionRequestInt(NamedTuple):
    src_system: int
    src_component: int
    target_system: int
    target_component: int
    seq: int
    mission_type: int = MISSION


class MissionAckIn(NamedTuple):
    src_system: int
    src_component: int
    target_system: int
    target_component: int
    type: int
    mission_type: int = MISSION


class MissionClearAll(NamedTuple):
    src_system: int
    src_component: int
    target_system: int
    target_component: int
    mission_type: int = MISSION


class MissionSetCurrent(NamedTuple):
    src_system: int
    src_component: int
    target_system: int
    target_component: int
    seq: int


# --- outgoing ------------------------------------------------------------------------------
class OutCount(NamedTuple):
    target_system: int
    target_component: int
    count: int
    mission_type: int
    opaque_id: int
    NAME = "MISSION_COUNT"


class OutRequestInt(NamedTuple):
    target_system: int
    target_component: int
    seq: int
    mission_type: int
    NAME = "MISSION_REQUEST_INT"


class OutItemInt(NamedTuple):
    target_system: int
    target_component: int
    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int
    NAME = "MISSION_ITEM_INT"


class OutAck(NamedTuple):
    target_system: int
    target_component: int
    type: int
    mission_type: int
    opaque_id: int
    NAME = "MISSION_ACK"


class OutCurrent(NamedTuple):
    seq: int
    total: int
    mission_state: int
    mission_mode: int
    mission_id: int
    NAME = "MISSION_CURRENT"


class OutReached(NamedTuple):
    seq: int
    NAME = "MISSION_ITEM_REACHED"


class OutStatusText(NamedTuple):
    severity: int
    text: str
    NAME = "STATUSTEXT"


Out = OutCount | OutRequestInt | OutItemInt | OutAck | OutCurrent | OutReached | OutStatusText

_INCOMING: dict[str, type] = {
    "MISSION_COUNT": MissionCount, "MISSION_ITEM_INT": MissionItemInt, "MISSION_ITEM": MissionItemInt,
    "MISSION_REQUEST_LIST": MissionRequestList, "MISSION_REQUEST_INT": MissionRequestInt,
    "MISSION_REQUEST": MissionRequestInt, "MISSION_ACK": MissionAckIn, "MISSION_CLEAR_ALL": MissionClearAll,
    "MISSION_SET_CURRENT": MissionSetCurrent}
#: the names of the messages :func:`incoming` takes
INCOMING_NAMES = frozenset(_INCOMING)
_GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
_LOCAL_FRAMES = frozenset({1, 4, 7, 8, 9, 20, 21})


def incoming(name: str, fields: Mapping[str, Any], src_system: int, src_component: int) -> Any | None:
    """The typed tuple of a received mission message (``fields`` as pymavlink's ``to_dict()``),
    or None if it is not a mission message or lacks a field. The deprecated float MISSION_ITEM
    is converted to MISSION_ITEM_INT's encoding (degrees × 1e7 in global frames, metres × 1e4 in
    local ones) and MISSION_REQUEST is answered like MISSION_REQUEST_INT, as the spec says."""
    cls = _INCOMING.get(name)
    if cls is None:
        return None
    vals = {"src_system": src_system, "src_component": src_component}
    for f in cls._fields[2:]:
        if f in fields:
            vals[f] = fields[f]
        elif f not in cls._field_defaults:
            return None
    if name == "MISSION_ITEM":
        scale = 1e7 if vals["frame"] in _GLOBAL_FRAMES else 1e4 if vals["frame"] in _LOCAL_FRAMES else 1.0
        try:
            vals["x"], vals["y"] = (round(float(vals[k]) * scale) for k in ("x", "y"))
        except (TypeError, ValueError, OverflowError):
            vals["x"] = vals["y"] = 0x7FFFFFFF + 1  # out of range: refused by the item check
    return cls(**vals)
