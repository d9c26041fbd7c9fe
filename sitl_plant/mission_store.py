"""The vehicle side of the MAVLink mission protocol, as a pure state machine (like PX4's
``mavlink_mission.cpp``, without its sockets and clocks).

    handle(state, t_us, msg) -> (state, [outgoing])     one received message
    tick(state, t_us)        -> (state, [outgoing])     retransmissions and timeouts

``t_us`` is injected (integer µs of a monotonic clock: the protocol's timeouts are about the
link, so the server passes wall-clock time, not simulated time). Messages are small typed
tuples whose fields are pymavlink's field names: a server builds the incoming ones with
:func:`incoming` (from ``msg.to_dict()``) and sends an outgoing ``m`` as
``getattr(mavlink, f"MAVLink_{m.NAME.lower()}_message")(**fields)``, dropping fields its
dialect lacks (``opaque_id``, ``mission_id`` are newer extensions). Outgoing tuples with
``target_system`` go to that partner; MISSION_CURRENT, MISSION_ITEM_REACHED and STATUSTEXT are
broadcasts.

Which items are accepted is not decided here: ``StoreConfig.check_item`` / ``check_mission``
are given by the server (``mission.items.check_item`` / ``check_mission``: one copy of the
rules, and this floor-1 module imports nothing above it). Without them only the protocol is
checked. Operations and error codes: docs/mission-protocol.md. An upload is atomic: the new
items replace the stored ones only after the last item is accepted; any error, cancellation,
timeout or new transaction leaves the stored mission as it was.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from longline.base.params import Params, param
# the protocol's messages and constants (sitl_plant.mission_messages), re-exported: this module's API
from sitl_plant.mission_messages import (  # noqa: F401
    MISSION, FENCE, RALLY, ALL, TYPES, ACCEPTED, ERROR, UNSUPPORTED, NO_SPACE, INVALID_SEQUENCE, DENIED,
    CANCELLED, SEV_WARNING, SEV_INFO, MISSION_STATE_NO_MISSION, MISSION_STATE_NOT_STARTED, Partner,
    MissionCount, MissionItemInt, MissionRequestList, MissionRequestInt, MissionAckIn, MissionClearAll,
    MissionSetCurrent, OutCount, OutRequestInt, OutItemInt, OutAck, OutCurrent, OutReached,
    OutStatusText, Out, incoming)


# --- configuration and state ---------------------------------------------------------------
class StoreParams(Params):
    """The protocol's limits and timers (mavlink.io/en/services/mission: item timeout 250 ms,
    default 1500 ms, 5 retries)."""

    max_items: int = param(1000, "-", ge=1, le=65535, doc="a larger MISSION_COUNT is answered NO_SPACE")
    item_timeout_s: float = param(0.25, "s", gt=0.0, le=60.0, doc="re-request a missing item after this")
    retries: int = param(5, "-", ge=0, le=100, doc="re-requests before an upload is abandoned")
    download_timeout_s: float = param(1.5 * 6, "s", gt=0.0, le=600.0,
                                      doc="a download with no request for this long ends (the GCS retries itself)")
    ack_memory_s: float = param(5.0, "s", ge=0.0, le=600.0,
                                doc="a repeated last item this soon after the final ACK gets that ACK again")


CheckItem = Callable[[Any, int], Any]  # (item, mission_type) -> None | refusal(.seq, .result, .reason)
CheckMission = Callable[[tuple, int], Any]


@dataclass(frozen=True, slots=True)
class StoreConfig:
    params: StoreParams = field(default_factory=StoreParams)
    check_item: CheckItem | None = None
    check_mission: CheckMission | None = None
    system_id: int = 1
    component_id: int = 1


@dataclass(frozen=True, slots=True)
class Upload:
    partner: Partner
    mission_type: int
    count: int
    items: tuple  # received so far, in order
    deadline_us: int
    retries_left: int


@dataclass(frozen=True, slots=True)
class Download:
    partner: Partner
    mission_type: int
    items: tuple  # a snapshot: what was stored when the list was requested
    deadline_us: int


@dataclass(frozen=True, slots=True)
class LastAck:
    partner: Partner
    mission_type: int
    last_seq: int
    result: int
    until_us: int


@dataclass(frozen=True, slots=True)
class StoreState:
    cfg: StoreConfig
    stored: tuple[tuple, tuple, tuple] = ((), (), ())  # by mission type: tuples of OutItemInt-like items
    opaque_ids: tuple[int, int, int] = (0, 0, 0)
    current_seq: int = 0
    reached_seq: int = -1
    locked: bool = False  # while the vehicle flies the mission: uploads and clears are DENIED
    txn: Upload | Download | None = None
    last_ack: LastAck | None = None
    uploads: int = 0  # accepted uploads (a counter for opaque ids and stats)


def new_store(cfg: StoreConfig | None = None) -> StoreState:
    return StoreState(cfg or StoreConfig())


def items(state: StoreState, mission_type: int = MISSION) -> tuple:
    """The stored items of a type (each with MISSION_ITEM_INT's field names)."""
    return state.stored[mission_type]


# --- helpers -------------------------------------------------------------------------------
def _ack(p: Partner, result: int, mtype: int, opaque: int = 0) -> OutAck:
    return OutAck(p[0], p[1], result, mtype if mtype in TYPES else MISSION, opaque)


def _text(text: str, sev: int = SEV_WARNING) -> OutStatusText:
    return OutStatusText(sev, text[:50])


def _stored_item(m: MissionItemInt) -> OutItemInt:
    return OutItemInt(0, 0, m.seq, m.frame, m.command, 0, m.autocontinue, m.param1, m.param2,
                      m.param3, m.param4, m.x, m.y, m.z, m.mission_type)


def _with(stored: tuple, mtype: int, new: tuple) -> tuple:
    return tuple(new if i == mtype else s for i, s in enumerate(stored))


def current_message(state: StoreState) -> OutCurrent:
    n = len(state.stored[MISSION])
    return OutCurrent(state.current_seq if n else 0, n,
                      MISSION_STATE_NOT_STARTED if n else MISSION_STATE_NO_MISSION, 0, state.opaque_ids[MISSION])


def _for_us(state: StoreState, m: Any) -> bool:
    c = state.cfg
    return m.target_system in (0, c.system_id) and m.target_component in (0, c.component_id)


def _valid_ints(m: Any) -> bool:
    return all(isinstance(v, int) and not isinstance(v, bool) for v in (m.src_system, m.src_component))


# --- operations ----------------------------------------------------------------------------
def handle(state: StoreState, t_us: int, msg: Any) -> tuple[StoreState, list[Out]]:
    """One received message. Never raises; a message that is not for this vehicle, or not a
    mission message, changes nothing."""
    try:
        if not _valid_ints(msg) or not _for_us(state, msg):
            return state, []
        fn = _HANDLERS.get(type(msg))
        return fn(state, t_us, msg) if fn else (state, [])
    except Exception as err:  # noqa: BLE001 - a malformed field must not take the vehicle down
        p = (msg.src_system, msg.src_component) if _valid_ints(msg) else (0, 0)
        return replace(state, txn=None), [_ack(p, ERROR, MISSION), _text(f"mission: bad message ({type(err).__name__})")]


def _busy_other(state: StoreState, p: Partner) -> bool:
    return state.txn is not None and state.txn.partner != p


def _on_count(s: StoreState, t: int, m: MissionCount):
    p, mt, n = (m.src_system, m.src_component), m.mission_type, m.count
    if mt not in TYPES:
        return s, [_ack(p, UNSUPPORTED, mt), _text(f"mission type {mt} not supported")]
    if _busy_other(s, p):
        return s, [_ack(p, DENIED, mt), _text("mission: busy with another transfer")]
    if s.locked and mt == MISSION:
        return s, [_ack(p, DENIED, mt), _text("mission: flying it, upload refused")]
    if not isinstance(n, int) or n < 0:
        return replace(s, txn=None), [_ack(p, ERROR, mt)]
    if n > s.cfg.params.max_items:
        return replace(s, txn=None), [_ack(p, NO_SPACE, mt),
                                      _text(f"mission: {n} items, at most {s.cfg.params.max_items}")]
    tx = s.txn
    if isinstance(tx, Upload) and tx.partner == p and tx.mission_type == mt and tx.count == n and not tx.items:
        # the partner repeats its count (our first request was lost): ask again, do not restart
        return replace(s, txn=replace(tx, deadline_us=t + _item_us(s))), [OutRequestInt(p[0], p[1], 0, mt)]
    if n == 0:  # an empty upload clears (spec)
        return _clear(s, t, p, mt)
    up = Upload(p, mt, n, (), t + _item_us(s), s.cfg.params.retries)
    return replace(s, txn=up), [OutRequestInt(p[0], p[1], 0, mt)]


def _item_us(s: StoreState) -> int:
    return int(s.cfg.params.item_timeout_s * 1e6)


def _on_item(s: StoreState, t: int, m: MissionItemInt):
    p, mt = (m.src_system, m.src_component), m.mission_type
    tx = s.txn
    if not isinstance(tx, Upload) or tx.partner != p:
        la = s.last_ack
        if (tx is None and la is not None and la.partner == p and la.mission_type == mt
                and m.seq == la.last_seq and t <= la.until_us):
            return s, [_ack(p, la.result, mt, s.opaque_ids[mt] if la.result == ACCEPTED else 0)]
        if tx is not None:
            return s, [_ack(p, DENIED, mt)]
        return s, [_ack(p, ERROR, mt), _text("mission: no upload in progress")]
    if mt != tx.mission_type or not isinstance(m.seq, int):
        return s, [OutRequestInt(p[0], p[1], len(tx.items), tx.mission_type)]
    nxt = len(tx.items)
    if m.seq >= tx.count or m.seq < 0:
        return replace(s, txn=None), [_ack(p, INVALID_SEQUENCE, mt),
                                      _text(f"mission: item {m.seq} beyond count {tx.count}")]
    if m.seq < nxt:  # a duplicate: the request for the next one is already out
        return s, []
    if m.seq > nxt:  # a gap: drop it, ask for the one expected (spec: recoverable)
        return replace(s, txn=replace(tx, deadline_us=t + _item_us(s))), [OutRequestInt(p[0], p[1], nxt, mt)]
    chk = s.cfg.check_item
    r = chk(m, mt) if chk else None
    if r is not None:
        return _fail(s, t, p, mt, m.seq, r.result, str(r))
    got = tx.items + (_stored_item(m),)
    if len(got) < tx.count:
        up = replace(tx, items=got, deadline_us=t + _item_us(s), retries_left=s.cfg.params.retries)
        return replace(s, txn=up), [OutRequestInt(p[0], p[1], len(got), mt)]
    chm = s.cfg.check_mission
    r = chm(got, mt) if chm else None
    if r is not None:
        return _fail(s, t, p, mt, m.seq, r.result, str(r))
    n_up = s.uploads + 1
    opaque = ((n_up * 2654435761) ^ (mt << 28) ^ len(got)) & 0xFFFFFFFF or 1
    ids = tuple(opaque if i == mt else o for i, o in enumerate(s.opaque_ids))
    s2 = replace(s, stored=_with(s.stored, mt, got), opaque_ids=ids, txn=None, uploads=n_up,
                 last_ack=LastAck(p, mt, m.seq, ACCEPTED, t + int(s.cfg.params.ack_memory_s * 1e6)))
    out: list[Out] = [_ack(p, ACCEPTED, mt, opaque)]
    if mt == MISSION:
        s2 = replace(s2, current_seq=0, reached_seq=-1)
        out.append(current_message(s2))
    return s2, out


def _fail(s: StoreState, t: int, p: Partner, mt: int, seq: int, result: int, why: str):
    la = LastAck(p, mt, seq, result, t + int(s.cfg.params.ack_memory_s * 1e6))
    return replace(s, txn=None, last_ack=la), [_ack(p, result, mt), _text(why)]


def _on_request_list(s: StoreState, t: int, m: MissionRequestList):
    p, mt = (m.src_system, m.src_component), m.mission_type
    if mt not in TYPES:
        return s, [_ack(p, UNSUPPORTED, mt)]
    if _busy_other(s, p):
        return s, [_ack(p, DENIED, mt), _text("mission: busy with another transfer")]
    snap = s.stored[mt]
    out = [OutCount(p[0], p[1], len(snap), mt, s.opaque_ids[mt])]
    if not snap:  # nothing to request: done
        return replace(s, txn=None), out
    return replace(s, txn=Download(p, mt, snap, t + int(s.cfg.params.download_timeout_s * 1e6))), out


def _on_request(s: StoreState, t: int, m: MissionRequestInt):
    p, mt, seq = (m.src_system, m.src_component), m.mission_type, m.seq
    tx = s.txn
    if isinstance(tx, Upload):
        return s, [_ack(p, DENIED, mt)] if tx.partner != p else []
    if isinstance(tx, Download) and tx.partner == p and tx.mission_type == mt:
        snap, s2 = tx.items, replace(s, txn=replace(tx, deadline_us=t + int(s.cfg.params.download_timeout_s * 1e6)))
    elif isinstance(tx, Download) and tx.partner != p:
        return s, [_ack(p, DENIED, mt)]
    elif mt in TYPES:  # idle: a read of the stored items (e.g. a repeated request after the ACK)
        snap, s2 = s.stored[mt], s
    else:
        return s, [_ack(p, UNSUPPORTED, mt)]
    if not isinstance(seq, int) or not 0 <= seq < len(snap):
        return replace(s, txn=None), [_ack(p, INVALID_SEQUENCE, mt),
                                      _text(f"mission: no item {seq} (count {len(snap)})")]
    it = snap[seq]
    cur = int(mt == MISSION and seq == s.current_seq)
    return s2, [it._replace(target_system=p[0], target_component=p[1], current=cur)]


def _on_ack(s: StoreState, t: int, m: MissionAckIn):
    p = (m.src_system, m.src_component)
    tx = s.txn
    if tx is not None and tx.partner == p:  # end of a download, or the partner cancels an upload
        return replace(s, txn=None), []
    return s, []


def _clear(s: StoreState, t: int, p: Partner, mt: int):
    kinds = TYPES if mt == ALL else (mt,)
    if s.locked and MISSION in kinds:
        return s, [_ack(p, DENIED, mt), _text("mission: flying it, clear refused")]
    stored, ids = s.stored, s.opaque_ids
    for k in kinds:
        stored = _with(stored, k, ())
        ids = tuple(0 if i == k else o for i, o in enumerate(ids))
    s2 = replace(s, stored=stored, opaque_ids=ids, txn=None)
    out: list[Out] = [_ack(p, ACCEPTED, mt)]
    if MISSION in kinds:
        s2 = replace(s2, current_seq=0, reached_seq=-1)
        out.append(current_message(s2))
    return s2, out


def _on_clear(s: StoreState, t: int, m: MissionClearAll):
    p, mt = (m.src_system, m.src_component), m.mission_type
    if mt not in TYPES and mt != ALL:
        return s, [_ack(p, UNSUPPORTED, mt)]
    if _busy_other(s, p):
        return s, [_ack(p, DENIED, mt), _text("mission: busy with another transfer")]
    return _clear(s, t, p, mt)


def _on_set_current(s: StoreState, t: int, m: MissionSetCurrent):
    s2, out, _ = set_current(s, m.seq)
    return s2, out


def set_current(state: StoreState, seq: Any) -> tuple[StoreState, list[Out], bool]:
    """MISSION_SET_CURRENT or MAV_CMD_DO_SET_MISSION_CURRENT: broadcast MISSION_CURRENT on
    success, a STATUSTEXT on failure (the spec's answers)."""
    n = len(state.stored[MISSION])
    if not isinstance(seq, int) or isinstance(seq, bool) or not 0 <= seq < n:
        return state, [_text(f"mission: cannot set current item {seq} (count {n})")], False
    s2 = replace(state, current_seq=seq)
    return s2, [current_message(s2)], True


def mark_reached(state: StoreState, seq: int) -> tuple[StoreState, list[Out]]:
    """The vehicle reached item ``seq``: MISSION_ITEM_REACHED, and the next item becomes current."""
    n = len(state.stored[MISSION])
    if not 0 <= seq < n:
        return state, []
    s2 = replace(state, reached_seq=seq, current_seq=min(seq + 1, n - 1))
    return s2, [OutReached(seq), current_message(s2)]


def lock(state: StoreState, locked: bool) -> StoreState:
    """While locked (the vehicle flies the mission) uploads and clears of the mission are DENIED."""
    return replace(state, locked=bool(locked))


def tick(state: StoreState, t_us: int) -> tuple[StoreState, list[Out]]:
    """Retransmit a request whose item is late; abandon an upload after the retries (the stored
    mission unchanged) and a download nobody pursues."""
    tx = state.txn
    if tx is None or t_us < tx.deadline_us:
        return state, []
    p = tx.partner
    if isinstance(tx, Download):
        return replace(state, txn=None), []
    nxt = len(tx.items)
    if tx.retries_left > 0:
        up = replace(tx, deadline_us=t_us + _item_us(state), retries_left=tx.retries_left - 1)
        return replace(state, txn=up), [OutRequestInt(p[0], p[1], nxt, tx.mission_type)]
    return replace(state, txn=None), [_ack(p, CANCELLED, tx.mission_type),
                                      _text(f"mission: upload abandoned at item {nxt}/{tx.count}")]


_HANDLERS: dict[type, Callable] = {
    MissionCount: _on_count, MissionItemInt: _on_item, MissionRequestList: _on_request_list,
    MissionRequestInt: _on_request, MissionAckIn: _on_ack, MissionClearAll: _on_clear,
    MissionSetCurrent: _on_set_current}


def consistent(state: StoreState) -> bool:
    """Invariant (for tests): every stored list is complete (seq 0..n-1) and the current item
    is inside it."""
    for mt in TYPES:
        if [getattr(i, "seq", None) for i in state.stored[mt]] != list(range(len(state.stored[mt]))):
            return False
    n = len(state.stored[MISSION])
    return (n == 0 and state.current_seq == 0) or 0 <= state.current_seq < n

