"""A route: what a MAVLink mission (or a QGroundControl plan) asks the vehicle to fly, in the
paper's world frame (x north, y west, z up: NWU about the home position), SI units.

Built from mission items by :func:`mission.items.to_route`; consumed later by the automaton's
multi-leg transit. Everything here is frozen data, no behaviour beyond small helpers.

Points are the items' positions as MAVLink defines them: the **vehicle's** position
(``z_m`` = altitude above home). The load hangs a cable length below; placing the load is the
consumer's job (docs/mission-protocol.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

Vec3 = tuple[float, float, float]


class Home(NamedTuple):
    """The geodetic origin of the route's world frame (the vehicle's home / planned home)."""

    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL


@dataclass(frozen=True, slots=True)
class Release:
    """DO_GRIPPER release at the leg's target (after its hold): ``amount_kg`` of load, or the
    whole load when None."""

    seq: int
    amount_kg: float | None


@dataclass(frozen=True, slots=True)
class Place:
    """Payload place at the leg's target: descend (at most ``max_descent_m``, None: to the
    ground) until the load touches down, release it, climb back to the target altitude.
    From NAV_PAYLOAD_PLACE or DO_WINCH(WINCH_DELIVER)."""

    seq: int
    max_descent_m: float | None


Action = Release | Place


@dataclass(frozen=True, slots=True)
class Takeoff:
    """NAV_TAKEOFF: climb from the start to ``altitude_m`` above home; ``xy_m`` where (None:
    where the vehicle stands)."""

    seq: int
    xy_m: tuple[float, float] | None
    altitude_m: float


@dataclass(frozen=True, slots=True)
class Leg:
    """One straight leg to ``target_m``.

    kind: ``waypoint`` (NAV_WAYPOINT), ``payload_place`` (NAV_PAYLOAD_PLACE: its first action is
    a :class:`Place`), ``land`` (NAV_LAND: the last leg; ``target_m[2]`` is the ground altitude,
    and a None ``target_m`` lands where the vehicle is).
    ``speed_m_s``: horizontal speed of this leg (DO_CHANGE_SPEED before it); None: the mission's
    cruise speed. ``hold_s``: hover at the target before the actions run (NAV_WAYPOINT param1).
    """

    seq: int
    kind: Literal["waypoint", "payload_place", "land"]
    target_m: Vec3 | None
    speed_m_s: float | None
    hold_s: float = 0.0
    accept_radius_m: float | None = None
    actions: tuple[Action, ...] = ()


@dataclass(frozen=True, slots=True)
class Route:
    """A mission: optional takeoff, legs in order, and how it ends.

    end: ``land`` (the last leg is a ``land`` leg) or ``rtl`` (NAV_RETURN_TO_LAUNCH after the
    last leg: back to home, or the nearest rally point, and land there).
    """

    takeoff: Takeoff | None
    legs: tuple[Leg, ...]
    end: Literal["land", "rtl"]
    end_seq: int
    home: Home | None = None
    rally_m: tuple[Vec3, ...] = ()

    def releases(self) -> tuple[tuple[int, Action], ...]:
        """``(leg index, action)`` of every release and place, in flight order."""
        return tuple((i, a) for i, leg in enumerate(self.legs) for a in leg.actions)

    def describe(self) -> list[str]:
        """One line per step, for ``longline validate`` and the docs."""
        out = []
        if self.takeoff:
            t = self.takeoff
            where = "here" if t.xy_m is None else f"x {t.xy_m[0]:.2f} y {t.xy_m[1]:.2f} m"
            out.append(f"#{t.seq} takeoff at {where} to {t.altitude_m:.2f} m")
        for leg in self.legs:
            p = "the current position" if leg.target_m is None else \
                f"({leg.target_m[0]:.2f}, {leg.target_m[1]:.2f}, {leg.target_m[2]:.2f}) m"
            sp = "cruise speed" if leg.speed_m_s is None else f"{leg.speed_m_s:g} m/s"
            hold = f", hold {leg.hold_s:g} s" if leg.hold_s else ""
            out.append(f"#{leg.seq} {leg.kind} to {p} at {sp}{hold}")
            for a in leg.actions:
                if isinstance(a, Release):
                    amt = "the whole load" if a.amount_kg is None else f"{a.amount_kg:g} kg"
                    out.append(f"#{a.seq}   release {amt}")
                else:
                    d = "to the ground" if a.max_descent_m is None else f"at most {a.max_descent_m:g} m"
                    out.append(f"#{a.seq}   place the load (descend {d}, release, climb back)")
        if self.end == "rtl":
            out.append(f"#{self.end_seq} return to launch" + (" (or the nearest rally point)" if self.rally_m else ""))
        return out
