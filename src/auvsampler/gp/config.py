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
``"nearest"`` files it as measured; with ``layer_band_m`` only samples within that many metres
of their layer's depth are filed (:mod:`auvsampler.agent.layer_filing`).
``bound_to_measured = true`` keeps the map's departure from the prior within the departures
measured (between the lowest and the highest of ``value - prior`` over the cells held, and 0):
a smooth kernel fitted to a steep stretch of measurements otherwise carries its slope on past
them and maps water the forecast had right as warmer or colder than anything measured.
``departure_exponent = g > 0`` leaves the map as the GP has it inside the measured area (the
convex hull of the columns measured) and outside it scales the departure from the prior by
``s ** g``, ``s`` the share of the cell's prior variance the measurements removed: a stationary
kernel carries what one line measured a range into water no one has seen, where a forecast
displaced by a front's width is often wrong the other way.

These are the settings only; the models they describe are made by
:mod:`auvsampler.gp.model_factory`.

Defaults are the thesis's (section 3.3.1 and the GP code of its lineage): exponential
kernel ``0.04 * exp(-3 d / 14 km)`` (range 70 cells of 200 m) and measurement noise
``tau = 0.005``. The thesis defines the noise covariance as ``T = tau^2 I`` (section 2.3.2), so
``tau`` is a standard deviation in C and the noise *variance* is ``tau^2 = 2.5e-5 C^2``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from auvsampler.gp.gridgp import BACKENDS
from auvsampler.gp.kernels import KERNELS, Kernel, make_kernel
from auvsampler.grid import MissionGrid
from auvsampler.settings import check_settings, read_settings, setting, settings_dict

THESIS_VARIANCE_C2 = 0.04
THESIS_RANGE_M = 14_000.0
THESIS_TAU_C = 0.005
THESIS_NOISE_VAR_C2 = THESIS_TAU_C**2

LEARNING = ("off", "online")
AMPLITUDES = ("none", "model-spread")
#: How a sample between two depth layers is filed under the nearest: shifted along the prior's
#: change in depth, or as measured (:mod:`auvsampler.agent.layer_filing`).
BETWEEN_LAYERS = ("prior-shift", "nearest")


@dataclass
class GPConfig:
    """``[gp]``: the map's Gaussian process: its kernel and hyperparameters, the measurement
    noise, the backend, and whether the hyperparameters are learned."""

    kernel: str = setting("exponential", choices=tuple(sorted(KERNELS)), doc="""The covariance:
        "exponential" (Alnæs 2020: variance_c2 * exp(-3 d / range_m)), "matern32" or
        "matern52".""")
    variance_c2: float = setting(THESIS_VARIANCE_C2, above=0,
                                 doc='Prior variance (fixed with learning = "off").')
    range_m: float = setting(THESIS_RANGE_M, above=0, doc="""Practical range: correlation 5 % at
        this distance (fixed with learning = "off").""")
    noise_var_c2: float = setting(THESIS_NOISE_VAR_C2, above=0,
                                  doc="Measurement noise variance of one observation.")
    sample_noise_var_c2: float = setting(0.0, minimum=0, omit_default=True, doc="""The
        sensor's noise variance of one sample: an observation averaging n samples counts with
        noise_var_c2 (learned online) plus this over n, so a held line's cell weighs more than a
        yo-yo's passing crossing (0: every observation with noise_var_c2).""")
    backend: str = setting("auto", choices=BACKENDS, doc=""""dense": n x n covariance (8 n^2
        bytes); "factor": the observation factor, 8 m n bytes for m cells held (a volume:
        4 m^2); "auto": dense up to 10 000 sea cells, factor above and on volumes. Where a
        layer of more than 10 000 sea cells would hold factor rows, the simulator's combined
        map of vehicles that do not share one (no planner reads it) holds L^-1 instead: 4
        m^2.""")
    ageing_rate_c2_per_s: float | None = setting(None, minimum=0, default_doc="none",
                                                 doc="""Variance an observation gains per
        second of age (an ocean that changes).""")
    fit: bool = setting(False, doc="Fit the hyperparameters to the file's time steps first.")
    learning: str = setting("off", choices=LEARNING, doc=""""online": re-estimate the
        hyperparameters from the cells measured; "off": fixed.""")
    amplitude: str = setting("none", choices=AMPLITUDES, doc=""""model-spread": prior
        variance per cell from the model's time-step spread; "none": uniform.""")
    vertical_range_m: float | None = setting(None, above=0, default_doc="estimated", doc="""Several
        layers: correlation range across depth (learned with learning = "online").""")
    between_layers: str = setting("prior-shift", choices=BETWEEN_LAYERS, doc="""Several layers:
        how a sample between two is filed: shifted by the prior's change in depth, or as
        measured ("nearest").""")
    layer_band_m: float | None = setting(None, above=0, default_doc="every sample", doc="""Several
        layers: file under a layer only the samples within this many metres of its depth (the
        others are recorded, not mapped).""")
    shift_to_cell_centre: bool = setting(False, doc="""Move each cell observation to its cell's
        centre along the gradient its vehicle measured (from its last observation of the
        layer, up to 2 cells and 10 minutes back): a yo-yo's crossing of a layer anywhere in a
        cell then carries the water of the centre the map holds.""")
    bound_to_measured: bool = setting(False, doc="""Keep the map's departure from the prior
        within the departures measured (between the lowest and the highest value - prior of
        the cells held, and 0).""")
    departure_exponent: float = setting(0.0, minimum=0, omit_default=True, doc="""Outside the
        measured area (the convex hull of the columns measured), scale the map's departure
        from the prior by ``s ** departure_exponent``, ``s`` the share of the cell's prior
        variance the measurements removed (0: the posterior mean as it is).""")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ConfigError (a ValueError) naming the first bad field."""
        check_settings(self, "gp")

    @classmethod
    def from_dict(cls, table: dict[str, Any]) -> GPConfig:
        """Build from a parsed ``[gp]`` table; unknown keys and bad values raise ValueError."""
        config: GPConfig = read_settings(cls, table, "gp")
        return config

    def to_dict(self) -> dict[str, Any]:
        """A TOML/JSON-ready table (``ageing_rate_c2_per_s`` and ``vertical_range_m`` omitted
        when unset)."""
        return settings_dict(self)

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
