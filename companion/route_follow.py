"""Multi-leg routes for the trajectory automaton: the leg table and its look-ups.

A route is a chain of straight legs ``start → w1 → … → wN → landing point`` (load positions
on the ground plane, the paper's world frame). The compiled automaton takes it as one
fixed-size array ``TrajConst.legs`` (one row per leg, columns below), so the const struct stays
a NamedTuple of numbers and arrays (numba). An empty table (0 rows) is the paper's one straight
leg: every look-up then returns the paper's own field of ``TrajConst`` (``start``, ``t``,
``distance_m``, ``cruise_speed_m_s``), so a one-leg mission computes exactly what it did before
(bit-identical logs).

How the automaton flies the legs (stop-and-go; guards in ``companion.automaton`` and
docs/automaton.md, "Multi-leg routes"): every leg but the last ends at rest on its waypoint,
decelerating at the paper's β11 from the paper's own deceleration point (remaining distance =
stopping distance); it hovers ``hold`` seconds, optionally releases load and hovers ``rest``
seconds more (the mass estimate converges at rest), or places the load (descends at β4 until
the load touches down, rests, climbs back with the paper's LO), and the next leg accelerates at
β10 towards its own speed. The corner is taken at rest: the load never has to follow a change
of direction at speed. The last leg ends with the paper's landing (locations 6-8).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from longline.base.jit import njit

# columns of TrajConst.legs
L_X0, L_Y0, L_TX, L_TY, L_D, L_V, L_HOLD, L_PLACE, L_REST, L_RELEASE = range(10)
N_LEG_COLS = 10

#: The table of a one-leg (the paper's) mission: no rows.
NO_ROUTE = np.zeros((0, N_LEG_COLS), dtype=np.float64)

MIN_LEG_M = 0.05  # shorter legs are refused (as the schema's start → landing distance)


def leg_table(start_xy: tuple[float, float], points_xy: Sequence[tuple[float, float]],
              speeds_m_s: Sequence[float], holds_s: Sequence[float], places: Sequence[bool],
              rests_s: Sequence[float], releases: Sequence[bool] | None = None) -> np.ndarray:
    """The leg table for the legs ``start → points[0] → … → points[-1]``.

    ``speeds_m_s[i]`` is the cruise speed of leg ``i`` (towards ``points[i]``); ``holds_s[i]``,
    ``places[i]``, ``rests_s[i]``, ``releases[i]`` what happens at ``points[i]`` (ignored for
    the last point, the landing point): a place rests ``rests_s`` on the ground before the
    release and the climb; a release without a place hovers ``rests_s`` after it. Raises ``ValueError`` naming the leg when a leg is shorter than
    ``MIN_LEG_M`` or a number is out of range.
    """
    n = len(points_xy)
    releases = [False] * n if releases is None else releases
    if not (len(speeds_m_s) == len(holds_s) == len(places) == len(rests_s) == len(releases) == n):
        raise ValueError("leg_table: one speed, hold, place flag and rest per point")
    tab = np.zeros((n, N_LEG_COLS), dtype=np.float64)
    x0, y0 = float(start_xy[0]), float(start_xy[1])
    for i, (x, y) in enumerate(points_xy):
        dx, dy = float(x) - x0, float(y) - y0
        d = float(np.hypot(dx, dy))
        if d < MIN_LEG_M:
            raise ValueError(f"leg {i}: {d:.3g} m long; a leg is at least {MIN_LEG_M} m")
        if not (speeds_m_s[i] > 0.0 and np.isfinite(speeds_m_s[i])):
            raise ValueError(f"leg {i}: speed must be > 0 (got {speeds_m_s[i]})")
        if not (holds_s[i] >= 0.0 and rests_s[i] >= 0.0):
            raise ValueError(f"leg {i}: hold and rest must be >= 0")
        tab[i] = (x0, y0, dx / d, dy / d, d, speeds_m_s[i], holds_s[i], 1.0 if places[i] else 0.0,
                  rests_s[i], 1.0 if releases[i] else 0.0)
        x0, y0 = float(x), float(y)
    return tab


@njit
def n_legs(tc):
    """Number of legs (1 for the paper's mission)."""
    n = tc.legs.shape[0]
    return 1 if n == 0 else n


@njit
def is_last(tc, leg):
    return leg >= tc.legs.shape[0] - 1


@njit
def origin(tc, leg):
    """Where leg ``leg`` starts (on the ground, world z up) [m]."""
    if tc.legs.shape[0] == 0:
        return tc.start
    return (tc.legs[leg, L_X0], tc.legs[leg, L_Y0], tc.start[2])


@njit
def direction(tc, leg):
    """Unit horizontal direction of leg ``leg``."""
    if tc.legs.shape[0] == 0:
        return tc.t
    return (tc.legs[leg, L_TX], tc.legs[leg, L_TY], 0.0)


@njit
def length(tc, leg):
    """Horizontal length of leg ``leg`` [m] (the paper's D for one leg)."""
    if tc.legs.shape[0] == 0:
        return tc.distance_m
    return tc.legs[leg, L_D]


@njit
def speed(tc, leg):
    """Cruise speed of leg ``leg`` [m/s] (the paper's β2 for one leg)."""
    if tc.legs.shape[0] == 0:
        return tc.cruise_speed_m_s
    return tc.legs[leg, L_V]


@njit
def hold_s(tc, leg):
    return 0.0 if tc.legs.shape[0] == 0 else tc.legs[leg, L_HOLD]


@njit
def place(tc, leg):
    return tc.legs.shape[0] > 0 and tc.legs[leg, L_PLACE] > 0.5


@njit
def release(tc, leg):
    """Does the waypoint at the end of leg ``leg`` release load (not by a place)?"""
    return tc.legs.shape[0] > 0 and tc.legs[leg, L_RELEASE] > 0.5 and tc.legs[leg, L_PLACE] < 0.5


@njit
def rest_s(tc, leg):
    return 0.0 if tc.legs.shape[0] == 0 else tc.legs[leg, L_REST]
