"""The link fault model (pure, seeded): what happens to each MAVLink frame — lost, duplicated,
delayed, reordered — and the spec it is drawn from (docs/faults.md). The UDP proxy
(``longline.tools.faultproxy``) and the in-process fault simulator (``longline.sim.faultsim``)
both draw from this one model, so a seed gives the same fates in both.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError, model_validator

from longline.base.params import Params, param

DIRECTIONS = ("uplink", "downlink")


class FaultSpec(Params):
    """Faults of one direction of the link."""

    loss_probability: float = param(0.0, "1", ge=0.0, le=1.0, doc="probability that a datagram is lost")
    duplicate_probability: float = param(0.0, "1", ge=0.0, le=1.0,
                                         doc="probability that a datagram is delivered twice")
    reorder_probability: float = param(0.0, "1", ge=0.0, le=1.0,
                                       doc="probability that a datagram is held back so that later ones overtake it")
    reorder_window_ms: float = param(20.0, "ms", ge=0.0, le=10000.0,
                                     doc="a reordered datagram is held back a further uniform 0..window")
    latency_ms: float = param(0.0, "ms", ge=0.0, le=10000.0, doc="mean one-way delay")
    jitter_ms: float = param(0.0, "ms", ge=0.0, le=10000.0,
                             doc="delay spread: uniform in latency_ms ± jitter_ms (at most latency_ms)")
    fifo: bool = param(True, "-", doc="true: the delay varies smoothly in time and a datagram never overtakes "
                                      "an earlier one; false: each delay drawn on its own (jitter reorders)")

    @model_validator(mode="after")
    def _jitter_within_latency(self) -> "FaultSpec":
        if self.jitter_ms > self.latency_ms:
            raise ValueError(f"jitter_ms {self.jitter_ms:g} exceeds latency_ms {self.latency_ms:g}: "
                             "a delay cannot be negative")
        return self


class ProxySpec(Params):
    """The proxy's faults: a seed and one :class:`FaultSpec` per direction."""

    seed: int = param(0, "-", ge=0, le=2**63 - 1, doc="seed of both directions' random draws")
    uplink: FaultSpec = param(FaultSpec(), "-", doc="client (companion) -> vehicle (plant)")
    downlink: FaultSpec = param(FaultSpec(), "-", doc="vehicle (plant) -> client (companion)")


class FaultSpecError(ValueError):
    """A fault specification that cannot be used; the message names the field."""


def load_proxy_spec(path: Path | None = None, seed: int | None = None, **both: Any) -> ProxySpec:
    """A :class:`ProxySpec` from an optional YAML/JSON file; ``seed`` and the keyword arguments
    (fields of :class:`FaultSpec`, ``None`` = not given) override it, the latter in both
    directions. Raises :class:`FaultSpecError` naming the field; nothing is half-applied."""
    from mission.schema import MissionError, format_errors, read_mapping

    data: dict[str, Any] = {}
    if path is not None:
        try:
            data = read_mapping(Path(path))
        except MissionError as e:
            raise FaultSpecError(str(e)) from None
    over = {k: v for k, v in both.items() if v is not None}
    unknown = set(over) - set(FaultSpec.model_fields)
    if unknown:
        raise FaultSpecError(f"unknown fault parameter(s) {sorted(unknown)}")
    data = dict(data)
    for d in DIRECTIONS:
        sub = data.get(d, {})
        if not isinstance(sub, dict):
            raise FaultSpecError(f"{path or 'proxy spec'}: {d}: expected a mapping, got {type(sub).__name__}")
        if over:
            data[d] = {**sub, **over}
    if seed is not None:
        data["seed"] = seed
    try:
        return ProxySpec.model_validate(data)
    except ValidationError as e:
        raise FaultSpecError(f"{path or 'proxy spec'}: invalid\n{format_errors(e)}") from None


# --------------------------------------------------------------------------- the model (pure)

@dataclass(frozen=True)
class Fate:
    """What happens to one datagram: delivered at ``deliver_at_s`` (two instants if duplicated,
    none if lost), in the clock of the injection time."""

    deliver_at_s: tuple[float, ...]
    lost: bool = False
    duplicated: bool = False
    reordered: bool = False


class FaultModel:
    """The fate of each datagram of one direction; deterministic for a seed and the sequence of
    injection times (no I/O, no clock of its own)."""

    def __init__(self, spec: FaultSpec, seed: int, direction: str = "uplink"):
        self.spec = spec
        self._key = f"longline-faults:{seed}:{direction}"
        self.rng = random.Random(self._key)
        self._knots: dict[int, float] = {}  # fifo jitter: knot index -> delay [s]
        self._fifo_s = -float("inf")  # latest delivery of an in-order datagram

    def _knot_s(self, n: int) -> float:
        d = self._knots.get(n)
        if d is None:
            if len(self._knots) > 64:
                self._knots.clear()
            u = random.Random(f"{self._key}:knot:{n}").random()
            d = self._knots[n] = (self.spec.latency_ms + self.spec.jitter_ms * (2.0 * u - 1.0)) / 1e3
        return d

    def smooth_delay_s(self, t_s: float) -> float:
        """The ``fifo`` delay at injection time ``t_s``: knots every 2·jitter, linear in between."""
        s = self.spec
        if s.jitter_ms <= 0.0:
            return s.latency_ms / 1e3
        period = 2.0 * s.jitter_ms / 1e3
        x = t_s / period
        n = math.floor(x)
        a = x - n
        return (1.0 - a) * self._knot_s(n) + a * self._knot_s(n + 1)

    def decide(self, t_s: float) -> Fate:
        s, r = self.spec, self.rng
        u_loss, u_dup, u_reorder, u_lat, u_lat2, u_hold = (r.random() for _ in range(6))
        if u_loss < s.loss_probability:
            return Fate((), lost=True)
        reordered = u_reorder < s.reorder_probability
        dup = u_dup < s.duplicate_probability
        if s.fifo:
            at = t_s + self.smooth_delay_s(t_s)
            if reordered:
                at += s.reorder_window_ms * u_hold / 1e3
            else:
                at = max(at, self._fifo_s)  # (rounding only: the smooth delay keeps the order)
                self._fifo_s = at
            return Fate((at, at) if dup else (at,), duplicated=dup, reordered=reordered)
        at = t_s + (s.latency_ms + s.jitter_ms * (2.0 * u_lat - 1.0)) / 1e3
        if reordered:
            at += s.reorder_window_ms * u_hold / 1e3
        if not dup:
            return Fate((at,), reordered=reordered)
        at2 = max(at, t_s + (s.latency_ms + s.jitter_ms * (2.0 * u_lat2 - 1.0)) / 1e3)
        return Fate((at, at2), duplicated=True, reordered=reordered)
