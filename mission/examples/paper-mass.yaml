# The paper's first simulation (Sec. 7, Figure 5): all three phases, a 0.02 kg drop of the
# load mass when the load passes x = 5 m. `longline sweep paper-mass` varies the load mass
# over 0.075 ... 0.095 kg. Every parameter not written here takes the paper's value
# (Tables 2-4); `longline params` lists them.
schema: longline.mission/1
name: paper-mass
phases: full
start: {x_m: 0.0, y_m: 0.0, z_m: 0.0}
landing_point: {x_m: 10.0, y_m: 0.0, z_m: 0.0}   # beta5 = 10 m along x
vehicle:
  load_mass_kg: 0.085          # true mass, unknown to the controller
companion:
  estimator:
    initial_mass_kg: 0.0       # the estimate starts from zero, as in the paper
events:
  - at_load_along_m: 5.0       # p_l . e1 = 5 m
    mass_change_kg: -0.02
