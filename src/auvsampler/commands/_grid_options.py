"""Command-line options shared by the commands that lay a mission grid on a data file."""

from __future__ import annotations

import argparse

from auvsampler.commands._types import int_range, non_negative_float, positive_float
from auvsampler.grid import MAX_SIDE_CELLS
from oceanserver import INTERPOLATIONS


def latlon_deg(text: str) -> tuple[float, float]:
    """Parse ``LAT,LON`` in degrees (latitude -90..90, longitude -180..360)."""
    try:
        lat_s, lon_s = text.split(",")
        lat, lon = float(lat_s), float(lon_s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}") from None
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 360.0):
        raise argparse.ArgumentTypeError(f"expected LAT,LON with latitude in -90..90 and "
                                         f"longitude in -180..360, got {text!r}")
    return lat, lon


def add_grid_arguments(parser: argparse.ArgumentParser, depth_help: str = "depth") -> None:
    """``--data``, ``--interpolation``, ``--nx``, ``--ny``, ``--cell-size-m``, ``--centre`` and
    ``--depth-m``."""
    side = int_range(2, MAX_SIDE_CELLS)
    parser.add_argument("--data", metavar="FILE", default=None,
                        help="SINMOD samples or CF z-level netCDF file (default: the embedded "
                        "field)")
    parser.add_argument("--interpolation", choices=INTERPOLATIONS, default="linear",
                        help="the file read between its grid nodes: bilinear (default) or "
                        "cubic (a mission's [data] interpolation)")
    parser.add_argument("--nx", type=side, default=50,
                        help=f"cells east-west, 2..{MAX_SIDE_CELLS} (default 50)")
    parser.add_argument("--ny", type=side, default=50,
                        help=f"cells north-south, 2..{MAX_SIDE_CELLS} (default 50)")
    parser.add_argument("--cell-size-m", type=positive_float, default=200.0,
                        help="cell side in metres (default 200)")
    parser.add_argument("--centre", type=latlon_deg, metavar="LAT,LON", default=None,
                        help="grid centre in degrees (default: centre of the data domain)")
    parser.add_argument("--depth-m", type=non_negative_float, default=0.5,
                        help=f"{depth_help} in metres, positive down (default 0.5)")
