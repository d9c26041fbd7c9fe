"""What the plant reports of its state: the exact reading (either plant) and, on the realistic
plant with its sensor model on, that reading ``latency_s`` old with bias and noise. A mixin of
``PlantServer`` (one reading per vehicle state, so every message of an instant agrees)."""

from __future__ import annotations

from collections import deque
from typing import Any

from longline.base.rng import rng_init
from sitl_plant.params import PlantConfig, sensor_const, sensors_on
from sitl_plant.realistic import SensorReading, paper_reading, real_reading, sense


class Sensing:
    """``PlantServer``'s sensor model."""

    def _init_sensors(self, cfg: PlantConfig) -> None:
        """The sensor model (realistic plant only): noise and bias drawn per report instant from
        its own seeded stream, latency as a delay line of exact readings, one per physics step."""
        self._sensing = self.c.rc is not None and sensors_on(cfg.realism.sensors)
        self.sc = sensor_const(cfg.realism.sensors)
        self._sensor_rng = rng_init(cfg.realism.sensors.seed)
        n_delay = int(round(self.sc.latency_s * 1e6 / self.c.dt_us))
        self._delay: deque | None = deque(maxlen=n_delay + 1) if self._sensing and n_delay > 0 else None
        if self._delay is not None:
            self._delay.append(self._exact_reading())
        self._reading_of: tuple[Any, SensorReading] | None = None

    def _exact_reading(self) -> SensorReading:
        st, c = self.st, self.c
        if st.real is not None:
            return real_reading(st.real, st.m_l, c.rc)
        return paper_reading(st.plant, st.last_thrust_n, st.m_l, c.pc)  # one compiled call

    def reading(self) -> SensorReading:
        """What the telemetry reports now: exact (paper plant, sensors off), else the reading
        ``latency_s`` old with bias and noise. One reading per vehicle state, so every message of
        an instant agrees."""
        if self._reading_of is not None and self._reading_of[0] is self.st:
            return self._reading_of[1]
        rd = self._delay[0] if self._delay is not None else self._exact_reading()
        if self._sensing:
            self._sensor_rng, rd = sense(self._sensor_rng, rd, self.sc)
        self._reading_of = (self.st, rd)
        return rd

