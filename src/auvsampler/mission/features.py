"""The truth's features a mission is flown for, and how well a map finds them.

Besides the map's MAE, three numbers judge whether the features came out right:

- **front MAE** (C): the MAE over the truth's front, the fraction ``front_fraction`` of sea
  cells (per depth layer) where the truth's horizontal gradient magnitude is largest;
- **front position error** (m): how far the map puts the front from where it is, the mean of
  the distances from each of the truth's front cells to the nearest front cell of the map and
  from each of the map's to the nearest of the truth's (the map's front: the same number of
  cells of its own largest gradient magnitude), within each layer. The fronts are bands a few
  cells wide, so a front moved by less than its width reads as less than the move (a band 4
  cells wide moved 3 cells: 1.5 cells), and 0 only where the bands coincide;
- **excursion-set error** (a fraction): the share of the sea cells the map puts on the wrong
  side of a threshold (by default the truth's 90th percentile), what missions that target the
  water above or below a threshold (a warm plume, fresh river water) report.

:class:`TruthFeatures` holds the truth's front and excursion set, made once per mission.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from auvsampler.gp import masked_gradient

FEATURE_KEYS = ("mae_front_c", "front_position_m", "excursion_error")
"""The metrics-row keys :meth:`TruthFeatures.metrics` returns."""


def _volume(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    return a[None] if a.ndim == 2 else a


def gradient_magnitude(field_c: np.ndarray, cell_size_m: float) -> np.ndarray:
    """Horizontal gradient magnitude (C/m) of a map or of each layer of a volume; NaN on
    land (non-finite cells)."""
    vol = _volume(np.asarray(field_c, float))
    out = np.empty(vol.shape)
    for k, layer in enumerate(vol):
        gx, gy = masked_gradient(layer, cell_size_m)
        out[k] = np.hypot(gx, gy)
    return out.reshape(np.shape(field_c))


def front_mask(field_c: np.ndarray, sea: np.ndarray, cell_size_m: float,
               fraction: float = 0.10) -> np.ndarray:
    """The ``ceil(fraction * n)`` sea cells of largest gradient magnitude in each layer (n: the
    layer's sea cells); ties broken by flat index, so the count is exact."""
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"front fraction must be in (0, 1], got {fraction}")
    values = np.where(sea, field_c, np.nan)
    grad = _volume(np.nan_to_num(gradient_magnitude(values, cell_size_m), nan=-np.inf))
    sea_v = _volume(np.asarray(sea, bool))
    mask = np.zeros(grad.shape, bool)
    for k in range(grad.shape[0]):
        idx = np.flatnonzero(sea_v[k].ravel())
        if idx.size == 0:
            continue
        n = max(1, math.ceil(fraction * idx.size - 1e-9))
        order = np.argsort(-grad[k].ravel()[idx], kind="stable")
        layer = np.zeros(grad[k].size, bool)
        layer[idx[order[:n]]] = True
        mask[k] = layer.reshape(grad[k].shape)
    return mask.reshape(np.shape(sea))


def _mean_distance_m(frm: np.ndarray, to: np.ndarray, cell_size_m: float,
                     to_distance_m: list[np.ndarray | None] | None = None) -> tuple[float, int]:
    """Sum of the distances (m) from each cell of ``frm`` to the nearest cell of ``to``, within
    each layer, and the number of cells summed (layers where ``to`` is empty are left out);
    ``to_distance_m``: :func:`_distance_to_m` of ``to``, when known."""
    from scipy import ndimage  # here: the actor's start-up does without it

    total, count = 0.0, 0
    for k, (f, t) in enumerate(zip(_volume(frm), _volume(to), strict=True)):
        if not f.any():
            continue
        if to_distance_m is None:
            dist = ndimage.distance_transform_edt(~t) * cell_size_m if t.any() else None
        else:
            dist = to_distance_m[k]
        if dist is None:
            continue
        total += float(dist[f].sum())
        count += int(f.sum())
    return total, count


def _distance_to_m(to: np.ndarray, cell_size_m: float) -> list[np.ndarray | None]:
    """Per layer, each cell's distance (m) to the nearest cell of ``to`` (None: a layer where
    ``to`` is empty)."""
    from scipy import ndimage  # here: the actor's start-up does without it

    return [ndimage.distance_transform_edt(~t) * cell_size_m if t.any() else None
            for t in _volume(to)]


@dataclass(frozen=True)
class TruthFeatures:
    """The truth's front and excursion set on the mission grid."""

    truth_c: np.ndarray
    sea: np.ndarray
    """Sea cells of the maps (``~land``)."""
    cell_size_m: float
    front: np.ndarray
    """The truth's front cells (shaped like ``truth_c``)."""
    front_fraction: float
    threshold_c: float
    """The excursion set's threshold."""
    above: bool
    """The set is the water above the threshold (False: below)."""

    @classmethod
    def of_truth(cls, truth_c: np.ndarray, land: np.ndarray, cell_size_m: float, *,
                 front_fraction: float = 0.10, excursion_threshold_c: float | str = "p90",
                 excursion_side: str = "above") -> TruthFeatures:
        """The features of ``truth_c`` (NaN or ``land`` cells are not sea). The threshold is a
        temperature or ``"pNN"``, the truth's NN-th percentile over its sea cells."""
        truth = np.asarray(truth_c, float)
        sea = ~np.asarray(land, bool) & np.isfinite(truth)
        if not sea.any():
            raise ValueError("no sea cell in the truth field")
        if isinstance(excursion_threshold_c, str):
            threshold = float(np.percentile(truth[sea], float(excursion_threshold_c[1:])))
        else:
            threshold = float(excursion_threshold_c)
        if excursion_side not in ("above", "below"):
            raise ValueError(f"excursion side must be 'above' or 'below', got "
                             f"{excursion_side!r}")
        front = front_mask(truth, sea, cell_size_m, front_fraction)
        return cls(truth, sea, float(cell_size_m), front, float(front_fraction), threshold,
                   excursion_side == "above")

    @cached_property
    def _front_distance_m(self) -> list[np.ndarray | None]:
        """Each cell's distance to the truth's front, per layer (the same for every map)."""
        return _distance_to_m(self.front, self.cell_size_m)

    def in_set(self, field_c: np.ndarray) -> np.ndarray:
        """Cells of a map inside the excursion set."""
        with np.errstate(invalid="ignore"):
            return field_c > self.threshold_c if self.above else field_c < self.threshold_c

    def front_mae_c(self, pred_c: np.ndarray) -> float:
        """MAE (C) over the truth's front cells where the map is finite."""
        pred = np.asarray(pred_c, float)
        cells = self.front & np.isfinite(pred)
        if not cells.any():
            return math.nan
        return float(np.mean(np.abs(self.truth_c[cells] - pred[cells])))

    def front_position_m(self, pred_c: np.ndarray) -> float:
        """Mean distance (m) between the truth's front cells and the map's, both ways."""
        pred = np.asarray(pred_c, float)
        sea = self.sea & np.isfinite(pred)
        if not sea.any():
            return math.nan
        mapped = front_mask(pred, sea, self.cell_size_m, self.front_fraction)
        a, na = _mean_distance_m(self.front, mapped, self.cell_size_m)
        b, nb = _mean_distance_m(mapped, self.front, self.cell_size_m, self._front_distance_m)
        return (a + b) / (na + nb) if na + nb else math.nan

    def excursion_error(self, pred_c: np.ndarray) -> float:
        """Fraction of the sea cells (where the map is finite) on the wrong side of the
        threshold."""
        pred = np.asarray(pred_c, float)
        cells = self.sea & np.isfinite(pred)
        if not cells.any():
            return math.nan
        wrong = self.in_set(pred[cells]) != self.in_set(self.truth_c[cells])
        return float(np.mean(wrong))

    def metrics(self, pred_c: np.ndarray) -> dict[str, float]:
        """The feature part of a metrics row (:data:`FEATURE_KEYS`)."""
        return {"mae_front_c": self.front_mae_c(pred_c),
                "front_position_m": self.front_position_m(pred_c),
                "excursion_error": self.excursion_error(pred_c)}
