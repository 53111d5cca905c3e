"""``auvsampler premission``: lay the mission grid on an ocean field and write prior and truth."""

from __future__ import annotations

import argparse

import numpy as np

from auvsampler import default_data_file
from auvsampler.commands._errors import UsageError
from auvsampler.commands._grid_options import add_grid_arguments
from auvsampler.commands._paths import data_file, output_dir
from auvsampler.grid import Cell
from auvsampler.mission import (
    MAX_LAYERS,
    MISSION_JSON,
    MISSION_NC,
    PRIORS,
    build_mission_fields,
    data_credit,
    default_starts,
    layer_mae_c,
    parse_time_posix_s,
    write_mission,
)
from oceanserver import open_field
from oceanserver.protocol import iso_time

DEFAULT_DEPTH_M = 0.5

NAME = "premission"
HELP = "prepare a mission: grid and land mask on an ocean field, prior and truth maps"


def _start(text: str) -> tuple[str, Cell]:
    try:
        name, cell = text.split("=")
        ix, iy = cell.split(",")
        start = name.strip(), (int(ix), int(iy))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=IX,IY, got {text!r}") from None
    if not start[0] or min(start[1]) < 0:
        raise argparse.ArgumentTypeError(f"expected NAME=IX,IY with a name and cell indices "
                                         f">= 0, got {text!r}")
    return start


def _depths(text: str) -> tuple[float, ...]:
    try:
        depths = tuple(float(d) for d in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected depths in metres D1,D2,..., got {text!r}"
                                         ) from None
    if not all(np.isfinite(d) and d >= 0 for d in depths) or any(
            b <= a for a, b in zip(depths, depths[1:], strict=False)):
        raise argparse.ArgumentTypeError(f"expected finite depths >= 0 in metres, strictly "
                                         f"increasing, got {text!r}")
    if len(depths) > MAX_LAYERS:
        raise argparse.ArgumentTypeError(f"at most {MAX_LAYERS} layers, got {len(depths)}")
    return depths


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_grid_arguments(parser, depth_help="sampling depth")
    parser.add_argument("--depths-m", type=_depths, metavar="D1,D2,...", default=None,
                        help="depth layers of a volume in metres, shallowest first (instead of "
                        "the one --depth-m)")
    parser.add_argument("--out", metavar="DIR", required=True,
                        help=f"folder for {MISSION_NC} and {MISSION_JSON}")
    parser.set_defaults(depth_m=None)  # None: not given (0.5 m, or the volume's layers)
    parser.add_argument("--prior", choices=PRIORS, default="model-mean",
                        help="prior mean: mean of the time steps per cell, or one flat value")
    parser.add_argument("--truth-time", metavar="ISO", default=None,
                        help="time of the truth map, ISO-8601 UTC (default: the last step)")
    parser.add_argument("--start", type=_start, action="append", metavar="NAME=IX,IY",
                        help="vehicle start cell (repeatable; default lauv-simulator-1=0,0 and "
                        "lauv-simulator-2=0,NY-1)")


def _depth_m(args: argparse.Namespace) -> float | None:
    """The one layer's depth, or None for a volume; ``--depth-m`` that is not one of
    ``--depths-m`` is refused, as ``grid.depth_m`` in a mission file is."""
    if args.depths_m is None:
        return DEFAULT_DEPTH_M if args.depth_m is None else args.depth_m
    if args.depth_m is not None and args.depth_m not in args.depths_m:
        raise UsageError(f"--depth-m {args.depth_m:g} is not one of --depths-m "
                         f"{','.join(f'{d:g}' for d in args.depths_m)} (give one of them, or "
                         "leave it out: a volume is laid on all of its layers)")
    return None


def run(args: argparse.Namespace) -> int:
    depth_m = _depth_m(args)
    data = data_file(args.data, "--data") if args.data else default_data_file()
    output_dir(args.out, "--out")
    try:
        truth_time = None if args.truth_time is None else parse_time_posix_s(args.truth_time)
    except ValueError as exc:
        raise UsageError(f"--truth-time: {exc}; e.g. 2016-01-14T01:00:00Z") from None
    field = open_field(data, args.interpolation)
    try:
        fields = build_mission_fields(field, args.nx, args.ny, args.cell_size_m, args.centre,
                                      depth_m, args.prior,
                                      truth_time, depths_m=args.depths_m)
    except ValueError as exc:
        raise UsageError(f"{exc} (see --centre, --nx, --ny, --cell-size-m, --depth-m, "
                         "--depths-m)") from None
    grid = fields.grid
    starts = dict(args.start) if args.start else default_starts(grid)
    try:
        write_mission(fields, args.out, starts, data_file=data, credit=data_credit(field))
    except ValueError as exc:  # the start cells are checked before anything is written
        raise UsageError(f"--start: {exc}") from None
    ocean = ~fields.map_land
    flat_mae = float(np.mean(np.abs(np.nanmean(fields.steps_c[:, ocean]) - fields.truth_c[ocean])))
    depths = ", ".join(f"{d:g}" for d in grid.depths_m)
    print(f"data        {data}")
    print(f"grid        {grid.nx} x {grid.ny} cells of {grid.cell_size_m:g} m, centre "
          f"{grid.centre_lat_deg:.5f} N {grid.centre_lon_deg:.5f} E, depth {depths} m")
    if fields.is_volume:
        maes = layer_mae_c(fields.truth_c, fields.prior_c, fields.map_land)
        for d, layer_land, mae in zip(grid.depths_m, grid.layer_land, maes, strict=True):
            print(f"layer       {d:g} m: {int(layer_land.sum())} of {grid.n_cells} cells without "
                  f"value; MAE prior vs truth {mae:.5f} degC")
    else:
        print(f"land        {int(grid.land.sum())} of {grid.n_cells} cells without value")
    print(f"time steps  {len(fields.step_times_posix_s)}: {iso_time(fields.step_times_posix_s[0])}"
          f" .. {iso_time(fields.step_times_posix_s[-1])}")
    note = " (outside the time axis: nearest step used)" if fields.truth_time_clamped else ""
    print(f"truth       {iso_time(fields.truth_time_posix_s)}{note}; "
          f"{np.nanmin(fields.truth_c):.3f} .. {np.nanmax(fields.truth_c):.3f} degC, "
          f"sd {np.nanstd(fields.truth_c):.3f}")
    print(f"prior       {fields.prior_kind}; MAE prior vs truth {fields.prior_mae_c():.5f} degC "
          f"(a flat prior: {flat_mae:.5f} degC)")
    for name, cell in starts.items():
        lat, lon = grid.cell_centre_latlon(cell)
        print(f"start       {name} at cell {list(cell)}: {lat:.6f} N {lon:.6f} E")
    print(f"wrote       {args.out}/{MISSION_NC}, {args.out}/{MISSION_JSON}")
    return 0
