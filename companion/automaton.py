"""The trajectory hybrid automaton of Sec. 5.4 (eight locations, Table 1, betas of Table 4).

The reference is generated in path coordinates: ``s`` along the horizontal unit vector ``t``
from the start point to the landing point, and ``h`` the height above the start point (the
ground). ``p_ld = start + s t + h e3``. The paper's e1 is ``t`` (its missions fly along x).

Locations (numbers as in the paper) and their activities (Table 1):

=====  ==========  ===========================  ===========================
 loc   name        vertical                     along-track
=====  ==========  ===========================  ===========================
 1     LO          ḣ = β8 (climb)               s constant
 2     R0V-RCF     ḧ = -β9                      s̈ = β10
 3     M0V-RCF     ḣ = 0                        s̈ = β10
 4     R0V-MCF     ḧ = -β9                      ṡ = cruise (β2)
 5     M0V-MCF     ḣ = 0                        ṡ = cruise (β2)
 6     L-R0F       ḣ = -β4                      s̈ = -a_stop (≈ β11)
 7     L-HLZ       ḣ = -β4                      s constant
 8     FA-HLZ      h = β7, ḣ = 0                s constant
=====  ==========  ===========================  ===========================

Guards (interpretation of the missing Figure 4; reasons in docs/automaton.md):

- 1 → 2  measured load height ≥ β1 (lift-off threshold);
- R0V → M0V (2→3, 4→5)  reference vertical speed ḣ ≤ 0; jump sets ḣ = 0;
- RCF → MCF (2→4, 3→5)  reference forward speed ṡ ≥ β2; jump sets ṡ = β2;
  (2 → 5 when both hold in the same step);
- 2, 3, 4, 5 → 6  the landing zone is close: remaining distance ``D - s ≤ ṡ² / (2 β11)``;
  the jump sets ḣ = -β4 and the deceleration ``a_stop = ṡ² / (2 (D - s))`` (≥ β11 by at most
  one step's travel) so that the reference stops exactly on the landing point. From 2, 3, 4
  this is the paper's early jump for a landing zone close to the lift-off point;
- 6 → 7  reference forward speed reaches 0 (the step is cut at the stop; ṡ = 0, s = D);
- 7 → 8  measured load height ≤ β6; the jump sets h = β7, ḣ = 0.

Extended automaton (``TrajConst.extended``, on for the ``realistic`` plant; docs/automaton.md):

- 11 M0V-R0F (ḣ = 0, s̈ = -a_stop): the guard from 2-5 leads here instead of to 6, so the load
  decelerates at its cruise height; 11 → 6 as soon as the remaining stopping time is no longer
  than the descent at β4 to β6 (``β4 ṡ / a_stop ≤ h - β6``), so the load cannot reach the ground
  before the stop. At the paper's speeds this holds at once and 11 → 6 is taken in the same
  step (the paper's path); from 3.5 m/s the paper's automaton commands the load below the
  ground, this one holds the height until the stop is near.
- 9 TU, 10 LT (before 1) and 12 SL, 13 QL, 14 OFF (after 8) are quad-referenced locations of
  ``companion.ground_ops``; this module only names them and holds its state while they run.

A transit-only mission (the paper's second simulation) never takes the guards to 6.

Multi-leg routes (``TrajConst.legs``, ``companion.route_follow``; docs/automaton.md, "Multi-leg
routes"): ``s`` runs along the current leg ``leg`` from its origin (``route_follow.origin``).
Every leg but the last is flown stop-and-go with the paper's activities and guards, its own
cruise speed in place of β2, and the guard to 6 leading to 15 instead:

- 15 WD (ḣ = 0, s̈ = -a_stop): decelerate onto the waypoint (the guard and ``a_stop`` of 2-5 → 6
  with the leg's length); 15 → 16 when ṡ reaches 0 (the step is cut at the stop, s = D_leg);
- 16 WH (hover): after the leg's hold → 17 if the waypoint places the load; → 19 on the next
  leg (s = 0: the same point) if it releases load; else → 3 on the next leg (s = 0, ṡ = 0: the
  paper's M0V-RCF accelerates at β10 along the new direction);
- 19 WR (hover after a release): after the waypoint's settle time → 3 (the mass estimate
  converges while the load hangs at rest, not while the next leg accelerates);
- 17 PD (ḣ = -β4): descend until the measured load height ≤ β6 → 18 (h = β7, as 7 → 8);
- 18 PR (rest): after the leg's rest time → 1 LO on the next leg (the paper's lift-off climbs
  at β8 from where the load rests, then 2 accelerates along the new leg).

A release at a waypoint is fired by the harness when ``leg`` passes the waypoint's index (on
entering 19 after the hold, or 1 after the place's rest). With no legs (``TrajConst.legs`` empty) none of this is
reachable and the automaton is the paper's, operation for operation.
The activities are constant-acceleration or constant-velocity, so each step is integrated
exactly (no integration error in the reference).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from companion import route_follow as rf
from longline.base import vec as v
from longline.base.jit import njit
from longline.base.vec import Vec3

LO, R0V_RCF, M0V_RCF, R0V_MCF, M0V_MCF, L_R0F, L_HLZ, FA_HLZ = 1, 2, 3, 4, 5, 6, 7, 8
TU, LT, M0V_R0F, SL, QL, OFF = 9, 10, 11, 12, 13, 14
WD, WH, PD, PR, WR = 15, 16, 17, 18, 19  # multi-leg routes (companion.route_follow)
LOCATION_NAMES = {1: "LO", 2: "R0V-RCF", 3: "M0V-RCF", 4: "R0V-MCF", 5: "M0V-MCF",
                  6: "L-R0F", 7: "L-HLZ", 8: "FA-HLZ",
                  9: "TU", 10: "LT", 11: "M0V-R0F", 12: "SL", 13: "QL", 14: "OFF",
                  15: "WD", 16: "WH", 17: "PD", 18: "PR", 19: "WR"}


class TrajConst(NamedTuple):
    """Mission geometry and betas as the compiled automaton takes them."""

    start: Vec3  # start point on the ground (world, z up) [m]
    t: Vec3  # unit horizontal direction start -> landing point
    distance_m: float  # D, horizontal distance start -> landing point
    transit_only: bool
    liftoff_height_m: float  # beta1
    cruise_speed_m_s: float  # beta2
    descent_speed_m_s: float  # beta4
    touchdown_height_m: float  # beta6
    final_height_m: float  # beta7
    climb_rate_m_s: float  # beta8
    vertical_decel_m_s2: float  # beta9
    forward_accel_m_s2: float  # beta10
    forward_decel_m_s2: float  # beta11
    extended: bool  # locations 9-14 (real ground, landing from any cruise speed)
    # multi-leg route: one row per leg (columns companion.route_follow.L_*); no rows: the
    # paper's one leg start -> landing point. With legs, start/t are the first leg's origin and
    # direction (t stays the body x axis, b1 of eq 28) and distance_m the route's length.
    legs: np.ndarray = rf.NO_ROUTE


class AutomatonState(NamedTuple):
    loc: int
    s: float  # along-track reference position [m]
    ds: float  # along-track reference speed [m/s]
    dds: float  # along-track reference acceleration [m/s^2] (held in 6: a_stop)
    h: float  # reference height above the ground [m]
    dh: float  # reference vertical speed [m/s]
    leg: int = 0  # current leg of a multi-leg route (0: the paper's only leg)
    t_w: float = 0.0  # time spent in 16 WH or 18 PR [s]


class Reference(NamedTuple):
    p: Vec3  # p_ld [m]
    v: Vec3  # ṗ_ld [m/s]
    a: Vec3  # p̈_ld [m/s^2]
    loc: int


@njit
def initial_state(tc):
    """Location 1 at the start point, climbing at β8."""
    return AutomatonState(LO, 0.0, 0.0, 0.0, 0.0, tc.climb_rate_m_s, 0, 0.0)


@njit
def _vertical_accel(loc, tc):
    if loc == R0V_RCF or loc == R0V_MCF:
        return -tc.vertical_decel_m_s2
    return 0.0


@njit
def _along_accel(st, tc):
    if st.loc == R0V_RCF or st.loc == M0V_RCF:
        return tc.forward_accel_m_s2
    if st.loc == L_R0F or st.loc == M0V_R0F or st.loc == WD:
        return st.dds
    return 0.0


@njit
def reference(st, tc):
    """``p_ld, ṗ_ld, p̈_ld`` in the world frame for the automaton state ``st``."""
    t = rf.direction(tc, st.leg)
    p = v.add(v.axpy(st.s, t, rf.origin(tc, st.leg)), (0.0, 0.0, st.h))
    vel = v.add(v.scale(st.ds, t), (0.0, 0.0, st.dh))
    acc = v.add(v.scale(_along_accel(st, tc), t), (0.0, 0.0, _vertical_accel(st.loc, tc)))
    return Reference(p, vel, acc, st.loc)


@njit
def _landing_zone_close(s, ds, d_m, tc):
    """Guard to 6 (15 on a leg that ends at a waypoint): the remaining distance to the leg's end
    ``d_m`` is within the stopping distance at β11."""
    return d_m - s <= ds * ds / (2.0 * tc.forward_decel_m_s2)


@njit
def _descent_fits(h, ds, dds, tc):
    """Guard 11 → 6: the stop comes no later than the descent at β4 from ``h`` reaches β6."""
    t_stop = ds / -dds if dds < 0.0 else 0.0
    return tc.descent_speed_m_s * t_stop <= h - tc.touchdown_height_m + 1e-12


@njit
def step(st, dt, load_s_m, load_h_m, tc):
    """Advance the reference by ``dt`` [s] in the current location, then take the guards.

    ``load_s_m`` and ``load_h_m`` are the measured load's along-track position and height
    (the automaton's inputs w of Sec. 5.4). Returns the new ``AutomatonState``.
    """
    loc = st.loc
    leg = st.leg
    t_w = st.t_w
    # --- flow: exact integration of the location's activity over dt ---
    ah = _vertical_accel(loc, tc)
    h = st.h + st.dh * dt + 0.5 * ah * dt * dt
    dh = st.dh + ah * dt
    a_s = _along_accel(st, tc)
    s = st.s + st.ds * dt + 0.5 * a_s * dt * dt
    ds = st.ds + a_s * dt
    if loc >= TU and loc <= OFF and loc != M0V_R0F:  # quad-referenced: companion.ground_ops flies them
        return st
    if (loc == L_R0F or loc == M0V_R0F or loc == WD) and ds <= 0.0:  # cut the step where the speed reaches zero
        s = st.s + st.ds * st.ds / (2.0 * -a_s) if a_s < 0.0 else st.s
        ds = 0.0
    dds = st.dds
    vc = rf.speed(tc, leg)  # β2 for the paper's one leg
    d_leg = rf.length(tc, leg)  # D for the paper's one leg
    last = rf.is_last(tc, leg)
    # --- guards and jumps ---
    if loc == LO:
        if load_h_m >= tc.liftoff_height_m:
            loc = R0V_RCF
    elif loc == R0V_RCF or loc == M0V_RCF or loc == R0V_MCF:
        vert_done = loc == M0V_RCF or dh <= 0.0
        fwd_done = loc == R0V_MCF or ds >= vc
        if vert_done:
            dh = 0.0
        if fwd_done:
            ds = vc
        if vert_done and fwd_done:
            loc = M0V_MCF
        elif vert_done:
            loc = M0V_RCF
        elif fwd_done:
            loc = R0V_MCF
    if (loc >= R0V_RCF and loc <= M0V_MCF and last and not tc.transit_only
            and _landing_zone_close(s, ds, d_leg, tc)):
        loc = L_R0F
        dh = -tc.descent_speed_m_s
        rem = d_leg - s
        dds = -ds * ds / (2.0 * rem) if rem > 1e-9 else -tc.forward_decel_m_s2
        if rem <= 1e-9:
            ds = 0.0
        if tc.extended and not _descent_fits(h, ds, dds, tc):
            loc = M0V_R0F
            dh = 0.0
    elif loc >= R0V_RCF and loc <= M0V_MCF and not last and _landing_zone_close(s, ds, d_leg, tc):
        loc = WD  # stop-and-go: decelerate onto the waypoint at its height (a climb still
        dh = 0.0  # running, a waypoint nearer than the climb takes, is cut: ḣ := 0)
        rem = d_leg - s
        dds = -ds * ds / (2.0 * rem) if rem > 1e-9 else -tc.forward_decel_m_s2
        if rem <= 1e-9:
            ds = 0.0
    elif loc == M0V_R0F and _descent_fits(h, ds, dds, tc):
        loc = L_R0F
        dh = -tc.descent_speed_m_s
    elif (loc == L_R0F or loc == M0V_R0F) and ds <= 0.0:
        loc = L_HLZ
        ds = 0.0
        dds = 0.0
        dh = -tc.descent_speed_m_s  # (already so when coming from 6)
    elif loc == L_HLZ and load_h_m <= tc.touchdown_height_m:
        loc = FA_HLZ
        h = tc.final_height_m
        dh = 0.0
    elif loc == WD and ds <= 0.0:
        loc = WH
        s = d_leg
        ds = 0.0
        dds = 0.0
        t_w = 0.0
    elif loc == WH:
        t_w = t_w + dt
        if t_w >= rf.hold_s(tc, leg):
            if rf.place(tc, leg):
                loc = PD
                dh = -tc.descent_speed_m_s
            else:  # the next leg (at its origin: the same point), after a release first 19 WR
                loc = WR if rf.release(tc, leg) else M0V_RCF
                leg = leg + 1
                s = 0.0
            t_w = 0.0
    elif loc == WR:
        t_w = t_w + dt
        if t_w >= rf.rest_s(tc, leg - 1):  # the paper's M0V-RCF from rest on the waypoint
            loc = M0V_RCF
            t_w = 0.0
    elif loc == PD and load_h_m <= tc.touchdown_height_m:
        loc = PR
        h = tc.final_height_m
        dh = 0.0
        t_w = 0.0
    elif loc == PR:
        t_w = t_w + dt
        if t_w >= rf.rest_s(tc, leg):  # the load is released (harness); climb: the paper's LO
            loc = LO
            leg = leg + 1
            s = 0.0
            dh = tc.climb_rate_m_s
            t_w = 0.0
    return AutomatonState(loc, s, ds, dds, h, dh, leg, t_w)
