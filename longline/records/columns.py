"""The flight log's columns: one row per logged instant, the same for every harness.

The in-process simulator (``longline.sim.kernel``: one row per physics step) and the MAVLink
companion (``companion.node.flight``: one row per control step) fill these columns with
``longline.records.row.fill_row``; ``log.csv``, ``summary.json`` and the plots read them
(docs/sim.md lists each column and its unit). Plain constants: no I/O, nothing compiled.
"""

from __future__ import annotations

COLUMNS = (
    "t_s", "location",
    "load_x_m", "load_y_m", "load_z_m", "load_vx_m_s", "load_vy_m_s", "load_vz_m_s",
    "quad_x_m", "quad_y_m", "quad_z_m", "quad_vx_m_s", "quad_vy_m_s", "quad_vz_m_s",
    "ref_x_m", "ref_y_m", "ref_z_m", "ref_vx_m_s", "ref_vy_m_s", "ref_vz_m_s",
    "ref_ax_m_s2", "ref_ay_m_s2", "ref_az_m_s2",
    "q_x", "q_y", "q_z", "qd_x", "qd_y", "qd_z",
    "att_w", "att_x", "att_y", "att_z", "attd_w", "attd_x", "attd_y", "attd_z",
    "rate_x_rad_s", "rate_y_rad_s", "rate_z_rad_s", "rated_x_rad_s", "rated_y_rad_s", "rated_z_rad_s",
    "e_r_x", "e_r_y", "e_r_z", "psi_q", "psi_r",
    "thrust_n", "tau_x_n_m", "tau_y_n_m", "tau_z_n_m",
    "mass_true_kg", "mass_est_kg", "tension_n", "load_pos_err_m",
    # realistic plant (paper model: rotors NaN, cable taut, nothing on the ground, no wind)
    "rotor1_n", "rotor2_n", "rotor3_n", "rotor4_n", "cable_taut", "load_on_ground", "quad_on_ground",
    "wind_x_m_s", "wind_y_m_s", "wind_z_m_s", "mass_frozen",
)
NCOL = len(COLUMNS)
#: column name -> index
INDEX = {name: i for i, name in enumerate(COLUMNS)}
_I = INDEX
C_T, C_LOC, C_PL, C_VL, C_PQ, C_VQ = _I["t_s"], _I["location"], _I["load_x_m"], _I["load_vx_m_s"], _I["quad_x_m"], _I["quad_vx_m_s"]
C_REF, C_VREF, C_AREF = _I["ref_x_m"], _I["ref_vx_m_s"], _I["ref_ax_m_s2"]
C_Q, C_QD, C_ATT, C_ATTD = _I["q_x"], _I["qd_x"], _I["att_w"], _I["attd_w"]
C_W, C_WD, C_ER, C_PSIQ, C_PSIR = _I["rate_x_rad_s"], _I["rated_x_rad_s"], _I["e_r_x"], _I["psi_q"], _I["psi_r"]
C_F, C_TAU, C_MT, C_MH, C_TEN, C_EP = _I["thrust_n"], _I["tau_x_n_m"], _I["mass_true_kg"], _I["mass_est_kg"], _I["tension_n"], _I["load_pos_err_m"]
C_ROT, C_TAUT, C_LG, C_QG, C_WIND, C_FRZ = (_I["rotor1_n"], _I["cable_taut"], _I["load_on_ground"],
                                           _I["quad_on_ground"], _I["wind_x_m_s"], _I["mass_frozen"])

#: ``printf`` formats of a ``log.csv`` row (time, location, then every other column)
CSV_FORMATS = ("%.6f", "%d") + ("%.9g",) * (NCOL - 2)

# how a flight ended (the simulator's kernels return the code; summaries carry the name)
COMPLETED, TIMEOUT, DIVERGED = 0, 1, 2
STATUS_NAMES = {COMPLETED: "completed", TIMEOUT: "timeout", DIVERGED: "diverged"}

#: the mass estimate has settled once it is within ±2 % of the true mass (summary.json)
SETTLE_BAND = 0.02
