# The paper's fast case (Sec. 7, Figure 8): cruise at 3.5 m/s, ten times the nominal speed.
# Transit only: with the paper's automaton a full landing from 3.5 m/s commands the load
# below the ground (the descent of L-R0F runs while the 44 s forward deceleration is still
# going), and `longline sim` refuses such a mission. Reaching 3.5 m/s at beta10 = 0.3 m/s^2
# takes 20 m, so the transit runs to 60 m.
schema: longline.mission/1
name: paper-fast
phases: transit
start: {x_m: 0.0, y_m: 0.0, z_m: 0.0}
landing_point: {x_m: 100.0, y_m: 0.0, z_m: 0.0}
betas:
  cruise_speed_m_s: 3.5
  transit_end_m: 60.0
vehicle:
  load_mass_kg: 0.085
events:
  - at_load_along_m: 5.0
    mass_change_kg: -0.02
