"""Replicate sweeps: many seeds of many scenarios on a Dask cluster, with intervals.

:mod:`~auvsampler.sweep.plan` lists the runs, :mod:`~auvsampler.sweep.execute` runs them on
Dask, :mod:`~auvsampler.sweep.aggregate` and :mod:`~auvsampler.sweep.figure` summarise a sweep
folder (also one made earlier, without running anything). :mod:`~auvsampler.sweep.fields`
places scenarios in mission areas and :mod:`~auvsampler.sweep.paired` compares methods seed by
seed.
"""

from auvsampler.sweep.aggregate import (
    AGGREGATE_FILE,
    RunRecord,
    aggregate,
    aggregate_dir,
    collect_runs,
    format_table,
    t_interval,
    write_aggregate,
)
from auvsampler.sweep.execute import (
    FAILED_FILE,
    MANIFEST_FILE,
    execute,
    open_client,
    run_task,
    survey,
    write_manifest,
)
from auvsampler.sweep.fields import FieldCase, file_case
from auvsampler.sweep.figure import FIGURE_FILE, plot_mae_over_time
from auvsampler.sweep.paired import area_report, overall, paired_ratio
from auvsampler.sweep.plan import (
    DEFAULT_NOISE_SD_C,
    DEFAULT_START_JITTER_CELLS,
    RunSpec,
    SweepPlan,
    base_mission,
    build_mission,
    build_plan,
    grid_land,
    parse_set,
    parse_vary,
    run_dir,
    seeded_mission,
)

__all__ = [
    "AGGREGATE_FILE", "DEFAULT_NOISE_SD_C", "DEFAULT_START_JITTER_CELLS", "FAILED_FILE",
    "FIGURE_FILE", "MANIFEST_FILE", "FieldCase", "RunRecord", "RunSpec", "SweepPlan",
    "aggregate", "aggregate_dir", "area_report", "base_mission", "build_mission", "build_plan",
    "collect_runs", "execute", "file_case", "format_table", "grid_land", "open_client",
    "overall", "paired_ratio", "parse_set", "parse_vary", "plot_mae_over_time", "run_dir",
    "run_task", "seeded_mission", "survey", "t_interval", "write_aggregate", "write_manifest",
]
