# firefighting.yaml (0.095 kg bucket, 8 m diagonal, 0.04 kg dumped at t = 20 s) with a
# delay-tolerant tuning of the same law, for lossy, slow links (docs/faults.md): the paper's
# tuning diverges beyond ~10 ms of link delay; this one completes through 10 % loss and
# 20 ms ± 10 ms each way. Differences from the paper's, and why (docs/control.md):
#  - autopilot k6 3x: a better damped attitude loop,
#  - k3, k4: a stiffer cable-direction loop,
#  - nu halved: a slower mass adaptation that does not overshoot into the delay,
#  - the reference acceleration in eqs (17), (26), and blended references.
schema: longline.mission/1
name: firefighting-robust
phases: full
start: {x_m: 0.0, y_m: 0.0, z_m: 0.0}
landing_point: {x_m: 6.4, y_m: 4.8, z_m: 0.0}
betas:
  cruise_speed_m_s: 0.4
vehicle:
  load_mass_kg: 0.095
autopilot:
  k6: 6.0e-4
companion:
  gains: {k3: 8.0, k4: 6.0, nu: 0.01}
  filters: {accel_source: reference}
  blend: {enabled: true}
events:
  - at_time_s: 20.0
    mass_change_kg: -0.04
