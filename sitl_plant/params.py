"""Declared parameters of the plant: the vehicle's true physics and its autopilot's inner loop.

Defaults are the paper's Table 2 (vehicle) and Table 3 (k5, k6, epsilon of the attitude loop).
These are the *true* values the simulated world uses; the companion has its own model
(``companion.params.ModelParams``) so that model mismatch can be simulated.
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

from pydantic import Field, StrictFloat, model_validator

from longline.base.params import Params, param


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
    model_inertia_x_kg_m2: float | None = param(None, "kg m^2", gt=0.0, le=10.0,
                                                doc="the autopilot's inertia model J_x; None: the vehicle's")
    model_inertia_y_kg_m2: float | None = param(None, "kg m^2", gt=0.0, le=10.0,
                                                doc="the autopilot's inertia model J_y; None: the vehicle's")
    model_inertia_z_kg_m2: float | None = param(None, "kg m^2", gt=0.0, le=10.0,
                                                doc="the autopilot's inertia model J_z; None: the vehicle's")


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
    """The loop's constants; its inertia is ``a.model_inertia_*`` where set, else the vehicle's."""
    jx = v.inertia_x_kg_m2 if a.model_inertia_x_kg_m2 is None else a.model_inertia_x_kg_m2
    jy = v.inertia_y_kg_m2 if a.model_inertia_y_kg_m2 is None else a.model_inertia_y_kg_m2
    jz = v.inertia_z_kg_m2 if a.model_inertia_z_kg_m2 is None else a.model_inertia_z_kg_m2
    return AttitudeConst(a.k5 / a.epsilon**2, a.k6 / a.epsilon, jx, jy, jz, a.rate_ff_tau_s)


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


# --------------------------------------------------------------------------- the realistic plant

Vec3Param = tuple[StrictFloat, StrictFloat, StrictFloat]


def _vec3(unit: str, doc: str):
    """A 3-vector parameter (x, y, z; world z up, or body FLU where the doc says so)."""
    return Field((0.0, 0.0, 0.0), strict=False, description=doc, json_schema_extra={"unit": unit})


class RotorParams(Params):
    """Four rotors in X configuration (PX4 numbering), thrust and yaw-drag per rotor, first-order
    motor lag. Defaults: an F330-class frame (330 mm motor-to-motor diagonal) with 8" props on
    2212-class motors, sized by the rule thrust-to-weight ≈ 2 with the heaviest (0.3 kg) load:
    4 x 3.6 N = 14.4 N for 0.72 kg (7.06 N). κ = 0.016 m is the torque-to-thrust ratio
    C_Q D / C_T of a typical 8" propeller (C_T ≈ 0.11, C_Q ≈ 0.008, D = 0.2 m); the motor time
    constant 0.03 s sits in the 12.5-25 ms (up/down) of PX4's Gazebo motor model and the 20-40 ms
    measured on small ESC + motor sets (docs/plant-realistic.md)."""

    arm_length_m: float = param(0.165, "m", gt=0.01, le=2.0, doc="body centre to rotor axis")
    yaw_moment_coeff_m: float = param(0.016, "m", gt=0.0, le=0.5,
                                      doc="kappa: rotor drag torque = kappa * rotor thrust")
    max_thrust_per_rotor_n: float = param(3.6, "N", gt=0.0, le=1e3, doc="thrust of one rotor at full throttle")
    min_thrust_per_rotor_n: float = param(0.0, "N", ge=0.0, le=1e3, doc="thrust of one rotor at idle")
    motor_time_constant_s: float = param(0.03, "s", ge=0.0, le=1.0,
                                         doc="first-order lag of a rotor's thrust; 0: instantaneous")


class CableParams(Params):
    """The cable only pulls; slack -> taut is an impulse."""

    restitution: float = param(0.0, "-", ge=0.0, le=1.0,
                               doc="coefficient of restitution of the jerk when the cable goes taut "
                                   "(0: inelastic, as RotorTM)")


class GroundParams(Params):
    """Flat ground at ``modes.ground_z_m``; the load and the quad's skids rest on it."""

    skid_height_m: float = param(0.1, "m", ge=0.0, le=2.0, doc="height of the quad's centre above its skids")
    quad_start_offset_x_m: float = param(-0.5, "m", ge=-50.0, le=50.0,
                                         doc="landed start: the quad's x relative to the load (cable slack)")
    quad_start_offset_y_m: float = param(0.0, "m", ge=-50.0, le=50.0,
                                         doc="landed start: the quad's y relative to the load")


class WindParams(Params):
    """Constant wind plus Dryden turbulence (first-order form on each world axis), seeded."""

    mean_speed_m_s: float = param(0.0, "m/s", ge=0.0, le=30.0, doc="mean horizontal wind speed")
    direction_deg: float = param(0.0, "deg", ge=0.0, le=360.0,
                                 doc="where the wind blows FROM, clockwise from north (world +x); "
                                     "meteorological convention: 90 = from the east")
    turbulence_sigma_m_s: float = param(0.0, "m/s", ge=0.0, le=10.0, doc="Dryden gust standard deviation per axis")
    length_scale_m: float = param(20.0, "m", gt=0.1, le=2000.0, doc="Dryden turbulence length scale L")
    min_advection_speed_m_s: float = param(1.0, "m/s", gt=0.0, le=50.0,
                                           doc="speed at which the frozen turbulence field passes the "
                                               "vehicle is max(this, mean speed): correlation time L/V")
    seed: int = param(1, "-", ge=0, le=2**31 - 2, doc="seed of the gust stream")


class DragParams(Params):
    """Quadratic aerodynamic drag ``-1/2 rho CdA |v_rel| v_rel`` on the quad and the load."""

    air_density_kg_m3: float = param(1.225, "kg/m^3", ge=0.0, le=2.0, doc="rho (ISA sea level)")
    quad_cd_area_m2: float = param(0.02, "m^2", ge=0.0, le=10.0, doc="Cd*A of the quad (isotropic)")
    load_cd_area_m2: float = param(0.01, "m^2", ge=0.0, le=10.0, doc="Cd*A of the load (a ~0.1 m box)")


class SensorParams(Params):
    """Noise (white, per report) and constant bias of what the plant reports; latency; seeded.
    Zero by default (exact reports)."""

    position_noise_std_m: float = param(0.0, "m", ge=0.0, le=10.0, doc="quad position (LOCAL_POSITION_NED)")
    velocity_noise_std_m_s: float = param(0.0, "m/s", ge=0.0, le=10.0, doc="quad velocity")
    attitude_noise_std_rad: float = param(0.0, "rad", ge=0.0, le=1.0, doc="attitude, per body axis")
    gyro_noise_std_rad_s: float = param(0.0, "rad/s", ge=0.0, le=10.0, doc="body rate")
    accel_noise_std_m_s2: float = param(0.0, "m/s^2", ge=0.0, le=50.0, doc="specific force (HIGHRES_IMU)")
    load_position_noise_std_m: float = param(0.0, "m", ge=0.0, le=10.0, doc="load tracker position")
    load_velocity_noise_std_m_s: float = param(0.0, "m/s", ge=0.0, le=10.0, doc="load tracker velocity")
    tension_noise_std_n: float = param(0.0, "N", ge=0.0, le=100.0, doc="TENSION_N")
    position_bias_m: Vec3Param = _vec3("m", "quad position bias (world)")
    velocity_bias_m_s: Vec3Param = _vec3("m/s", "quad velocity bias (world)")
    attitude_bias_rad: Vec3Param = _vec3("rad", "attitude bias: small rotation about body x, y, z")
    gyro_bias_rad_s: Vec3Param = _vec3("rad/s", "body-rate bias (body FLU)")
    accel_bias_m_s2: Vec3Param = _vec3("m/s^2", "specific-force bias (body FLU)")
    load_position_bias_m: Vec3Param = _vec3("m", "load tracker position bias (world)")
    load_velocity_bias_m_s: Vec3Param = _vec3("m/s", "load tracker velocity bias (world)")
    latency_s: float = param(0.0, "s", ge=0.0, le=1.0, doc="every report shows the state this long ago")
    seed: int = param(2, "-", ge=0, le=2**31 - 2, doc="seed of the sensor-noise stream")
    load_rate_hz: float | None = param(None, "Hz", gt=0.0, le=1000.0,
                                       doc="in-process simulator: the load tracker gives fixes at this "
                                           "rate (its noise: load_position/velocity_noise_std_*) into the "
                                           "companion's cable-state EKF, as a slow source does in the "
                                           "companion process; None: the load's state in every report")
    load_latency_s: float = param(0.0, "s", ge=0.0, le=0.2,
                                  doc="with load_rate_hz: age of a load fix when it arrives")
    load_fix_velocity: bool = param(True, "-", doc="with load_rate_hz: the fixes carry the load's velocity")

    @model_validator(mode="after")
    def _fix_age(self) -> "SensorParams":
        if self.load_rate_hz is not None and self.load_latency_s - self.latency_s > 0.2:
            raise ValueError(f"load_latency_s {self.load_latency_s:g} s is more than 0.2 s older than the "
                             f"quad's reports (latency_s {self.latency_s:g} s): the estimator's history "
                             "would not reach back")
        return self


class LinkParams(Params):
    """The companion -> autopilot setpoint link of the in-process simulator (realistic plant):
    each setpoint is delayed and possibly lost as ``longline.sim.faultmodel.FaultModel`` draws it
    (the same model as ``longline proxy``, in order: fifo); the autopilot holds the newest one
    delivered. Zero by default (every setpoint at once)."""

    latency_ms: float = param(0.0, "ms", ge=0.0, le=1000.0, doc="mean one-way delay of a setpoint")
    jitter_ms: float = param(0.0, "ms", ge=0.0, le=1000.0,
                             doc="delay spread (smooth in time, order kept); at most latency_ms")
    loss_probability: float = param(0.0, "1", ge=0.0, le=0.5, doc="probability that a setpoint is lost")
    seed: int = param(0, "-", ge=0, le=2**31 - 2, doc="seed of the link's draws")

    @model_validator(mode="after")
    def _jitter(self) -> "LinkParams":
        if self.jitter_ms > self.latency_ms:
            raise ValueError(f"jitter_ms {self.jitter_ms:g} exceeds latency_ms {self.latency_ms:g}")
        return self

    @property
    def on(self) -> bool:
        return self.latency_ms > 0.0 or self.loss_probability > 0.0


class RealismParams(Params):
    """Which plant runs: ``paper`` (the paper's rigid cable, no ground, ideal actuators: Section 7
    reproduces exactly; every block below is ignored) or ``realistic`` (docs/plant-realistic.md)."""

    model: Literal["paper", "realistic"] = param("paper", "-", doc="paper | realistic")
    rotors: RotorParams = RotorParams()
    cable: CableParams = CableParams()
    ground: GroundParams = GroundParams()
    wind: WindParams = WindParams()
    drag: DragParams = DragParams()
    sensors: SensorParams = SensorParams()
    link: LinkParams = LinkParams()


class RealConst(NamedTuple):
    """Constants of the realistic plant as the compiled core takes them (SI, world z up)."""

    m_q: float
    jx: float
    jy: float
    jz: float
    l: float
    g: float
    arm_d: float  # arm length / sqrt(2): |x| = |y| of every rotor
    kappa: float
    f_min: float  # per rotor [N]
    f_max: float
    motor_tau_s: float
    restitution: float
    skid_h: float
    ground_z: float
    wind_x: float  # mean wind velocity (where the air goes) [m/s]
    wind_y: float
    gust_sigma: float
    gust_tau_s: float  # correlation time L / V
    rho: float
    cda_q: float
    cda_l: float
    start_dx: float
    start_dy: float


class SensorConst(NamedTuple):
    """Sensor-model constants (standard deviations, biases, latency)."""

    pos_std: float
    vel_std: float
    att_std: float
    gyro_std: float
    acc_std: float
    lpos_std: float
    lvel_std: float
    ten_std: float
    pos_bias: tuple
    vel_bias: tuple
    att_bias: tuple
    gyro_bias: tuple
    acc_bias: tuple
    lpos_bias: tuple
    lvel_bias: tuple
    latency_s: float


def realism_const(rp: RealismParams, vp: VehicleParams, ground_z_m: float = 0.0) -> RealConst:
    """The core's constants; raises ``ValueError`` when the blocks contradict each other."""
    r, g, w, d = rp.rotors, rp.ground, rp.wind, rp.drag
    if r.min_thrust_per_rotor_n >= r.max_thrust_per_rotor_n:
        raise ValueError(f"realism.rotors: min_thrust_per_rotor_n {r.min_thrust_per_rotor_n:g} N must be "
                         f"below max_thrust_per_rotor_n {r.max_thrust_per_rotor_n:g} N")
    l = vp.cable_length_m
    start = math.sqrt(g.quad_start_offset_x_m**2 + g.quad_start_offset_y_m**2 + g.skid_height_m**2)
    if start >= l:
        raise ValueError(f"realism.ground: the landed quad is {start:.3g} m from the load (offsets and "
                         f"skid_height_m); it must be closer than the cable length {l:g} m (slack at start)")
    th = math.radians(w.direction_deg)
    # FROM direction θ clockwise from north (world +x; world +y is west): the air moves towards θ+180°
    wx, wy = -w.mean_speed_m_s * math.cos(th), w.mean_speed_m_s * math.sin(th)
    v_adv = max(w.mean_speed_m_s, w.min_advection_speed_m_s)
    return RealConst(vp.quad_mass_kg, vp.inertia_x_kg_m2, vp.inertia_y_kg_m2, vp.inertia_z_kg_m2, l,
                     vp.gravity_m_s2, r.arm_length_m / math.sqrt(2.0), r.yaw_moment_coeff_m,
                     r.min_thrust_per_rotor_n, r.max_thrust_per_rotor_n, r.motor_time_constant_s,
                     rp.cable.restitution, g.skid_height_m, ground_z_m, wx, wy,
                     w.turbulence_sigma_m_s, w.length_scale_m / v_adv, d.air_density_kg_m3,
                     d.quad_cd_area_m2, d.load_cd_area_m2, g.quad_start_offset_x_m, g.quad_start_offset_y_m)


def sensor_const(sp: SensorParams) -> SensorConst:
    f = lambda t: (float(t[0]), float(t[1]), float(t[2]))  # noqa: E731
    return SensorConst(sp.position_noise_std_m, sp.velocity_noise_std_m_s, sp.attitude_noise_std_rad,
                       sp.gyro_noise_std_rad_s, sp.accel_noise_std_m_s2, sp.load_position_noise_std_m,
                       sp.load_velocity_noise_std_m_s, sp.tension_noise_std_n, f(sp.position_bias_m),
                       f(sp.velocity_bias_m_s), f(sp.attitude_bias_rad), f(sp.gyro_bias_rad_s),
                       f(sp.accel_bias_m_s2), f(sp.load_position_bias_m), f(sp.load_velocity_bias_m_s),
                       sp.latency_s)


def sensors_on(sp: SensorParams) -> bool:
    """Whether the sensor model changes anything (else reports are exact and undelayed)."""
    c = sensor_const(sp)
    return any(x != 0.0 for x in c[:8]) or any(x != 0.0 for t in c[8:15] for x in t) or c.latency_s > 0.0


class PlantConfig(Params):
    """Everything ``longline plant`` runs with (``--config FILE`` takes this as YAML/JSON)."""

    vehicle: VehicleParams = VehicleParams()
    autopilot: AutopilotParams = AutopilotParams()
    modes: VehicleModeParams = VehicleModeParams()
    realism: RealismParams = RealismParams()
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

    @model_validator(mode="after")
    def _realism_consistent(self) -> "PlantConfig":
        if self.realism.model == "realistic":
            realism_const(self.realism, self.vehicle, self.modes.ground_z_m)
        return self
