# Base mission of `longline sweep robustness` (issue 6): the realistic plant, flown over
# masses 0.02-0.3 kg x cruise 0.25-3.5 m/s x wind 0-2 m/s x model mismatch ±20 % on the quad's
# mass and inertia (longline/tools/sweep.py holds the axes). A 45 m track with 0.35 m/s^2 forward
# acceleration and deceleration, so that every cruise speed is reached and held; no mass drop
# (the lightest load is 0.02 kg). Everything else as paper-mass-realistic.yaml.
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
    load_position_noise_std_m: 0.0005
    load_velocity_noise_std_m_s: 0.001
    latency_s: 0.005
    seed: 3
sim:
  max_duration_s: 400.0
