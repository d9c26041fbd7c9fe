"""Declared parameters of the companion: its model of the vehicle, gains, estimator, filters,
and the trajectory's betas (paper Tables 2, 3, 4).

The role given to each beta is an interpretation (the paper's Figure 4 is missing): see
``docs/automaton.md``. Every beta can also be written under its paper name (``beta1`` ...).
"""

from __future__ import annotations

from typing import Literal

from pydantic import AliasChoices, ConfigDict, Field, model_validator

from longline.base.params import Params, param


class ModelParams(Params):
    """What the controller believes about the vehicle (Table 2); the load mass is not known."""

    quad_mass_kg: float = param(0.42, "kg", gt=0.0, le=100.0, doc="m_q in eqs (17), (26)")
    cable_length_m: float = param(0.75, "m", gt=0.0, le=50.0, doc="l in eqs (17), (26)")
    gravity_m_s2: float = param(9.81, "m/s^2", gt=0.0, le=30.0, doc="g")
    max_thrust_n: float | None = param(None, "N", gt=0.0, le=1e4,
                                       doc="largest collective thrust the vehicle can give; the "
                                           "setpoint is clipped to [0, max] and the mass estimate "
                                           "stops integrating into the saturation (anti-windup). "
                                           "None: 4 x the rotors' maximum on the realistic plant, "
                                           "unlimited on the paper's")


class GainParams(Params):
    """Load-controller and estimator gains (Table 3)."""

    k1: float = param(0.5, "N/m", gt=0.0, le=1e3, doc="load position gain, eq (35)")
    k2: float = param(0.9, "N s/m", gt=0.0, le=1e3, doc="load velocity gain, eq (35)")
    k3: float = param(0.125, "1/s^2", gt=0.0, le=1e3, doc="cable direction gain, eq (26)")
    k4: float = param(3.0, "1/s", gt=0.0, le=1e3, doc="cable angular velocity gain, eq (26)")
    nu: float = param(0.02, "kg s/m^2", ge=0.0, le=10.0, doc="v, adaptation gain of eq (34)")
    c1: float = param(0.5, "1/s", ge=0.0, le=100.0, doc="c1 of eq (34)")


class EstimatorParams(Params):
    """Adaptive load-mass estimate, eq (34), with projection onto [min, max]."""

    initial_mass_kg: float = param(0.0, "kg", ge=0.0, le=100.0,
                                   doc="m̂_l at the start (the paper starts from 0)")
    min_mass_kg: float = param(0.0, "kg", ge=0.0, le=100.0, doc="lower projection bound")
    max_mass_kg: float = param(1.0, "kg", gt=0.0, le=100.0, doc="upper projection bound")

    @model_validator(mode="after")
    def _bounds(self) -> "EstimatorParams":
        if not self.min_mass_kg < self.max_mass_kg:
            raise ValueError("min_mass_kg must be below max_mass_kg")
        if not self.min_mass_kg <= self.initial_mass_kg <= self.max_mass_kg:
            raise ValueError("initial_mass_kg must lie within [min_mass_kg, max_mass_kg]")
        return self


class FilterParams(Params):
    """Time constants of the filtered finite differences (see ``longline.base.filters``)."""

    accel_tau_s: float = param(0.0, "s", ge=0.0, le=1.0,
                               doc="measured load acceleration a of eqs (17), (26), from d(v_l)/dt")
    accel_source: Literal["measured", "reference", "auto"] = param(
        "auto", "-", doc="a of eqs (17), (26): the measured load acceleration (the paper's plant), "
                         "or the reference's p̈_ld + g e3 (a real vehicle: the measured one closes a "
                         "fast loop through the actuators; docs/control.md); auto: reference on the "
                         "realistic plant and for controller robust on any plant")
    cable_ff_tau_s: float = param(0.10, "s", ge=0.0, le=1.0,
                                  doc="dq_d/dt (eq 22) and d(omega_cd)/dt (eq 26)")
    attitude_ff_tau_s: float = param(0.02, "s", ge=0.0, le=1.0,
                                     doc="omega_qd = S^-1(R_d^T dR_d/dt), eq (29)")


class GroundOpsParams(Params):
    """Lift-off from and landing on real ground (locations 9-14, docs/automaton.md).

    The paper's plant has no ground and a cable that never goes slack; these locations take the
    vehicle from landed (load resting on the ground, cable slack) to the paper's LO, and from the
    paper's FA-HLZ to a quad landed beside its load with the motors off. ``enabled: None`` turns
    them on exactly when the mission's plant model is ``realistic``."""

    enabled: bool | None = param(None, "-", doc="use locations 9-14 (None: on for plant.model realistic)")
    approach_speed_m_s: float = param(0.3, "m/s", gt=0.0, le=5.0,
                                      doc="9 TU: horizontal speed of the quad reference towards the "
                                          "point above the load")
    takeup_climb_m_s: float = param(0.15, "m/s", gt=0.0, le=5.0,
                                    doc="9 TU: climb rate of the quad reference while the cable is slack")
    taut_tolerance_m: float = param(0.02, "m", gt=0.0, le=1.0,
                                    doc="the cable counts as taut when the quad-load distance is "
                                        "at least l minus this")
    lift_ramp_n_s: float = param(0.5, "N/s", gt=0.0, le=100.0,
                                 doc="10 LT: rate of the thrust ramp that lifts the load")
    liftoff_detect_m: float = param(0.01, "m", gt=0.0, le=1.0,
                                    doc="10 LT -> 1 LO: measured load height that means lift-off")
    liftoff_confirm_s: float = param(0.0, "s", ge=0.0, le=5.0,
                                     doc="10 LT -> 1 LO only once the height stayed above liftoff_detect_m "
                                         "this long (0: at the first measurement above; with slow, noisy "
                                         "load fixes longer than their period, so one noisy fix is not a lift)")
    quad_pos_freq_rad_s: float = param(2.5, "rad/s", gt=0.0, le=50.0,
                                       doc="natural frequency of the quad position loop used in 9, 10, 12, 13")
    quad_pos_damping: float = param(1.0, "-", gt=0.0, le=10.0, doc="its damping ratio")
    quad_pos_ki_s3: float = param(2.0, "1/s^3", ge=0.0, le=100.0,
                                  doc="integral gain of the quad position loop (a quad heavier "
                                      "than the model's m_q)")
    max_tilt_deg: float = param(25.0, "deg", gt=0.0, le=80.0, doc="tilt limit of the quad position loop")
    settle_time_s: float = param(1.0, "s", ge=0.0, le=60.0,
                                 doc="8 FA-HLZ -> 12 SL: the load rests this long before set-down")
    slack_drop_m: float = param(0.15, "m", gt=0.0, le=10.0,
                                doc="12 SL: the quad first descends this much straight down (slack cable)")
    setdown_offset_m: float = param(0.5, "m", gt=0.0, le=50.0,
                                    doc="12 SL: the quad lands this far behind the load (along the "
                                        "track); must be below the cable length")
    move_speed_m_s: float = param(0.2, "m/s", gt=0.0, le=5.0, doc="12, 13: speed of the quad reference")
    touchdown_speed_m_s: float = param(0.05, "m/s", gt=0.0, le=2.0,
                                       doc="13 QL -> 14 OFF: |vertical speed| below this ...")
    touchdown_time_s: float = param(0.5, "s", gt=0.0, le=10.0, doc="... for this long, within 0.3 m of the ground")


class BlendParams(Params):
    """Smooth references across location switches (docs/control.md, "Blending").

    The automaton's reference jumps in acceleration (and in 2->3, 4->5, 2/3/4/5->6 in velocity) at
    every switch; through the cable filters that becomes the moment spikes of the paper's results.
    With blending on, the load reference is the output of a jerk-limited third-order tracking
    filter of the automaton's reference (its p, v and a are consistent and continuous)."""

    enabled: bool | None = param(None, "-", doc="None: on for plant.model realistic")
    omega_rad_s: float = param(2.0, "rad/s", gt=0.0, le=100.0, doc="bandwidth of the blending filter")
    max_jerk_m_s3: float = param(1.0, "m/s^3", gt=0.0, le=1e3, doc="jerk limit of the blended reference")
    start_speed_error_m_s: float = param(
        0.25, "m/s", ge=0.0, le=100.0,
        doc="the lift-off's blend starts at the load's measured velocity, at most this far from the "
            "reference's (an estimator's velocity at the lift-off is not trusted further)")


class RobustParams(Params):
    """The ``robust`` controller (docs/robust-control.md): the paper's law with gains scheduled
    on the mass estimate, an integral, tilt/thrust limits, a tension-based mass estimate, gap
    tolerance and a quad-only loop after a full release. Unused by ``controller: paper``."""

    omega_rad_s: float = param(2.4, "rad/s", gt=0.0, le=50.0,
                               doc="load-loop natural frequency: k1 = m_s w^2, k2 = 2 zeta m_s w "
                                   "(m_s = max(m_hat, m_floor)); Routh bound w tau < zeta/(1+zeta^2) "
                                   "with tau = robust.cable_ff_tau_s")
    damping: float = param(1.0, "-", gt=0.0, le=10.0, doc="zeta of the scheduled load loop")
    integral_time_s: float | None = param(3.0, "s", gt=0.0, le=1e4,
                                          doc="ki = k1 / T_i on the load position error (None: no integral)")
    mass_floor_kg: float = param(0.03, "kg", gt=0.0, le=10.0, doc="m_floor of the gain schedule")
    cable_ff_tau_s: float = param(
        0.2, "s", gt=0.0, le=1.0,
        doc="the robust law's filter of dq_d/dt (eq 22) and d(omega_cd)/dt (eq 26) at m_hat >= "
            "m_floor; a lighter estimate shortens it by (1 + zeta^2)/(1 + r zeta^2), r = m_floor/m_hat, "
            "never below filters.cable_ff_tau_s, which keeps the Routh margin (docs/robust-control.md §2)")
    integral_max_tilt: float = param(0.5, "-", ge=0.0, le=2.0,
                                     doc="|horizontal integral| <= this x m_s g")
    integral_max_z_n: float = param(1.5, "N", ge=0.0, le=100.0,
                                    doc="|vertical integral| (the quad weight the model misses)")
    max_tilt_deg: float = param(35.0, "deg", gt=0.0, le=80.0, doc="tilt limit of mu_d, i.e. of q_d (eq 21)")
    min_lift_frac: float = param(0.3, "-", gt=0.0, le=1.0, doc="mu_d,z >= this x m_s g (cable taut)")
    thrust_margin: float = param(0.9, "-", gt=0.0, le=1.0,
                                 doc="|mu_d| + m_q |a_ld + g e3| <= this x the thrust limit")
    tension_tau_s: float | None = param(0.12, "s", gt=0.0, le=100.0,
                                        doc="time constant of the mass estimate from the measured "
                                            "tension (None: not used; eq 34 only)")
    accel_tau_s: float = param(0.03, "s", ge=0.0, le=1.0,
                               doc="low-pass of the load acceleration in m = T/|a|")
    dob_tau_s: float | None = param(0.1, "s", gt=0.0, le=100.0,
                                    doc="disturbance observer on the load, d = m_hat a - T q "
                                        "(horizontal, needs the tension; None: off)")
    quad_dob_tau_s: float | None = param(
        0.3, "s", gt=0.0, le=100.0,
        doc="disturbance observer on the quad (horizontal): d_q = m_q (a_q + g e3) - f R e3 + T q, "
            "low-passed with this, subtracted from the quad's force u (its drag in gusts; needs the "
            "tension; docs/robust-control.md section 10); None: off")
    quad_dob_max_frac: float = param(0.3, "-", ge=0.0, le=1.0,
                                     doc="|d_q| <= this x m_q g")
    release_mass_kg: float = param(0.006, "kg", gt=0.0, le=10.0, doc="full release: m_hat below this ...")
    release_tension_n: float = param(0.05, "N", gt=0.0, le=100.0, doc="... and the tension below this ...")
    release_time_s: float = param(0.3, "s", gt=0.0, le=10.0,
                                  doc="... for this long (longer than the period of a 10 Hz tension "
                                      "source: one held low sample is not a release)")
    switch_tau_s: float = param(1.0, "s", gt=0.0, le=60.0,
                                doc="after a release the quad reference's offset decays with this")
    dt_max_s: float = param(0.05, "s", gt=0.0, le=1.0, doc="largest step of integrators and filters")
    dt_gap_s: float = param(0.05, "s", gt=0.0, le=10.0,
                            doc="a control period longer than this re-primes the derivative filters")
    landing_freeze_m: float = param(0.1, "m", ge=0.0, le=10.0,
                                    doc="landing (locations 6-8): the mass estimate stops integrating "
                                        "once the load is this close to the ground (a load touching "
                                        "down unloads the cable: the estimate would follow it down)")
    vertical_omega_rad_s: float | None = param(
        None, "rad/s", gt=0.0, le=20.0,
        doc="whole-body vertical loop: u_z -= m_q (w_z^2 e_z + 2 zeta w_z de_z) on the load's height "
            "error (eq 35's feedback moves the quad's mass too: k1 = m_s w^2 alone is a ~0.4 rad/s "
            "vertical mode for a 0.3 kg load under a 3 kg quad); None: off (the paper's eq 35 only)")
    quad_mass_tau_s: float | None = param(
        1.0, "s", gt=0.0, le=100.0,
        doc="time constant of the quad-mass estimate from the vertical force balance "
            "m_q (a_q,z + g) = f (R e3)_z - T q_z (needs the tension); the law's m_q is the estimate "
            "(docs/robust-control.md §5b); None: the model's quad_mass_kg")
    quad_mass_range: float = param(0.3, "-", ge=0.0, le=0.9,
                                   doc="the quad-mass estimate stays within quad_mass_kg x (1 +/- this)")
    quad_accel_tau_s: float = param(0.05, "s", gt=0.0, le=1.0,
                                    doc="low-pass of the quad's acceleration d(v_q)/dt in that estimate")
    light_mass_kg: float | None = param(
        0.05, "kg", gt=0.0, le=10.0,
        doc="light-load mode below this load mass (m-hat; in LO also the measured T q_z / g): the quad "
            "is flown by the position loop of a full release, with the load's weight fed forward and "
            "its horizontal error as a slow outer loop (docs/robust-control.md section 9); None: never")
    light_gain_1_s: float = param(0.5, "1/s", gt=0.0, le=10.0,
                                  doc="gain of that outer loop: the quad reference moves against the "
                                      "load's horizontal error at this rate per metre")


def check_robust(c: "CompanionParams") -> None:
    """Routh-Hurwitz bound of the scheduled load loop (docs/robust-control.md §2):
    ``m s² (τ s + 1)² + k2 s + k1`` with ``k1 = m ω²``, ``k2 = 2 ζ m ω`` is Hurwitz iff
    ``ζ ω τ < 1`` and ``ω τ < ζ (1 - ζ ω τ)``, τ the cable feed-forward filter; ValueError if not."""
    r = c.robust
    tau = r.cable_ff_tau_s
    x = r.omega_rad_s * tau
    if not (r.damping * x < 1.0 and x < r.damping * (1.0 - r.damping * x)):
        raise ValueError(f"robust.omega_rad_s: {r.omega_rad_s:g} rad/s with damping {r.damping:g} and "
                         f"robust.cable_ff_tau_s {tau:g} s leaves the load loop unstable "
                         f"(Routh: omega tau < zeta (1 - zeta omega tau))")


class CompanionParams(Params):
    """Everything the companion's control law needs."""

    rate_hz: float = param(250.0, "Hz", ge=10.0, le=2000.0, doc="control loop rate")
    controller: Literal["paper", "robust"] | None = param(
        None, "-", doc="paper: the paper's law exactly (Sec. 6); robust: docs/robust-control.md; "
                       "None: robust for plant.model realistic, paper for the paper plant")
    robust: RobustParams = RobustParams()

    @model_validator(mode="after")
    def _robust_stable(self) -> "CompanionParams":
        if self.controller == "robust":
            check_robust(self)
        return self
    model: ModelParams = ModelParams()
    gains: GainParams = GainParams()
    estimator: EstimatorParams = EstimatorParams()
    filters: FilterParams = FilterParams()
    ground: GroundOpsParams = GroundOpsParams()
    blend: BlendParams = BlendParams()


_BETA_NAMES = {1: "liftoff_height_m", 2: "cruise_speed_m_s", 3: "transit_end_m", 4: "descent_speed_m_s",
               5: "landing_distance_m", 6: "touchdown_height_m", 7: "final_height_m", 8: "climb_rate_m_s",
               9: "vertical_decel_m_s2", 10: "forward_accel_m_s2", 11: "forward_decel_m_s2"}


def _beta(n: int, default: float, unit: str, doc: str, **rng: float):
    """Beta ``n`` of Table 4: accepted under its role name or as ``beta<n>``."""
    return Field(default, description=f"beta{n}: {doc}", json_schema_extra={"unit": unit},
                 validation_alias=AliasChoices(_BETA_NAMES[n], f"beta{n}"), **rng)


class Betas(Params):
    """Trajectory parameters of Table 4, named by the role this implementation gives them."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False, strict=True,
                              populate_by_name=True)

    liftoff_height_m: float = _beta(1, 0.5, "m", "load height that ends lift-off (1 -> 2)", gt=0.0, le=100.0)
    cruise_speed_m_s: float = _beta(2, 0.35, "m/s", "forward speed held in MCF", gt=0.0, le=20.0)
    transit_end_m: float = _beta(3, 8.7, "m", "along-track load position that ends a transit-only mission",
                                 gt=0.0, le=1e4)
    descent_speed_m_s: float = _beta(4, 0.11, "m/s", "descent speed in L", gt=0.0, le=10.0)
    landing_distance_m: float = _beta(5, 10.0, "m", "default distance from the start point to the landing "
                                      "point along x", gt=0.0, le=1e4)
    touchdown_height_m: float = _beta(6, 0.03, "m", "load height that ends L (7 -> 8)", ge=0.0, le=10.0)
    final_height_m: float = _beta(7, 0.0, "m", "load height held in FA", ge=0.0, le=10.0)
    climb_rate_m_s: float = _beta(8, 0.15, "m/s", "climb rate in LO", gt=0.0, le=10.0)
    vertical_decel_m_s2: float = _beta(9, 0.04, "m/s^2", "vertical deceleration in R0V", gt=0.0, le=20.0)
    forward_accel_m_s2: float = _beta(10, 0.3, "m/s^2", "forward acceleration in RCF", gt=0.0, le=20.0)
    forward_decel_m_s2: float = _beta(11, 0.08, "m/s^2", "forward deceleration in R0F", gt=0.0, le=20.0)

    @model_validator(mode="after")
    def _heights(self) -> "Betas":
        if self.final_height_m > self.touchdown_height_m:
            raise ValueError("final_height_m (beta7) must not exceed touchdown_height_m (beta6)")
        if self.touchdown_height_m >= self.liftoff_height_m:
            raise ValueError("touchdown_height_m (beta6) must be below liftoff_height_m (beta1)")
        return self
