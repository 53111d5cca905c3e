"""auvsampler: adaptive ocean sampling with fleets of autonomous underwater vehicles."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from auvsampler.runs import RunDatasets

__version__ = "0.1.0"


def default_data_file() -> Path:
    """Path of the embedded default ocean field (MET Norway NorKyst-800m, SINMOD layout)."""
    return Path(str(files("auvsampler") / "data" / "samples_2016.01.14.nc"))


def open_run(path: str | Path) -> RunDatasets:
    """A run folder as xarray Datasets: ``map, samples = auvsampler.open_run("runs/x")``.

    ``map`` holds the GP estimate and sd per snapshot time and depth layer, the prior and the
    truth (map.nc); ``samples`` every sample, one trajectory per vehicle (samples.nc); both
    carry summary.json as attributes, and ``.summary`` holds it as read. A folder written
    before runs wrote the netCDF files gets them first. Needs xarray
    (``pip install 'auvsampler[notebook]'``); imported only here.
    """
    from auvsampler.runs import open_run as _open_run

    return _open_run(path)
