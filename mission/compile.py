"""Mission geometry → automaton constants, and the planned flight (the automaton run against a
load that tracks its reference perfectly). Used to validate missions before anything flies.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from companion import automaton as am
from companion.automaton import TrajConst
from companion.params import Betas
from longline.base.jit import njit


class Plan(NamedTuple):
    duration_s: float  # time until location 8 (full) or the transit end (transit-only)
    locations: tuple[int, ...]  # locations visited, in order
    min_height_m: float  # lowest reference height after lift-off
    final_along_m: float  # where the reference stops along the track


def traj_const(betas: Betas, start, landing, transit_only: bool, extended: bool = False) -> TrajConst:
    """``TrajConst`` for points with ``x_m, y_m, z_m`` (ground: ``start.z_m``)."""
    dx, dy = landing.x_m - start.x_m, landing.y_m - start.y_m
    d = math.hypot(dx, dy)
    b = betas
    return TrajConst((start.x_m, start.y_m, start.z_m), (dx / d, dy / d, 0.0), d, transit_only,
                     b.liftoff_height_m, b.cruise_speed_m_s, b.descent_speed_m_s,
                     b.touchdown_height_m, b.final_height_m, b.climb_rate_m_s,
                     b.vertical_decel_m_s2, b.forward_accel_m_s2, b.forward_decel_m_s2, extended)


def plan(betas: Betas, start, landing, transit_only: bool, max_s: float, dt: float = 0.01,
         extended: bool = False) -> Plan:
    """Run the automaton alone, feeding its own reference back as the load measurement."""
    tc = traj_const(betas, start, landing, transit_only, extended)
    t, locs, n_locs, min_h, s = _run(tc, betas.transit_end_m, int(max_s / dt) + 1, dt)
    return Plan(t, tuple(int(x) for x in locs[:n_locs]), min_h, s)


@njit
def _run(tc, transit_end_m, n, dt):
    """The loop of :func:`plan`, compiled: a long mission is millions of automaton steps
    (``sim.max_duration_s`` may be 36000 s, 3.6 million steps at 10 ms), which took tens of
    seconds in the interpreter and blocked whoever validated the mission."""
    st = am.initial_state(tc)
    locs = np.zeros(256, np.int64)  # locations visited (the automaton visits at most 14)
    locs[0] = st.loc
    n_locs = 1
    t, min_h = 0.0, math.inf
    done = False
    for _ in range(n):
        st = am.step(st, dt, st.s, st.h, tc)
        t += dt
        if st.loc != locs[n_locs - 1] and n_locs < locs.shape[0]:
            locs[n_locs] = st.loc
            n_locs += 1
        if st.loc > am.LO:
            min_h = min(min_h, st.h)
        if (tc.transit_only and st.s >= transit_end_m) or st.loc == am.FA_HLZ:
            done = True
            break
    return (t if done else math.inf), locs, n_locs, min_h, st.s
