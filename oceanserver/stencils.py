"""Horizontal interpolation stencils on a model grid: which nodes a point reads, with what weights.

* ``"linear"``: the 2 x 2 nodes around the point, bilinear weights. Continuous, but its slope
  jumps at every grid line, so a field sampled finer than the model's node spacing carries a
  ripple along the model's grid lines (kinks at each node line).
* ``"cubic"``: the 4 x 4 nodes around the point with the cubic convolution weights of Keys
  (1981, a = -1/2, the Catmull-Rom spline): it passes through the node values, reproduces any
  quadratic exactly and has a continuous slope, so the field between nodes is as smooth as the
  data allow. Weights can be negative (they sum to one).

Indices outside the grid are clamped to its edge (the edge node's value repeats).
"""

from __future__ import annotations

import numpy as np

INTERPOLATIONS = ("linear", "cubic")
"""The horizontal interpolations a gridded field offers."""


def check_interpolation(kind: str) -> str:
    """``kind`` if it is one of :data:`INTERPOLATIONS`, else ValueError naming them."""
    if kind not in INTERPOLATIONS:
        raise ValueError(f"interpolation must be one of {', '.join(INTERPOLATIONS)}, "
                         f"got {kind!r}")
    return kind


def cubic_weights(frac: np.ndarray) -> np.ndarray:
    """``(4, m)`` weights of the nodes at offsets -1, 0, 1, 2 from the lower node, for
    fractions ``frac`` in [0, 1] between nodes 0 and 1 (Keys' cubic convolution, a = -1/2)."""
    a = np.asarray(frac, float)
    return np.stack([((-0.5 * a + 1.0) * a - 0.5) * a,
                     (1.5 * a - 2.5) * a * a + 1.0,
                     ((-1.5 * a + 2.0) * a + 0.5) * a,
                     (0.5 * a - 0.5) * a * a])


def cubic_stencil(i0: np.ndarray, ax: np.ndarray, j0: np.ndarray, ay: np.ndarray, nx: int,
                  ny: int) -> tuple[np.ndarray, np.ndarray]:
    """The 16 flat node indices (``j * nx + i``) and weights, each ``(16, m)``, of points whose
    lower nodes are ``(i0, j0)`` and fractions ``(ax, ay)`` on an ``nx`` x ``ny`` grid."""
    offsets = np.arange(-1, 3)[:, None]
    ii = np.clip(np.asarray(i0)[None, :] + offsets, 0, nx - 1)
    jj = np.clip(np.asarray(j0)[None, :] + offsets, 0, ny - 1)
    wi, wj = cubic_weights(ax), cubic_weights(ay)
    nodes = (jj[:, None, :] * nx + ii[None, :, :]).reshape(16, -1)
    weights = (wj[:, None, :] * wi[None, :, :]).reshape(16, -1)
    return nodes, weights
