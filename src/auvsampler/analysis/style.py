"""Map drawing shared by every figure: colour maps, grid orientation, land, labels.

Per-cell arrays are indexed ``[ix, iy]`` with ``ix`` growing *westwards* from the east edge and
``iy`` northwards (see :mod:`auvsampler.grid`). Maps are drawn in the grid's local frame, in km
east and north of the grid centre, north up and east to the right; :func:`to_image` does the
index flip.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import cast, overload

import numpy as np
from matplotlib import MatplotlibDeprecationWarning, colormaps
from matplotlib.axes import Axes
from matplotlib.collections import PatchCollection
from matplotlib.colors import Colormap, ListedColormap, Normalize
from matplotlib.image import AxesImage
from matplotlib.patches import Rectangle
from matplotlib.ticker import FuncFormatter, MaxNLocator
from numpy.typing import ArrayLike

from auvsampler.grid import MissionGrid

LAND_COLOUR = "#b4b0a8"
DEGREE_C = "\N{DEGREE SIGN}C"

try:  # cmocean's perceptually uniform oceanographic maps when available
    with warnings.catch_warnings():  # cmocean builds its maps with arguments matplotlib deprecates
        warnings.simplefilter("ignore", MatplotlibDeprecationWarning)
        import cmocean

    _TEMPERATURE: Colormap = cmocean.cm.thermal
    _DIVERGING: Colormap = cmocean.cm.balance
    _SPREAD: Colormap = cmocean.cm.amp
    _SALINITY: Colormap = cmocean.cm.haline
except ImportError:  # pragma: no cover - depends on the installation
    _TEMPERATURE = colormaps["inferno"]
    _DIVERGING = colormaps["RdBu_r"]
    _SPREAD = colormaps["Reds"]
    _SALINITY = colormaps["viridis"]

VEHICLE_COLOURS = ("#1f77b4", "#2ca02c", "#d62728", "#9467bd", "#ff7f0e", "#17becf",
                   "#e377c2", "#8c564b", "#bcbd22", "#7f7f7f")
COMBINED_COLOUR = "black"


def temperature_cmap() -> Colormap:
    """Colour map of every temperature map (cmocean ``thermal``, else ``inferno``)."""
    return _TEMPERATURE


def diverging_cmap() -> Colormap:
    """Colour map of signed errors, centred on zero (cmocean ``balance``, else ``RdBu_r``)."""
    return _DIVERGING


def spread_cmap() -> Colormap:
    """Colour map of standard deviations (cmocean ``amp``, else ``Reds``)."""
    return _SPREAD


def salinity_cmap() -> Colormap:
    """Colour map of salinity (cmocean ``haline``, else ``viridis``)."""
    return _SALINITY


def vehicle_colour(vehicles: Sequence[str], name: str) -> str:
    """A stable colour per vehicle (by its position in the run's vehicle list)."""
    if name not in vehicles:
        return COMBINED_COLOUR
    return VEHICLE_COLOURS[list(vehicles).index(name) % len(VEHICLE_COLOURS)]


def model_colour(vehicles: Sequence[str], model: str) -> str:
    return vehicle_colour(vehicles, model)


def to_image(arr: np.ndarray) -> np.ndarray:
    """An ``(nx, ny)`` per-cell array as an image ``(ny, nx)``: row 0 south, column 0 west."""
    a = np.asarray(arr)
    if a.ndim != 2:
        raise ValueError(f"a per-cell array must be 2-D, got shape {a.shape}")
    return a[::-1, :].T


def extent_km(grid: MissionGrid) -> tuple[float, float, float, float]:
    """(west, east, south, north) edges of the grid in km from its centre."""
    half_e = grid.nx * grid.cell_size_m / 2000.0
    half_n = grid.ny * grid.cell_size_m / 2000.0
    return (-half_e, half_e, -half_n, half_n)


def format_latlon(lat_deg: float, lon_deg: float) -> str:
    ns = "N" if lat_deg >= 0 else "S"
    ew = "E" if lon_deg >= 0 else "W"
    return f"{abs(lat_deg):.4f}\N{DEGREE SIGN}{ns} {abs(lon_deg):.4f}\N{DEGREE SIGN}{ew}"


def format_hours(time_s: float) -> str:
    return f"t = {time_s / 3600.0:.2f} h"


@overload
def draw_map(ax: Axes, grid: MissionGrid, values: np.ndarray, *, cmap: Colormap,
             norm: Normalize, title: str = "", labels: bool = True) -> AxesImage: ...


@overload
def draw_map(ax: Axes, grid: MissionGrid, values: np.ndarray | None, *, cmap: Colormap,
             norm: Normalize, title: str = "", labels: bool = True) -> AxesImage | None: ...


def draw_map(
    ax: Axes,
    grid: MissionGrid,
    values: np.ndarray | None,
    *,
    cmap: Colormap,
    norm: Normalize,
    title: str = "",
    labels: bool = True,
) -> AxesImage | None:
    """Draw a per-cell field (or only the land when ``values`` is None) in km east/north."""
    extent = extent_km(grid)
    image = None
    if values is not None:
        data = np.ma.masked_invalid(to_image(np.asarray(values, float)))
        image = ax.imshow(data, origin="lower", extent=extent,
                          cmap=cmap.with_extremes(bad=(0.0, 0.0, 0.0, 0.0)), norm=norm,
                          interpolation="nearest")
    draw_land(ax, grid)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    if labels:
        ax.set_xlabel("km east of grid centre")
        ax.set_ylabel("km north of grid centre")
    add_latlon_axes(ax, grid, labels=labels)
    if title:
        ax.set_title(title, fontsize="medium")
    return image


LONGITUDE_AXIS = "longitude axis"
LATITUDE_AXIS = "latitude axis"


def add_latlon_axes(ax: Axes, grid: MissionGrid, *, labels: bool = True) -> None:
    """Longitude on a top axis and latitude on a right axis of a km east/north map (through
    the grid centre; the grid is small enough for the lines of the other to be straight)."""

    def east_to_lon(x_km: ArrayLike) -> np.ndarray:
        return np.asarray(grid.east_north_m_to_latlon(np.asarray(x_km) * 1000.0, 0.0)[1], float)

    def lon_to_east(lon_deg: ArrayLike) -> np.ndarray:
        return grid.latlon_to_east_north_m(grid.centre_lat_deg, lon_deg)[0] / 1000.0

    def north_to_lat(y_km: ArrayLike) -> np.ndarray:
        return np.asarray(grid.east_north_m_to_latlon(0.0, np.asarray(y_km) * 1000.0)[0], float)

    def lat_to_north(lat_deg: ArrayLike) -> np.ndarray:
        return grid.latlon_to_east_north_m(lat_deg, grid.centre_lon_deg)[1] / 1000.0

    top = ax.secondary_xaxis("top", functions=(east_to_lon, lon_to_east))
    right = ax.secondary_yaxis("right", functions=(north_to_lat, lat_to_north))
    top.set_label(LONGITUDE_AXIS)
    right.set_label(LATITUDE_AXIS)
    top.xaxis.set_major_formatter(FuncFormatter(lambda v, _: _degrees(v, "E", "W")))
    right.yaxis.set_major_formatter(FuncFormatter(lambda v, _: _degrees(v, "N", "S")))
    top.xaxis.set_major_locator(MaxNLocator(4))
    top.tick_params(labelsize="small")
    right.tick_params(labelsize="small")
    if labels:
        top.set_xlabel("longitude", fontsize="small")
        right.set_ylabel("latitude", fontsize="small")


def _degrees(value: float, positive: str, negative: str) -> str:
    return f"{abs(value):.2f}\N{DEGREE SIGN}{positive if value >= 0 else negative}"


def latlon_axes(ax: Axes) -> dict[str, Axes]:
    """The longitude and latitude axes :func:`add_latlon_axes` put on a map, by label."""
    return {str(child.get_label()): cast(Axes, child) for child in ax.child_axes
            if child.get_label() in (LONGITUDE_AXIS, LATITUDE_AXIS)}


def draw_land(ax: Axes, grid: MissionGrid) -> None:
    """Grey land cells on top of whatever is drawn."""
    if not grid.land.any():
        return
    land = np.ma.masked_where(~to_image(grid.land), np.ones((grid.ny, grid.nx)))
    ax.imshow(land, origin="lower", extent=extent_km(grid), cmap=ListedColormap([LAND_COLOUR]),
              vmin=0, vmax=1, interpolation="nearest", zorder=2)


def cell_outlines(
    grid: MissionGrid, ix: np.ndarray, iy: np.ndarray, *, colour: str, inset: float = 0.0,
    label: str | None = None,
) -> PatchCollection:
    """Outlines (km frame) of the given cells, shrunk by ``inset`` (a fraction of a cell)."""
    size_km = grid.cell_size_m / 1000.0
    east_m, north_m = grid.cell_east_north_m(np.asarray(ix), np.asarray(iy))
    side = size_km * (1.0 - 2.0 * inset)
    rects = [Rectangle((e / 1000.0 - side / 2, n / 1000.0 - side / 2), side, side)
             for e, n in zip(np.atleast_1d(east_m), np.atleast_1d(north_m), strict=True)]
    return PatchCollection(rects, facecolor="none", edgecolor=colour, linewidth=0.9, zorder=3,
                           label=label)


def temperature_norm(*fields: np.ndarray | None) -> Normalize:
    """One colour scale spanning every finite value of the given fields (min to max)."""
    lows, highs = [], []
    for f in fields:
        if f is None:
            continue
        a = np.asarray(f, float)
        a = a[np.isfinite(a)]
        if a.size:
            lows.append(a.min())
            highs.append(a.max())
    if not lows:
        return Normalize(0.0, 1.0)
    lo, hi = float(min(lows)), float(max(highs))
    if hi - lo < 1e-6:
        lo, hi = lo - 0.05, hi + 0.05
    return Normalize(lo, hi)
