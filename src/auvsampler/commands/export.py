"""`auvsampler export RUN_DIR ...`: a run folder's CF netCDF files (map.nc, samples.nc), for
folders written before runs wrote them (or to write them again)."""

from __future__ import annotations

import argparse
from pathlib import Path

from auvsampler.commands._errors import RunError
from auvsampler.commands._paths import input_dir

NAME = "export"
HELP = ("write a run folder's map (map.nc) and samples (samples.nc) as CF netCDF for xarray, "
        "Panoply, ncview and ODV")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dirs", type=Path, nargs="+", metavar="RUN_DIR",
                        help="run folders (of `auvsampler sim` or `auvsampler run`)")


def run(args: argparse.Namespace) -> int:
    import os

    from auvsampler.runs import export_run

    for path in args.run_dirs:
        input_dir(path, "RUN_DIR")
        if not os.access(path, os.W_OK | os.X_OK):
            raise RunError(f"RUN_DIR {path}: cannot write in it (permission denied)")
    for path in args.run_dirs:
        try:
            written = export_run(path)
        except OSError as exc:
            raise RunError(f"{path}: cannot write the netCDF files: "
                           f"{exc.strerror or exc}") from None
        for file in written:
            print(file)
    return 0
