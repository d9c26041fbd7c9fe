# Base mission of `longline sweep robustness` (issues 6, 12): the realistic plant, flown by both
# controllers over load 0.02-0.3 kg x initial mass guess ±50 % x cruise 0.25-3.5 m/s x wind 0-5 m/s
# with gusts x quad mass/inertia mismatch ±20 % x setpoint-link latency 0-100 ms and loss 0-10 %
# (longline/tools/robustness.py holds the grid and sets the track length per cruise speed). Sensor
# noise on; in the sweep the load is observed as in the field (robustness.FIELD_OBSERVATIONS: 10 Hz,
# 1 cm noisy, 50 ms late, through the companion's cable-state EKF); flown alone (`longline sim`)
# it has the precise tracker. 0.35 m/s^2 forward acceleration and deceleration; no mass drop.
schema: longline.mission/1
name: robustness
phases: full
start: {x_m: 0.0, y_m: 0.0, z_m: 0.0}
landing_point: {x_m: 45.0, y_m: 0.0, z_m: 0.0}
betas:
  forward_accel_m_s2: 0.35
  forward_decel_m_s2: 0.35
vehicle:
  load_mass_kg: 0.085
autopilot:
  k6: 6.0e-4
companion:
  gains:
    k3: 8.0
    k4: 6.0
  ground:
    liftoff_confirm_s: 0.15   # lift-off only once the load stayed up for 0.15 s: with the sweep's
                              # 10 Hz, 1 cm fixes a single noisy fix (2 sigma) started the load law on a
                              # load still on the ground (docs/robust-control.md "Session 8")
    liftoff_detect_m: 0.04    # ... and only 4 cm up (4 sigma of those fixes): at 1 cm the EKF saw a resting
                              # load lifted in 15 of 80 lift-offs (docs/robust-control.md "Session 15")
    settle_time_s: 0.3        # set down 0.3 s after the load reached the touchdown height: in 1 s a load held
                              # 3 cm up drifted 5-9 cm before it rested (docs/robust-control.md "Session 16")
plant:
  model: realistic
  wind:
    mean_speed_m_s: 1.0
    direction_deg: 90.0
    turbulence_sigma_m_s: 0.2
    seed: 7
  sensors:
    position_noise_std_m: 0.002
    velocity_noise_std_m_s: 0.005
    attitude_noise_std_rad: 0.002
    gyro_noise_std_rad_s: 0.005
    load_position_noise_std_m: 0.0005  # the sweep flies field observations instead (robustness.py)
    load_velocity_noise_std_m_s: 0.001
    latency_s: 0.005
    seed: 3
  link: {latency_ms: 0.0, loss_probability: 0.0, seed: 0}   # the sweep sets these
sim:
  max_duration_s: 400.0
