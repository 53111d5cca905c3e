"""``python -m oceanserver``: run the ocean server (same options as ``auvsampler oceanserver``)."""

from __future__ import annotations

import argparse
import sys

from oceanserver.server import ServerSetupError, add_server_arguments, run_server

PROG = "python -m oceanserver"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Serve an ocean field (SINMOD or CF z-level netCDF) over TCP (line and "
                    "JSON-lines protocols).")
    add_server_arguments(parser)
    try:
        return run_server(parser.parse_args(argv))
    except ServerSetupError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return exc.exit_status


if __name__ == "__main__":
    sys.exit(main())
