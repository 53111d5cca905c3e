"""Which way survey lines should run, judged from the ocean model before the mission.

Lines sample densely along themselves and coarsely across (at the line spacing), so they should
run the way the field changes fastest. The prior's error is what the survey has to find; the
ocean model's time steps give a proxy for it (their deviations from the time mean, the same
anomalies the pre-mission GP fit uses). :func:`choose_line_axis` lays the lines a vehicle's
budget affords over its region both ways, reconstructs each anomaly field from the cells on the
lines by linear interpolation across them (land breaks lines and is skipped), and picks the
axis with the smaller mean reconstruction error. Land shapes and the region's aspect (how many
lines each way the budget pays for) are part of the comparison.
"""

from __future__ import annotations

import numpy as np

from auvsampler.gp import helmert_contrasts
from auvsampler.grid import MissionGrid

AXES = ("ns", "ew")


def _reconstruction_error(anomaly: np.ndarray, sea: np.ndarray, positions: np.ndarray
                          ) -> tuple[float, int]:
    """Summed |error| and count of interpolating ``anomaly`` (lines along axis 1 at
    ``positions`` of axis 0) linearly across the lines, per row of axis 1."""
    total, count = 0.0, 0
    idx = np.arange(anomaly.shape[0])
    for j in range(anomaly.shape[1]):
        ok = sea[:, j]
        on = [p for p in positions if ok[p]]
        if len(on) < 2:
            continue
        rec = np.interp(idx, on, anomaly[on, j])
        err = np.abs(anomaly[:, j] - rec)[ok]
        total += float(err.sum())
        count += int(err.size)
    return total, count


def line_axis_errors(grid: MissionGrid, region: np.ndarray, steps_c: np.ndarray,
                     budget_m: float) -> dict[str, float]:
    """Mean reconstruction error (C) of the model's anomalies for lines along each axis.

    ``steps_c`` is ``(n_steps, nx, ny)``, or ``(n_steps, n_layers, nx, ny)`` over a volume:
    lines flown through every layer (a yo-yo), each layer's anomalies reconstructed over its
    own sea cells and the errors pooled over the layers.
    """
    steps = np.asarray(steps_c, float)
    if steps.ndim == 3:
        steps = steps[:, None]
        layer_sea = [grid.ocean]
    elif steps.ndim == 4 and steps.shape[1] == grid.n_layers:
        layer_sea = list(grid.layer_ocean)
    else:
        return {}
    if steps.shape[0] < 2:
        return {}
    anomalies = np.nan_to_num(helmert_contrasts(steps))
    rows = np.flatnonzero(region.any(axis=0))
    cols = np.flatnonzero(region.any(axis=1))
    if rows.size < 2 or cols.size < 2:
        return {}
    box = (slice(cols[0], cols[-1] + 1), slice(rows[0], rows[-1] + 1))
    sea = (region & grid.ocean)[box]
    cell_m = grid.cell_size_m
    out = {}
    for axis in AXES:
        # "ns": lines of constant ix (along iy); "ew": lines of constant iy
        a_sea = sea if axis == "ns" else sea.T
        across, along = a_sea.shape
        n_lines = int((budget_m - across * cell_m) // max(along * cell_m, cell_m))
        n_lines = int(np.clip(n_lines, 2, across))
        positions = np.unique(np.round(np.linspace(0, across - 1, n_lines)).astype(int))
        total, count = 0.0, 0
        for k, sea_k in enumerate(layer_sea):
            s_k = (region & sea_k)[box]
            s_k = s_k if axis == "ns" else s_k.T
            for field in anomalies[:, k]:
                f = field[box] if axis == "ns" else field[box].T
                t, c = _reconstruction_error(f, s_k, positions)
                total, count = total + t, count + c
        out[axis] = total / count if count else float("inf")
    return out


def choose_line_axis(grid: MissionGrid, region: np.ndarray, steps_c: np.ndarray | None,
                     budget_m: float | None) -> str:
    """``"ns"`` or ``"ew"``: the line direction with the smaller proxy error (``"ns"`` when
    there is nothing to judge by: no time steps, no budget, or a tie)."""
    if steps_c is None or budget_m is None or not np.isfinite(budget_m):
        return "ns"
    errors = line_axis_errors(grid, region, steps_c, float(budget_m))
    if not errors or not errors["ew"] < errors["ns"]:
        return "ns"
    return "ew"
