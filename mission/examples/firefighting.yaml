# A fire-fighting bucket: 0.095 kg lifted off at the origin, flown diagonally to a landing
# point 8 m away, dumping 0.04 kg of water halfway at t = 20 s. The quad faces along the track.
schema: longline.mission/1
name: firefighting
phases: full
start: {x_m: 0.0, y_m: 0.0, z_m: 0.0}
landing_point: {x_m: 6.4, y_m: 4.8, z_m: 0.0}
betas:
  cruise_speed_m_s: 0.4
vehicle:
  load_mass_kg: 0.095
events:
  - at_time_s: 20.0
    mass_change_kg: -0.04
