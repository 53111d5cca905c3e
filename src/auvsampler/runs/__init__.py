"""The run-folder format: layout, writer, file readers, reader, and the append-only vehicle log."""

from auvsampler.runs.layout import COMBINED_MODEL, RunFolderError
from auvsampler.runs.reader import RunFolder
from auvsampler.runs.writer import RunWriter

__all__ = ["COMBINED_MODEL", "RunFolder", "RunFolderError", "RunWriter"]
