#!/usr/bin/env python3
"""Post-mission plots, as the seed's plot program: same as `auvsampler plot RUN_DIR ...`."""

from __future__ import annotations

import sys

from auvsampler.cli import run_single
from auvsampler.commands import plot


def main(argv: list[str] | None = None) -> int:
    return run_single(plot, argv, prog="plot_mission.py")


if __name__ == "__main__":
    sys.exit(main())
