"""Command-line options shared by the commands that lay a mission grid on a data file."""

from __future__ import annotations

import argparse


def latlon_deg(text: str) -> tuple[float, float]:
    """Parse ``LAT,LON`` in degrees."""
    try:
        lat_s, lon_s = text.split(",")
        return float(lat_s), float(lon_s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}") from None


def add_grid_arguments(parser: argparse.ArgumentParser, depth_help: str = "depth") -> None:
    """``--data``, ``--nx``, ``--ny``, ``--cell-size-m``, ``--centre`` and ``--depth-m``."""
    parser.add_argument("--data", metavar="FILE", default=None,
                        help="SINMOD samples or CF z-level netCDF file (default: the embedded "
                        "field)")
    parser.add_argument("--nx", type=int, default=50, help="cells east-west (default 50)")
    parser.add_argument("--ny", type=int, default=50, help="cells north-south (default 50)")
    parser.add_argument("--cell-size-m", type=float, default=200.0,
                        help="cell side in metres (default 200)")
    parser.add_argument("--centre", type=latlon_deg, metavar="LAT,LON", default=None,
                        help="grid centre in degrees (default: centre of the data domain)")
    parser.add_argument("--depth-m", type=float, default=0.5,
                        help=f"{depth_help} in metres (default 0.5)")
