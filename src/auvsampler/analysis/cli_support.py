"""Helpers shared by the analysis subcommands (loading with readable warnings)."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path
from typing import TextIO

from auvsampler.runs import RunFolder


def open_run(path: str | Path, stream: TextIO | None = None) -> RunFolder:
    """Load a run folder, printing its load warnings (e.g. a dropped last line) as one-liners."""
    stream = stream if stream is not None else sys.stderr
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = RunFolder.load(path)
        _ = run.config  # parse now, so a broken config.toml is reported here
    for w in caught:
        print(f"warning: {w.message}", file=stream)
    return run
