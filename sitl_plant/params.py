"""Declared parameters of the plant: the vehicle's true physics and its autopilot's inner loop.

Defaults are the paper's Table 2 (vehicle) and Table 3 (k5, k6, epsilon of the attitude loop).
These are the *true* values the simulated world uses; the companion has its own model
(``companion.params.ModelParams``) so that model mismatch can be simulated.
"""

from __future__ import annotations

from typing import NamedTuple

from longline.params import Params, param


class VehicleParams(Params):
    """Quadrotor + point-mass load on a massless rigid cable (paper Sec. 2, Table 2)."""

    quad_mass_kg: float = param(0.42, "kg", gt=0.0, le=100.0, doc="m_q, quadrotor mass (Table 2)")
    inertia_x_kg_m2: float = param(2.2383e-3, "kg m^2", gt=0.0, le=10.0, doc="J_x (Table 2)")
    inertia_y_kg_m2: float = param(2.9858e-3, "kg m^2", gt=0.0, le=10.0, doc="J_y (Table 2)")
    inertia_z_kg_m2: float = param(4.8334e-3, "kg m^2", gt=0.0, le=10.0, doc="J_z (Table 2)")
    cable_length_m: float = param(0.75, "m", gt=0.0, le=50.0, doc="l, cable length (Table 2)")
    load_mass_kg: float = param(0.085, "kg", gt=0.0, le=100.0,
                                doc="m_l, true initial load mass (unknown to the controller)")
    gravity_m_s2: float = param(9.81, "m/s^2", gt=0.0, le=30.0, doc="g")


class AutopilotParams(Params):
    """The autopilot's inner attitude loop, eqs (30)-(33), gains of Table 3."""

    k5: float = param(1e-4, "N m rad^-1 (times eps^2)", gt=0.0, le=1.0, doc="rotation gain k5 (Table 3)")
    k6: float = param(2e-4, "N m s rad^-1 (times eps)", gt=0.0, le=1.0,
                      doc="angular-velocity gain k6 (Table 3)")
    epsilon: float = param(1e-2, "-", gt=0.0, le=1.0, doc="epsilon of eq (33) (Table 3)")
    rate_ff_tau_s: float = param(0.02, "s", ge=0.0, le=1.0,
                                 doc="time constant of the filtered finite difference that gives "
                                     "the angular-acceleration feed-forward d(omega_qd)/dt of eq (33)")


class PlantConst(NamedTuple):
    """Immutable plant constants as the compiled core takes them (SI units)."""

    m_q: float
    jx: float
    jy: float
    jz: float
    l: float
    g: float


class AttitudeConst(NamedTuple):
    """Attitude-loop constants: gains k_R = k5/eps^2, k_w = k6/eps and the inertia J.

    The autopilot uses the vehicle's inertia (a real autopilot is tuned for its airframe)."""

    k_r: float
    k_w: float
    jx: float
    jy: float
    jz: float
    rate_ff_tau_s: float


def plant_const(v: VehicleParams) -> PlantConst:
    return PlantConst(v.quad_mass_kg, v.inertia_x_kg_m2, v.inertia_y_kg_m2, v.inertia_z_kg_m2,
                      v.cable_length_m, v.gravity_m_s2)


def attitude_const(a: AutopilotParams, v: VehicleParams) -> AttitudeConst:
    return AttitudeConst(a.k5 / a.epsilon**2, a.k6 / a.epsilon, v.inertia_x_kg_m2,
                         v.inertia_y_kg_m2, v.inertia_z_kg_m2, a.rate_ff_tau_s)


class VehicleModeParams(Params):
    """The emulated autopilot around the attitude loop: thrust scale, failsafe, hold and land."""

    max_thrust_n: float = param(10.0, "N", gt=0.0, le=1e4,
                                doc="thrust at normalised thrust 1 (SET_ATTITUDE_TARGET.thrust)")
    offboard_loss_timeout_s: float = param(1.0, "s", gt=0.0, le=60.0,
                                           doc="no setpoint for this long in OFFBOARD: failsafe "
                                               "(PX4's COM_OF_LOSS_T)")
    failsafe_hold_s: float = param(2.0, "s", ge=0.0, le=600.0,
                                   doc="failsafe: hold position this long, then land")
    land_speed_m_s: float = param(0.3, "m/s", gt=0.0, le=5.0, doc="descent speed of LAND")
    disarm_after_land_s: float = param(2.0, "s", ge=0.0, le=60.0,
                                       doc="auto-disarm this long after touchdown (COM_DISARM_LAND)")
    hold_pos_gain: float = param(1.0, "1/s", gt=0.0, le=20.0, doc="HOLD/LAND position gain")
    hold_vel_gain: float = param(2.0, "1/s", gt=0.0, le=50.0, doc="HOLD/LAND velocity gain")
    hold_int_gain: float = param(1.0, "1/s^2", ge=0.0, le=50.0, doc="HOLD/LAND velocity integral gain")
    max_tilt_deg: float = param(25.0, "deg", gt=0.0, le=80.0, doc="HOLD/LAND tilt limit")
    gripper_release_kg: float = param(0.0, "kg", ge=0.0, le=100.0,
                                      doc="mass dropped by DO_GRIPPER release; 0: the whole load")
    ground_z_m: float = param(0.0, "m", ge=-1e4, le=1e4, doc="ground height (world z up)")


class PlantConfig(Params):
    """Everything ``longline plant`` runs with (``--config FILE`` takes this as YAML/JSON)."""

    vehicle: VehicleParams = VehicleParams()
    autopilot: AutopilotParams = AutopilotParams()
    modes: VehicleModeParams = VehicleModeParams()
    physics_rate_hz: float = param(1000.0, "Hz", ge=100.0, le=20000.0, doc="RK4 step rate")
    lockstep_period_ms: int = param(4, "ms", ge=1, le=1000,
                                    doc="lockstep: simulated time advanced per client setpoint")
    lockstep_timeout_s: float = param(0.5, "s", gt=0.0, le=60.0,
                                      doc="lockstep: wall time without a setpoint, while flying, "
                                          "after which the plant runs in real time (failsafe)")
    load_odometry_rate_hz: float = param(100.0, "Hz", gt=0.0, le=1000.0,
                                         doc="ODOMETRY of the load (load-tracker component)")
    origin_lat_deg: float = param(47.397742, "deg", ge=-90.0, le=90.0,
                                  doc="geodetic origin (home) latitude; PX4 SITL's default")
    origin_lon_deg: float = param(8.545594, "deg", ge=-180.0, le=180.0, doc="home longitude")
    origin_alt_m: float = param(488.0, "m", ge=-500.0, le=9000.0, doc="home altitude (AMSL)")
