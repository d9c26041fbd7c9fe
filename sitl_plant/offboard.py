"""The autopilot's offboard tick: one physics step of following a held attitude setpoint.

The setpoint (desired attitude R_d, desired body rate ω_d, thrust) is held between the
companion's updates; every physics step the angular-acceleration feed-forward ω̇_d of eq (33)
is advanced (a filtered finite difference of the held ω_d, ``longline.base.filters``) and the
attitude loop of eqs (30)-(33) (``sitl_plant.attitude``) gives the moment; the thrust is the
setpoint's. Used by the emulated autopilot (``sitl_plant.autopilot``), the in-process kernel
(``longline.sim.kernel``) and the fault model (``longline.sim.faultsim``). Compiled.
"""

from __future__ import annotations

from longline.base import vec as v
from longline.base.filters import deriv3_step
from longline.base.jit import njit
from sitl_plant.attitude import AttitudeOutput, attitude_control, rate_control

_ZERO3 = (0.0, 0.0, 0.0)


@njit
def offboard_tick(rate_ff, r, w_q, r_d, w_d, thrust_n, dt_s, ac, track_attitude=True):
    """``(rate_ff, att, thrust_n)`` for one physics step of ``dt_s`` [s] on a held setpoint.

    ``rate_ff``: the ``Deriv3`` of ω_d (its ``d`` is ω̇_d); ``r``: attitude (matrix) and ``w_q``
    body rate as the autopilot senses them; ``r_d``, ``w_d`` [rad/s], ``thrust_n`` [N]: the
    setpoint; ``ac``: ``AttitudeConst``. ``track_attitude=False`` (SET_ATTITUDE_TARGET ignoring
    the attitude) flies the body-rate loop instead: ``att.tau`` from ``rate_control``, ``e_r = 0``,
    ``r_d`` unused."""
    rate_ff = deriv3_step(rate_ff, w_d, dt_s, ac.rate_ff_tau_s)
    if track_attitude:
        att = attitude_control(r, w_q, r_d, w_d, rate_ff.d, ac)
    else:
        att = AttitudeOutput(rate_control(w_q, w_d, rate_ff.d, ac), _ZERO3, v.sub(w_q, w_d))
    return rate_ff, att, thrust_n
