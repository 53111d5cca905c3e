"""Quality control of samples: the QARTOD tests against ioos-qc's results on the same series,
the faults of a lying sensor, and what the simulator files of them."""

from __future__ import annotations

import csv
import dataclasses
import json

import numpy as np
import pytest
from ioos_qc import qartod

from auvsampler.agent.plausible import PlausibleRange
from auvsampler.agent.qc import (
    FAIL,
    FLAT_FAIL_S,
    FLAT_SUSPECT_S,
    FLAT_TOLERANCE_C,
    MISSING,
    PASS,
    RATE_SUSPECT_C_PER_S,
    REST_M,
    SPIKE_FAIL_C,
    SPIKE_SUSPECT_C,
    SUSPECT,
    SampleQC,
)
from auvsampler.drive.simulated import run_mission
from auvsampler.mission.config import ConfigError
from auvsampler.mission.config_parse import mission_from_dict
from auvsampler.mission.scenarios import load_scenario
from auvsampler.mission.sensor_faults import FaultInjector, SensorFaults

RANGE = PlausibleRange(7.0, 8.0)


def _series(n: int = 3000, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A vehicle's 1 Hz temperature through smooth water with a front."""
    t = np.arange(n, dtype=float)
    v = 7.5 + 0.2 * np.sin(t / 300.0) + 0.3 * np.tanh((t - 1500.0) / 40.0)
    v += np.random.default_rng(seed).normal(0.0, 0.002, n)
    return t, v


def _flags(t: np.ndarray, v: np.ndarray, batch: int = 7) -> np.ndarray:
    qc = SampleQC(RANGE)
    return np.concatenate([qc.flags(t[k:k + batch], v[k:k + batch])
                           for k in range(0, len(t), batch)])


def test_gross_range_rate_of_change_and_flat_line_flag_as_ioos_qc():
    t, v = _series()
    v[[100, 900]] = [20.0, 7.85]           # far outside: fail; a little outside: suspect
    v[2000:2100] = v[2000]                 # a stuck sensor for 100 s
    v[2500] = np.nan
    ours = _flags(t, v)
    gross = qartod.gross_range_test(v, fail_span=(RANGE.low_c, RANGE.high_c),
                                    suspect_span=(7.0 - RANGE.expected_margin_c,
                                                  8.0 + RANGE.expected_margin_c))
    times = t.astype("datetime64[s]")
    rate = qartod.rate_of_change_test(v, times, threshold=RATE_SUSPECT_C_PER_S)
    flat = qartod.flat_line_test(v, times, suspect_threshold=int(FLAT_SUSPECT_S),
                                 fail_threshold=int(FLAT_FAIL_S), tolerance=FLAT_TOLERANCE_C)
    spike_free = np.ones(len(v), bool)
    spike_free[[100, 101, 900, 901, 2000, 2100]] = False    # where our spike test speaks
    reference = np.maximum.reduce([np.ma.filled(gross, MISSING), np.ma.filled(rate, MISSING),
                                   np.ma.filled(flat, MISSING)])
    np.testing.assert_array_equal(ours[spike_free], reference[spike_free])
    assert ours[100] == FAIL and ours[2500] == MISSING
    assert set(np.flatnonzero(ours[2000:2100] == FAIL)) == set(range(60, 100))


def test_isolated_spikes_fail_where_ioos_qc_fails_them():
    t, v = _series()
    rng = np.random.default_rng(5)
    spiked = np.sort(rng.choice(np.arange(5, len(v) - 5, 11), 30, replace=False))
    # spikes between one and two fail thresholds: ioos-qc fails a spike's neighbours too when
    # it is more than twice the threshold (they are half a spike from their neighbours' mean)
    v[spiked] += rng.choice([-1.6, 1.6], spiked.size)
    ours = _flags(t, v)
    ref = np.ma.filled(qartod.spike_test(v, suspect_threshold=SPIKE_SUSPECT_C,
                                         fail_threshold=SPIKE_FAIL_C), 2)
    assert set(np.flatnonzero(ours == FAIL)) == set(np.flatnonzero(ref == FAIL)) == set(spiked)
    # ioos-qc also calls a spike's two neighbours suspect (half a spike from their mean);
    # judged against the last good sample they pass (see agent/qc.py)
    assert np.all(ref[spiked + 1] == SUSPECT) and np.all(ours[spiked + 1] == SUSPECT)  # rate
    assert np.all(ref[spiked - 1] == SUSPECT) and np.all(ours[spiked - 1] == PASS)


def test_a_step_in_the_water_is_taken_after_three_samples():
    t = np.arange(200, dtype=float)
    v = np.where(t < 100, 7.2, 8.7) + 1e-4 * t
    flags = _flags(t, v)
    assert list(flags[100:104]) == [FAIL, FAIL, SUSPECT, PASS]
    assert np.all(flags[104:] == PASS) and np.all(flags[:100] == PASS)


def _track(n: int, speed_m_s: float = 1.6) -> tuple[np.ndarray, np.ndarray]:
    """Positions of a vehicle going north at ``speed_m_s``, one a second."""
    return 63.47 + np.arange(n) * speed_m_s / 111_195.0, np.full(n, 7.52)


def test_a_vehicle_at_rest_is_not_a_stuck_sensor():
    """Steady water read by a vehicle at rest repeats its value; a moving one's does not."""
    t = np.arange(200, dtype=float)
    v = np.full(200, 7.5)
    lat, lon = _track(200)
    moving = SampleQC(RANGE).flags(t, v, lat, lon)
    assert set(np.flatnonzero(moving == FAIL)) == set(range(60, 200))
    v[:50] += 1e-4 * (t[:50] - 50.0)   # through changing water, then
    lat[50:150] = lat[50]   # it stops for 100 s (waiting for its plan), then goes on
    resting = SampleQC(RANGE).flags(t, v, lat, lon)
    assert np.all(resting[:150] == PASS)
    # the line counts again once it moves: 30 s of it suspect, 60 s failed
    assert resting[180] == SUSPECT and resting[199] == SUSPECT
    lat[150:] = lat[149] + np.arange(50) * 0.5 * REST_M / 111_195.0   # creeping: at rest
    assert np.all(SampleQC(RANGE).flags(t, v, lat, lon) == PASS)


def test_samples_apart_in_time_make_no_flat_line():
    """Two runs of one value with a gap between them (the vehicle or its actor was away)
    are judged each on its own samples."""
    t = np.concatenate([np.arange(20.0), 60.0 + np.arange(20.0)])
    v = np.full(t.size, 7.5)
    assert np.all(SampleQC(RANGE).flags(t, v, *_track(t.size)) == PASS)
    t = np.concatenate([np.arange(20.0), 25.0 + np.arange(20.0)])   # a short gap: one line
    assert SampleQC(RANGE).flags(t, v, *_track(t.size))[-1] == SUSPECT


def test_resumed_quality_control_flags_as_if_never_interrupted():
    """The tests' memory taken back from a log: a spike, a step and a stuck period across the
    resume get the flags they get without one, and the counts go on."""
    t, v = _series(600)
    v[[290, 310]] += 1.6                    # spikes just before and after the resume
    v[250:330] = np.where(np.arange(80) % 37 == 0, v[250:330] + 1.6, v[250])  # stuck
    v[340:] += 1.4                          # a step in the water
    lat, lon = _track(600)
    whole = SampleQC(RANGE)
    flags = np.concatenate([whole.flags(t[k:k + 7], v[k:k + 7], lat[k:k + 7], lon[k:k + 7])
                            for k in range(0, 600, 7)])
    assert {FAIL, SUSPECT} <= set(flags[250:350].tolist())
    for split in (295, 300, 305, 341):
        again = SampleQC(RANGE)
        again.resume(t[:split], v[:split], flags[:split], lat[:split], lon[:split])
        rest = again.flags(t[split:], v[split:], lat[split:], lon[split:])
        np.testing.assert_array_equal(rest, flags[split:], err_msg=f"resumed at {split}")
        assert again.counts == whole.counts
        fresh = SampleQC(RANGE).flags(t[split:], v[split:], lat[split:], lon[split:])
        assert not np.array_equal(fresh, flags[split:])  # without the memory it differs


def test_faults_are_seeded_and_as_described():
    faults = SensorFaults(spike_rate=0.01, spike_size_c=2.0, stuck_s=600.0, dropout_rate=0.002,
                          drift_c_per_h=0.01)
    t = np.arange(0.0, 13 * 3600.0)
    truth = 7.5 + 0.1 * np.sin(t / 900.0)
    runs = []
    for _ in range(2):
        inj = FaultInjector(faults, np.random.default_rng(3), 13 * 3600.0)
        runs.append(np.concatenate([inj.apply(t[k:k + 13], truth[k:k + 13])
                                    for k in range(0, len(t), 13)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    out = runs[0]
    stuck = (t >= inj.stuck_from_s) & (t < inj.stuck_from_s + 600.0)
    assert stuck.sum() == 600 and inj.stuck == 600
    assert np.isnan(out).sum() == inj.dropped > 0
    spikes = np.isfinite(out) & (np.abs(out - truth - 0.01 * t / 3600.0) > 1.5) & ~stuck
    assert abs(spikes.sum() - 0.01 * len(t)) < 0.2 * 0.01 * len(t)
    assert np.nanmax(np.abs(out - truth)[~spikes & ~stuck]) == pytest.approx(0.13, abs=0.01)


def _faulty(name: str, qc: bool, seed: int = 0, hours: float = 3.0, **faults):
    mission = load_scenario(name)
    sensor = dataclasses.replace(mission.sensor, qc=qc, faults=SensorFaults(**faults))
    return dataclasses.replace(mission, seed=seed, duration_h=hours, sensor=sensor)


def test_qc_keeps_a_lying_sensor_out_of_the_map(tmp_path):
    faults = {"spike_rate": 0.01, "spike_size_c": 2.0, "stuck_s": 600.0,
              "stuck_start_s": 1800.0}
    clean = run_mission(_faulty("default", True)).summary["mae_final"]
    with_qc = run_mission(_faulty("default", True, **faults), tmp_path / "qc").summary
    without = run_mission(_faulty("default", False, **faults)).summary["mae_final"]
    assert with_qc["mae_final"] < 1.1 * clean < without
    rows = list(csv.DictReader((tmp_path / "qc" / "samples.csv").read_text().splitlines()))
    flags = np.array([int(r["qc_flag"]) for r in rows])
    assert (flags == FAIL).sum() >= 0.01 * len(rows)  # every spike, most of the stuck period
    faults_summary = json.loads((tmp_path / "qc" / "summary.json").read_text())["per_vehicle"]
    for v in faults_summary.values():
        assert v["qc"]["fail"] >= v["sensor_faults"]["spiked"] * 0.95
    # failed samples are in the record, not in any cell
    cells = list(csv.DictReader((tmp_path / "qc" / "cells.csv").read_text().splitlines()))
    assert sum(int(c["n_samples"]) for c in cells if c["holder"] == c["vehicle"]) <= \
        int((flags != FAIL).sum())


def test_the_faults_table_is_checked():
    base = {"vehicles": [{"name": "a", "start_cell": [0, 0]}]}
    mission = mission_from_dict({**base, "sensor": {"faults": {"spike_rate": 0.01}}})
    assert mission.sensor.faults.spike_rate == 0.01 and mission.sensor.qc
    with pytest.raises(ConfigError, match="sensor.faults.spike_rate"):
        mission_from_dict({**base, "sensor": {"faults": {"spike_rate": 2}}})
    with pytest.raises(ConfigError, match="sensor.faults.stuck"):
        mission_from_dict({**base, "sensor": {"faults": {"stuck": 5}}})


def test_a_batch_that_passes_at_once_is_flagged_as_sample_by_sample(monkeypatch):
    # a walk whose steps land on each test's threshold and just past it (rate 0.25 C/s at
    # 1 s, spike 0.5 and 1 C, flat 1e-6 C), out of the expected span (6-9 C) and back, with
    # missing values, a stuck stretch and times 1-3 s apart (some equal), in short batches
    rng = np.random.default_rng(5)
    n = 6000
    sizes = [0.125, 0.25, 0.27, 0.5, 0.55, 1.25]
    steps = rng.choice(sizes + [-x for x in sizes] + [0.0, FLAT_TOLERANCE_C], n,
                       p=[0.25, 0.07, 0.04, 0.04, 0.03, 0.01] * 2 + [0.06, 0.06])
    v = 7.5 + np.cumsum(steps)
    v = 5.5 + (v - 5.5) % 4.0  # 5.5-9.5 C
    v[rng.random(n) < 0.005] = np.nan
    v[3000:3080] = v[3000]  # a stuck stretch
    t = np.cumsum(rng.choice([0.0, 1.0, 2.0, 3.0], n, p=[0.01, 0.75, 0.16, 0.08]))
    batches = np.cumsum(rng.integers(1, 7, n))
    batches = batches[batches < n]

    def run(qc: SampleQC) -> tuple[np.ndarray, dict[int, int]]:
        return np.concatenate([qc.flags(tc, vc) for tc, vc in zip(
            np.split(t, batches), np.split(v, batches), strict=True)]), dict(qc.counts)

    at_once = SampleQC(RANGE)
    got, got_counts = run(at_once)
    one_by_one = SampleQC(RANGE)
    monkeypatch.setattr(one_by_one, "_all_pass", lambda times, values: False)
    want, want_counts = run(one_by_one)
    assert np.array_equal(got, want)
    assert got_counts == want_counts
    assert (at_once._previous, at_once._reference, list(at_once._recent)) == (
        one_by_one._previous, one_by_one._reference, list(one_by_one._recent))
    assert {PASS, SUSPECT, FAIL, MISSING} <= set(got.tolist())
