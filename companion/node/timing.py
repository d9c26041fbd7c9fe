"""The companion's timing rules and the fields it publishes (one place for the loop and its mixins)."""

#: the autopilot counts as lost after this long without its HEARTBEAT (1 Hz): five missed, as
#: mavlink.io's heartbeat protocol says of RF links ("four or five"). Three (the earlier value)
#: was two lost heartbeats plus the link's delay: on a 10 % lossy link that is about one window
#: in a hundred, and a lossy flight ended link-lost mid-cruise (docs/faults.md).
HEARTBEAT_LOSS_S = 5.0
LANDING_TIMEOUT_S = 60.0  # vehicle time from the land command to the disarm
#: log columns published in every telemetry/state sample (None until flying)
STATE_FIELDS = ("t_s", "load_x_m", "load_y_m", "load_z_m", "load_vx_m_s", "load_vy_m_s", "load_vz_m_s",
                "quad_x_m", "quad_y_m", "quad_z_m", "ref_x_m", "ref_y_m", "ref_z_m", "q_x", "q_y", "q_z",
                "qd_x", "qd_y", "qd_z", "mass_est_kg", "mass_true_kg", "thrust_n", "psi_q", "psi_r",
                "load_pos_err_m", "tension_n", "cable_taut")
ACK_HOLD_S = 0.2
ABORT_HOLD_S = 2.0

__all__ = ['HEARTBEAT_LOSS_S', 'LANDING_TIMEOUT_S', 'STATE_FIELDS', 'ACK_HOLD_S', 'ABORT_HOLD_S']
