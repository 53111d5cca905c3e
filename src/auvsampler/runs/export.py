"""A run folder's CF netCDF files (``map.nc``, ``samples.nc``), written from the folder itself:
at the end of ``auvsampler sim`` and of an actor's mission, and by ``auvsampler export`` for
folders written before. netCDF4 is imported only here (an actor calls this in a child
process)."""

from __future__ import annotations

from pathlib import Path

from auvsampler.runs.cf_map import MAP_FILE, write_map
from auvsampler.runs.cf_samples import SAMPLES_NC_FILE, write_samples
from auvsampler.runs.files import Table
from auvsampler.runs.reader import RunFolder

NETCDF_FILES = (MAP_FILE, SAMPLES_NC_FILE)


def export_run(folder: str | Path, samples: Table | None = None) -> list[Path]:
    """Write (or rewrite) ``map.nc`` and ``samples.nc`` in a run folder; returns their paths.
    ``samples``: the folder's samples.csv as its writer kept it (not read again). A folder
    written without its raw samples gets ``map.nc`` alone (a ``samples.nc`` left by an earlier
    run in the folder is removed). Raises RunFolderError when the folder cannot be read."""
    run = RunFolder.load(folder, samples=samples)
    root = Path(folder)
    written = [write_map(run, root / MAP_FILE)]
    if run.raw_samples:
        written.append(write_samples(run, root / SAMPLES_NC_FILE))
    else:
        (root / SAMPLES_NC_FILE).unlink(missing_ok=True)
    return written
