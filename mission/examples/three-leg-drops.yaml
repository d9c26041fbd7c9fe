# A three-leg delivery route on the paper's plant (docs/automaton.md, "Multi-leg routes"): the
# 0.085 kg load of paper-mass lifts off at the origin, flies 5 m north to the first waypoint,
# 5 m west to the second, where it hovers 3 s and 0.02 kg of it is released (a parcel of a
# partial delivery), then 5 m north to the landing point. Each leg has its own cruise speed;
# every corner is flown stop-and-go: the leg decelerates at beta11 from the paper's own
# deceleration point to rest on the waypoint, hovers, and the next leg accelerates at beta10.
# The quad keeps its body x axis along the first leg (it flies the west leg sideways).
schema: longline.mission/1
name: three-leg-drops
phases: full
start: {x_m: 0.0, y_m: 0.0, z_m: 0.0}
landing_point: {x_m: 10.0, y_m: 5.0, z_m: 0.0}
vehicle:
  load_mass_kg: 0.085          # true mass, unknown to the controller
companion:
  estimator:
    initial_mass_kg: 0.0       # the estimate starts from zero, as in the paper
route:
  waypoints:
    - {x_m: 5.0, y_m: 0.0, speed_m_s: 0.35, hold_s: 2.0}
    - {x_m: 5.0, y_m: 5.0, speed_m_s: 0.3, hold_s: 3.0, release_kg: 0.02, settle_s: 4.0}
  landing_speed_m_s: 0.4       # the last leg, to the landing point
