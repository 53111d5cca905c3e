"""A run folder as xarray Datasets, for notebooks: ``auvsampler.open_run(path)``.

The map (``map.nc``) and the samples (``samples.nc``) are opened with xarray; a folder written
before runs wrote them gets them first (as ``auvsampler export`` writes them). summary.json
goes onto both as attributes (``mae_final``, ``per_vehicle.NAME.mae_final``, ...).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from auvsampler.runs.cf_map import MAP_FILE
from auvsampler.runs.cf_metadata import summary_attributes
from auvsampler.runs.cf_samples import SAMPLES_NC_FILE
from auvsampler.runs.export import export_run
from auvsampler.runs.layout import SUMMARY_FILE, RunFolderError, written_with_samples

NOTEBOOK_EXTRA = "pip install 'auvsampler[notebook]' (xarray, cf-xarray)"


@dataclass
class RunDatasets:
    """``map`` and ``samples`` of a run as xarray Datasets, and its ``summary``;
    ``map, samples = open_run(path)`` unpacks the two Datasets."""

    map: Any
    samples: Any
    """None for a folder written without its raw samples."""
    summary: dict[str, Any]

    def __iter__(self) -> Iterator[Any]:
        yield self.map
        yield self.samples


def open_run(path: str | Path) -> RunDatasets:
    """The run folder at ``path`` as xarray Datasets (see the module)."""
    try:
        import xarray as xr
    except ImportError:
        raise ImportError(f"auvsampler.open_run needs xarray: {NOTEBOOK_EXTRA}") from None
    root = Path(path)
    if not root.is_dir():
        raise RunFolderError(f"run folder {root} does not exist or is not a folder")
    summary: dict[str, Any] = {}
    if (root / SUMMARY_FILE).exists():
        summary = json.loads((root / SUMMARY_FILE).read_text(encoding="utf-8"))
    names = [MAP_FILE, SAMPLES_NC_FILE] if written_with_samples(summary) else [MAP_FILE]
    if not all((root / name).exists() for name in names):
        export_run(root)
    datasets: list[Any] = [None, None]
    for k, name in enumerate(names):
        ds = xr.open_dataset(root / name)
        for key, value in summary_attributes(summary).items():
            ds.attrs.setdefault(key, value)
        datasets[k] = ds
    return RunDatasets(datasets[0], datasets[1], summary)
