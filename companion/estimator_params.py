"""Declared parameters of the cable/load state estimator (``companion.cable_estimator``,
docs/estimator.md) and their conversion into the compiled filter's ``EstConst``.

Each observation has its rate, noise and latency. The filter itself takes every observation
with its own stamp (the instant it describes); ``latency_s`` is what a caller subtracts from
the arrival time when the source carries no stamp, and it sizes the history the filter keeps.
``rate_hz`` is the rate the source is asked for (and the rate a simulated source is degraded to).
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import model_validator

from companion.cable_estimator import EstConst
from longline.base.params import Params, param


class LoadFixParams(Params):
    """Load position (and optionally velocity) fixes: a load GPS, a camera, a tracker."""

    rate_hz: float = param(10.0, "Hz", gt=0.0, le=1000.0, doc="rate of the load fixes")
    position_noise_std_m: float = param(0.02, "m", gt=0.0, le=10.0, doc="per-axis std of a position fix")
    velocity: bool = param(False, "", doc="the fixes carry a load velocity")
    velocity_noise_std_m_s: float = param(0.05, "m/s", gt=0.0, le=10.0, doc="per-axis std of a velocity fix")
    latency_s: float = param(0.05, "s", ge=0.0, le=0.25, doc="age of a fix when it arrives")


class CableDirParams(Params):
    """Cable direction (an angle encoder at the hook, a downward camera), world frame."""

    enabled: bool = param(False, "", doc="a cable-direction source exists")
    rate_hz: float = param(50.0, "Hz", gt=0.0, le=1000.0, doc="rate of the direction readings")
    noise_std_rad: float = param(0.01, "rad", gt=0.0, le=1.0, doc="per-axis std of a direction reading")
    latency_s: float = param(0.01, "s", ge=0.0, le=0.25, doc="age of a reading when it arrives")


class TensionParams(Params):
    """Cable tension (a load cell at the hook): here used to detect a slack cable."""

    enabled: bool = param(False, "", doc="a tension source exists")
    rate_hz: float = param(50.0, "Hz", gt=0.0, le=1000.0, doc="rate of the tension readings")
    noise_std_n: float = param(0.02, "N", gt=0.0, le=100.0, doc="std of a tension reading")
    latency_s: float = param(0.01, "s", ge=0.0, le=0.25, doc="age of a reading when it arrives")
    slack_below_n: float = param(0.05, "N", ge=0.0, le=100.0, doc="a reading below this: the cable is slack")


class CableEstimatorParams(Params):
    """The EKF on (q, ω_c, w): process model eqs (1), (12) with the load's drag in the wind w;
    docs/estimator.md."""

    input_source: Literal["imu", "thrust"] = param(
        "imu", "", doc="quad specific force from the IMU (actual thrust, lag and drag included) or "
                       "from the last thrust setpoint (eq 12)")
    accel_noise_m_s2: float = param(
        0.02, "m/s^2/sqrt(Hz)", gt=0.0, le=100.0,
        doc="unmodelled specific force normal to the cable (load drag, IMU noise, thrust error): "
            "drives the cable-rate process noise q_acc / l^2")
    angle_noise_rad: float = param(1e-3, "rad/sqrt(s)", ge=0.0, le=1.0, doc="random walk on q")
    initial_angle_std_rad: float = param(0.3, "rad", gt=0.0, le=3.0, doc="initial std of q")
    initial_rate_std_rad_s: float = param(1.0, "rad/s", gt=0.0, le=100.0, doc="initial std of ω_c")
    gate_nis: float = param(15.0, "1", gt=0.0, le=1e6,
                            doc="an observation whose innovation squared per degree of freedom "
                                "exceeds this is rejected (15: a fix ~6.7 sigma off; 5 refused every "
                                "fix of a light load swinging out at a windy lift-off: docs/estimator.md)")
    reset_after_rejections: int = param(3, "1", ge=1, le=1000,
                                        doc="consecutive gated rejections after which the next fix "
                                            "re-initialises the filter from its geometry (a "
                                            "non-finite frame does not count)")
    slack_margin_m: float = param(0.05, "m", ge=0.0, le=10.0,
                                  doc="a fix closer than l - max(margin, 4 std) to the quad: slack")
    ground_margin_m: float = param(0.02, "m", ge=0.0, le=10.0,
                                   doc="a fix less than max(margin, 4 std) above the ground is on it: "
                                       "refused, it re-initialises the filter (the ground does not swing)")
    fix_timeout_s: float = param(0.5, "s", gt=0.0, le=60.0, doc="no accepted fix for longer: health STALE")
    max_angle_std_rad: float = param(0.05, "rad", gt=0.0, le=3.0, doc="angle std above this: health UNCERTAIN")
    compensate_latency: bool = param(True, "", doc="re-propagate from each observation's stamp")
    max_latency_s: float = param(0.1, "s", ge=0.0, le=0.25, doc="oldest observation the history covers")
    max_substep_s: float = param(0.005, "s", gt=0.0, le=0.1, doc="RK4 sub-step of the prediction")
    load_drag: bool = param(True, "", doc="model the load's drag and estimate the wind (docs/estimator.md); "
                                          "off: the 6-state filter on (q, ω_c) alone")
    load_cd_area_m2: float = param(0.01, "m^2", gt=0.0, le=10.0, doc="C_d A of the load")
    air_density_kg_m3: float = param(1.225, "kg/m^3", gt=0.0, le=2.0, doc="rho")
    drag_min_mass_kg: float = param(0.01, "kg", gt=0.0, le=100.0,
                                    doc="the drag acceleration divides by max(m_hat, this)")
    wind_noise_m_s: float = param(0.3, "m/s/sqrt(s)", gt=0.0, le=100.0,
                                  doc="random walk on the horizontal wind (gusts)")
    wind_tau_s: float = param(60.0, "s", gt=0.0, le=1e5, doc="the wind estimate decays to 0 with this")
    initial_wind_std_m_s: float = param(3.0, "m/s", gt=0.0, le=100.0, doc="initial std of the wind, per axis")
    load_fix: LoadFixParams = LoadFixParams()
    cable_dir: CableDirParams = CableDirParams()
    tension: TensionParams = TensionParams()

    @model_validator(mode="after")
    def _latencies(self) -> CableEstimatorParams:
        for name, block in (("load_fix", self.load_fix), ("cable_dir", self.cable_dir),
                            ("tension", self.tension)):
            if block.latency_s > self.max_latency_s:
                raise ValueError(f"{name}.latency_s ({block.latency_s} s) exceeds max_latency_s "
                                 f"({self.max_latency_s} s): the history would not reach back")
        return self


def est_const(p: CableEstimatorParams, cable_length_m: float, quad_mass_kg: float,
              gravity_m_s2: float, control_rate_hz: float, ground_z_m: float = -math.inf) -> EstConst:
    """The filter's constants; the model (l, m_q, g) is the companion's (``ModelParams``), the
    ground's height the mission's start (``-inf``: unknown)."""
    if not (cable_length_m > 0 and quad_mass_kg > 0 and gravity_m_s2 > 0 and control_rate_hz > 0):
        raise ValueError("cable_length_m, quad_mass_kg, gravity_m_s2 and control_rate_hz must be > 0")
    n_hist = int(math.ceil(p.max_latency_s * control_rate_hz)) + 3
    return EstConst(float(cable_length_m), float(quad_mass_kg), float(gravity_m_s2),
                    p.input_source == "imu", p.accel_noise_m_s2 ** 2, p.angle_noise_rad ** 2,
                    p.initial_angle_std_rad ** 2, p.initial_rate_std_rad_s ** 2,
                    p.load_fix.position_noise_std_m ** 2, p.load_fix.velocity_noise_std_m_s ** 2,
                    p.cable_dir.noise_std_rad ** 2, p.tension.slack_below_n, p.slack_margin_m,
                    p.gate_nis, p.reset_after_rejections, p.fix_timeout_s, p.max_angle_std_rad,
                    p.compensate_latency, n_hist, p.max_substep_s,
                    0.5 * p.air_density_kg_m3 * p.load_cd_area_m2 if p.load_drag else 0.0, p.drag_min_mass_kg,
                    p.wind_noise_m_s ** 2 if p.load_drag else 0.0, p.wind_tau_s,
                    p.initial_wind_std_m_s ** 2 if p.load_drag else 0.0,
                    float(ground_z_m) + max(p.ground_margin_m, 4.0 * p.load_fix.position_noise_std_m))
