"""Map metrics against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvsampler.mission.metrics import (
    field_metrics,
    hotspot_mask,
    mae_c,
    mae_hotspot_c,
    mean_sd_c,
    rmse_c,
    time_mean,
    track_length_m,
)

TRUTH = np.array([[10.0, 11.0, np.nan], [12.0, 13.0, 14.0]])
PRED = np.array([[10.5, 10.0, 9.0], [12.0, 15.0, 14.0]])
# valid cells (truth finite): errors 0.5, 1.0, 0.0, 2.0, 0.0


def test_mae_and_rmse_by_hand():
    assert mae_c(TRUTH, PRED) == pytest.approx((0.5 + 1.0 + 0.0 + 2.0 + 0.0) / 5)
    assert rmse_c(TRUTH, PRED) == pytest.approx(math.sqrt((0.25 + 1.0 + 4.0) / 5))


def test_land_cells_are_excluded():
    land = np.zeros_like(TRUTH, bool)
    land[1, 1] = True  # drops the error of 2.0
    assert mae_c(TRUTH, PRED, land) == pytest.approx(1.5 / 4)


def test_hotspot_is_the_warmest_tenth():
    truth = np.arange(20, dtype=float).reshape(4, 5)  # 20 valid cells -> 2 hottest: 18, 19
    pred = truth.copy()
    pred.flat[19] += 1.0
    pred.flat[18] -= 3.0
    pred.flat[0] += 100.0  # a large error outside the hotspot is ignored
    mask = hotspot_mask(truth)
    assert mask.sum() == 2 and mask.flat[18] and mask.flat[19]
    assert mae_hotspot_c(truth, pred) == pytest.approx(2.0)
    assert mae_hotspot_c(truth, pred, fraction=0.25) == pytest.approx(4.0 / 5)


def test_hotspot_ignores_land_and_nan():
    truth = np.array([[1.0, 2.0, 30.0], [np.nan, 5.0, 6.0]])
    land = np.array([[False, False, True], [False, False, False]])
    pred = np.zeros_like(truth)
    # valid: 1, 2, 5, 6 -> ceil(0.1*4) = 1 cell: the 6.0
    assert mae_hotspot_c(truth, pred, land=land) == pytest.approx(6.0)


def test_time_mean_is_the_trapezoid_over_duration():
    # 0..10 s at 1.0, then linear 1.0 -> 3.0 from 10 to 20 s: (10 + 20) / 20 = 1.5
    assert time_mean([0.0, 10.0, 20.0], [1.0, 1.0, 3.0]) == pytest.approx(1.5)
    # unsorted input and a NaN value give the same answer
    assert time_mean([20.0, 0.0, 15.0, 10.0], [3.0, 1.0, np.nan, 1.0]) == pytest.approx(1.5)
    assert time_mean([5.0], [0.7]) == pytest.approx(0.7)
    with pytest.raises(ValueError, match="no finite"):
        time_mean([1.0], [np.nan])


def test_field_metrics_row_and_sd():
    sd = np.array([[0.1, 0.3, np.nan], [0.2, 0.2, 0.2]])
    row = field_metrics(TRUTH, PRED, sd)
    assert set(row) == {"mae_c", "rmse_c", "mae_hotspot_c", "mean_sd_c"}
    assert row["mean_sd_c"] == pytest.approx(1.0 / 5)
    assert row["mae_hotspot_c"] == pytest.approx(0.0)  # hottest valid cell is 14 -> exact
    assert mean_sd_c(sd) == row["mean_sd_c"]


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="shape"):
        mae_c(np.zeros((2, 2)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="no valid cells"):
        mae_c(np.full((2, 2), np.nan), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="fraction"):
        hotspot_mask(np.zeros((2, 2)), fraction=0.0)


def test_track_length():
    assert track_length_m([0.0, 3.0, 3.0], [0.0, 4.0, 10.0]) == pytest.approx(11.0)
    assert track_length_m([1.0], [2.0]) == 0.0
