"""A small synthetic run folder, for trying ``plot``, ``report`` and ``compare`` without a mission.

The field and the vehicles' straight-leg paths are synthetic, and the snapshots are the
package's grid GP given the sampled cells: enough to give figures, metrics and summaries the
shape a real run has.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from auvsampler.gp import GridGP
from auvsampler.gp.kernels import Matern52Kernel
from auvsampler.grid import MissionGrid
from auvsampler.mission.metrics import field_metrics, mae_c, time_mean, track_length_m
from auvsampler.model import Observation
from auvsampler.runs.layout import COMBINED_MODEL
from auvsampler.runs.writer import RunWriter


def _map(
    grid: MissionGrid, prior_c: np.ndarray, cells: dict[tuple[int, int], float], range_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sd of the package's GP (Matern 5/2) given the cells' values, around the prior."""
    gp = GridGP(grid, prior_c, Matern52Kernel(0.01, range_m))
    gp.assimilate(Observation(c, v, 1e-4, f"demo/{c[0]},{c[1]}", 0.0) for c, v in cells.items())
    return gp.mean_grid(), gp.sd_grid()


def write_demo_run(
    out_dir: str | os.PathLike[str],
    *,
    nx: int = 12,
    ny: int = 10,
    cell_size_m: float = 400.0,
    vehicles: tuple[str, ...] = ("lauv-1", "lauv-2"),
    legs: int = 8,
    n_snapshots: int = 3,
    sample_interval_s: float = 20.0,
    speed_m_s: float = 1.5,
    communication: str = "perfect",
    scenario: str = "demo",
    seed: int = 0,
    overwrite: bool = False,
) -> Path:
    """Write a synthetic mission with land, ``len(vehicles)`` vehicles and GP-like snapshots."""
    rng = np.random.default_rng(seed)
    land = np.zeros((nx, ny), bool)
    land[nx - 3:, ny - 3:] = True  # a headland in the north-west corner
    land[nx - 1, ny - 4] = True
    grid = MissionGrid(63.95, 8.65, nx, ny, cell_size_m, land)
    east, north = grid.cell_east_north_m(*np.indices(grid.shape))
    prior = 7.0 + 0.05 * north / 1000.0 - 0.03 * east / 1000.0
    hot_e, hot_n = 0.2 * nx * cell_size_m, -0.1 * ny * cell_size_m
    blob = np.exp(-0.5 * ((east - hot_e) ** 2 + (north - hot_n) ** 2) / (1.2 * cell_size_m) ** 2)
    truth = prior + 0.25 * blob + rng.normal(0.0, 0.01, grid.shape)
    prior = np.where(land, np.nan, prior)
    truth = np.where(land, np.nan, truth)
    sea = np.argwhere(~land)

    step_s = sample_interval_s
    paths: dict[str, list[tuple[float, float, float]]] = {}
    for k, name in enumerate(vehicles):
        start = sea[(k * 7) % len(sea)]
        pos = np.array(grid.cell_east_north_m(*start), float)
        t = 0.0
        path = [(t, pos[0], pos[1])]
        for _ in range(legs):
            goal = _clear_goal(grid, pos, sea, rng)
            n_steps = max(1, int(np.linalg.norm(goal - pos) / (speed_m_s * step_s)))
            for s in range(1, n_steps + 1):
                t += step_s
                p = pos + (goal - pos) * s / n_steps
                path.append((t, float(p[0]), float(p[1])))
            pos = goal
        paths[name] = path
    end_s = max(p[-1][0] for p in paths.values())
    snap_times = np.linspace(0.0, end_s, n_snapshots)

    own: dict[str, dict[tuple[int, int], tuple[float, float]]] = {v: {} for v in vehicles}
    peer_delay_s = 0.25 * end_s
    per_vehicle: dict[str, dict] = {}
    with RunWriter(out_dir, overwrite=overwrite) as w:
        w.write_config(
            f'scenario = "{scenario}"\nseed = {seed}\n\n[communication]\nmode = "{communication}"\n'
        )
        w.write_fields(grid, prior, truth, truth_time_posix_s=1452729600.0)
        events: list[tuple[float, str, float, float]] = []
        for name, path in paths.items():
            events.extend((t, name, e, n) for t, e, n in path)
        events.sort()
        pending: dict[str, list[float]] = {v: [] for v in vehicles}
        current: dict[str, tuple[int, int] | None] = {v: None for v in vehicles}
        counters = {v: 0 for v in vehicles}
        snap_k = 0
        history: dict[str, list[tuple[float, float]]] = {}

        def snapshot(t_s: float) -> None:
            combined: dict[tuple[int, int], float] = {}
            for v in vehicles:
                combined.update({c: val for c, (val, _) in own[v].items()})
            models = {COMBINED_MODEL: combined}
            for v in vehicles:
                # a vehicle knows its own cells, and its peers' ones after a delivery delay
                known = {c: val for c, (val, _) in own[v].items()}
                if communication != "none":
                    for u in vehicles:
                        if u != v:
                            known.update({c: val for c, (val, t_c) in own[u].items()
                                          if t_c <= t_s - peer_delay_s})
                models[v] = known
            for model, cells in models.items():
                mean, sd = _map(grid, prior, cells, 3.7 * cell_size_m)
                w.add_snapshot(t_s, model, mean, sd)
                row = field_metrics(truth, mean, sd)
                dist = sum(_distance(paths[v], t_s) for v in
                           (vehicles if model == COMBINED_MODEL else (model,)))
                w.add_metrics(t_s, model, **row, cells_sampled=len(cells), distance_m=dist)
                history.setdefault(model, []).append((t_s, row["mae_c"]))

        for t, name, e, n in events:
            while snap_k < len(snap_times) and snap_times[snap_k] <= t:
                snapshot(float(snap_times[snap_k]))
                snap_k += 1
            ix, iy = (int(a) for a in grid.cell_of_east_north(e, n))
            cell = (ix, iy)
            value = float(truth[cell]) + rng.normal(0.0, 0.005)
            lat, lon = grid.east_north_m_to_latlon(e, n)
            w.add_sample(t, name, float(lat), float(lon), 0.5, e, n, ix, iy, value)
            if round(t / step_s) % 3 == 0:
                w.add_track(t, name, float(lat), float(lon), e, n, 0.5)
            if current[name] is not None and current[name] != cell and pending[name]:
                _emit_cell(w, t, name, current[name], pending[name], counters, own)
                w.add_decision({
                    "time_s": t, "vehicle": name, "iteration": counters[name],
                    "cell": list(current[name]), "waypoint": list(cell),
                    "target": "temperature", "stop_reason": None, "planning_time_s": 0.004,
                })
                pending[name] = []
            current[name] = cell
            pending[name].append(value)
        for name in vehicles:
            if pending[name]:
                _emit_cell(w, end_s, name, current[name], pending[name], counters, own)
        while snap_k < len(snap_times):
            snapshot(float(snap_times[snap_k]))
            snap_k += 1

        final_mean = {m: w.last_snapshot(m)[1] for m in history}
        for v in vehicles:
            per_vehicle[v] = {
                "mae_final": mae_c(truth, final_mean[v]),
                "mae_time_mean": time_mean(*zip(*history[v], strict=True)),
                "distance_m": _distance(paths[v], end_s),
                "cells_sampled": len(own[v]),
                "waypoints_reached": legs,
                "peer_cells_received": 0 if communication == "none" else sum(
                    1 for u in vehicles if u != v for _, t_c in own[u].values()
                    if t_c <= end_s - peer_delay_s),
                "stop_reason": "time limit",
            }
        combined_mean, combined_sd = final_mean[COMBINED_MODEL], w.last_snapshot(
            COMBINED_MODEL)[2]
        final = field_metrics(truth, combined_mean, combined_sd)
        w.write_summary({
            "scenario": scenario,
            "data_file": "synthetic",
            "seed": seed,
            "vehicles": list(vehicles),
            "sim_seconds": end_s,
            "wall_seconds": 0.0,
            "cells_sampled": len(set().union(*(own[v] for v in vehicles))),
            "distance_m": sum(p["distance_m"] for p in per_vehicle.values()),
            "mae_prior": mae_c(truth, prior),
            "mae_final": final["mae_c"],
            "rmse_final": final["rmse_c"],
            "mae_hotspot_final": final["mae_hotspot_c"],
            "mae_time_mean": time_mean(*zip(*history[COMBINED_MODEL], strict=True)),
            "per_vehicle": per_vehicle,
        })
    return Path(out_dir)


def _clear_goal(
    grid: MissionGrid, pos: np.ndarray, sea: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """A random sea cell centre reachable from ``pos`` in a straight line over sea only."""
    for _ in range(200):
        goal = np.array(grid.cell_east_north_m(*sea[rng.integers(len(sea))]), float)
        n = max(2, int(np.linalg.norm(goal - pos) / (0.2 * grid.cell_size_m)))
        pts = pos + (goal - pos) * np.linspace(0.0, 1.0, n)[:, None]
        ix, iy = grid.cell_of_east_north(pts[:, 0], pts[:, 1])
        inside = (ix >= 0) & (ix < grid.nx) & (iy >= 0) & (iy < grid.ny)
        if inside.all() and not grid.land[ix, iy].any():
            return goal
    return pos.copy()


def _distance(path: list[tuple[float, float, float]], until_s: float) -> float:
    pts = np.array([(e, n) for t, e, n in path if t <= until_s])
    return track_length_m(pts[:, 0], pts[:, 1]) if len(pts) else 0.0


def _emit_cell(
    w: RunWriter,
    t_s: float,
    vehicle: str,
    cell: tuple[int, int],
    values: list[float],
    counters: dict[str, int],
    own: dict[str, dict[tuple[int, int], tuple[float, float]]],
) -> None:
    sid = f"{vehicle}/{counters[vehicle]}"
    counters[vehicle] += 1
    value = float(np.mean(values))
    w.add_cell(t_s, vehicle, sid, cell[0], cell[1], value, 1e-4 / len(values), len(values))
    own[vehicle][cell] = (value, t_s)
