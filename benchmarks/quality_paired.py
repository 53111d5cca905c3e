"""Paired comparisons of methods across the seeds of a sweep.

Seed ``k`` of every case of one sweep shares the sensor-noise seed and the launch cells (see
:mod:`auvsampler.sweep.plan`), so methods are compared seed by seed: for each seed run by both,
``ratio = metric(method) / metric(baseline)``, then the mean of those ratios and its 95 %
Student-t interval over seeds (:func:`~auvsampler.sweep.aggregate.t_interval`).

:data:`RATIOS` compares a plane mission with the lawnmower and the thesis's Sim 6;
:data:`VOLUME_RATIOS` a volume mission with the yo-yo lawnmower and the one-depth lawnmower.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from auvsampler.sweep import RunRecord, t_interval

LAWNMOWER = "lawnmower"
THESIS_SIM06 = "thesis-sim06"
YOYO_LAWNMOWER = "volume-yoyo-lawnmower"
LAYER_LAWNMOWER = "volume-lawnmower"

# JSON key -> (summary metric, baseline case)
RATIOS: dict[str, tuple[str, str]] = {
    "ratio_final_vs_lawnmower": ("mae_final", LAWNMOWER),
    "ratio_time_mean_vs_lawnmower": ("mae_time_mean", LAWNMOWER),
    "ratio_hotspot_vs_lawnmower": ("mae_hotspot_final", LAWNMOWER),
    "ratio_final_vs_thesis_sim06": ("mae_final", THESIS_SIM06),
    "ratio_front_vs_lawnmower": ("mae_front_final", LAWNMOWER),
    "ratio_front_position_vs_lawnmower": ("front_position_final_m", LAWNMOWER),
    "ratio_excursion_vs_lawnmower": ("excursion_error_final", LAWNMOWER),
}
GOAL = "ratio_final_vs_lawnmower"
# the same over a volume: against the lawnmower yo-yoing over the layers, and holding one depth
VOLUME_RATIOS: dict[str, tuple[str, str]] = {
    "ratio_final_vs_yoyo_lawnmower": ("mae_final", YOYO_LAWNMOWER),
    "ratio_time_mean_vs_yoyo_lawnmower": ("mae_time_mean", YOYO_LAWNMOWER),
    "ratio_hotspot_vs_yoyo_lawnmower": ("mae_hotspot_final", YOYO_LAWNMOWER),
    "ratio_final_vs_layer_lawnmower": ("mae_final", LAYER_LAWNMOWER),
    "ratio_time_mean_vs_layer_lawnmower": ("mae_time_mean", LAYER_LAWNMOWER),
    "ratio_hotspot_vs_layer_lawnmower": ("mae_hotspot_final", LAYER_LAWNMOWER),
    "ratio_front_vs_yoyo_lawnmower": ("mae_front_final", YOYO_LAWNMOWER),
    "ratio_front_position_vs_yoyo_lawnmower": ("front_position_final_m", YOYO_LAWNMOWER),
    "ratio_excursion_vs_yoyo_lawnmower": ("excursion_error_final", YOYO_LAWNMOWER),
}
VOLUME_GOAL = "ratio_final_vs_yoyo_lawnmower"
# summary metrics averaged per method
ABSOLUTE = ("mae_final", "mae_time_mean", "mae_hotspot_final", "mae_front_final",
            "front_position_final_m", "excursion_error_final", "distance_m")
PRIOR = ("mae_prior", "mae_hotspot_prior", "mae_front_prior", "front_position_prior_m",
         "excursion_error_prior")
"""The prior's errors against the truth (the same for every method of an area)."""
INTERVAL = ("95 % Student t over seeds of the per-seed ratios: "
            "mean +- t(0.975, n-1) * sd / sqrt(n)")


def _value(summary: Mapping[str, Any], key: str) -> float:
    v = summary.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return math.nan
    return float(v)


def by_seed(records: Iterable[RunRecord]) -> dict[str, dict[int, dict[str, Any]]]:
    """``{case: {seed: summary}}`` of finished runs."""
    out: dict[str, dict[int, dict[str, Any]]] = {}
    for r in records:
        out.setdefault(r.case, {})[r.seed] = r.summary
    return out


def paired_ratio(method: Mapping[int, Mapping[str, Any]], baseline: Mapping[int, Mapping[str, Any]],
                 key: str) -> dict[str, Any] | None:
    """Mean and 95 % interval of ``method[k][key] / baseline[k][key]`` over the shared seeds.

    Seeds where either value is missing, not finite or the baseline's is 0 are left out;
    ``None`` when no seed is left. ``ci95`` is ``[None, None]`` with a single seed.
    """
    ratios: dict[int, float] = {}
    for seed in sorted(set(method) & set(baseline)):
        a, b = _value(method[seed], key), _value(baseline[seed], key)
        if math.isfinite(a) and math.isfinite(b) and b != 0:
            ratios[seed] = a / b
    if not ratios:
        return None
    iv = t_interval(ratios.values())
    return {"mean": iv.mean, "ci95": [iv.low, iv.high], "n": iv.n,
            "per_seed": {str(k): v for k, v in ratios.items()}}


def _layer_means(runs: Mapping[int, Mapping[str, Any]]) -> list[float] | None:
    """Mean over runs of each layer's final MAE (``mae_final_layers``), None without layers."""
    rows = [s["mae_final_layers"] for s in runs.values()
            if isinstance(s.get("mae_final_layers"), list)]
    if not rows or len({len(r) for r in rows}) != 1:
        return None
    values = np.array([[math.nan if v is None else v for v in r] for r in rows], float)
    return [float(v) for v in values.mean(axis=0)]


def method_means(runs: Mapping[int, Mapping[str, Any]]) -> dict[str, Any]:
    """``n``, the seeds and the mean of each of :data:`ABSOLUTE` over a case's runs, and of
    each layer's final MAE (``mae_final_layers_mean``) for a volume."""
    out: dict[str, Any] = {"n": len(runs), "seeds": sorted(runs)}
    for key in ABSOLUTE:
        values = np.array([_value(s, key) for s in runs.values()], float)
        out[f"{key}_mean"] = float(np.nanmean(values)) if np.isfinite(values).any() else None
    layers = _layer_means(runs)
    if layers is not None:
        out["mae_final_layers_mean"] = layers
    return out


def prior_errors(records: Iterable[RunRecord]) -> dict[str, float | None]:
    """The prior's errors of an area (:data:`PRIOR`, the mean over its runs: launch cells and
    noise do not change them)."""
    summaries = [r.summary for r in records]
    out: dict[str, float | None] = {}
    for key in PRIOR:
        values = np.array([_value(s, key) for s in summaries], float)
        out[key] = float(np.nanmean(values)) if np.isfinite(values).any() else None
    return out


def area_report(records: Iterable[RunRecord], methods: Sequence[str], primary: str,
                ratios: Mapping[str, tuple[str, str]] = RATIOS) -> dict[str, Any]:
    """One area: the primary method's ``ratios`` at the top level, then per method its
    means and its ratios against each baseline other than itself, and the distance per method.
    """
    runs = by_seed(records)
    per_method: dict[str, Any] = {}
    for m in methods:
        entry = method_means(runs.get(m, {}))
        for name, (key, base) in ratios.items():
            if base != m and base in runs and m in runs:
                entry[name] = paired_ratio(runs[m], runs[base], key)
        per_method[m] = entry
    doc: dict[str, Any] = {name: per_method[primary].get(name) for name in ratios}
    doc["prior"] = prior_errors(records)
    doc["methods"] = per_method
    doc["distance_m"] = {m: per_method[m]["distance_m_mean"] for m in methods}
    return doc


def _ratio_means(fields: Mapping[str, Mapping[str, Any]], method: str, names: Iterable[str],
                 goal: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in names:
        means = {area: r["mean"] for area, doc in fields.items()
                 if (r := doc["methods"].get(method, {}).get(name)) is not None}
        out[name] = float(np.mean(list(means.values()))) if means else None
        if name == goal:
            worst = max(means, key=means.__getitem__) if means else None
            out[f"worst_{goal}"] = None if worst is None else means[worst]
            out["worst_field"] = worst
            out["n_fields"] = len(means)
    return out


def overall(fields: Mapping[str, Mapping[str, Any]], methods: Sequence[str], primary: str,
            ratios: Mapping[str, tuple[str, str]] = RATIOS, goal: str = GOAL) -> dict[str, Any]:
    """Means over areas of the per-area mean ratios, the worst area's ``goal`` ratio
    (``worst_<goal>``, ``worst_field``); the primary method's at the top level, every
    method's under ``methods``."""
    if goal not in ratios:
        raise ValueError(f"goal {goal!r} is not one of the ratios {list(ratios)}")
    doc = _ratio_means(fields, primary, ratios, goal)
    doc["methods"] = {m: _ratio_means(fields, m, ratios, goal) for m in methods}
    return doc
