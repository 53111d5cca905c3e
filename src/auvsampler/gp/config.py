"""The ``[gp]`` table of a mission file: kernel, hyperparameters, noise, backend, learning.

``learning = "online"`` re-estimates the hyperparameters during the mission from the cells
measured (:mod:`auvsampler.gp.online`), starting from a fit to the ocean model's time steps; the
fixed values in the table are then unused. ``amplitude = "model-spread"`` makes the prior
covariance non-stationary, scaled per cell by the spread of the model's time steps
(:mod:`auvsampler.gp.amplitude`), with an exponent learned online (1 when not learning).
``vertical_range_m`` is the correlation range across depth layers of a grid of several layers
(unused on one); ``fit = true`` and ``learning = "online"`` estimate it from the time steps.
``between_layers`` says how a sample taken between two layers is filed under the nearest:
``"prior-shift"`` (default) shifts it by the prior's change from its depth to the layer's,
``"nearest"`` files it as measured. ``bound_to_measured = true`` keeps the map's departure from
the prior within the departures measured (between the lowest and the highest of
``value - prior`` over the cells held, and 0): a smooth kernel fitted to a steep stretch of
measurements otherwise carries its slope on past them and maps water the forecast had right as
warmer or colder than anything measured.

These are the settings only; the models they describe are made by
:mod:`auvsampler.gp.model_factory`.

Defaults are the seed's (thesis section 3.3.1 and the GP code of its lineage): exponential
kernel ``0.04 * exp(-3 d / 14 km)`` (range 70 cells of 200 m) and measurement noise
``tau = 0.005``. The thesis defines the noise covariance as ``T = tau^2 I`` (section 2.3.2), so
``tau`` is a standard deviation in C and the noise *variance* is ``tau^2 = 2.5e-5 C^2``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from auvsampler.gp.gridgp import BACKENDS
from auvsampler.gp.kernels import KERNELS, Kernel, make_kernel
from auvsampler.grid import MissionGrid

SEED_VARIANCE_C2 = 0.04
SEED_RANGE_M = 14_000.0
SEED_TAU_C = 0.005
SEED_NOISE_VAR_C2 = SEED_TAU_C**2

LEARNING = ("off", "online")
AMPLITUDES = ("none", "model-spread")
#: How a sample between two depth layers is filed under the nearest: shifted along the prior's
#: change in depth, or as measured (:mod:`auvsampler.agent.layer_filing`).
BETWEEN_LAYERS = ("prior-shift", "nearest")


def _number(key: str, value: Any, *, positive: bool, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"gp.{key} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"gp.{key} must be finite, got {value!r}")
    if positive and (v < 0 or (v == 0 and not allow_zero)):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"gp.{key} must be {bound}, got {value!r}")
    return v


@dataclass
class GPConfig:
    """GP settings of a mission (units in the names; see the module docstring for defaults)."""

    kernel: str = "exponential"
    variance_c2: float = SEED_VARIANCE_C2
    range_m: float = SEED_RANGE_M
    noise_var_c2: float = SEED_NOISE_VAR_C2
    backend: str = "auto"
    ageing_rate_c2_per_s: float | None = None
    fit: bool = False
    learning: str = "off"
    amplitude: str = "none"
    vertical_range_m: float | None = None
    between_layers: str = "prior-shift"
    bound_to_measured: bool = False

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        if self.kernel not in KERNELS:
            raise ValueError(
                f"gp.kernel must be one of {', '.join(sorted(KERNELS))}, got {self.kernel!r}"
            )
        self.variance_c2 = _number("variance_c2", self.variance_c2, positive=True)
        self.range_m = _number("range_m", self.range_m, positive=True)
        self.noise_var_c2 = _number("noise_var_c2", self.noise_var_c2, positive=True)
        if self.backend not in BACKENDS:
            raise ValueError(
                f"gp.backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}"
            )
        if self.ageing_rate_c2_per_s is not None:
            self.ageing_rate_c2_per_s = _number(
                "ageing_rate_c2_per_s", self.ageing_rate_c2_per_s, positive=True, allow_zero=True
            )
        if self.vertical_range_m is not None:
            self.vertical_range_m = _number("vertical_range_m", self.vertical_range_m,
                                            positive=True)
        for key in ("fit", "bound_to_measured"):
            if not isinstance(getattr(self, key), bool):
                raise ValueError(f"gp.{key} must be true or false, got {getattr(self, key)!r}")
        for key, choices in (("learning", LEARNING), ("amplitude", AMPLITUDES),
                             ("between_layers", BETWEEN_LAYERS)):
            if getattr(self, key) not in choices:
                raise ValueError(f"gp.{key} must be one of {', '.join(choices)}, "
                                 f"got {getattr(self, key)!r}")

    @classmethod
    def from_dict(cls, table: dict[str, Any]) -> GPConfig:
        """Build from a parsed ``[gp]`` table; unknown keys and bad values raise ValueError."""
        if not isinstance(table, dict):
            raise ValueError(f"[gp] must be a table, got {type(table).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        for key in table:
            if key not in known:
                raise ValueError(
                    f"gp.{key} is not a known setting (known: {', '.join(sorted(known))})"
                )
        return cls(**table)

    def to_dict(self) -> dict[str, Any]:
        """A TOML/JSON-ready table (``ageing_rate_c2_per_s`` and ``vertical_range_m`` omitted
        when unset)."""
        out = dataclasses.asdict(self)
        for key in ("ageing_rate_c2_per_s", "vertical_range_m"):
            if out[key] is None:
                del out[key]
        return out

    def make_kernel(self) -> Kernel:
        return make_kernel(self.kernel, self.variance_c2, self.range_m)

    def check_grid(self, grid: MissionGrid, learning: bool | None = None) -> None:
        """Raise ValueError when these settings cannot map ``grid``: a grid of several depth
        layers needs ``vertical_range_m`` unless it is learned (``learning``: whether it is,
        default from ``learning``)."""
        learned = self.learning == "online" if learning is None else learning
        if grid.n_layers > 1 and self.vertical_range_m is None and not learned:
            raise ValueError(f"gp.vertical_range_m is needed on a grid of {grid.n_layers} depth "
                             "layers (or gp.fit = true or gp.learning = 'online', which "
                             "estimate it)")
