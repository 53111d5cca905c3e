"""Replicate sweeps: many seeds of many scenarios on a Dask cluster, with intervals.

:mod:`~auvsampler.sweep.plan` lists the runs, :mod:`~auvsampler.sweep.execute` runs them on
Dask, :mod:`~auvsampler.sweep.aggregate` and :mod:`~auvsampler.sweep.figure` summarise a sweep
folder (also one made earlier, without running anything), :mod:`~auvsampler.sweep.missions`
lays out a mission area's grid.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from auvsampler.surface import public_names

if TYPE_CHECKING:
    from auvsampler.sweep.aggregate import (
        RunRecord,
        aggregate_dir,
        format_table,
        t_interval,
        write_aggregate,
    )
    from auvsampler.sweep.execute import execute as execute_runs
    from auvsampler.sweep.execute import open_client, survey, write_manifest
    from auvsampler.sweep.figure import FIGURE_FILE, plot_mae_over_time
    from auvsampler.sweep.missions import grid_land
    from auvsampler.sweep.plan import (
        DEFAULT_NOISE_SD_C,
        DEFAULT_START_JITTER_CELLS,
        SEED_PREFIX,
        SweepPlan,
        build_plan,
        parse_set,
        parse_vary,
    )

__all__ = [
    "DEFAULT_NOISE_SD_C",
    "DEFAULT_START_JITTER_CELLS",
    "FIGURE_FILE",
    "SEED_PREFIX",
    "RunRecord",
    "SweepPlan",
    "aggregate_dir",
    "build_plan",
    "execute_runs",
    "format_table",
    "grid_land",
    "open_client",
    "parse_set",
    "parse_vary",
    "plot_mae_over_time",
    "survey",
    "t_interval",
    "write_aggregate",
    "write_manifest",
]

__getattr__, __dir__ = public_names(__name__, __file__)
