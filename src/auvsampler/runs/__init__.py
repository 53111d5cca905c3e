"""The run-folder format: layout, writer, file readers, reader, and the append-only vehicle log."""

from __future__ import annotations

from typing import TYPE_CHECKING

from auvsampler.surface import public_names

if TYPE_CHECKING:
    from auvsampler.runs.actor_log import LOG_FORMAT_VERSION, SampleLog, read_log
    from auvsampler.runs.export import export_run
    from auvsampler.runs.files import Table
    from auvsampler.runs.layout import (
        COMBINED_MODEL,
        CONFIG_FILE,
        FIELDS_FILE,
        LAYER_MAE_PREFIX,
        METRICS_FILE,
        NO_RAW_SAMPLES,
        RAW_SAMPLES_KEY,
        SUMMARY_FILE,
        RunFolderError,
        layer_metric_columns,
        written_with_samples,
    )
    from auvsampler.runs.reader import RunFolder
    from auvsampler.runs.recorder import RunRecorder, read_snapshots
    from auvsampler.runs.resume import ResumeState, restore_core, resume_state
    from auvsampler.runs.writer import RunWriter
    from auvsampler.runs.xarray_view import RunDatasets, open_run

__all__ = [
    "COMBINED_MODEL",
    "CONFIG_FILE",
    "FIELDS_FILE",
    "LAYER_MAE_PREFIX",
    "LOG_FORMAT_VERSION",
    "METRICS_FILE",
    "NO_RAW_SAMPLES",
    "RAW_SAMPLES_KEY",
    "ResumeState",
    "RunDatasets",
    "RunFolder",
    "RunFolderError",
    "RunRecorder",
    "RunWriter",
    "SUMMARY_FILE",
    "SampleLog",
    "Table",
    "export_run",
    "layer_metric_columns",
    "open_run",
    "read_log",
    "read_snapshots",
    "restore_core",
    "resume_state",
    "written_with_samples",
]

__getattr__, __dir__ = public_names(__name__, __file__)
