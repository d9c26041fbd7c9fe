"""What the companion accepts: requests (missions, commands) and the checks that refuse them.

A request comes from any thread (the Zenoh bus, ``--mission``/``--start``) and is served by the
control loop (``companion.node.flight.Companion``), which answers ``(ok, message)``. The checks
here only look: each raises :class:`RequestError` with the reason, and nothing has changed
when it does; the loop acts on what passes (docs/companion.md "Commands").
"""

from __future__ import annotations

import math
import queue
from dataclasses import dataclass, field
from typing import Any

from mission.schema import (FULL_RELEASE_KG, Mission, check_drops, check_left_mass, full_release_refusal,
                            min_flyable_mass)

#: the paper law's floor with Table 3 gains (kept for older importers; the rule is
#: ``mission.schema.min_flyable_mass``, per mission and controller)
MIN_FLYABLE_LOAD_KG = 0.05
#: the load must rest this close (horizontally) to the mission's start
START_TOLERANCE_M = 0.5
BUSY = "vehicle-busy"  # the phase of an armed vehicle this process is not flying
IN_FLIGHT = ("starting", "flying", "landing")
COMMANDS = "start, release-load, abort, land, status"


class RequestError(ValueError):
    """A command or mission the companion refuses; the message says why."""


@dataclass
class Request:
    kind: str  # "mission" | "cmd"
    payload: Any  # a Mission, or (command name, arguments dict)
    done: Any = field(default_factory=lambda: queue.Queue(maxsize=1))  # receives (ok, message)
    abandoned: bool = False  # the requester stopped waiting (a deferred start is then not carried out)


def mission_for_mavlink(m: Mission) -> None:
    """Refuse what a MAVLink flight cannot do (raises ``RequestError`` naming the field)."""
    for i, ev in enumerate(m.events):
        if ev.mass_change_kg >= 0.0:
            raise RequestError(f"events.{i}.mass_change_kg: only releases (negative changes) can be "
                               "flown over MAVLink (MAV_CMD_DO_GRIPPER)")
    # the mass the drops leave: the one rule (mission.schema.check_drops), already applied when
    # the mission was parsed; checked again here for a Mission built without validation
    try:
        check_drops(m, [(f"events.{i}.mass_change_kg", ev.mass_change_kg) for i, ev in enumerate(m.events)],
                    m.vehicle.load_mass_kg)
    except ValueError as e:
        raise RequestError(str(e)) from None


def check_mission(phase: str, m: Mission) -> None:
    """A mission upload: refused in flight, or when MAVLink cannot fly it."""
    if phase in IN_FLIGHT:
        raise RequestError(f"mission refused: the vehicle is {phase}; a mission cannot be "
                           "replaced in flight")
    mission_for_mavlink(m)


def check_start(phase: str, view: Any, vehicle_text: str, mission: Mission | None,
                max_thrust_n: float | None, thrust_param: str, params_ok: bool,
                required_params: tuple[str, ...]) -> None:
    """``start``: an idle, connected, healthy, disarmed vehicle whose load rests on the mission's
    start, with its thrust scale read and the required parameters verified. ``view`` is the
    link's ``VehicleView``; ``vehicle_text`` the vehicle as its autopilot reports it."""
    if phase == BUSY or (phase == "idle" and view.armed):
        raise RequestError(f"start refused: the vehicle is already armed ({vehicle_text}) in a "
                           "flight this companion did not start; land it (land) and let it disarm first")
    if mission is None:
        raise RequestError("start refused: no mission uploaded")
    if phase == "connecting":
        raise RequestError("start refused: autopilot not connected")
    if phase == "link-lost":
        raise RequestError("start refused: autopilot link lost")
    if phase != "idle":
        raise RequestError(f"start refused: already {phase}")
    if not view.sensors_ok:
        raise RequestError("start refused: autopilot not healthy (pre-arm check)")
    if max_thrust_n is None:
        raise RequestError(f"start refused: {thrust_param} not read yet")
    p_l = view.p_l
    st = mission.start
    if p_l is None:
        raise RequestError("start refused: no load position from the autopilot yet")
    off = math.hypot(p_l[0] - st.x_m, p_l[1] - st.y_m)
    if off > START_TOLERANCE_M:
        raise RequestError(f"start refused: the load is {off:.2f} m from the mission's start point "
                           f"({st.x_m:g}, {st.y_m:g}); upload a mission that starts where it is")
    if not params_ok:
        raise RequestError("start refused: required autopilot parameters not verified "
                           f"({', '.join(required_params)})")


def check_release(phase: str, args: dict, m_hat_kg: float | None, mission: Mission | None = None,
                  fired: list[bool] | None = None) -> float:
    """``release-load`` in flight; returns the amount [kg], 0.0 for a full release.

    No ``amount_kg``: a full release (gripper open), allowed where the mission's plant and
    controller fly one (``mission.schema.full_release_refusal``) and when no mission event is
    still to come. An amount: a positive number that leaves the estimate ``m_hat_kg`` above the
    controller's floor **and** keeps every event still to come (``fired[i]`` False) flyable: the
    one rule of ``mission.schema.check_drops``; the refusal names the later event that breaks."""
    if phase != "flying":
        raise RequestError(f"release-load refused: the vehicle is {phase}, not flying")
    later = [] if mission is None else [
        (f"events.{i}.mass_change_kg (still to come)", ev.mass_change_kg)
        for i, ev in enumerate(mission.events) if not (fired is not None and i < len(fired) and fired[i])]
    amount = args.get("amount_kg")
    if amount is None:
        why = "no mission" if mission is None else full_release_refusal(mission)
        if why is not None:
            raise RequestError(f"release-load refused: no amount_kg means a full release (the whole load); {why}")
        if later:
            raise RequestError(f"release-load refused: a full release (the whole load) now leaves nothing "
                               f"for {later[0][0]}")
        return 0.0
    if isinstance(amount, bool) or not isinstance(amount, (int, float)) or not (
            math.isfinite(amount) and amount > 0):
        raise RequestError("release-load refused: amount_kg must be a positive number (no amount_kg: "
                           "a full release)")
    left = m_hat_kg - float(amount) if m_hat_kg is not None else math.nan
    if not math.isfinite(left):
        raise RequestError("release-load refused: no mass estimate yet")
    if mission is None:
        if not left >= MIN_FLYABLE_LOAD_KG:
            raise RequestError(f"release-load refused: would leave about {left:.3f} kg (estimate), below "
                               f"the flyable minimum {MIN_FLYABLE_LOAD_KG} kg")
        return float(amount)
    if left <= FULL_RELEASE_KG:
        floor, _ = min_flyable_mass(mission)
        raise RequestError(f"release-load refused: {amount:g} kg is the whole load or more (estimate "
                           f"{m_hat_kg:.3f} kg, would leave {left:.3f} kg, below the flyable minimum "
                           f"{floor:.4g} kg); send no amount_kg for a full release")
    try:
        check_left_mass(mission, left, f"release-load of {amount:g} kg (estimate {m_hat_kg:.3f} kg)")
        check_drops(mission, later, left)
    except ValueError as e:
        raise RequestError(f"release-load refused: {e}") from None
    return float(amount)


def check_busy_land(on_ground: bool) -> None:
    """``land`` for a vehicle found busy: not while it stands armed on the ground."""
    if on_ground:
        raise RequestError("land refused: the vehicle is armed on the ground; abort disarms it")


def check_abort(phase: str) -> None:
    if phase not in ("starting", "flying"):
        raise RequestError(f"abort refused: the vehicle is {phase}")


def check_land(phase: str) -> None:
    if phase not in IN_FLIGHT:
        raise RequestError(f"land refused: the vehicle is {phase}")


def unknown_command(cmd: Any) -> RequestError:
    return RequestError(f"unknown command {cmd!r}: use {COMMANDS}")
