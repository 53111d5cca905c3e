"""Faults of a lying CTD, injected into a vehicle's samples (``[sensor] faults``), seeded.

Real CTDs spike, stick, drop out and drift. :class:`SensorFaults` describes them, per vehicle:

- ``spike_rate`` of the samples (0-1) get ``+-spike_size_c`` added (the sign drawn per spike);
- one stuck period of ``stuck_s`` seconds, starting at ``stuck_start_s`` of mission time or,
  when that is not given, at a time drawn within the mission (the period inside it): every
  sample in it repeats the value the sensor gave when it stuck, exactly (no spike either);
- ``dropout_rate`` of the samples have no value (NaN);
- a slow drift of ``drift_c_per_h`` per hour of mission time added to every value.

:class:`FaultInjector` applies them to one vehicle's samples in time order, from the vehicle's
own fault stream (the mission seed and the vehicle's index), so a run is repeatable and the
faults do not depend on how samples are batched. Both transports apply them where sensor noise
is added (:class:`~auvsampler.mission.vehicle_runner.VehicleRunner`): the fast simulator's
field reads and the ocean-server answers of an actor driving a vehicle-sim lie alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvsampler.settings import check_settings, setting


@dataclass(frozen=True)
class SensorFaults:
    """``[sensor] faults``: what the sensor does wrong (all off by default)."""

    spike_rate: float = setting(0.0, minimum=0, maximum=1, unit="of the samples",
                                doc="Samples that get +-spike_size_c added (the sign drawn).")
    spike_size_c: float = setting(2.0, minimum=0, doc="The size of a spike.")
    stuck_s: float = setting(0.0, minimum=0, doc="""One stuck period this long: every sample in
        it repeats the value the sensor gave when it stuck.""")
    stuck_start_s: float | None = setting(None, minimum=0, default_doc="drawn in the mission",
                                          doc="Mission time the stuck period starts at.")
    dropout_rate: float = setting(0.0, minimum=0, maximum=1, unit="of the samples",
                                  doc="Samples without a value (NaN).")
    drift_c_per_h: float = setting(0.0, doc="A slow drift added to every value.")

    def __post_init__(self) -> None:
        check_settings(self, "sensor.faults")

    @property
    def any(self) -> bool:
        return (self.spike_rate > 0 or self.stuck_s > 0 or self.dropout_rate > 0
                or self.drift_c_per_h != 0)


class FaultInjector:
    """The faults of one vehicle's sensor over a mission of ``duration_s``."""

    def __init__(self, faults: SensorFaults, rng: np.random.Generator, duration_s: float
                 ) -> None:
        self.faults = faults
        self.rng = rng
        start = faults.stuck_start_s
        if faults.stuck_s > 0 and start is None:
            start = float(rng.uniform(0.0, max(duration_s - faults.stuck_s, 0.0)))
        self.stuck_from_s = start if faults.stuck_s > 0 else None
        self._stuck_value: float | None = None
        self.spiked = 0
        self.stuck = 0
        self.dropped = 0

    def apply(self, times_s: np.ndarray, values_c: np.ndarray) -> np.ndarray:
        """The values the faulty sensor reports for true ``values_c`` at ``times_s``."""
        f = self.faults
        values = np.array(values_c, float)
        times = np.asarray(times_s, float)
        n = values.size
        if f.drift_c_per_h:
            values = values + f.drift_c_per_h * times / 3600.0
        stuck = np.zeros(n, bool)
        if self.stuck_from_s is not None:
            start = self.stuck_from_s
            stuck = (times >= start) & (times < start + f.stuck_s)
            for k in np.flatnonzero(stuck).tolist():
                if self._stuck_value is None:
                    self._stuck_value = float(values[k])
                values[k] = self._stuck_value   # a stuck sensor repeats itself exactly
            self.stuck += int(stuck.sum())
        if f.spike_rate > 0:   # drawn for every sample, so the streams do not depend on stuck
            draw = self.rng.random(n)
            signs = np.where(self.rng.random(n) < 0.5, -1.0, 1.0)
            hit = (draw < f.spike_rate) & ~stuck
            values[hit] += signs[hit] * f.spike_size_c
            self.spiked += int(hit.sum())
        if f.dropout_rate > 0:
            gone = self.rng.random(n) < f.dropout_rate
            values[gone] = math.nan
            self.dropped += int(gone.sum())
        return values

    def summary(self) -> dict[str, float | int | None]:
        return {"spiked": self.spiked, "stuck": self.stuck, "dropped": self.dropped,
                "stuck_from_s": None if self.stuck_from_s is None else round(
                    self.stuck_from_s, 1)}
