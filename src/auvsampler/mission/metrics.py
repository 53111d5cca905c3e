"""How well a predicted temperature map matches the truth.

Every map metric is taken over the *valid* cells: sea cells (not ``land``) where both the truth
and the prediction are finite. The mean absolute error is the thesis's evaluation metric: the mean
over valid cells of ``|truth - prediction|``.

The maps may be volumes ``(n_layers, nx, ny)`` with a land mask per layer: the metrics are then
over every layer's sea cells, and :func:`field_metrics` adds each layer's MAE.
"""

from __future__ import annotations

import math

import numpy as np

from auvsampler.mission.features import TruthFeatures, largest
from auvsampler.runs import layer_metric_columns


def _pair(
    truth_c: np.ndarray, pred_c: np.ndarray, land: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    truth = np.asarray(truth_c, float)
    pred = np.asarray(pred_c, float)
    if truth.shape != pred.shape:
        raise ValueError(f"truth has shape {truth.shape}, prediction {pred.shape}")
    valid = np.isfinite(truth) & np.isfinite(pred)
    if land is not None:
        land = np.asarray(land, bool)
        if land.shape != truth.shape:
            raise ValueError(f"land mask has shape {land.shape}, fields are {truth.shape}")
        valid &= ~land
    if not valid.any():
        raise ValueError("no valid cells: truth and prediction share no finite sea cell")
    return truth[valid], pred[valid]


def mae_c(truth_c: np.ndarray, pred_c: np.ndarray, land: np.ndarray | None = None) -> float:
    """Mean absolute error in degrees Celsius over the valid cells."""
    truth, pred = _pair(truth_c, pred_c, land)
    return float(np.mean(np.abs(truth - pred)))


def rmse_c(truth_c: np.ndarray, pred_c: np.ndarray, land: np.ndarray | None = None) -> float:
    """Root-mean-square error in degrees Celsius over the valid cells."""
    truth, pred = _pair(truth_c, pred_c, land)
    return float(np.sqrt(np.mean((truth - pred) ** 2)))


def hotspot_mask(
    truth_c: np.ndarray, fraction: float = 0.10, land: np.ndarray | None = None
) -> np.ndarray:
    """Boolean mask of the hotspot: the ``ceil(fraction * n)`` warmest of the n valid cells.

    Ties at the threshold are broken by flat cell index, so the count is always exact.
    """
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"hotspot fraction must be in (0, 1], got {fraction}")
    truth = np.asarray(truth_c, float)
    valid = np.isfinite(truth)
    if land is not None:
        valid &= ~np.asarray(land, bool)
    idx = np.flatnonzero(valid.ravel())
    if idx.size == 0:
        raise ValueError("no valid cells in the truth field")
    n_hot = max(1, math.ceil(fraction * idx.size - 1e-9))
    mask = np.zeros(truth.size, bool)
    mask[idx[largest(truth.ravel()[idx], n_hot)]] = True
    return mask.reshape(truth.shape)


def mae_hotspot_c(
    truth_c: np.ndarray,
    pred_c: np.ndarray,
    fraction: float = 0.10,
    land: np.ndarray | None = None,
) -> float:
    """Mean absolute error in degrees Celsius over the warmest ``fraction`` of the true field."""
    truth = np.asarray(truth_c, float)
    pred = np.asarray(pred_c, float)
    if truth.shape != pred.shape:
        raise ValueError(f"truth has shape {truth.shape}, prediction {pred.shape}")
    valid = np.isfinite(pred)
    if land is not None:
        valid &= ~np.asarray(land, bool)
    hot = hotspot_mask(np.where(valid, truth, np.nan), fraction)
    return float(np.mean(np.abs(truth[hot] - pred[hot])))


def mean_sd_c(sd_c: np.ndarray, land: np.ndarray | None = None) -> float:
    """Mean posterior standard deviation in degrees Celsius over the finite sea cells."""
    sd = np.asarray(sd_c, float)
    valid = np.isfinite(sd)
    if land is not None:
        valid &= ~np.asarray(land, bool)
    if not valid.any():
        raise ValueError("no finite sea cell in the standard deviation grid")
    return float(np.mean(sd[valid]))


def time_mean(times_s: np.ndarray, values: np.ndarray) -> float:
    """Average of a quantity over mission time: trapezoid integral divided by the duration.

    Pairs with a non-finite value are skipped; with one time stamp (or all alike) it is the plain
    mean of the values.
    """
    t = np.asarray(times_s, float).ravel()
    v = np.asarray(values, float).ravel()
    if t.shape != v.shape:
        raise ValueError(f"{t.size} times but {v.size} values")
    keep = np.isfinite(t) & np.isfinite(v)
    t, v = t[keep], v[keep]
    if t.size == 0:
        raise ValueError("no finite (time, value) pairs to average")
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    duration = t[-1] - t[0]
    if duration <= 0.0:
        return float(np.mean(v))
    return float(np.trapezoid(v, t) / duration)


def field_metrics(
    truth_c: np.ndarray,
    mean_c: np.ndarray,
    sd_c: np.ndarray,
    *,
    land: np.ndarray | None = None,
    hotspot_fraction: float = 0.10,
    features: TruthFeatures | None = None,
) -> dict[str, float]:
    """The map part of a metrics row for one model's mean and sd grids.

    Returns ``mae_c``, ``rmse_c``, ``mae_hotspot_c`` and ``mean_sd_c`` (the keyword names of
    ``RunWriter.add_metrics``), so ``writer.add_metrics(t, model, **field_metrics(...),
    cells_sampled=n, distance_m=d)`` writes a full row; with the truth's ``features`` also
    ``mae_front_c``, ``front_position_m`` and ``excursion_error``
    (:mod:`auvsampler.mission.features`). For volumes of several layers they are over the
    whole volume, followed by ``mae_c_layer0`` ... ``mae_c_layer{n-1}`` (:func:`layer_mae_c`).
    """
    out = {
        "mae_c": mae_c(truth_c, mean_c, land),
        "rmse_c": rmse_c(truth_c, mean_c, land),
        "mae_hotspot_c": mae_hotspot_c(truth_c, mean_c, hotspot_fraction, land),
        "mean_sd_c": mean_sd_c(sd_c, land),
    }
    if features is not None:
        out.update(features.metrics(mean_c))
    truth = np.asarray(truth_c)
    if truth.ndim == 3 and truth.shape[0] > 1:
        maes = layer_mae_c(truth_c, mean_c, land)
        out.update(zip(layer_metric_columns(len(maes)), maes, strict=True))
    return out


def layer_mae_c(truth_c: np.ndarray, pred_c: np.ndarray, land: np.ndarray | None = None
                ) -> list[float]:
    """The MAE of each layer of ``(n_layers, nx, ny)`` volumes (NaN: no valid cell there)."""
    truth = np.asarray(truth_c, float)
    pred = np.asarray(pred_c, float)
    if truth.ndim != 3 or truth.shape != pred.shape:
        raise ValueError(f"volumes (n_layers, nx, ny) expected, got truth {truth.shape}, "
                         f"prediction {pred.shape}")
    layers = np.zeros(truth.shape, bool) if land is None else np.asarray(land, bool)
    if layers.shape != truth.shape:
        raise ValueError(f"land masks have shape {layers.shape}, volumes are {truth.shape}")
    out = []
    for k in range(truth.shape[0]):
        valid = np.isfinite(truth[k]) & np.isfinite(pred[k]) & ~layers[k]
        out.append(float(np.mean(np.abs(truth[k][valid] - pred[k][valid]))) if valid.any()
                   else math.nan)
    return out


def track_length_m(east_m: np.ndarray, north_m: np.ndarray) -> float:
    """Length in metres of a polyline of east/north positions (in travel order)."""
    e = np.asarray(east_m, float)
    n = np.asarray(north_m, float)
    if e.shape != n.shape:
        raise ValueError(f"{e.size} east values but {n.size} north values")
    if e.size < 2:
        return 0.0
    return float(np.sum(np.hypot(np.diff(e), np.diff(n))))
