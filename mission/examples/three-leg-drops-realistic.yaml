# three-leg-drops.yaml on the realistic plant (docs/plant-realistic.md), with the plant, gains
# and sensors of paper-mass-realistic: the vehicle starts landed beside its load, 1 m/s wind
# from the east (across the first and last legs, along the second), rotor limits and lag, noise
# and latency. Ground operations (locations 9-14) lift the load off and land the quad beside it.
# Route: 5 m north, hold 2 s; 5 m west, hold 3 s and release 0.02 kg; 5 m north and land.
# Every corner is stop-and-go (docs/automaton.md, "Multi-leg routes").
schema: longline.mission/1
name: three-leg-drops-realistic
phases: full
start: {x_m: 0.0, y_m: 0.0, z_m: 0.0}
landing_point: {x_m: 10.0, y_m: 5.0, z_m: 0.0}
vehicle:
  load_mass_kg: 0.085
autopilot:
  k6: 6.0e-4             # 3x the paper's rate damping: with 30 ms motor lag the paper's attitude
                         # loop is unstable
companion:
  estimator:
    initial_mass_kg: 0.0
  gains:
    k3: 8.0              # the paper's 0.125 gives the cable direction a stiffness of 0.04 N/rad:
    k4: 6.0              # 1 m/s of wind on the quad alone tilts it 0.3 rad off q_d
plant:
  model: realistic
  wind:
    mean_speed_m_s: 1.0
    direction_deg: 90.0  # from the east: across the track (world +y is west)
    turbulence_sigma_m_s: 0.2
    seed: 7
  sensors:               # a motion-capture-grade load tracker; the law differentiates q_d twice,
    position_noise_std_m: 0.002      # 1 mm / 2 mm/s on the load already breaks it (docs/control.md)
    velocity_noise_std_m_s: 0.005
    attitude_noise_std_rad: 0.002
    gyro_noise_std_rad_s: 0.005
    load_position_noise_std_m: 0.0005
    load_velocity_noise_std_m_s: 0.001
    latency_s: 0.005
    seed: 3
route:
  waypoints:
    - {x_m: 5.0, y_m: 0.0, speed_m_s: 0.35, hold_s: 2.0}
    - {x_m: 5.0, y_m: 5.0, speed_m_s: 0.3, hold_s: 3.0, release_kg: 0.02, settle_s: 4.0}
  landing_speed_m_s: 0.4
