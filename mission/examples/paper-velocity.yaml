# The paper's second simulation (Sec. 7, Figures 6-7): lift-off and transit only, load
# 0.085 kg dropping 0.02 kg at x = 5 m. `longline sweep paper-velocity` varies the cruise
# speed (beta2) over 0.25 ... 0.45 m/s. The run ends when the load passes transit_end_m
# (beta3 = 8.7 m: see docs/automaton.md).
schema: longline.mission/1
name: paper-velocity
phases: transit
start: {x_m: 0.0, y_m: 0.0, z_m: 0.0}
landing_point: {x_m: 10.0, y_m: 0.0, z_m: 0.0}
betas:
  beta2: 0.35                  # cruise speed; the paper's names are accepted too
  transit_end_m: 8.7
vehicle:
  load_mass_kg: 0.085
events:
  - at_load_along_m: 5.0
    mass_change_kg: -0.02
