"""Quality control of every sample before it is filed: the QARTOD tests a data centre applies to
temperature, in real time, with the IOOS QARTOD flags (1 pass, 3 suspect, 4 fail, 9 missing).

:class:`SampleQC` takes one vehicle's samples in time order, batch by batch, and flags each as
it arrives (a vehicle needs a sample's flag before the sample is filed):

- gross range: fail outside the plausible range, suspect outside the forecast's span widened by
  its expected margin (:mod:`auvsampler.agent.plausible`: the QARTOD "sensor" and "user"
  spans);
- spike: the sample against the last sample that did not fail, suspect beyond
  :data:`SPIKE_SUSPECT_C`, fail beyond :data:`SPIKE_FAIL_C`. QARTOD's own spike test (and
  ``ioos_qc.qartod.spike_test``) judges a sample against the mean of its two neighbours, so
  it needs the next sample first; judged against the last good one the flag is known at once.
  An isolated spike fails alike in both; QARTOD's also calls its two neighbours suspect
  (they are half a spike from their neighbours' mean), or failed where the spike is more
  than twice the fail threshold, this test does not (the rate of change calls the sample after
  a spike suspect). A level that holds
  for :data:`STEP_SAMPLES` samples is a step in the water, not a spike: its third sample is
  suspect and the new reference;
- rate of change: suspect where the change from the previous sample is faster than
  :data:`RATE_SUSPECT_C_PER_S` (as ``ioos_qc.qartod.rate_of_change_test``);
- flat line: suspect when every sample of the last :data:`FLAT_SUSPECT_S`, fail when every one
  of the last :data:`FLAT_FAIL_S` lies within :data:`FLAT_TOLERANCE_C` (as
  ``ioos_qc.qartod.flat_line_test``): a stuck sensor. The tolerance is the resolution of the
  ocean server's answers; near a smooth extremum of the field a moving vehicle's values, read
  to 1e-6 C, can repeat for a while (14 s at most in the default mission), a stuck sensor's
  for as long as it is stuck. The line is judged on the samples of a moving vehicle, without a
  gap: a vehicle at rest (less than :data:`REST_M` from its previous sample: waiting for its
  plan, placed, held) reads one value of steady water without its sensor being stuck, and
  samples more than :data:`FLAT_SUSPECT_S` apart (the vehicle or its actor was away) say
  nothing of the water between them; either starts the window again;
- a sample without a value is missing (9).

A sample's flag is the worst of its tests. Failed and missing samples are kept in the record
(samples.csv, the log) but not filed in any cell; suspect ones are filed. On clean data of the
shipped scenarios no sample fails (``tests/agent/test_qc.py``), so QC changes nothing there.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from auvsampler.agent.plausible import PlausibleRange

PASS, NOT_EVALUATED, SUSPECT, FAIL, MISSING = 1, 2, 3, 4, 9
UNFILED_FLAGS = frozenset({FAIL, MISSING})
"""Flags of samples kept in the record but filed in no cell."""

SPIKE_SUSPECT_C = 0.5
SPIKE_FAIL_C = 1.0
STEP_SAMPLES = 3
RATE_SUSPECT_C_PER_S = 0.25
FLAT_TOLERANCE_C = 1e-6
FLAT_SUSPECT_S = 30.0
FLAT_FAIL_S = 60.0
REST_M = 0.1
"""A sample this close to the previous one was taken at rest (no flat-line evidence)."""
_M_PER_DEG = 111_195.0


class SampleQC:
    """QARTOD flags of one vehicle's samples, in time order (see the module docstring)."""

    def __init__(self, plausible: PlausibleRange) -> None:
        self.plausible = plausible
        self._reference: float | None = None
        """The last sample that did not fail the spike test."""
        self._previous: tuple[float, float] | None = None
        """(time, value) of the previous sample with a value."""
        self._candidates: list[float] = []
        """Samples in a row that failed the spike test (a step, if they hold)."""
        self._recent: deque[tuple[float, float]] = deque()
        """(time, value) of the samples of the last FLAT_FAIL_S."""
        self._where: tuple[float, float] | None = None
        """(lat, lon) of the previous sample, when positions are given."""
        self.counts = {PASS: 0, SUSPECT: 0, FAIL: 0, MISSING: 0}

    def flags(self, times_s: np.ndarray, values_c: np.ndarray,
              lat_deg: np.ndarray | None = None, lon_deg: np.ndarray | None = None
              ) -> np.ndarray:
        """The flag of each sample (``uint8``); the tests' memory moves on past them. With
        the samples' positions a vehicle at rest is told from a stuck sensor."""
        times = np.asarray(times_s, float).tolist()
        values = np.asarray(values_c, float).tolist()
        at_rest = [False] * len(values) if lat_deg is None or lon_deg is None else \
            self._at_rest(np.asarray(lat_deg, float), np.asarray(lon_deg, float))
        if not any(at_rest) and self._all_pass(times, values):
            self.counts[PASS] += len(values)
            return np.full(len(values), PASS, np.uint8)
        out = np.empty(len(values), np.uint8)
        for k, (t, v) in enumerate(zip(times, values, strict=True)):
            out[k] = self._flag(t, v, at_rest[k])
            self.counts[int(out[k])] += 1
        return out

    def _at_rest(self, lat: np.ndarray, lon: np.ndarray) -> list[bool]:
        """Whether each sample is within REST_M of the one before it (the first of a batch:
        of the previous batch's last)."""
        if not lat.size:
            return []
        before = self._where if self._where is not None else (math.nan, math.nan)
        plat = np.concatenate([[before[0]], lat[:-1]])
        plon = np.concatenate([[before[1]], lon[:-1]])
        north = (lat - plat) * _M_PER_DEG
        east = (lon - plon) * _M_PER_DEG * np.cos(np.radians(lat))
        self._where = (float(lat[-1]), float(lon[-1]))
        return (np.hypot(north, east) < REST_M).tolist()

    def resume(self, times_s: np.ndarray, values_c: np.ndarray, flags: np.ndarray,
               lat_deg: np.ndarray, lon_deg: np.ndarray) -> None:
        """Take back the samples a resumed mission's log holds (in the order they were flagged,
        NaN where a sample had no value, with their logged flags and positions): the tests'
        memory moves past them as it did when they came, and the counts are the log's."""
        counts = dict(self.counts)
        self.flags(times_s, values_c, lat_deg, lon_deg)
        for flag, n in zip(*np.unique(np.asarray(flags, int), return_counts=True), strict=True):
            if int(flag) in counts:
                counts[int(flag)] += int(n)
        self.counts = counts

    def _all_pass(self, times: list[float], values: list[float]) -> bool:
        """Whether every sample passes every test, judged in one pass (the usual case); when
        so, the tests' memory is moved past them as :meth:`_flag` would."""
        if not values or self._previous is None or self._candidates or \
                self._reference != self._previous[1]:
            return False
        p = self.plausible
        low = p.forecast_low_c - p.expected_margin_c
        high = p.forecast_high_c + p.expected_margin_c
        t0, v0 = self._previous
        for t, v in zip(times, values, strict=True):
            dv = abs(v - v0)    # NaN fails every comparison below
            if not (low <= v <= high and FLAT_TOLERANCE_C <= dv <= SPIKE_SUSPECT_C
                    and t > t0 and dv <= RATE_SUSPECT_C_PER_S * (t - t0)):
                return False
            t0, v0 = t, v
        self._reference = v0
        self._previous = (t0, v0)
        self._recent.clear()
        self._recent.append(self._previous)
        return True

    def _flag(self, t: float, v: float, at_rest: bool = False) -> int:
        if not math.isfinite(v):
            return MISSING
        flag = max(self._gross_range(v), self._spike(v), self._rate(t, v),
                   self._flat(t, v, at_rest))
        self._previous = (t, v)
        return flag

    def _gross_range(self, v: float) -> int:
        if not self.plausible.contains(v):
            return FAIL
        return PASS if self.plausible.expected(v) else SUSPECT

    def _spike(self, v: float) -> int:
        ref = self._reference
        if ref is None:
            self._reference = v
            return PASS
        jump = abs(v - ref)
        if jump <= SPIKE_FAIL_C:
            self._reference, self._candidates = v, []
            return SUSPECT if jump > SPIKE_SUSPECT_C else PASS
        self._candidates.append(v)
        held = self._candidates[-STEP_SAMPLES:]
        if len(held) == STEP_SAMPLES and max(held) - min(held) <= SPIKE_SUSPECT_C:
            self._reference, self._candidates = v, []   # the water stepped: a new level
            return SUSPECT
        return FAIL

    def _rate(self, t: float, v: float) -> int:
        if self._previous is None:
            return PASS
        t0, v0 = self._previous
        dt = t - t0
        if dt > 0 and abs(v - v0) / dt > RATE_SUSPECT_C_PER_S:
            return SUSPECT
        return PASS

    def _flat(self, t: float, v: float, at_rest: bool = False) -> int:
        recent = self._recent
        if recent and (abs(v - recent[-1][1]) >= FLAT_TOLERANCE_C or at_rest
                       or t - recent[-1][0] > FLAT_SUSPECT_S):
            recent.clear()  # no flat window holds both: the usual case, decided at once
        if at_rest:
            return PASS
        recent.append((t, v))
        while recent and recent[0][0] < t - FLAT_FAIL_S - 1e-9:
            recent.popleft()
        flag = PASS
        for span_s, level in ((FLAT_SUSPECT_S, SUSPECT), (FLAT_FAIL_S, FAIL)):
            window = [x for s, x in recent if s >= t - span_s - 1e-9]
            # flat over a whole window: samples reach back that far, all within tolerance
            if recent[0][0] <= t - span_s + 1e-9 and len(window) > 1 and \
                    max(window) - min(window) < FLAT_TOLERANCE_C:
                flag = level
        return flag
