"""Filing a sample taken between two depth layers under its nearest layer.

A vehicle flying a yo-yo measures at every depth, while the map holds a few layers; a sample is
filed under the nearest layer. Filed as measured, it carries the water's change in temperature
between its depth and the layer's (across a thermocline, tenths of a degree). Filed
*prior-shifted*, the change the prior expects is taken off first::

    value_at_layer = value - prior(depth) + prior(layer depth)

where ``prior(depth)`` is the prior interpolated linearly in depth between the two layers about
the sample (the way the ocean server interpolates between a file's levels). What is filed is
then the prior at the layer plus the residual measured nearby, and the residual changes with
depth much less than the temperature does. Where the prior is missing on one of the two layers
(below the seabed), or the depth lies beyond the first or last layer, the value is filed as
measured.

With a *band* (``band_m``) only samples within that many metres of their layer's depth are
filed; the others are measured and recorded but go into no cell. The prior's change in depth is
only a guess of the water's: across a stratified surface layer it can be wrong by tenths of a
degree over the metre or two a sample may lie from its layer, and a yo-yo crossing a layer
still gives it samples close to its depth (at 15 degrees of pitch and 1.6 m/s a vehicle
crosses a metre in 2.4 s, two or more samples at 1 Hz).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class PriorShiftFiling:
    """Shifts samples to the depth of the layer they are filed under, along the prior
    (``shift=False``: as measured), and with ``band_m`` leaves out those farther from it."""

    def __init__(self, depths_m: Sequence[float], prior_c: np.ndarray, *, shift: bool = True,
                 band_m: float | None = None) -> None:
        if band_m is not None and not band_m > 0:
            raise ValueError(f"band_m must be > 0 m, got {band_m!r}")
        self.shift = bool(shift)
        self.band_m = band_m
        self.depths_m = np.asarray(depths_m, float)
        prior = np.asarray(prior_c, float)
        if prior.ndim != 3 or prior.shape[0] != self.depths_m.size:
            raise ValueError(f"prior_c has shape {prior.shape}; {self.depths_m.size} layers "
                             "need (layers, nx, ny)")
        self.prior_c = prior

    def values_at_layers(self, ix: np.ndarray, iy: np.ndarray, depth_m: np.ndarray,
                         layers: np.ndarray, values_c: np.ndarray) -> np.ndarray:
        """The values shifted from each sample's depth to the depth of its layer (cell
        ``(ix, iy)``; indices outside the grid are filed as measured); NaN for a sample
        outside the band about its layer's depth (filed nowhere)."""
        values = np.array(values_c, float)
        ix, iy = np.asarray(ix, int), np.asarray(iy, int)
        depth = np.asarray(depth_m, float)
        layers = np.asarray(layers, int)
        if self.band_m is not None:
            known = (layers >= 0) & (layers < self.depths_m.size)
            layer_depth = self.depths_m[np.clip(layers, 0, self.depths_m.size - 1)]
            values[known & (np.abs(depth - layer_depth) > self.band_m)] = np.nan
        if not self.shift:
            return values
        _, nx, ny = self.prior_c.shape
        depths = self.depths_m
        upper = np.clip(np.searchsorted(depths, depth, side="right") - 1, 0, depths.size - 2)
        inside = ((ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny) & (depth >= depths[0])
                  & (depth <= depths[-1]) & (layers >= 0) & (layers < depths.size))
        if not inside.any():
            return values
        k, i, j = upper[inside], ix[inside], iy[inside]
        weight = (depth[inside] - depths[k]) / (depths[k + 1] - depths[k])
        prior_here = (1.0 - weight) * self.prior_c[k, i, j] + weight * self.prior_c[k + 1, i, j]
        shift = self.prior_c[layers[inside], i, j] - prior_here
        shifted = values[inside] + shift
        values[inside] = np.where(np.isfinite(shift), shifted, values[inside])
        return values
