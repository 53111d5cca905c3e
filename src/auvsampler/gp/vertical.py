"""The vertical part of a volume GP's separable covariance.

On a grid of several depth layers the prior covariance of cells ``(k, i)`` and ``(k', j)`` is

    a_i a_j * k(d_ij) * rho_v(|z_k - z_k'|)

with ``k`` the horizontal kernel (variance and horizontal range), ``d_ij`` the horizontal
distance, ``z`` the layer depths (``grid.depths_m``, any spacing) and ``rho_v`` the correlation of
the same kernel family with the practical range ``vertical_range_m`` in place of ``range_m``:
``rho_v(dz) = k(dz * range_m / vertical_range_m) / variance_c2``. A product of positive
definite kernels is positive definite, so the volume prior is too.

:func:`time_step_points` lays out the ocean model's time steps as fit data: the sea cells'
plane cells, their depths on a volume, and each step's values there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from auvsampler.gp.kernels import Kernel
from auvsampler.grid import MissionGrid


def vertical_correlation(kernel: Kernel, depths_m: Sequence[float] | np.ndarray,
                         vertical_range_m: float) -> np.ndarray:
    """``(n_layers, n_layers)`` correlation of the layers at ``depths_m`` (1 on the diagonal)."""
    vr = float(vertical_range_m)
    if not (math.isfinite(vr) and vr > 0):
        raise ValueError(f"vertical_range_m must be a finite number > 0, got {vertical_range_m!r}")
    z = np.asarray(depths_m, dtype=float)
    dz = np.abs(z[:, None] - z[None, :])
    return kernel_correlation(kernel, dz, vr)


def kernel_correlation(kernel: Kernel, distance_m: np.ndarray, range_m: float) -> np.ndarray:
    """The correlation of ``kernel``'s family at ``distance_m`` for the practical range
    ``range_m`` (``kernel`` itself fixes only the shape)."""
    scaled = np.asarray(distance_m, dtype=float) * (kernel.range_m / float(range_m))
    return kernel(scaled) / kernel.variance_c2


def vertical_range_bounds_m(depths_m: Sequence[float]) -> tuple[float, float]:
    """Search bounds of the vertical range: half the smallest layer spacing to ten times the
    depth span of the layers."""
    z = np.asarray(depths_m, dtype=float)
    if z.size < 2:
        raise ValueError("a vertical range needs at least two depth layers")
    return 0.5 * float(np.diff(z).min()), 10.0 * float(z[-1] - z[0])


def time_step_points(grid: MissionGrid, steps_c: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """``(plane (p,), depths_m (p,) or None, series (n_steps, p))`` of the sea cells that are
    finite in every step: ``plane`` their flat ``(ix, iy)`` indices. ``steps_c`` is
    ``(n_steps, nx, ny)`` on a one-layer grid (depths None) and ``(n_steps, n_layers, nx, ny)``
    on a volume."""
    steps = np.asarray(steps_c, dtype=float)
    if grid.n_layers == 1:
        if steps.ndim != 3 or steps.shape[1:] != grid.shape:
            raise ValueError(
                f"steps_c must have shape (n_steps, {grid.nx}, {grid.ny}), got {steps.shape}")
        valid = np.isfinite(steps).all(axis=0) & ~grid.land
        flat = np.flatnonzero(valid.ravel())
        return flat, None, steps.reshape(steps.shape[0], -1)[:, flat]
    if steps.ndim != 4 or steps.shape[1:] != grid.volume_shape:
        raise ValueError(f"steps_c of a volume must have shape (n_steps, {grid.n_layers}, "
                         f"{grid.nx}, {grid.ny}), got {steps.shape}")
    valid = np.isfinite(steps).all(axis=0) & grid.layer_ocean
    flat = np.flatnonzero(valid.ravel())
    layer, plane = np.divmod(flat, grid.n_cells)
    depths = np.asarray(grid.depths_m, dtype=float)[layer]
    return plane, depths, steps.reshape(steps.shape[0], -1)[:, flat]
