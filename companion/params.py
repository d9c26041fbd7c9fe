"""Declared parameters of the companion: its model of the vehicle, gains, estimator, filters,
and the trajectory's betas (paper Tables 2, 3, 4).

The role given to each beta is an interpretation (the paper's Figure 4 is missing): see
``docs/automaton.md``. Every beta can also be written under its paper name (``beta1`` ...).
"""

from __future__ import annotations

from pydantic import AliasChoices, ConfigDict, Field, model_validator

from longline.params import Params, param


class ModelParams(Params):
    """What the controller believes about the vehicle (Table 2); the load mass is not known."""

    quad_mass_kg: float = param(0.42, "kg", gt=0.0, le=100.0, doc="m_q in eqs (17), (26)")
    cable_length_m: float = param(0.75, "m", gt=0.0, le=50.0, doc="l in eqs (17), (26)")
    gravity_m_s2: float = param(9.81, "m/s^2", gt=0.0, le=30.0, doc="g")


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
    """Time constants of the filtered finite differences (see ``longline.filters``)."""

    accel_tau_s: float = param(0.0, "s", ge=0.0, le=1.0,
                               doc="measured load acceleration a of eqs (17), (26), from d(v_l)/dt")
    cable_ff_tau_s: float = param(0.10, "s", ge=0.0, le=1.0,
                                  doc="dq_d/dt (eq 22) and d(omega_cd)/dt (eq 26)")
    attitude_ff_tau_s: float = param(0.02, "s", ge=0.0, le=1.0,
                                     doc="omega_qd = S^-1(R_d^T dR_d/dt), eq (29)")


class CompanionParams(Params):
    """Everything the companion's control law needs."""

    rate_hz: float = param(250.0, "Hz", ge=10.0, le=2000.0, doc="control loop rate")
    model: ModelParams = ModelParams()
    gains: GainParams = GainParams()
    estimator: EstimatorParams = EstimatorParams()
    filters: FilterParams = FilterParams()


class Betas(Params):
    """Trajectory parameters of Table 4, named by the role this implementation gives them."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False, strict=True,
                              populate_by_name=True)

    liftoff_height_m: float = Field(0.5, gt=0.0, le=100.0, json_schema_extra={"unit": "m"},
                                    validation_alias=AliasChoices("liftoff_height_m", "beta1"),
                                    description="beta1: load height that ends lift-off (1 -> 2)")
    cruise_speed_m_s: float = Field(0.35, gt=0.0, le=20.0, json_schema_extra={"unit": "m/s"},
                                    validation_alias=AliasChoices("cruise_speed_m_s", "beta2"),
                                    description="beta2: forward speed held in MCF")
    transit_end_m: float = Field(8.7, gt=0.0, le=1e4, json_schema_extra={"unit": "m"},
                                 validation_alias=AliasChoices("transit_end_m", "beta3"),
                                 description="beta3: along-track load position that ends a "
                                             "transit-only mission")
    descent_speed_m_s: float = Field(0.11, gt=0.0, le=10.0, json_schema_extra={"unit": "m/s"},
                                     validation_alias=AliasChoices("descent_speed_m_s", "beta4"),
                                     description="beta4: descent speed in L")
    landing_distance_m: float = Field(10.0, gt=0.0, le=1e4, json_schema_extra={"unit": "m"},
                                      validation_alias=AliasChoices("landing_distance_m", "beta5"),
                                      description="beta5: default distance from the start point "
                                                  "to the landing point along x")
    touchdown_height_m: float = Field(0.03, ge=0.0, le=10.0, json_schema_extra={"unit": "m"},
                                      validation_alias=AliasChoices("touchdown_height_m", "beta6"),
                                      description="beta6: load height that ends L (7 -> 8)")
    final_height_m: float = Field(0.0, ge=0.0, le=10.0, json_schema_extra={"unit": "m"},
                                  validation_alias=AliasChoices("final_height_m", "beta7"),
                                  description="beta7: load height held in FA")
    climb_rate_m_s: float = Field(0.15, gt=0.0, le=10.0, json_schema_extra={"unit": "m/s"},
                                  validation_alias=AliasChoices("climb_rate_m_s", "beta8"),
                                  description="beta8: climb rate in LO")
    vertical_decel_m_s2: float = Field(0.04, gt=0.0, le=20.0, json_schema_extra={"unit": "m/s^2"},
                                       validation_alias=AliasChoices("vertical_decel_m_s2", "beta9"),
                                       description="beta9: vertical deceleration in R0V")
    forward_accel_m_s2: float = Field(0.3, gt=0.0, le=20.0, json_schema_extra={"unit": "m/s^2"},
                                      validation_alias=AliasChoices("forward_accel_m_s2", "beta10"),
                                      description="beta10: forward acceleration in RCF")
    forward_decel_m_s2: float = Field(0.08, gt=0.0, le=20.0, json_schema_extra={"unit": "m/s^2"},
                                      validation_alias=AliasChoices("forward_decel_m_s2", "beta11"),
                                      description="beta11: forward deceleration in R0F")

    @model_validator(mode="after")
    def _heights(self) -> "Betas":
        if self.final_height_m > self.touchdown_height_m:
            raise ValueError("final_height_m (beta7) must not exceed touchdown_height_m (beta6)")
        if self.touchdown_height_m >= self.liftoff_height_m:
            raise ValueError("touchdown_height_m (beta6) must be below liftoff_height_m (beta1)")
        return self
