"""A flight's life on a stack that flies many: where a mission starts, whether the control loop
kept up, a vehicle that rebooted, and what the summary says happened.

- :func:`place_mission`: a mission is flown from where its load rests (``placement: relative``,
  the default: translated there when the load rests more than ``START_TOLERANCE_M`` from its
  start) or only from its own start (``placement: absolute``, and every mission with a geofence).
- :class:`OverrunMonitor`: control periods the loop lost (the vehicle's stamps stepped more than
  1.5 periods), of them those whose state reports had arrived but were answered too late (the
  loop fell behind: an overrun; a lossy link loses periods too, but not so), the worst lateness,
  the vehicle clock's rate against the wall clock (a real-time plant's real-time factor); a
  warning when a window skipped too many.
- :class:`BootWatch`: the autopilot's clock went back — a new boot (a restarted plant).

Pure: numbers in, numbers and texts out; times are passed in (vehicle µs, wall seconds).
docs/companion.md "Many flights per stack" and "Outcomes".
"""

from __future__ import annotations

import math
from typing import Any

from mission.schema import Mission

#: the load must rest this close (horizontally) to the start of an absolute mission; a relative
#: one resting farther is translated (companion.node.request.START_TOLERANCE_M is the same)
START_TOLERANCE_M = 0.5
#: lost control periods / periods in a window of vehicle time above which the companion warns
OVERRUN_WARN_FRACTION = 0.05
#: ... and over a whole flight above which its status is ``overran`` (instead of ``completed``)
OVERRUN_STATUS_FRACTION = 0.05
OVERRUN_WINDOW_S = 1.0  # vehicle time (or wall time, whichever passes first)
OVERRUN_WARN_EVERY_S = 5.0  # wall time between two warnings
#: a stamp this far behind the newest of its stream is a new boot of the autopilot [µs]
REBOOT_BACKSTEP_US = 1_000_000


class PlacementError(ValueError):
    """A mission that cannot be flown from where the load rests; the message says why."""


def place_mission(m: Mission, p_l: tuple[float, float, float]) -> tuple[Mission, tuple[float, float] | None]:
    """The mission to fly with the load resting at ``p_l`` (world): ``(m, None)`` when it rests
    within ``START_TOLERANCE_M`` of the start; a copy translated horizontally by the offset
    ``(dx, dy)`` — start, landing point, route waypoints (along-track event triggers are relative
    already; heights stay) — when ``m.placement`` is relative and it has no geofence;
    :class:`PlacementError` otherwise."""
    st = m.start
    dx, dy = p_l[0] - st.x_m, p_l[1] - st.y_m
    off = math.hypot(dx, dy)
    if off <= START_TOLERANCE_M:
        return m, None
    placement = getattr(m, "placement", "relative")
    if placement == "absolute" or getattr(m, "geofence", None) is not None:
        why = "placement: absolute" if placement == "absolute" else "it has a geofence (placement: absolute)"
        raise PlacementError(f"start refused: the load is {off:.2f} m from the mission's start point "
                             f"({st.x_m:g}, {st.y_m:g}) and the mission is flown only from there ({why}); "
                             "upload a mission that starts where it is")
    data = m.model_dump(by_alias=True)
    data["start"] = dict(data["start"], x_m=st.x_m + dx, y_m=st.y_m + dy)
    if data.get("landing_point") is not None:
        lp = data["landing_point"]
        data["landing_point"] = dict(lp, x_m=lp["x_m"] + dx, y_m=lp["y_m"] + dy)
    if data.get("route") is not None:
        data["route"]["waypoints"] = [dict(w, x_m=w["x_m"] + dx, y_m=w["y_m"] + dy)
                                      for w in data["route"]["waypoints"]]
    try:
        return Mission.model_validate(data), (dx, dy)
    except ValueError as e:  # pydantic's ValidationError is a ValueError
        raise PlacementError(f"start refused: the mission translated to the resting load is not "
                             f"flyable: {e}") from None


class OverrunMonitor:
    """Lost control periods and lateness of one flight (vehicle time), and the vehicle clock's
    rate against the wall clock."""

    def __init__(self, period_s: float):
        self.period_s = period_s
        self.steps = 0  # control steps after the first
        self.lost = 0  # periods with no control step (the stamps stepped over them)
        self.skipped = 0  # of them: their reports arrived, and were superseded before a step answered
        self.worst_late_s = 0.0  # largest step beyond one period
        self.t0_us: int | None = None
        self.wall0 = math.nan
        self.t_us = 0
        self.wall = math.nan
        self._win = (0, 0, 0, math.nan)  # window start: (t_us, steps, skipped, wall)
        self._warned_wall = -math.inf
        self.warnings = 0

    def start(self, t_us: int, wall_s: float) -> None:
        self.t0_us, self.wall0, self.t_us, self.wall = t_us, wall_s, t_us, wall_s
        self._win = (t_us, 0, 0, wall_s)

    def step(self, dt_s: float, t_us: int, wall_s: float, reports: int = 1) -> str | None:
        """One control step ``dt_s`` after the last (vehicle time), answering the newest of the
        ``reports`` state reports received since the last step; a warning text when the window
        just closed skipped more than ``OVERRUN_WARN_FRACTION`` and none was given for
        ``OVERRUN_WARN_EVERY_S`` of wall time."""
        self.steps += 1
        self.t_us, self.wall = t_us, wall_s
        if dt_s > 1.5 * self.period_s:
            lost = int(round(dt_s / self.period_s)) - 1
            self.lost += lost
            self.skipped += min(lost, max(0, reports - 1))
        self.worst_late_s = max(self.worst_late_s, dt_s - self.period_s)
        w_t, w_steps, w_lost, w_wall = self._win
        # a window is 1 s of vehicle time, or of wall time when the vehicle clock crawls
        if (t_us - w_t) / 1e6 < OVERRUN_WINDOW_S and wall_s - w_wall < OVERRUN_WINDOW_S:
            return None
        steps, lost = self.steps - w_steps, self.skipped - w_lost
        self._win = (t_us, self.steps, self.skipped, wall_s)
        frac = lost / (steps + lost) if steps + lost else 0.0
        if frac <= OVERRUN_WARN_FRACTION or wall_s - self._warned_wall < OVERRUN_WARN_EVERY_S:
            return None
        self._warned_wall = wall_s
        self.warnings += 1
        rate = (t_us - w_t) / 1e6 / (wall_s - w_wall) if wall_s > w_wall else math.nan
        return (f"overrun: {lost} of {steps + lost} control periods skipped in the last {(t_us - w_t) / 1e6:.1f} s "
                f"of vehicle time ({100 * frac:.0f} %, limit {100 * OVERRUN_WARN_FRACTION:.0f} %); worst lateness "
                f"{1e3 * self.worst_late_s:.1f} ms; vehicle clock at {rate:.2f}x the wall clock")

    @property
    def late_fraction(self) -> float:
        """Reports answered too late (skipped) / (steps + skipped)."""
        n = self.steps + self.skipped
        return self.skipped / n if n else 0.0

    def clock_rate(self) -> float | None:
        """Vehicle seconds per wall second over the flight (a real-time plant's real-time factor)."""
        if self.t0_us is None or not self.wall > self.wall0:
            return None
        return (self.t_us - self.t0_us) / 1e6 / (self.wall - self.wall0)

    def overran(self) -> bool:
        return self.late_fraction > OVERRUN_STATUS_FRACTION

    def figures(self) -> dict[str, Any]:
        """The summary's overrun figures."""
        rate = self.clock_rate()
        return {"deadline_misses": self.lost, "control_periods": self.steps, "reports_skipped": self.skipped,
                "late_fraction": round(self.late_fraction, 6),
                "worst_late_ms": round(1e3 * self.worst_late_s, 3),
                "vehicle_clock_rate": None if rate is None else round(rate, 4),
                "overrun_limit_fraction": OVERRUN_STATUS_FRACTION, "overrun_warnings": self.warnings}


class BootWatch:
    """The newest stamp of each of the autopilot's streams; a stamp ``REBOOT_BACKSTEP_US``
    behind it means the autopilot booted again (its clock starts over)."""

    def __init__(self) -> None:
        self.newest: dict[str, int] = {}

    def seen(self, stream: str, t_us: int) -> str | None:
        """A text naming the step back when ``t_us`` is a new boot (the watch starts over)."""
        if t_us < 0:
            return None
        last = self.newest.get(stream, -1)
        if last - t_us > REBOOT_BACKSTEP_US:
            self.newest = {stream: t_us}
            return f"its clock went back from {last / 1e6:.3f} s to {t_us / 1e6:.3f} s ({stream})"
        if t_us > last:
            self.newest[stream] = t_us
        return None

    def clear(self) -> None:
        self.newest = {}
