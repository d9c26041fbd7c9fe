"""The plant's mission store on the wire: MAVLink mission messages <-> the pure store
(``sitl_plant.mission_store``), with longline's item rules (``mission.items.check_item`` /
``check_mission``: the one copy of what is accepted). docs/mission-protocol.md.

A thin adapter: it converts a received pymavlink message into the store's typed tuple, passes
it with the wall clock (the protocol's timeouts are about the link, never simulated time),
and encodes what the store answers. Answers addressed to a partner (``target_system``) go back
to the address the request came from; MISSION_CURRENT, MISSION_ITEM_REACHED and STATUSTEXT go
to every peer. Fields the dialect lacks (pymavlink 2.4.50: ``opaque_id``, ``mission_id``) are
dropped. MISSION_CURRENT is also broadcast once a wall second, as PX4 streams it.

The server owns one ``Missions``: ``handle(msg, dest)`` in its receive path (True: it was a
mission message), ``tick()`` from its housekeeping, ``lock(armed)`` while the vehicle flies (the
mission cannot be replaced or cleared under it), ``set_current`` / ``mark_reached`` for
MAV_CMD_DO_SET_MISSION_CURRENT and progress reports.
"""

from __future__ import annotations

import os
import time
from typing import Any, Callable

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from mission import items as mi  # noqa: E402
from sitl_plant import mission_store as ms  # noqa: E402
from sitl_plant.mission_messages import INCOMING_NAMES  # noqa: E402

CURRENT_PERIOD_S = 1.0  # MISSION_CURRENT broadcast period (PX4 streams it at 1 Hz or faster)
NAMES = INCOMING_NAMES  # the mission messages this adapter takes

Send = Callable[[Any, Any], None]  # (pymavlink message, destination or None: every peer)


def encode(out: Any) -> Any:
    """The pymavlink message of one outgoing store tuple; fields this dialect lacks are
    dropped, fields the tuple lacks are 0."""
    cls = getattr(mavlink, f"MAVLink_{out.NAME.lower()}_message")
    vals = out._asdict()
    if out.NAME == "STATUSTEXT":
        return cls(vals["severity"], vals["text"][:50].encode("utf-8", "replace")[:50])
    return cls(*(vals.get(f, 0) for f in cls.fieldnames))


class Missions:
    """The mission store of one vehicle and its wire adapter."""

    def __init__(self, send: Send, system_id: int = 1, component_id: int = 1,
                 params: ms.StoreParams | None = None, clock_us: Callable[[], int] | None = None,
                 log: Callable[[str], None] | None = None):
        cfg = ms.StoreConfig(params or ms.StoreParams(), mi.check_item, mi.check_mission, system_id, component_id)
        self.state = ms.new_store(cfg)
        self._send = send
        self._clock_us = clock_us or (lambda: time.monotonic_ns() // 1000)
        self._log = log or (lambda s: None)
        self._next_current_us = 0
        self._dest: dict[tuple[int, int], Any] = {}  # where each partner's frames came from
        self.counters = {"rx": 0, "tx": 0, "uploads": 0, "refused": 0}

    # ------------------------------------------------------------------ receive
    def handle(self, msg: Any, dest: Any) -> bool:
        """One received message: True if it was a mission message (answered here)."""
        name = msg.get_type()
        if name not in NAMES:
            return False
        m = ms.incoming(name, msg.to_dict(), msg.get_srcSystem(), msg.get_srcComponent())
        if m is None:
            return True
        self.counters["rx"] += 1
        self._dest[(m.src_system, m.src_component)] = dest
        n0 = self.state.uploads
        self.state, out = ms.handle(self.state, self._clock_us(), m)
        if self.state.uploads != n0:
            self.counters["uploads"] += 1
            self._log(f"[plant] mission upload accepted: {len(ms.items(self.state, m.mission_type))} items "
                      f"(type {m.mission_type})")
        self._emit(out, dest)
        return True

    def tick(self) -> None:
        """Retransmissions and timeouts of the store; MISSION_CURRENT once a second."""
        t = self._clock_us()
        tx = self.state.txn
        self.state, out = ms.tick(self.state, t)
        self._emit(out, self._dest.get(tx.partner) if tx is not None else None)
        if t >= self._next_current_us:
            self._next_current_us = t + int(CURRENT_PERIOD_S * 1e6)
            self._emit([ms.current_message(self.state)], None)

    # ------------------------------------------------------------------ vehicle side
    def lock(self, locked: bool) -> None:
        if locked != self.state.locked:
            self.state = ms.lock(self.state, locked)

    def set_current(self, seq: Any) -> bool:
        self.state, out, ok = ms.set_current(self.state, seq)
        self._emit(out, None)
        return ok

    def mark_reached(self, seq: int) -> None:
        self.state, out = ms.mark_reached(self.state, seq)
        self._emit(out, None)

    def items(self, mission_type: int = ms.MISSION) -> tuple:
        return ms.items(self.state, mission_type)

    # ------------------------------------------------------------------ send
    def _emit(self, out: list, dest: Any) -> None:
        """Send the store's answers: addressed ones to ``dest`` (None: every peer, they carry
        their target), broadcasts to every peer."""
        for o in out:
            targeted = "target_system" in o._fields
            if o.NAME == "MISSION_ACK" and o.type != ms.ACCEPTED:
                self.counters["refused"] += 1
            try:
                msg = encode(o)
            except Exception as err:  # noqa: BLE001 - a field out of the wire's range: report, go on
                self._log(f"[plant] mission: cannot encode {o.NAME}: {type(err).__name__}: {err}")
                continue
            self.counters["tx"] += 1
            self._send(msg, dest if targeted else None)
