"""Mission geometry → automaton constants, and the planned flight (the automaton run against a
load that tracks its reference perfectly). Used to validate missions before anything flies.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from companion import automaton as am
from companion.automaton import TrajConst
from companion.params import Betas


class Plan(NamedTuple):
    duration_s: float  # time until location 8 (full) or the transit end (transit-only)
    locations: tuple[int, ...]  # locations visited, in order
    min_height_m: float  # lowest reference height after lift-off
    final_along_m: float  # where the reference stops along the track


def traj_const(betas: Betas, start, landing, transit_only: bool) -> TrajConst:
    """``TrajConst`` for points with ``x_m, y_m, z_m`` (ground: ``start.z_m``)."""
    dx, dy = landing.x_m - start.x_m, landing.y_m - start.y_m
    d = math.hypot(dx, dy)
    b = betas
    return TrajConst((start.x_m, start.y_m, start.z_m), (dx / d, dy / d, 0.0), d, transit_only,
                     b.liftoff_height_m, b.cruise_speed_m_s, b.descent_speed_m_s,
                     b.touchdown_height_m, b.final_height_m, b.climb_rate_m_s,
                     b.vertical_decel_m_s2, b.forward_accel_m_s2, b.forward_decel_m_s2)


def plan(betas: Betas, start, landing, transit_only: bool, max_s: float, dt: float = 0.01) -> Plan:
    """Run the automaton alone, feeding its own reference back as the load measurement."""
    tc = traj_const(betas, start, landing, transit_only)
    st = am.initial_state(tc)
    locs = [st.loc]
    t, min_h = 0.0, math.inf
    n = int(max_s / dt) + 1
    for _ in range(n):
        st = am.step(st, dt, st.s, st.h, tc)
        t += dt
        if st.loc != locs[-1]:
            locs.append(st.loc)
        if st.loc > am.LO:
            min_h = min(min_h, st.h)
        if (transit_only and st.s >= betas.transit_end_m) or st.loc == am.FA_HLZ:
            break
    else:
        t = math.inf
    return Plan(t, tuple(locs), min_h, st.s)
