"""Grid Gaussian process: kernels, the sequentially updated GP, its configuration, the models
the configuration describes, fitting."""

from auvsampler.gp.config import THESIS_NOISE_VAR_C2, THESIS_RANGE_M, THESIS_VARIANCE_C2, GPConfig
from auvsampler.gp.fit import (
    FitResult,
    fit_for_prior,
    fit_from_observations,
    fit_from_time_steps,
    fit_hyperparameters,
    helmert_contrasts,
)
from auvsampler.gp.gradient import masked_gradient
from auvsampler.gp.gridgp import AUTO_DENSE_MAX_CELLS, GridGP
from auvsampler.gp.kernels import KERNELS, ExponentialKernel, Kernel, Matern32Kernel, make_kernel
from auvsampler.gp.model_factory import ModelBuilder, build_gp, model_builder, resolve_fit
from auvsampler.gp.online import learned_summary

__all__ = [
    "AUTO_DENSE_MAX_CELLS",
    "KERNELS",
    "THESIS_NOISE_VAR_C2",
    "THESIS_RANGE_M",
    "THESIS_VARIANCE_C2",
    "ExponentialKernel",
    "FitResult",
    "GPConfig",
    "GridGP",
    "Kernel",
    "Matern32Kernel",
    "ModelBuilder",
    "build_gp",
    "fit_for_prior",
    "fit_from_observations",
    "fit_from_time_steps",
    "fit_hyperparameters",
    "helmert_contrasts",
    "learned_summary",
    "make_kernel",
    "masked_gradient",
    "model_builder",
    "resolve_fit",
]
