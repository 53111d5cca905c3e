"""``python -m oceanserver``: run the ocean server (same options as ``auvsampler oceanserver``)."""

from __future__ import annotations

import argparse
import sys

from oceanserver.server import add_server_arguments, run_server


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m oceanserver",
        description="Serve an ocean field (SINMOD or CF z-level netCDF) over TCP (line and "
                    "JSON-lines protocols).")
    add_server_arguments(parser)
    return run_server(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
