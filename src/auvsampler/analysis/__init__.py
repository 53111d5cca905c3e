"""Run folders, evaluation metrics and post-mission figures, reports and comparisons."""

from auvsampler.analysis.runfolder import COMBINED_MODEL, RunFolder, RunFolderError, RunWriter

__all__ = ["COMBINED_MODEL", "RunFolder", "RunFolderError", "RunWriter"]
