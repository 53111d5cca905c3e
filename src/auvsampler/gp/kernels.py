"""Stationary isotropic covariance functions of distance in metres.

Both kernels are parameterised by their *practical range* ``range_m``: the distance at which the
correlation has fallen to about 5 %.

* :class:`ExponentialKernel` is the thesis's ``variance_c2 * exp(-3 d / range_m)``; its correlation
  at ``d = range_m`` is ``exp(-3) = 4.98 %``.
* :class:`Matern32Kernel` is ``variance_c2 * (1 + a d) exp(-a d)`` with ``a = x5 / range_m`` where
  ``x5 = 4.7439`` solves ``(1 + x) exp(-x) = 0.05``, so its correlation at ``range_m`` is exactly
  5 %. (In the usual Matérn notation ``a = sqrt(3) / lengthscale``, i.e. the lengthscale is
  ``range_m * sqrt(3) / 4.7439 = 0.365 range_m``.)

Both are positive definite in any dimension. ``variance_c2`` is the marginal variance in C^2.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.optimize import brentq
from scipy.special import lambertw

#: Correlation that defines the practical range.
PRACTICAL_RANGE_CORRELATION = 0.05

#: ``x`` with ``(1 + x) exp(-x) = 0.05`` (the Matérn 3/2 practical-range factor).
MATERN32_RANGE_FACTOR = float(-1.0 - lambertw(-PRACTICAL_RANGE_CORRELATION / math.e, k=-1).real)

#: ``x`` with ``(1 + x + x^2 / 3) exp(-x) = 0.05`` (the Matérn 5/2 practical-range factor).
MATERN52_RANGE_FACTOR = float(brentq(
    lambda x: (1.0 + x + x * x / 3.0) * math.exp(-x) - PRACTICAL_RANGE_CORRELATION, 1.0, 20.0))

#: The thesis's exponential decay factor: correlation exp(-3) at the range.
EXPONENTIAL_RANGE_FACTOR = 3.0


@runtime_checkable
class Kernel(Protocol):
    """A covariance function of distance: ``kernel(distance_m) -> covariance in C^2``."""

    variance_c2: float
    range_m: float

    def __call__(self, distance_m: np.ndarray) -> np.ndarray: ...


def _check_positive(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value}")
    return value


class ExponentialKernel:
    """The thesis's kernel ``variance_c2 * exp(-3 d / range_m)`` (defaults are the thesis's)."""

    name = "exponential"

    def __init__(self, variance_c2: float = 0.04, range_m: float = 14_000.0) -> None:
        self.variance_c2 = _check_positive("variance_c2", variance_c2)
        self.range_m = _check_positive("range_m", range_m)

    def __call__(self, distance_m: np.ndarray) -> np.ndarray:
        d = np.asarray(distance_m, dtype=float)
        out = np.exp(d * (-EXPONENTIAL_RANGE_FACTOR / self.range_m))
        out *= self.variance_c2
        return out

    def __repr__(self) -> str:
        return f"ExponentialKernel(variance_c2={self.variance_c2!r}, range_m={self.range_m!r})"


class Matern32Kernel:
    """Matérn 3/2 ``variance_c2 * (1 + a d) exp(-a d)``, ``a = 4.7439 / range_m`` (5 % at range)."""

    name = "matern32"

    def __init__(self, variance_c2: float, range_m: float) -> None:
        self.variance_c2 = _check_positive("variance_c2", variance_c2)
        self.range_m = _check_positive("range_m", range_m)

    def __call__(self, distance_m: np.ndarray) -> np.ndarray:
        ad = np.multiply(np.asarray(distance_m, dtype=float), MATERN32_RANGE_FACTOR / self.range_m)
        out = np.exp(-ad)
        ad += 1.0
        out *= ad
        out *= self.variance_c2
        return out

    def __repr__(self) -> str:
        return f"Matern32Kernel(variance_c2={self.variance_c2!r}, range_m={self.range_m!r})"


class Matern52Kernel:
    """Matérn 5/2 ``variance_c2 * (1 + a d + (a d)^2 / 3) exp(-a d)``, ``a = 5.9186 / range_m``.

    Twice differentiable, so smoother at short distances than Matérn 3/2: closer to ocean-model
    output interpolated onto cells finer than the model's own grid.
    """

    name = "matern52"

    def __init__(self, variance_c2: float, range_m: float) -> None:
        self.variance_c2 = _check_positive("variance_c2", variance_c2)
        self.range_m = _check_positive("range_m", range_m)

    def __call__(self, distance_m: np.ndarray) -> np.ndarray:
        ad = np.multiply(np.asarray(distance_m, dtype=float), MATERN52_RANGE_FACTOR / self.range_m)
        out = np.exp(-ad)
        poly = ad * ad
        poly *= 1.0 / 3.0
        poly += ad
        poly += 1.0
        out *= poly
        out *= self.variance_c2
        return out

    def __repr__(self) -> str:
        return f"Matern52Kernel(variance_c2={self.variance_c2!r}, range_m={self.range_m!r})"


#: Kernel classes by their configuration name.
KERNELS: dict[str, type[ExponentialKernel] | type[Matern32Kernel] | type[Matern52Kernel]] = {
    ExponentialKernel.name: ExponentialKernel,
    Matern32Kernel.name: Matern32Kernel,
    Matern52Kernel.name: Matern52Kernel,
}


def make_kernel(name: str, variance_c2: float, range_m: float) -> Kernel:
    """A kernel by name (``"exponential"``, ``"matern32"`` or ``"matern52"``)."""
    try:
        cls = KERNELS[name]
    except KeyError:
        raise ValueError(
            f"unknown kernel {name!r}; choose one of {', '.join(sorted(KERNELS))}"
        ) from None
    return cls(variance_c2, range_m)
