# The paper's first simulation (paper-mass) scaled to ArduCopter SITL and its own slung payload
# (../shared/autopilots/ardupilot: the `+` quad of 3.0 kg, slung-payload.parm: 0.5 kg on a 2 m
# line). Flown by `longline companion --autopilot ardupilot --load-source payload` (docs/ardupilot.md):
# the companion waits for the EKF, calibrates its thrust model from a 1 m hover of the quad alone
# (the payload still on the ground), then the extended automaton: take up the slack (9), lift
# (10), the paper's locations 1-8 on the payload's reports, set the payload down on the landing
# point, move the quad 1.2 m back along the track (12) and hand it to ArduPilot's LAND (13), which
# lands it beside the payload and disarms. One partial release at x = 5 m: SIM_SLUP_WEIGHT
# 0.5 -> 0.3 kg by PARAM_SET (the payload model obeys at once; the estimator is not told).
# `vehicle:` is the in-process simulator's truth (unused on ArduPilot).
schema: longline.mission/1
name: ardupilot-slung-payload
phases: full
start: {x_m: 0.0, y_m: 0.0, z_m: 0.0}
landing_point: {x_m: 10.0, y_m: 0.0, z_m: 0.0}
betas:
  liftoff_height_m: 0.5
  cruise_speed_m_s: 1.0
  climb_rate_m_s: 0.3
  vertical_decel_m_s2: 0.2
  forward_accel_m_s2: 0.4
  forward_decel_m_s2: 0.3
  descent_speed_m_s: 0.15
  touchdown_height_m: 0.05
vehicle:
  quad_mass_kg: 3.0
  cable_length_m: 2.0
  load_mass_kg: 0.5
  gravity_m_s2: 9.80665
companion:
  rate_hz: 50.0
  controller: robust
  model:
    quad_mass_kg: 3.0          # ArduPilot has no mass parameter: the frame model's 3.0 kg
    cable_length_m: 2.0        # SIM_SLUP_LINELEN
    gravity_m_s2: 9.80665      # ArduPilot's GRAVITY_MSS
    max_thrust_n: 70.0         # ~0.88 of the calibrated T_max (~80 N): the law's thrust limit
  estimator:
    initial_mass_kg: 0.0
    max_mass_kg: 2.0
  gains:                       # the cable loop's stiffness softer than the realistic plant's 8/6:
    k3: 1.5                    # the cable state between the payload's 10 Hz reports is a propagated
    k4: 8.0                    # estimate, and ArduPilot's attitude loop answers with its own lag
                               # (k3 4 diverged); its damping high: the swing in cruise is 7.6 deg
                               # at k4 2, 4.7 at 3, 1.3 at 5, 1.1 at 8 (docs/ardupilot.md)
  filters:
    accel_source: reference
    cable_ff_tau_s: 0.2
    attitude_ff_tau_s: 0.05
  robust:
    omega_rad_s: 1.2
    integral_time_s: 1.0       # the load loop is soft (k1 = m w^2 = 0.7 N/m): a 2 % thrust-scale
    integral_max_z_n: 1.0      # error alone is 0.3 m of height; the mass estimate comes from the
                               # tension (tension_tau_s), which the integral does not touch. 1 s,
                               # not 3: the integral takes up the quad's drag in cruise and gives
                               # it back in the hover over the landing point (at 3 s it was still
                               # wound up there: the payload landed 0.54 m long; none: 2.7 m)
    vertical_omega_rad_s: 1.2  # the whole body's height loop (docs/ardupilot.md "Session 8"): eq (35)
                               # alone moves 3.3 kg with k1 = m w^2 of the 0.3-0.5 kg load, a 0.4 rad/s
                               # mode: after the release the load rose 0.3 m above its reference and
                               # touched down 0.2 m below it at 0.37 m/s; with it |dz| <= 0.05 m
    dob_tau_s: null
    mass_floor_kg: 0.1
    tension_tau_s: 0.3         # tension from the quad's dynamics (companion.node.ardupilot_link)
    release_time_s: 10.0       # no full release on this payload model: the tension from the quad's
                               # dynamics dips to 0 for ~0.1 s in the vertical deceleration, which
                               # the full-release detector would take for a release
  ground:
    enabled: true
    approach_speed_m_s: 0.5
    takeup_climb_m_s: 0.5
    taut_tolerance_m: 0.05
    lift_ramp_n_s: 3.0
    liftoff_detect_m: 0.05
    setdown_offset_m: 1.2      # the quad lands 1.2 m behind the payload: beside it, cable slack
    move_speed_m_s: 0.4
    slack_drop_m: 0.4
    settle_time_s: 0.2         # 8 -> 12 at once: a taut line over a resting payload drags it
    max_tilt_deg: 20.0
  blend:
    enabled: true
sim:
  physics_rate_hz: 1000.0
  max_duration_s: 200.0
  stable_max_load_err_m: 2.0
events:
  - at_load_along_m: 5.0
    mass_change_kg: -0.2
