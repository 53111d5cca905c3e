"""Metrics rows and the summary.json blocks every transport writes, computed one way."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from auvsampler.agent import DecisionCore
from auvsampler.gp import learned_summary
from auvsampler.mission.assembly import MissionSetup
from auvsampler.mission.features import TruthFeatures
from auvsampler.mission.metrics import (
    field_metrics,
    layer_mae_c,
    mae_c,
    mae_hotspot_c,
    rmse_c,
    time_mean,
)
from auvsampler.mission.mission_fields import MissionFields
from auvsampler.model import FieldModel
from auvsampler.runs import COMBINED_MODEL, LAYER_MAE_PREFIX

SUMMARY_METRICS = ("mae_final", "rmse_final", "mae_hotspot_final", "mean_sd_final",
                   "mae_time_mean", "mae_front_final", "front_position_final_m",
                   "excursion_error_final")
FEATURE_SUMMARY = {"mae_front_c": "mae_front", "front_position_m": "front_position",
                   "excursion_error": "excursion_error"}
"""A metrics-row feature key -> the stem of its summary.json keys (``<stem>_final``, and
``_prior``; the position's keys end in ``_m``)."""


def _feature_key(row_key: str, when: str) -> str:
    stem = FEATURE_SUMMARY[row_key]
    return f"{stem}_{when}_m" if row_key.endswith("_m") else f"{stem}_{when}"


def model_metrics(fields: MissionFields, model: FieldModel,
                  features: TruthFeatures | None = None, *, hotspot_fraction: float = 0.10
                  ) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """A model's mean and sd grids and its field metrics against the truth (with the truth's
    ``features``: the feature metrics too).

    All a model needs is ``mean_grid()`` and ``sd_grid()`` shaped like the truth: ``(nx, ny)``
    on a one-layer grid (a ``(1, nx, ny)`` volume is taken as that map), ``(n_layers, nx, ny)``
    on a grid of several layers (the metrics then cover the volume and each layer).
    """
    mean, sd = np.asarray(model.mean_grid()), np.asarray(model.sd_grid())
    shape = fields.truth_c.shape
    if not fields.is_volume and mean.shape == (1, *shape):
        mean, sd = mean[0], sd[0]
    if mean.shape != shape or sd.shape != shape:
        raise ValueError(f"the model's mean and sd grids have shapes {mean.shape}, {sd.shape}; "
                         f"the mission's maps are {shape}")
    return mean, sd, field_metrics(fields.truth_c, mean, sd, land=fields.map_land,
                                   hotspot_fraction=hotspot_fraction, features=features)


def prior_metrics(fields: MissionFields, features: TruthFeatures | None = None, *,
                  hotspot_fraction: float = 0.10) -> dict[str, Any]:
    """summary.json's ``mae_prior`` and ``rmse_prior`` (over the volume), with
    ``mae_prior_layers`` (one MAE per layer) for a grid of several layers and, with the
    truth's ``features``, the prior's feature metrics (``mae_front_prior``, ...)."""
    truth, prior, land = fields.truth_c, fields.prior_c, fields.map_land
    out: dict[str, Any] = {"mae_prior": mae_c(truth, prior, land),
                           "rmse_prior": rmse_c(truth, prior, land)}
    if fields.is_volume:
        out["mae_prior_layers"] = layer_mae_c(truth, prior, land)
    if features is not None:
        out["mae_hotspot_prior"] = mae_hotspot_c(truth, prior, hotspot_fraction, land)
        out.update({_feature_key(k, "prior"): v for k, v in features.metrics(prior).items()})
    return out


def metrics_row(time_s: float, name: str, metrics: dict[str, float], cells_sampled: int,
                distance_m: float) -> dict[str, Any]:
    """One metrics.csv row."""
    return {"time_s": float(time_s), "model": name, **metrics,
            "cells_sampled": int(cells_sampled), "distance_m": float(distance_m)}


def metrics_summary(rows: Sequence[dict[str, Any]], model: str) -> dict[str, Any]:
    """The summary.json metrics of one model from its metrics rows (NaN without rows); rows
    with per-layer columns add ``mae_final_layers`` (the last row's MAE of each layer)."""
    sel = [r for r in rows if r["model"] == model]
    if not sel:
        return dict.fromkeys(SUMMARY_METRICS, float("nan"))
    final = sel[-1]
    t = np.array([r["time_s"] for r in sel], float)
    mae = np.array([r["mae_c"] for r in sel], float)
    out: dict[str, Any] = {
        "mae_final": final["mae_c"],
        "rmse_final": final["rmse_c"],
        "mae_hotspot_final": final["mae_hotspot_c"],
        "mean_sd_final": final["mean_sd_c"],
        "mae_time_mean": time_mean(t, mae),
        **{_feature_key(k, "final"): final.get(k, float("nan")) for k in FEATURE_SUMMARY},
    }
    layers = sorted((k for k in final if k.startswith(LAYER_MAE_PREFIX)),
                    key=lambda k: int(k[len(LAYER_MAE_PREFIX):]))
    if layers:
        out["mae_final_layers"] = [final[k] for k in layers]
    return out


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


def _gp_block(setup: MissionSetup, model: Any) -> dict[str, Any]:
    gp = setup.mission.gp
    return {"kernel": gp.kernel, "variance_c2": gp.variance_c2, "range_m": gp.range_m,
            "noise_var_c2": gp.noise_var_c2, "fitted": setup.fit is not None,
            **learned_summary(model)}


def _mission_block(setup: MissionSetup) -> dict[str, Any]:
    m = setup.mission
    return {"scenario": m.name, "description": m.description, "data_file": str(m.data_path()),
            "seed": m.seed, "truth": truth_block(setup)}


def truth_block(setup: MissionSetup) -> dict[str, Any]:
    """Where the truth came from and what the forecast was: summary.json's ``truth``."""
    m, f = setup.mission, setup.fields
    feats = setup.features
    return {
        "file": str(m.truth_path()),
        "time": iso_utc(f.truth_time_posix_s),
        "displace_m": list(m.truth.displace_m),
        "from_forecast_file": m.truth.file is None,
        "forecast_steps": [iso_utc(t) for t in f.step_times_posix_s],
        "prior_until": m.data.prior_until,
        "interpolation": m.data.interpolation,
        "excursion_threshold_c": feats.threshold_c,
        "excursion_side": "above" if feats.above else "below",
    }


def iso_utc(posix_s: float) -> str:
    """An ISO-8601 UTC time ending in Z."""
    import datetime as dt

    t = dt.datetime.fromtimestamp(float(posix_s), dt.UTC)
    return t.isoformat().replace("+00:00", "Z")


def fleet_summary(setup: MissionSetup, runner: Any, wall_s: float, *,
                  sampling_time_clamped: bool) -> dict[str, Any]:
    """summary.json of a mission whose every vehicle ran in one process (``auvsampler sim``):
    top-level metrics describe the combined map."""
    rows = runner.metrics_rows
    cores = [r.core for r in runner.runners.values()]
    sampled: set[tuple[int, int]] = set()
    for c in cores:
        sampled |= own_cells(c)
    combined = runner.combined if runner.combined is not None else cores[0].model
    duration = setup.duration_s
    return {
        **_mission_block(setup),
        "vehicles": [c.name for c in cores],
        "communication": setup.mission.communication.mode,
        "sim_seconds": duration,
        "wall_seconds": round(wall_s, 3),
        "speedup_vs_real_time": round(duration / max(wall_s, 1e-9), 1),
        "cells_sampled": len(sampled),
        "distance_m": round(sum(c.distance_m for c in cores), 1),
        **prior_metrics(setup.fields, setup.features,
                        hotspot_fraction=setup.mission.metrics.hotspot_fraction),
        **metrics_summary(rows, COMBINED_MODEL if runner.combined is not None
                          else cores[0].name),
        "gp": _gp_block(setup, combined),
        "truth_time_clamped": bool(setup.fields.truth_time_clamped),
        "sampling_time_clamped": bool(sampling_time_clamped),
        "messages_sent": runner.messages_sent,
        "messages_lost": runner.messages_lost,
        "message_bytes_sent": runner.bytes_sent,
        "messages_out_of_range": runner.messages_out_of_range,
        "per_vehicle": {r.name: {**vehicle_summary(r.core, rows, r.stop_reason),
                                 **_sharing_counts(r.sharing), **r.sensor_counts()}
                        for r in runner.runners.values()},
    }


def _sharing_counts(sharing: Any) -> dict[str, int]:
    """What one vehicle sent (messages and bytes) and how many messages it heard from a sender
    out of range."""
    if sharing is None:
        return {}
    return {"messages_sent": sharing.messages_sent, "message_bytes_sent": sharing.bytes_sent,
            "messages_out_of_range": sharing.out_of_range,
            "peer_rejects": {} if sharing.checks is None else sharing.checks.by_peer()}


def vehicle_mission_summary(setup: MissionSetup, core: DecisionCore,
                            metrics_rows: Sequence[dict[str, Any]], t_end_s: float,
                            stop_reason: str, counters: dict[str, Any],
                            sampling_time_clamped: bool, **extra: Any) -> dict[str, Any]:
    """summary.json of one vehicle's mission (``auvsampler run``), with the keys
    :func:`fleet_summary` writes.

    Top-level metrics describe the vehicle's onboard model (its own and its peers' cells: the
    map as this vehicle knows it); ``per_vehicle`` adds ``plan_restarts``; ``extra`` keys are
    appended.
    """
    name = core.name
    observations = core.model.observations
    by_source: dict[str, int] = {}
    for o in observations:
        if o.source != name:
            by_source[o.source] = by_source.get(o.source, 0) + 1
    wall = float(counters["wall_seconds"])
    return {
        **_mission_block(setup),
        "vehicles": [name],
        "communication": setup.mission.communication.mode,
        "sim_seconds": t_end_s,
        "wall_seconds": wall,
        "speedup_vs_real_time": round(t_end_s / max(wall, 1e-9), 1),
        "cells_sampled": len({o.cell for o in observations}),
        "distance_m": round(core.distance_m, 1),
        **prior_metrics(setup.fields, setup.features,
                        hotspot_fraction=setup.mission.metrics.hotspot_fraction),
        **metrics_summary(metrics_rows, name),
        "gp": _gp_block(setup, core.model),
        "truth_time_clamped": bool(setup.fields.truth_time_clamped),
        "sampling_time_clamped": bool(sampling_time_clamped),
        "messages_sent": counters["messages_sent"],
        "messages_lost": counters["messages_lost"],
        "message_bytes_sent": counters.get("message_bytes_sent", 0),
        "messages_out_of_range": counters.get("messages_out_of_range", 0),
        "per_vehicle": {name: {
            **vehicle_summary(core, metrics_rows, stop_reason),
            "plan_restarts": counters.get("plan_restarts", 0),
            "peer_rejects": counters.get("peer_rejects", {}),
            **counters.get("sensor", {}),
        }},
        "peer_cells_by_source": by_source,
        "ocean_samples_missing": counters.get("ocean_samples_missing", 0),
        **extra,
    }
