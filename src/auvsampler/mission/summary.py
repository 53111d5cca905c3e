"""Metrics rows and the summary.json blocks every transport writes, computed one way."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from auvsampler.agent.core import DecisionCore
from auvsampler.mission.metrics import field_metrics, time_mean
from auvsampler.mission.premission import MissionFields
from auvsampler.model import FieldModel

SUMMARY_METRICS = ("mae_final", "rmse_final", "mae_hotspot_final", "mean_sd_final",
                   "mae_time_mean")


def model_metrics(fields: MissionFields, model: FieldModel
                  ) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """A model's mean and sd grids and its field metrics against the truth."""
    mean, sd = model.mean_grid(), model.sd_grid()
    return mean, sd, field_metrics(fields.truth_c, mean, sd, land=fields.grid.land)


def metrics_row(time_s: float, name: str, metrics: dict[str, float], cells_sampled: int,
                distance_m: float) -> dict[str, Any]:
    """One metrics.csv row."""
    return {"time_s": float(time_s), "model": name, **metrics,
            "cells_sampled": int(cells_sampled), "distance_m": float(distance_m)}


def metrics_summary(rows: Sequence[dict[str, Any]], model: str) -> dict[str, float]:
    """The summary.json metrics of one model from its metrics rows (NaN without rows)."""
    sel = [r for r in rows if r["model"] == model]
    if not sel:
        return dict.fromkeys(SUMMARY_METRICS, float("nan"))
    final = sel[-1]
    t = np.array([r["time_s"] for r in sel], float)
    mae = np.array([r["mae_c"] for r in sel], float)
    return {
        "mae_final": final["mae_c"],
        "rmse_final": final["rmse_c"],
        "mae_hotspot_final": final["mae_hotspot_c"],
        "mean_sd_final": final["mean_sd_c"],
        "mae_time_mean": time_mean(t, mae),
    }


def own_cells(core: DecisionCore) -> set[tuple[int, int]]:
    """The cells a vehicle measured itself (from its model's observations)."""
    return {o.cell for o in core.model.observations if o.source == core.name}


def vehicle_summary(core: DecisionCore, rows: Sequence[dict[str, Any]], stop_reason: str | None
                    ) -> dict[str, Any]:
    """The ``per_vehicle`` entry of one vehicle in summary.json."""
    s = core.stats
    return {
        **metrics_summary(rows, core.name),
        "distance_m": round(s.distance_m, 1),
        "cells_sampled": len(own_cells(core)),
        "observations": s.own_cells,
        "samples": s.samples,
        "waypoints_reached": s.waypoints_reached,
        "decisions": s.decisions,
        "peer_cells_received": s.peer_cells_received,
        "planning_time_s": round(s.planning_time_s, 3),
        "stop_reason": stop_reason,
    }
