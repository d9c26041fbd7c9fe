# The paper's first simulation (paper-mass) on the realistic plant (docs/plant-realistic.md): the
# vehicle starts landed beside its load (cable slack); four rotors with thrust limits and 30 ms
# motor lag; 1 m/s cross wind with Dryden gusts; drag; sensor noise and 5 ms latency. The
# companion adds the ground locations 9-14 (take up the slack, lift, ..., set down, land the
# quad beside the load, motors off), blends its references, clips its thrust (anti-windup) and
# uses the reference acceleration in eqs (17), (26) (all "auto" on the realistic plant).
# A 0.02 kg drop at x = 5 m as in the paper. Gains that differ from the paper's, and why:
# docs/control.md, "The realistic plant".
schema: longline.mission/1
name: paper-mass-realistic
phases: full
start: {x_m: 0.0, y_m: 0.0, z_m: 0.0}
landing_point: {x_m: 10.0, y_m: 0.0, z_m: 0.0}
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
events:
  - at_load_along_m: 5.0
    mass_change_kg: -0.02
