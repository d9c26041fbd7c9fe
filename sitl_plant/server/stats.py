"""The plant's counters and the JSON it writes on exit (``--stats FILE``)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sitl_plant import autopilot as ap


@dataclass
class Stats:
    rx_frames: int = 0
    rx_bad: int = 0
    rx_unknown: int = 0
    rx_rejected: int = 0  # well-formed but refused (bad setpoint, wrong target, bad param)
    rx_setpoints: int = 0
    tx_frames: int = 0
    lockstep_steps: int = 0
    lockstep_stale: int = 0
    realtime_overruns: int = 0
    physics_steps: int = 0
    events: list[str] = field(default_factory=list)
    setpoint_latency_us: list[float] = field(default_factory=list)  # wall: rx -> first physics step


def write_stats(path: Path, s: Stats, st: ap.VehicleState, verifier: Any) -> None:
    """The counters, the setpoint latency percentiles and the vehicle's final state."""
    lat = sorted(s.setpoint_latency_us)
    data = {k: getattr(s, k) for k in ("rx_frames", "rx_bad", "rx_unknown", "rx_rejected", "rx_setpoints",
                                       "tx_frames", "lockstep_steps", "lockstep_stale",
                                       "realtime_overruns", "physics_steps", "events")}
    data["sim_time_s"] = st.t_us / 1e6
    data["signing"] = verifier is not None
    if verifier is not None:
        data.update(verifier.counters.as_dict())
    data["setpoint_latency_us_p50"] = lat[len(lat) // 2] if lat else None
    data["setpoint_latency_us_p99"] = lat[int(len(lat) * 0.99)] if lat else None
    data["final"] = {"armed": st.armed, "mode": ap.MODE_NAMES.get(st.mode),
                     "pinned": st.pinned, "load_mass_kg": st.m_l,
                     "released_kg": st.released_kg}
    if st.real is not None:
        r = st.real
        data["final"].update(model="realistic", quad_on_ground=bool(r.quad_on_ground),
                             load_on_ground=bool(r.load_on_ground), cable_taut=bool(r.taut),
                             quad_z_m=r.p_q[2], load_z_m=r.p_l[2])
    path.write_text(json.dumps(data, indent=2) + "\n")

