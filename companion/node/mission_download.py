"""The companion flies the autopilot's mission: it downloads it with the MAVLink mission
protocol (as a companion computer does from PX4 or ArduPilot), converts it to a longline
mission (``mission.items`` → ``mission.route.Route`` → ``mission.plan_mission``), flies it
with the load controller, and reports progress on Zenoh. docs/mission-protocol.md, "The
companion flies the autopilot's mission"; docs/zenoh.md for the events.

When: ``start`` (Zenoh) with no longline mission uploaded (or after a flight of a downloaded
one: the autopilot's mission may have changed), or the operator switching the idle, disarmed
vehicle to the mission mode (AUTO.MISSION on PX4, AUTO on ArduPilot). A longline mission
uploaded before is flown instead; its vehicle, controller, plant and betas are the base of a
downloaded mission only when the args say ``"mission": "autopilot"`` (not yet accepted by the
bus's command parser).

Download (client side, pure: ``begin`` / ``on_message`` / ``tick`` over a frozen
:class:`Download`): MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT 0 … n−1 ←
MISSION_ITEM_INT → MISSION_ACK(ACCEPTED); a request unanswered for ``ITEM_TIMEOUT_S`` is sent
again, ``RETRIES`` times; then the download fails (ACK CANCELLED) and nothing changes. The
mission (type 0), then the geofence (1) and the rally points (2) are read; an autopilot that
refuses the fence or rally types (ACK with an error) simply has none.

In flight (``Companion._mission_logic`` calls :meth:`AutopilotMission.flight_step`): the
route's releases (``Mission.route_releases``: DO_GRIPPER when the automaton starts the leg
after the waypoint), MISSION_CURRENT / MISSION_ITEM_REACHED equivalents as Zenoh events
(``mission_current``, ``mission_item_reached``), and the geofence: the load outside the
inclusion fence (or inside an exclusion zone) aborts the flight (hold, then land).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, replace
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from mission.schema import Mission, MissionError  # noqa: E402

MISSION, FENCE, RALLY = 0, 1, 2
ACCEPTED, CANCELLED = 0, 15
ITEM_TIMEOUT_S = 0.5
RETRIES = 5
AUTOPILOT_MISSION = "autopilot-mission"  # the name of a downloaded mission (a later start downloads again)
DEFERRED = object()  # a request answered later (``Companion._serve_requests`` leaves it open)
#: the heartbeat's custom_mode of the mission mode, by profile
MISSION_MODES = {"longline": (4 << 16) | (4 << 24), "px4": (4 << 16) | (4 << 24), "ardupilot": 3}
ITEM_FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4",
               "x", "y", "z", "mission_type")


# --------------------------------------------------------------------------- the pure client
@dataclass(frozen=True, slots=True)
class Download:
    target: tuple[int, int]
    mission_type: int
    count: int | None  # None: MISSION_COUNT not received yet
    items: tuple  # dicts of MISSION_ITEM_INT's fields, in order
    deadline_us: int
    retries_left: int
    result: str | None = None  # None: running; "ok"; or why it failed


def _req_list(d: Download) -> tuple[str, dict]:
    return "MISSION_REQUEST_LIST", {"target_system": d.target[0], "target_component": d.target[1],
                                    "mission_type": d.mission_type}


def _req_item(d: Download) -> tuple[str, dict]:
    return "MISSION_REQUEST_INT", {"target_system": d.target[0], "target_component": d.target[1],
                                   "seq": len(d.items), "mission_type": d.mission_type}


def _ack(d: Download, result: int) -> tuple[str, dict]:
    return "MISSION_ACK", {"target_system": d.target[0], "target_component": d.target[1], "type": result,
                           "mission_type": d.mission_type}


def begin(t_us: int, target: tuple[int, int], mission_type: int = MISSION) -> tuple[Download, list]:
    d = Download(target, mission_type, None, (), t_us + int(ITEM_TIMEOUT_S * 1e6), RETRIES)
    return d, [_req_list(d)]


def on_message(d: Download, t_us: int, name: str, src: tuple[int, int], f: dict) -> tuple[Download, list]:
    """One received message (``f``: pymavlink's ``to_dict()``); anything not of this download
    changes nothing."""
    if d.result is not None or src[0] != d.target[0] or f.get("mission_type", MISSION) != d.mission_type:
        return d, []
    nxt = t_us + int(ITEM_TIMEOUT_S * 1e6)
    if name == "MISSION_COUNT" and d.count is None:
        n = f.get("count")
        if not isinstance(n, int) or n < 0 or n > 65535:
            return replace(d, result=f"the autopilot announced {n!r} items"), []
        d = replace(d, count=n, deadline_us=nxt, retries_left=RETRIES)
        if n == 0:
            return replace(d, result="ok"), [_ack(d, ACCEPTED)]
        return d, [_req_item(d)]
    if name in ("MISSION_ITEM_INT", "MISSION_ITEM") and d.count is not None:
        if f.get("seq") != len(d.items):
            return d, []  # a duplicate or a stray: the request for the one expected is out
        item = {k: f[k] for k in ITEM_FIELDS if k in f}
        if name == "MISSION_ITEM":  # the deprecated float item: as MISSION_ITEM_INT's encoding
            scale = 1e7 if item.get("frame") in (0, 3, 5, 6, 10, 11) else 1e4
            try:
                item["x"], item["y"] = (round(float(item[k]) * scale) for k in ("x", "y"))
            except (KeyError, TypeError, ValueError, OverflowError):
                return replace(d, result=f"item {len(d.items)}: a position that is not a number"), [_ack(d, 1)]
        d = replace(d, items=d.items + (item,), deadline_us=nxt, retries_left=RETRIES)
        if len(d.items) == d.count:
            return replace(d, result="ok"), [_ack(d, ACCEPTED)]
        return d, [_req_item(d)]
    if name == "MISSION_ACK" and f.get("type", 0) != ACCEPTED:
        return replace(d, result=f"the autopilot refused (MAV_MISSION_RESULT {f.get('type')})"), []
    return d, []


def tick(d: Download, t_us: int) -> tuple[Download, list]:
    """Re-send the request whose answer is late; give up after the retries."""
    if d.result is not None or t_us < d.deadline_us:
        return d, []
    if d.retries_left <= 0:
        what = "MISSION_COUNT" if d.count is None else f"item {len(d.items)} of {d.count}"
        return replace(d, result=f"no {what} from the autopilot after {RETRIES} retries"), [_ack(d, CANCELLED)]
    d = replace(d, deadline_us=t_us + int(ITEM_TIMEOUT_S * 1e6), retries_left=d.retries_left - 1)
    return d, [_req_list(d) if d.count is None else _req_item(d)]


# --------------------------------------------------------------------------- the companion's side
def _item(fields: dict):
    from mission.items import MissionItem

    return MissionItem(**{k: fields[k] for k in MissionItem._fields if k in fields})


def mission_from_items(got: dict, origin: tuple, base: Any, p_l: tuple | None) -> tuple[Mission, Any]:
    """The downloaded items (``got``: mission type → MISSION_ITEM_INT field dicts) as a longline
    mission and its route, about the autopilot's home ``origin`` (lat, lon, alt AMSL), the load
    at ``p_l`` (None: unknown). Raises only ``MissionError`` (a refusal that names the problem)."""
    from longline.base.frames import world_from_ned
    from mission import items as mi
    from mission.geofence import to_local
    from mission.plan_mission import RouteError, mission_data
    from mission.qgc_plan import fence_from_items
    from mission.route import Home
    from mission.schema import parse_mission

    for mtype, what in ((MISSION, "mission"), (FENCE, "fence"), (RALLY, "rally point")):
        # longline's item rules first (the autopilot may accept what longline cannot fly, and the
        # converters below take checked items only)
        its = [_item(f) for f in got.get(mtype, ())]
        bad = next((r for r in (mi.check_item(it, mtype) for it in its) if r is not None), None)
        bad = bad or mi.check_mission(its, mtype)
        if bad is not None:
            raise MissionError(f"the autopilot's {what}: {bad}")
    home = Home(*origin)
    g = mi.geodetic()
    o = g.GeoOrigin(*home)
    try:
        rally = tuple(world_from_ned(tuple(g.geodetic_to_ned_m(o, it.x / 1e7, it.y / 1e7, home.alt_m + it.z)))
                      for it in map(_item, got.get(RALLY, ())))
        route = mi.to_route([_item(f) for f in got[MISSION]], home, rally)
        fence_items = [_item(f) for f in got.get(FENCE, ())]
        fence = to_local(fence_from_items(fence_items), home) if fence_items else None
        data = mission_data(route, base, AUTOPILOT_MISSION, None if p_l is None else (p_l[0], p_l[1]), None, fence)
    except (RouteError, ValueError) as err:
        raise MissionError(str(err)) from None
    return parse_mission(data, "the autopilot's mission"), route


def leg_item_seqs(route: Any, m: Mission, n_items: int) -> list[tuple[int, ...]]:
    """For each leg the automaton flies (``m``'s waypoints, then the landing leg): every item
    seq reached when it ends (its navigation item, the DO items before it and its actions), in
    order; the first is the leg's navigation item. Items up to the takeoff are reached at
    lift-off (``Route.takeoff``)."""
    nav = [lg for lg in route.legs if lg.kind != "land"]
    n_wp = len(m.route.waypoints) if m.route else 0
    prev = route.takeoff.seq if route.takeoff is not None else -1
    out = []
    for lg in nav[:n_wp]:
        end = max([lg.seq] + [a.seq for a in lg.actions])
        out.append((lg.seq,) + tuple(s for s in range(prev + 1, end + 1) if s != lg.seq))
        prev = end
    last_nav = (route.legs[-1].seq if route.legs[-1].kind == "land" else route.end_seq)
    out.append((last_nav,) + tuple(s for s in range(prev + 1, n_items) if s != last_nav))
    return out


class AutopilotMission:
    """The companion's mission download, conversion, progress, releases and geofence."""

    def __init__(self, comp: Any):
        self.comp = comp
        self.dl: Download | None = None
        self.pending: Any = None  # the deferred start request (None: a mode switch started it)
        self.got: dict[int, tuple] = {}
        self.base: Mission | None = None
        self.route = None
        self.leg_seqs: list[tuple[int, ...]] = []
        self.releases_done = 0
        self.reached: set[int] = set()
        self.current: int | None = None
        self.fence = None
        self._last_mode: int | None = None
        self._starting = False

    # ------------------------------------------------------------------ start
    def wanted(self, args: dict) -> bool:
        """Does this start fly the autopilot's mission?"""
        if self._starting:  # the start of the mission just downloaded
            return False
        m = self.comp.mission
        return m is None or m.name == AUTOPILOT_MISSION or args.get("mission") == "autopilot"

    def start_download(self, request: Any, why: str) -> Any:
        """Begin the download; ``request`` is answered when it ends (DEFERRED)."""
        if self.dl is not None and self.dl.result is None:
            raise self._error("start refused: a mission download is already running")
        self.pending = request
        self.base = None if self.comp.mission is None or self.comp.mission.name == AUTOPILOT_MISSION \
            else self.comp.mission
        self.got = {}
        self._begin(MISSION)
        self.comp.event("mission", f"downloading the autopilot's mission ({why})")
        return DEFERRED

    def _error(self, text: str):
        from companion.node.request import RequestError

        return RequestError(text)

    def _begin(self, mtype: int) -> None:
        link = self.comp.link
        self.dl, out = begin(self._now_us(), (link.target_system, mavlink.MAV_COMP_ID_AUTOPILOT1), mtype)
        self._send(out)

    @staticmethod
    def _now_us() -> int:
        return time.monotonic_ns() // 1000

    def _send(self, out: list) -> None:
        conn = self.comp.link.conn
        for name, f in out:
            cls = getattr(mavlink, f"MAVLink_{name.lower()}_message")
            conn.mav.send(cls(*(f.get(k, 0) for k in cls.fieldnames)))

    # ------------------------------------------------------------------ the loop
    def feed(self, msgs: list) -> None:
        """Messages the link received this pass (never raises: a failure ends the download)."""
        if self.dl is None or self.dl.result is not None:
            return
        try:
            self._feed(msgs)
        except Exception as err:  # noqa: BLE001 - the flight loop must go on
            self.dl = replace(self.dl, result=f"internal error: {type(err).__name__}: {err}")
            self._finish(False, f"mission download failed: {self.dl.result}")

    def _feed(self, msgs: list) -> None:
        for msg in msgs:
            name = msg.get_type()
            if not name.startswith("MISSION_"):
                continue
            self.dl, out = on_message(self.dl, self._now_us(), name, (msg.get_srcSystem(), msg.get_srcComponent()),
                                      msg.to_dict())
            self._send(out)
            if self.dl.result is not None:
                self._step_done()
                if self.dl is None or self.dl.result is not None:
                    return

    def tick(self) -> None:
        comp = self.comp
        if self.dl is not None and self.dl.result is None:
            try:
                self.dl, out = tick(self.dl, self._now_us())
                self._send(out)
                if self.dl.result is not None:
                    self._step_done()
            except Exception as err:  # noqa: BLE001 - the flight loop must go on
                self.dl = replace(self.dl, result=f"internal error: {type(err).__name__}: {err}")
                self._finish(False, f"mission download failed: {self.dl.result}")
        mode = comp.link.view.custom_mode
        if (self._last_mode is not None and mode != self._last_mode and mode == MISSION_MODES.get(comp.profile.name)
                and comp.phase == "idle" and not comp.link.view.armed and (self.dl is None or self.dl.result)):
            try:
                self.start_download(None, "the vehicle was switched to the mission mode")
            except Exception as err:  # noqa: BLE001
                comp.event("error", str(err))
        self._last_mode = mode

    def _step_done(self) -> None:
        d = self.dl
        if d.result != "ok":
            if d.mission_type == MISSION:
                self._finish(False, f"mission download failed: {d.result}")
                return
            self.got[d.mission_type] = ()  # no fence / rally points on this autopilot
        else:
            self.got[d.mission_type] = d.items
        if d.mission_type == MISSION and not d.items:
            self._finish(False, "start refused: the autopilot has no mission (upload one, or a longline mission)")
            return
        if d.mission_type < RALLY:
            self._begin(d.mission_type + 1)
            return
        try:
            m = self._convert()
        except (MissionError, ValueError) as err:
            self._finish(False, f"start refused: the autopilot's mission cannot be flown: {err}")
            return
        self._finish(*self._fly(m))

    def _convert(self) -> Mission:
        view = self.comp.link.view
        if view.origin is None:
            raise MissionError("no HOME_POSITION from the autopilot yet: the mission's global items need it")
        m, self.route = mission_from_items(self.got, view.origin, self.base, view.p_l)
        self.leg_seqs = leg_item_seqs(self.route, m, len(self.got[MISSION]))
        return m

    def _fly(self, m: Mission) -> tuple[bool, str]:
        from companion.node.request import Request, RequestError

        comp = self.comp
        n = len(self.got[MISSION])
        if self.pending is not None and self.pending.abandoned:
            return False, "start dropped: the request was answered 'busy' before the download ended"
        self._starting = True
        try:
            msg = comp._apply(Request("mission", m))
            if comp.max_thrust_n is None and comp.profile.thrust_param in comp.link.view.params:
                comp._thrust_scale()
            comp._apply(Request("cmd", ("start", {})))
        except RequestError as err:
            return False, str(err)
        finally:
            self._starting = False
        return True, f"start accepted: the autopilot's mission ({n} items); {msg}"

    def _finish(self, ok: bool, text: str) -> None:
        self.comp.event("mission" if ok else "error", text)
        if self.pending is not None:
            self.pending.done.put((ok, text))
        self.pending = None

    # ------------------------------------------------------------------ in flight
    def begin_flight(self, m: Mission) -> None:
        self.releases_done = 0
        self.reached = set()
        self.current = None
        self.fence = m.geofence.local() if m.geofence is not None else None
        if self.route is not None and m.name != AUTOPILOT_MISSION:
            self.route, self.leg_seqs = None, []  # a longline mission replaced the downloaded one

    def flight_step(self, leg: int, loc: int, p_l: tuple) -> None:
        comp, m = self.comp, self.comp.mission
        rel = m.route_releases
        while self.releases_done < len(rel) and leg >= rel[self.releases_done][0]:
            k, d = rel[self.releases_done]
            self.releases_done += 1
            comp._release(0.0 if math.isinf(d) else -d, f"route waypoint {k - 1}")
        self._progress(leg, loc)
        if self.fence is not None and comp.phase == "flying":
            from mission.geofence import inside_inclusion, outside_exclusions

            xy = (p_l[0], p_l[1])
            if not (inside_inclusion(self.fence, xy) and outside_exclusions(self.fence, xy)):
                comp.status = "geofence"
                comp.event("error", f"geofence breach: the load at ({xy[0]:.2f}, {xy[1]:.2f}) m left the fence")
                comp._abort("geofence breach")

    def _progress(self, leg: int, loc: int) -> None:
        if not self.leg_seqs:
            return
        tk = self.route.takeoff
        if tk is not None and loc != 1 and tk.seq not in self.reached:
            for s in range(tk.seq + 1):
                self._reached(s)
        for k in range(min(leg, len(self.leg_seqs))):
            for s in self.leg_seqs[k]:
                if s not in self.reached:
                    self._reached(s)
        if loc == 8:
            for s in self.leg_seqs[-1]:
                if s not in self.reached:
                    self._reached(s)
        cur = self.leg_seqs[min(leg, len(self.leg_seqs) - 1)][0]
        if cur != self.current:
            self.current = cur
            self._publish("mission_current", cur)

    def _reached(self, seq: int) -> None:
        self.reached.add(seq)
        self._publish("mission_item_reached", seq)

    def _publish(self, kind: str, seq: int) -> None:
        comp = self.comp
        total = len(self.got.get(MISSION, ()))
        comp.log(f"[companion {comp._t_s():.3f}s] {kind} {seq}/{total}")
        if comp.bus is not None:
            comp.bus.publish_event({"kind": kind, "seq": seq, "total": total, "text": f"{kind} {seq}",
                                    "phase": comp.phase, "t_us": comp._stamp_us()})
