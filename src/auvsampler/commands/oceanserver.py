"""``auvsampler oceanserver``: serve an ocean field over TCP."""

from __future__ import annotations

import argparse

from auvsampler.commands._errors import RunError, UsageError
from auvsampler.commands._paths import data_file
from oceanserver.server import ServerSetupError, add_server_arguments, run_server

NAME = "oceanserver"
HELP = ("serve an ocean field (SINMOD or CF z-level netCDF) over TCP (line protocol and JSON "
        "lines), loopback by default")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_server_arguments(parser)


def run(args: argparse.Namespace) -> int:
    if args.data is not None:
        data_file(args.data, "--data")
    try:
        return run_server(args)
    except ServerSetupError as exc:
        raise (UsageError if exc.exit_status == 2 else RunError)(str(exc)) from None
