"""The plant's MAVLink parameter table (PARAM_REQUEST_LIST / _READ / SET).

Each parameter maps a PX4-style name onto a field of ``sitl_plant.params.PlantConfig``; its
range is that field's declared range (``longline.base.params.param``), read from the model, never
declared again. A PARAM_SET outside it, not finite, of a read-only or unknown parameter is
refused (the unchanged value is sent back, as PX4 does); an accepted one rebuilds the autopilot's
constants. ``Parameters`` is a mixin of ``PlantServer``."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from typing import Any, Callable  # noqa: E402

from pydantic import BaseModel  # noqa: E402

from sitl_plant.params import PlantConfig  # noqa: E402
from sitl_plant.server.telemetry import AUTOPILOT_COMP  # noqa: E402


def declared_range(model: type[BaseModel], key: str) -> tuple[float | None, bool, float | None, bool]:
    """``(lo, lo_inclusive, hi, hi_inclusive)`` of field ``key`` of ``model`` (None: unbounded)."""
    lo = hi = None
    lo_inc = hi_inc = True
    for m in model.model_fields[key].metadata:
        for attr, inclusive, is_lo in (("ge", True, True), ("gt", False, True), ("le", True, False),
                                       ("lt", False, False)):
            x = getattr(m, attr, None)
            if x is not None:
                if is_lo:
                    lo, lo_inc = float(x), inclusive
                else:
                    hi, hi_inc = float(x), inclusive
    return lo, lo_inc, hi, hi_inc


@dataclass(frozen=True)
class ParamDef:
    name: str  # <= 16 chars
    get: Callable[[PlantConfig], float]
    put: Callable[[PlantConfig, float], PlantConfig] | None  # None: read-only
    lo: float | None = None  # declared range (None: unbounded / not a declared field)
    hi: float | None = None
    lo_inclusive: bool = True
    hi_inclusive: bool = True

    def in_range(self, x: float) -> bool:
        if self.lo is not None and not (x >= self.lo if self.lo_inclusive else x > self.lo):
            return False
        return self.hi is None or (x <= self.hi if self.hi_inclusive else x < self.hi)


def _put(section: str, key: str):
    def put(cfg: PlantConfig, x: float) -> PlantConfig:
        sub = getattr(cfg, section)
        return cfg.model_copy(update={section: sub.model_validate({**sub.model_dump(), key: x})})
    return put


def field_param(name: str, section: str, key: str, writable: bool = True) -> ParamDef:
    """The parameter ``name`` for ``PlantConfig.<section>.<key>``, with that field's declared range."""
    lo, lo_inc, hi, hi_inc = declared_range(type(getattr(PlantConfig(), section)), key)
    return ParamDef(name, lambda c: getattr(getattr(c, section), key), _put(section, key) if writable else None,
                    lo, hi, lo_inc, hi_inc)


PARAMS: tuple[ParamDef, ...] = (
    field_param("ATT_K5", "autopilot", "k5"),
    field_param("ATT_K6", "autopilot", "k6"),
    field_param("ATT_EPS", "autopilot", "epsilon"),
    field_param("ATT_RFF_TAU", "autopilot", "rate_ff_tau_s"),
    field_param("COM_OF_LOSS_T", "modes", "offboard_loss_timeout_s"),
    field_param("LL_FS_HOLD_S", "modes", "failsafe_hold_s"),
    field_param("MPC_LAND_SPEED", "modes", "land_speed_m_s"),
    field_param("COM_DISARM_LAND", "modes", "disarm_after_land_s"),
    field_param("LL_GRIP_REL_KG", "modes", "gripper_release_kg"),
    field_param("LL_THR_MAX_N", "modes", "max_thrust_n", writable=False),
    # derived, read-only: the airframe's hover thrust (the quad alone, as PX4 is tuned before a
    # payload hangs under it), which is how the companion's `px4` profile reads it:
    # max thrust = m_q g / MPC_THR_HOVER (companion/node/profiles.py)
    ParamDef("MPC_THR_HOVER", lambda c: c.vehicle.quad_mass_kg * c.vehicle.gravity_m_s2 / c.modes.max_thrust_n,
             None),
)


class Parameters:
    """``PlantServer``'s parameter protocol."""

    def _param_index(self, pid: Any, index: int) -> int | None:
        if isinstance(pid, bytes):
            pid = pid.decode("ascii", "replace")
        pid = (pid or "").rstrip("\x00")
        if index >= 0:
            return index if index < len(PARAMS) else None
        for i, pd in enumerate(PARAMS):
            if pd.name == pid:
                return i
        return None

    def _param_value(self, i: int, dest=None) -> None:
        pd = PARAMS[i]
        self.send(AUTOPILOT_COMP, mavlink.MAVLink_param_value_message(
            pd.name.encode(), float(pd.get(self.cfg)), mavlink.MAV_PARAM_TYPE_REAL32, len(PARAMS), i), dest)

    def _on_param_set(self, lk, addr, msg) -> None:
        i = self._param_index(msg.param_id, -1)
        if i is None:
            self._rejected(f"PARAM_SET unknown {msg.param_id!r}")
            return
        pd = PARAMS[i]
        x = float(msg.param_value)
        if pd.put is None or not math.isfinite(x) or not pd.in_range(x):
            self._rejected(f"PARAM_SET {pd.name}={x:g} refused")
            self._param_value(i, (lk, addr))  # the unchanged value, as PX4 answers a refused set
            return
        try:
            cfg = pd.put(self.cfg, x)
        except ValueError as e:
            self._rejected(f"PARAM_SET {pd.name}: {e}"[:80])
            self._param_value(i, (lk, addr))
            return
        self.cfg = cfg
        self._build(cfg)
        self._param_value(i)
