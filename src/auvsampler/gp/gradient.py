"""Gradients of gridded fields that are NaN on land."""

from __future__ import annotations

import numpy as np


def masked_gradient(values: np.ndarray, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """``numpy.gradient`` of a field with NaN on land, along both index axes, per metre.

    Central differences where both neighbours along an axis are sea, one-sided where only one
    is, 0 where neither is; NaN on land. Identical to ``numpy.gradient`` on an all-sea grid.
    """
    sea = np.isfinite(values)
    out = []
    for axis in (0, 1):
        f = np.moveaxis(values, axis, 0)
        nan_row = np.full((1, f.shape[1]), np.nan)
        nxt = np.concatenate([f[1:], nan_row])
        prv = np.concatenate([nan_row, f[:-1]])
        with np.errstate(invalid="ignore"):
            central = (nxt - prv) / (2.0 * spacing_m)
            forward = (nxt - f) / spacing_m
            backward = (f - prv) / spacing_m
        g = np.where(
            np.isfinite(central),
            central,
            np.where(np.isfinite(forward), forward, np.where(np.isfinite(backward), backward, 0.0)),
        )
        g = np.moveaxis(g, 0, axis).copy()
        g[~sea] = np.nan
        out.append(g)
    return out[0], out[1]
