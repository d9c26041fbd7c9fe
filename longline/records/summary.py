"""A flight's record and the figures of its ``summary.json`` (docs/sim.md defines each).

One record type for every harness: the in-process simulator returns a :class:`FlightRecord`
(``longline.sim.run.run``), the MAVLink companion makes one from the rows it logged
(``companion.node.record``); both are summed up by :func:`summarize`. Pure: arrays in, a dict
out, no files (``longline.records.logfile`` writes them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.automaton import LOCATION_NAMES
from companion.safety import is_within_envelope
from longline.records.columns import C_ROT, COLUMNS, INDEX, SETTLE_BAND
from mission.schema import Mission


#: what ``status`` says happened (docs/sim.md "summary.json"): the simulator ends completed, timeout
#: or diverged; the companion also landed-early (a land command before the mission's end), aborted
#: (an abort command, a signal, the geofence: ``reason`` says which), overran (completed, but the
#: control loop lost more than its limit of periods), link-lost (the autopilot's heartbeat, or the
#: autopilot itself: a reboot), landing-timeout (no disarm after the land command)
STATUSES = ("completed", "overran", "landed-early", "aborted", "diverged", "timeout", "link-lost",
            "landing-timeout")
#: flown to the mission's end: the landing error and the stability verdict mean something
FLOWN_TO_END = ("completed", "overran")
#: cut short from outside (an operator, the link): whether the law held over the mission is unknown
CUT_SHORT = ("landed-early", "aborted", "link-lost")


@dataclass(frozen=True, slots=True)
class FlightRecord:
    """A flown mission: its log and how it ended."""

    mission: Mission
    log: np.ndarray  # one row per logged step, columns longline.records.columns.COLUMNS
    status: str  # completed | timeout | diverged | aborted | ... (the harness's end)
    event_steps: tuple[int, ...]  # row after which each mass event applied (-1: never)
    wall_time_s: float


def settling(t: np.ndarray, m_hat: np.ndarray, m_true: np.ndarray, i0: int, i1: int):
    """Seconds from row i0 until m̂ first enters ±2 % of the true mass, and the overshoot after."""
    band = SETTLE_BAND * m_true[i0:i1]
    inside = np.nonzero(np.abs(m_hat[i0:i1] - m_true[i0:i1]) <= band)[0]
    if len(inside) == 0:
        return None, None
    j = i0 + int(inside[0])
    over = float(max(0.0, np.max(m_hat[j:i1] - m_true[j:i1])))
    return float(t[j] - t[i0]), over


def mass_events(r: FlightRecord, t: np.ndarray, L: np.ndarray, c: dict) -> tuple[list, list, list, list]:
    """Per entry — the start, then each of ``r.event_steps`` in its order — the time, the true
    mass after it, the estimate's settling time and overshoot (``settling``, until the next mass
    change that happened). An event that never fired (step -1, or past the log's end) has
    ``None`` in all four: it is not an event at t = 0, and the start's settling stays the start's."""
    n = len(t)
    fired = {i: k + 1 for i, k in enumerate(r.event_steps) if k >= 0 and k + 1 < n}
    bounds = sorted(set(fired.values()) - {0})
    m_hat, m_true = L[:, c["mass_est_kg"]], L[:, c["mass_true_kg"]]

    def figures(i0: int) -> tuple:
        i1 = next((b for b in bounds if b > i0), n)
        s, o = settling(t, m_hat, m_true, i0, i1)
        return (round(float(t[i0]), 6), float(m_true[i0]), None if s is None else round(s, 6),
                None if o is None else round(o, 9))

    rows = [figures(0) if n else (None, None, None, None)]
    rows += [figures(fired[i]) if i in fired else (None, None, None, None) for i in range(len(r.event_steps))]
    return [list(col) for col in zip(*rows)]  # type: ignore[return-value]


def summarize(r: FlightRecord) -> dict[str, Any]:
    """The figures of ``summary.json`` (docs/sim.md defines each)."""
    m, L = r.mission, r.log
    c = INDEX
    t = L[:, c["t_s"]]
    loc = L[:, c["location"]].astype(int)
    sim_time = float(t[-1]) if len(t) else 0.0
    ev_time, ev_mass, settle, over = mass_events(r, t, L, c)
    e_p = L[:, c["load_pos_err_m"]]
    by_loc = {str(k): float(np.max(e_p[loc == k])) for k in sorted(set(loc.tolist()))}
    landing_error = None
    if m.phases == "full" and len(t):
        lp = m.landing
        landing_error = float(math.hypot(L[-1, c["load_x_m"]] - lp.x_m, L[-1, c["load_y_m"]] - lp.y_m))
    # columns a companion flying a real autopilot cannot know (moments, tension, true mass) may be
    # NaN; everything else must be finite
    unknowable = {c["tau_x_n_m"], c["tau_y_n_m"], c["tau_z_n_m"], c["tension_n"], c["mass_true_kg"],
                  c["e_r_x"], c["e_r_y"], c["e_r_z"]} | {c[n] for n in COLUMNS[C_ROT:]}  # + plant extras
    known = [i for i in range(L.shape[1]) if i not in unknowable]
    finite = bool(np.all(np.isfinite(L[:, known])))
    # --- full release (issue 12 item 3; docs/robust-control.md §7): once the true mass is 0 the
    # load is gone: the load error says nothing, the quad's landing is judged instead
    m_tr = L[:, c["mass_true_kg"]]
    gone = np.zeros(len(t), dtype=bool) if m.phases != "full" else (m_tr <= 0.0)
    full_release = None
    if gone.any():
        k0 = int(np.argmax(gone))
        lp = m.landing
        q_err = float(math.hypot(L[-1, c["quad_x_m"]] - lp.x_m, L[-1, c["quad_y_m"]] - lp.y_m))
        full_release = {"t_s": float(t[k0]), "load_rest_m": [float(L[-1, c[f"load_{a}_m"]]) for a in "xyz"],
                        "quad_landing_error_m": q_err}
        landing_error = q_err  # the quad's: the load rests where it fell
    keep = ~gone
    max_err = float(np.max(e_p[keep])) if keep.any() else math.inf
    max_psi_q = float(np.max(L[keep, c["psi_q"]])) if keep.any() else math.inf
    stable = (r.status in FLOWN_TO_END and finite
              and bool(is_within_envelope(max_psi_q, max_err, m.sim.stable_max_load_err_m))
              and (full_release is None or full_release["quad_landing_error_m"] < m.sim.stable_max_load_err_m))
    # --- end full release
    if r.status not in FLOWN_TO_END:  # issue 16 item 4: only where they mean something
        landing_error = None  # not flown to the landing point
    if r.status in CUT_SHORT:
        stable = None  # cut short from outside: unknown
    tau = L[:, c["tau_x_n_m"]:c["tau_z_n_m"] + 1]
    visits = [int(loc[0])] + [int(b) for a, b in zip(loc[:-1], loc[1:]) if a != b] if len(t) else []
    return {
        "schema": "longline.summary/1",
        "mission": m.name,
        "status": r.status,
        "stable": stable,
        "sim_time_s": sim_time,
        "wall_time_s": r.wall_time_s,
        "realtime_factor": sim_time / r.wall_time_s if r.wall_time_s > 0 else None,
        "physics_rate_hz": m.sim.physics_rate_hz,
        "companion_rate_hz": m.companion.rate_hz,
        "final_location": int(loc[-1]) if len(t) else None,
        "final_location_name": LOCATION_NAMES.get(int(loc[-1])) if len(t) else None,
        "locations_visited": visits,
        "landing_error_m": landing_error,
        "full_release": full_release,  # None, or when, where the load rests, the quad's landing error
        "mass_event_times_s": ev_time,
        "mass_true_kg": ev_mass,
        "mass_settle_s": settle,
        "mass_overshoot_kg": over,
        "mass_events_fired": [x is not None for x in ev_time[1:]],
        "mass_final_estimate_kg": float(L[-1, c["mass_est_kg"]]),
        "max_load_pos_err_m": max_err,
        "max_load_pos_err_m_by_location": by_loc,
        "max_psi_q": max_psi_q,
        "max_psi_r": float(np.max(L[:, c["psi_r"]])),
        "peak_thrust_n": float(np.max(np.abs(L[:, c["thrust_n"]]))),
        "peak_moment_n_m": float(np.nanmax(np.abs(tau))) if np.any(np.isfinite(tau)) else None,
        "min_load_z_m": float(np.min(L[:, c["load_z_m"]])),
        **realistic_figures(r, L, c, loc),
    }


def realistic_figures(r: FlightRecord, L: np.ndarray, c: dict, loc: np.ndarray) -> dict[str, Any]:
    """Figures of the realistic plant: bodies vs the ground, rotors vs their limits, the mass
    estimate in cruise (location 5, from 3 s after each mass change). ``{}`` for the paper plant."""
    m = r.mission
    if not m.realistic or not len(L):
        return {}
    ground = m.start.z_m
    rot = L[:, c["rotor1_n"]:c["rotor4_n"] + 1]
    f_max, f_min = m.plant.rotors.max_thrust_per_rotor_n, m.plant.rotors.min_thrust_per_rotor_n
    t = L[:, c["t_s"]]
    changes = [t[k + 1] for k in r.event_steps if 0 <= k + 1 < len(t)]
    cruise = loc == 5
    for tc in changes:
        cruise &= ~((t >= tc) & (t < tc + 3.0))
    m_true, m_hat = L[:, c["mass_true_kg"]], L[:, c["mass_est_kg"]]
    err = np.abs(m_hat[cruise] - m_true[cruise]) / m_true[cruise] if cruise.any() else np.array([])
    quad_low = L[:, c["quad_z_m"]] - m.plant.ground.skid_height_m
    return {
        "plant_model": "realistic",
        "min_body_z_m": float(min(np.min(L[:, c["load_z_m"]]), np.min(quad_low)) - ground),
        "max_rotor_thrust_n": float(np.max(rot)),
        "min_rotor_thrust_n": float(np.min(rot)),
        "rotor_limits_n": [f_min, f_max],
        "rotors_within_limits": bool(np.all(rot <= f_max + 1e-9) and np.all(rot >= f_min - 1e-9)),
        "rotor_saturated_fraction": float(np.mean(np.any(rot >= f_max - 1e-6, axis=1))),
        "max_tension_n": float(np.max(L[:, c["tension_n"]])),
        "min_tension_n": float(np.min(L[:, c["tension_n"]])),
        "mass_cruise_max_error_pct": float(100.0 * np.max(err)) if len(err) else None,
        "mass_cruise_mean_error_pct": float(100.0 * np.mean(err)) if len(err) else None,
        "quad_landed_disarmed": bool(loc[-1] == 14),
    }
