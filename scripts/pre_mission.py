"""Prepare a mission (same as ``auvsampler premission``): grid, land mask, prior and truth."""

import sys

from auvsampler.cli import run_single
from auvsampler.commands import premission

if __name__ == "__main__":
    sys.exit(run_single(premission, prog="pre_mission"))
