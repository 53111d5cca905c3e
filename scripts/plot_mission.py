#!/usr/bin/env python3
"""Post-mission plots, as the seed's plot program: same as `auvsampler plot RUN_DIR ...`."""

from __future__ import annotations

import argparse
import sys

from auvsampler.commands import plot


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="plot_mission.py", description=plot.HELP)
    plot.add_arguments(parser)
    return plot.run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
