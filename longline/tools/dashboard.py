"""The monitor's dashboard: what ``longline monitor`` shows, one screen a pilot reads at a glance.

:class:`Dashboard` keeps what the telemetry said (``longline.state/1`` samples and
``longline.event/1`` events, docs/zenoh.md) and :meth:`Dashboard.render` draws it as one rich
panel that fits an 80x24 terminal: vehicle and mission, phase, autopilot mode by name,
automaton location by name, load and quad positions, mass estimate vs true mass, cable tension
and angle, thrust, load error, link health (telemetry age, rate, samples lost in the 25 Hz
sequence of vehicle time) and the last events.

The flight fields of a state sample are ``null`` outside the flying phase (while landing, for
instance): the dashboard then keeps the last known values and marks them stale with their age
rather than showing ``None``. Pure: no I/O, no clock of its own (``rx`` / ``now`` are passed in,
monotonic seconds); Zenoh is ``longline.tools.ops.monitor``'s.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from rich import box
from rich.console import Group
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

#: the companion publishes a state sample every 40 ms of vehicle time (25 Hz)
STATE_PERIOD_US = 40_000
#: a link with no sample for this long is shown as stale (red)
STALE_AFTER_S = 1.0
#: the flight fields that are held when a sample has them ``null``
FLIGHT_FIELDS = ("t_s", "load_x_m", "load_y_m", "load_z_m", "load_vx_m_s", "load_vy_m_s", "load_vz_m_s",
                 "quad_x_m", "quad_y_m", "quad_z_m", "q_x", "q_y", "q_z", "mass_est_kg", "mass_true_kg",
                 "thrust_n", "tension_n", "psi_q", "psi_r", "load_pos_err_m")
EVENTS_SHOWN = 5
WIDTH = 80


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def location_name(loc: Any) -> str:
    """``5 M0V-MCF``: the automaton's location number and name (companion.automaton)."""
    if not isinstance(loc, int) or isinstance(loc, bool):
        return "-"
    from companion.automaton import LOCATION_NAMES

    return f"{loc} {LOCATION_NAMES.get(loc, '?')}"


def mode_text(state: dict) -> str:
    """The autopilot mode by name: the sample's ``mode`` (the companion names it with its
    autopilot profile, companion.node.profiles.mode_name); else the raw ``custom_mode`` in hex."""
    mode = state.get("mode")
    if isinstance(mode, str) and mode:
        return mode
    cm = state.get("custom_mode")
    return f"{cm:#x}" if isinstance(cm, int) else "-"


def cable_angle_deg(q: tuple[Any, Any, Any]) -> float | None:
    """Angle of the cable from the vertical [deg]: q points from the load to the quad (z up)."""
    if any(not isinstance(c, (int, float)) or not math.isfinite(c) for c in q):
        return None
    n = math.sqrt(sum(c * c for c in q))
    return None if n == 0.0 else math.degrees(math.acos(max(-1.0, min(1.0, q[2] / n))))


@dataclass
class Dashboard:
    vehicle: str
    state: dict = field(default_factory=dict)  # the latest sample, as received
    held: dict = field(default_factory=dict)  # the last finite value of each flight field
    held_rx: float | None = None  # when the held values were last fresh (monotonic s)
    last_rx: float | None = None
    first_rx: float | None = None
    last_t_us: int | None = None
    rx: int = 0  # samples received
    lost: int = 0  # samples missing in the t_us sequence
    restarts: int = 0  # vehicle time went backwards
    n_events: int = 0
    events: deque = field(default_factory=lambda: deque(maxlen=EVENTS_SHOWN))

    def on_state(self, d: dict, rx: float) -> None:
        t_us = d.get("t_us")
        if isinstance(t_us, int) and not isinstance(t_us, bool):
            if self.last_t_us is not None:
                if t_us < self.last_t_us:
                    self.restarts += 1
                else:
                    self.lost += max(0, min(round((t_us - self.last_t_us) / STATE_PERIOD_US) - 1, 10_000))
            self.last_t_us = t_us
        self.rx += 1
        self.first_rx = rx if self.first_rx is None else self.first_rx
        self.last_rx = rx
        self.state = d
        for k in FLIGHT_FIELDS:
            x = d.get(k)
            if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x):
                self.held[k] = float(x)
        if _finite(d.get("load_x_m")):  # a sample of the flying phase: the positions are fresh
            self.held_rx = rx

    def on_event(self, d: dict, rx: float) -> None:
        self.n_events += 1
        self.events.append(d)

    # ---------------------------------------------------------------- rendering
    def stale_s(self, now: float) -> float | None:
        """How old the held flight values are when the latest sample had none (else None)."""
        if self.held_rx is None or self.held_rx == self.last_rx:
            return None
        return max(0.0, now - self.held_rx)

    def _num(self, key: str, fmt: str, scale: float = 1.0) -> str:
        x = self.held.get(key)
        return "-" if x is None else fmt.format(x * scale)

    def render(self, now: float) -> Panel:
        s, h = self.state, self.held
        g = Table.grid(padding=(0, 1))
        g.add_column(style="bold", min_width=8, no_wrap=True)
        g.add_column(no_wrap=True, overflow="ellipsis")
        phase = str(s.get("phase") or "waiting")
        armed = s.get("armed")
        g.add_row("phase", Text.assemble((phase, "bold cyan"), "   mode ", (mode_text(s), "bold"),
                                         "   " + ("armed" if armed else "disarmed" if armed is False else "")))
        stale = self.stale_s(now)
        g.add_row("location", Text.assemble(location_name(s.get("location")) + (
            f"   t {h['t_s']:.1f} s" if "t_s" in h else ""), (
            f"   values held, stale {stale:.1f} s" if stale is not None else "", "yellow")))
        g.add_row("load", Text.assemble(
            f"x {self._num('load_x_m', '{:7.2f}')}  y {self._num('load_y_m', '{:6.2f}')}  "
            f"z {self._num('load_z_m', '{:5.2f}')} m   vx {self._num('load_vx_m_s', '{:5.2f}')} "
            f"vz {self._num('load_vz_m_s', '{:5.2f}')} m/s"))
        g.add_row("quad", f"x {self._num('quad_x_m', '{:7.2f}')}  y {self._num('quad_y_m', '{:6.2f}')}  "
                          f"z {self._num('quad_z_m', '{:5.2f}')} m")
        est, true = h.get("mass_est_kg"), h.get("mass_true_kg")
        mass = Text(f"est {self._num('mass_est_kg', '{:.4f}')} kg   true "
                    f"{self._num('mass_true_kg', '{:.4f}')} kg")
        if est is not None and true:
            pct = 100.0 * (est - true) / true
            mass.append(f"   {pct:+.1f} %", style="green" if abs(pct) <= 2.0 else "yellow")
        elif est is not None:
            mass.append("   (true mass unknown)", style="dim")
        g.add_row("mass", mass)
        angle = cable_angle_deg((h.get("q_x"), h.get("q_y"), h.get("q_z")))
        g.add_row("cable", f"tension {self._num('tension_n', '{:.3f}')} N   angle "
                           f"{'-' if angle is None else f'{angle:.1f}'} deg   thrust {self._num('thrust_n', '{:.2f}')} N")
        err = h.get("load_pos_err_m")
        g.add_row("error", Text.assemble(
            ("load " + ("-" if err is None else f"{err:.3f}") + " m",
             "" if err is None or err < 0.1 else "yellow" if err < 0.5 else "bold red"),
            f"   psi_q {self._num('psi_q', '{:.1e}')}   psi_R {self._num('psi_r', '{:.1e}')}"))
        g.add_row("link", self._link(now))
        lines = []
        for e in self.events:
            t_us = e.get("t_us")
            line = Text(no_wrap=True, overflow="ellipsis")
            line.append(f"{t_us / 1e6:7.1f} s " if _finite(t_us) else " " * 10, style="dim")
            line.append(f"{str(e.get('kind') or '')[:8]:<9}", style="magenta")
            line.append(str(e.get("text") or ""))
            lines.append(line)
        if not lines:
            lines.append(Text("  no events yet", style="dim"))
        mission = s.get("mission")
        title = Text(f"longline monitor · {self.vehicle}" + (f" · {mission}" if mission else ""), style="bold")
        body = Group(g, Text(f"events ({self.n_events})", style="bold"), *lines)
        return Panel(body, title=title, title_align="left", box=box.ROUNDED, width=WIDTH,
                     subtitle="Ctrl-C to stop", subtitle_align="right")

    def _link(self, now: float) -> Text:
        if self.last_rx is None:
            return Text("waiting for telemetry …", style="yellow")
        age = now - self.last_rx
        span = self.last_rx - (self.first_rx or self.last_rx)
        rate = (self.rx - 1) / span if span > 0 else 0.0
        pct = 100.0 * self.lost / max(1, self.rx + self.lost)
        t = Text()
        t.append(f"age {age:.2f} s", style="bold red" if age > STALE_AFTER_S else "green")
        if age > STALE_AFTER_S:
            t.append(" STALE", style="bold red")
        t.append(f"   rx {self.rx} ({rate:.0f}/s)   lost {self.lost} ({pct:.1f} %)",
                 style="yellow" if pct > 1.0 else "")
        if self.restarts:
            t.append(f"   restarts {self.restarts}", style="yellow")
        return t
