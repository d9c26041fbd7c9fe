"""Several physics steps of offboard flight in one compiled call (docs/performance.md).

``sitl_plant.autopilot.step`` advances one physics step in the interpreter: a mode check, three
calls into compiled code (the attitude matrix, the offboard tick, the RK4 step) and a new
``VehicleState``, ~50 µs; a lockstep period of 4 ms at 1 kHz physics took four of them. While the
vehicle flies offboard on a held setpoint, nothing can happen between two telemetry instants
but the physics, so :func:`advance_offboard` runs those steps in one call of :func:`offboard_run`,
the same compiled functions in the same order (``offboard_tick`` of eqs (30)-(33), then
``rk4_step``), so the states are bit-for-bit those of stepping one at a time
(``tests/processes/test_physics_batch.py``). Everything else — the stand, takeoff, HOLD/LAND, the failsafe,
the realistic plant — stays on ``autopilot.step``: :func:`advance_offboard` returns None then.
"""

from __future__ import annotations

from dataclasses import replace

from longline.base.jit import njit
from longline.base.vec import quat_to_mat
from sitl_plant import autopilot as ap
from sitl_plant.dynamics import rk4_step
from sitl_plant.offboard import offboard_tick


@njit
def offboard_run(s, rate_ff, quat_d, w_d, thrust_n, m_l, dt, n, ac, pc):
    """``n`` physics steps of ``dt`` [s] on the held setpoint (``quat_d`` body → world, ``w_d``
    [rad/s], ``thrust_n`` [N]) with load mass ``m_l``: ``(plant state, rate_ff, f, tau)`` after
    the last, as ``autopilot.step`` computes them one by one."""
    r_d = quat_to_mat(quat_d)
    f = thrust_n
    tau = (0.0, 0.0, 0.0)
    for _ in range(n):
        rate_ff, att, f = offboard_tick(rate_ff, quat_to_mat(s.quat), s.w_q, r_d, w_d, thrust_n, dt, ac, True)
        tau = att.tau
        s = rk4_step(s, f, tau, m_l, dt, pc)
    return s, rate_ff, f, tau


def can_batch(st: ap.VehicleState, c: ap.Consts, n: int) -> bool:
    """True when ``n`` steps from ``st`` are physics only: the paper's plant airborne in OFFBOARD
    on an attitude setpoint that stays fresh (no failsafe) through the last of them."""
    sp = st.sp
    return (n >= 1 and c.rc is None and st.armed and st.mode == ap.MODE_OFFBOARD and not st.pinned
            and not st.failsafe and sp is not None and sp.quat_d is not None
            and st.t_us + (n - 1) * c.dt_us - sp.t_us <= c.mp.offboard_loss_timeout_s * 1e6)


def advance_offboard(st: ap.VehicleState, c: ap.Consts, n: int) -> ap.VehicleState | None:
    """The vehicle ``n`` physics steps later (no events can occur), or None when those steps are
    not physics only (:func:`can_batch`): then step with ``autopilot.step``."""
    if not can_batch(st, c, n):
        return None
    sp = st.sp
    s, rate_ff, f, tau = offboard_run(st.plant, st.rate_ff, sp.quat_d, sp.w_d, sp.thrust_n, st.m_l,
                                      c.dt_us * 1e-6, n, c.ac, c.pc)
    return replace(st, t_us=st.t_us + n * c.dt_us, plant=s, rate_ff=rate_ff, last_thrust_n=f, last_tau=tau)


def warm_up(c: ap.Consts) -> None:
    """Load (or compile) :func:`offboard_run` before a server starts its clock."""
    st = ap.initial(c, 0.05)
    s = st.plant
    offboard_run(s, st.rate_ff, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0, st.m_l, c.dt_us * 1e-6, 1, c.ac, c.pc)
