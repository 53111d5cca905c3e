"""``auvsampler oceanserver``: serve an ocean field over TCP."""

from __future__ import annotations

import argparse

from oceanserver.server import add_server_arguments, run_server

NAME = "oceanserver"
HELP = ("serve an ocean field (SINMOD or CF z-level netCDF) over TCP (line protocol and JSON "
        "lines), loopback by default")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_server_arguments(parser)


def run(args: argparse.Namespace) -> int:
    return run_server(args)
