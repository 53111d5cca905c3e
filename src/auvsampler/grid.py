"""The mission grid: square cells in a local east/north frame, cell indices <-> WGS84.

Cell indices follow the thesis's convention: a cell is ``(ix, iy)`` where ``ix`` counts cells
westwards from the grid's east edge and ``iy`` counts cells northwards from its south edge, so
cell ``(0, 0)`` is the south-east corner and ``(0, ny - 1)`` the north-east corner. Every
per-cell array in the package has shape ``(nx, ny)`` and is indexed ``[ix, iy]``; the flat index
of a cell is ``ix * ny + iy`` (``numpy.ravel_multi_index`` on that shape).

Positions are converted with a local tangent plane at the grid's centre using the WGS84 radii of
curvature there; over a mission area of tens of kilometres its error is far below a cell.

A grid maps one or more depth layers (``depths_m``, shallowest first); a cell observed at one
depth is ``(ix, iy)`` with a layer index into ``depths_m``. A mission of one depth is the
one-layer grid, layer 0. Each layer has its land mask (``layer_land``, shape
``(n_layers, nx, ny)``: below the bottom is land too); ``land`` is the first layer's, the mask of
every 2-D map. Per-layer arrays of a volume have shape ``(n_layers, nx, ny)`` (``volume_shape``),
so ``volume[k]`` is layer ``k``'s map.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

Cell = tuple[int, int]

MAX_SIDE_CELLS = 1000
"""Most cells along one side of a mission grid (a million cells in all)."""

DEFAULT_DEPTH_M = 0.5
"""The depth of a grid built without one (the mission configuration's default depth)."""

WGS84_A_M = 6_378_137.0
WGS84_E2 = 6.694_379_990_14e-3

_DIAGONAL_STEPS: tuple[Cell, ...] = (
    (1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1),
)


def _radii_of_curvature_m(lat_deg: float) -> tuple[float, float]:
    """Meridional and prime-vertical radii of the WGS84 ellipsoid at a latitude."""
    s = math.sin(math.radians(lat_deg))
    w = math.sqrt(1.0 - WGS84_E2 * s * s)
    meridional = WGS84_A_M * (1.0 - WGS84_E2) / w**3
    prime_vertical = WGS84_A_M / w
    return meridional, prime_vertical


@functools.lru_cache(maxsize=64)
def _plane(centre_lat_deg: float) -> tuple[float, float, float]:
    """The radii of curvature and the cosine of a grid centre's latitude (its local plane)."""
    r_n, r_e = _radii_of_curvature_m(centre_lat_deg)
    return r_n, r_e, math.cos(math.radians(centre_lat_deg))


_SCALARS = (float, int, np.float64)
"""Types of one coordinate, converted without numpy arrays (bit for bit as with them)."""
_DEG_TO_RAD = math.pi / 180.0
"""numpy's ``radians`` factor (and ``math.radians``'s)."""
_RAD_TO_DEG = 180.0 / math.pi
"""numpy's ``degrees`` factor."""


def _checked_depths(depths_m: Any) -> tuple[float, ...]:
    depths = tuple(float(d) for d in depths_m)
    if not depths:
        raise ValueError("a grid needs at least one depth layer")
    if not all(math.isfinite(d) and d >= 0 for d in depths):
        raise ValueError(f"layer depths {list(depths)} must be finite depths in metres >= 0")
    if any(b <= a for a, b in zip(depths, depths[1:], strict=False)):
        raise ValueError(f"layer depths {list(depths)} must increase strictly")
    return depths


@dataclass(frozen=True, eq=False)
class MissionGrid:
    """A rectangle of ``nx`` x ``ny`` square cells centred on (centre_lat_deg, centre_lon_deg),
    mapped at the depths ``depths_m`` (metres, positive down, shallowest first)."""

    centre_lat_deg: float
    centre_lon_deg: float
    nx: int
    ny: int
    cell_size_m: float
    land: np.ndarray = field(default=None)  # type: ignore[arg-type]  # set by __post_init__
    depths_m: tuple[float, ...] = (DEFAULT_DEPTH_M,)
    layer_land: np.ndarray = field(default=None)  # type: ignore[arg-type]  # (as land)

    def __post_init__(self) -> None:
        if self.nx < 1 or self.ny < 1:
            raise ValueError(f"grid needs at least one cell, got nx={self.nx}, ny={self.ny}")
        if not self.cell_size_m > 0:
            raise ValueError(f"cell_size_m must be positive, got {self.cell_size_m}")
        if not -90.0 < self.centre_lat_deg < 90.0:
            raise ValueError(f"centre latitude {self.centre_lat_deg} is not a latitude")
        land_given = self.land is not None
        land = np.zeros(self.shape, bool) if self.land is None else np.asarray(self.land, bool)
        if land.shape != self.shape:
            raise ValueError(f"land mask has shape {land.shape}, grid is {self.shape}")
        land = land.copy()
        land.setflags(write=False)
        object.__setattr__(self, "land", land)
        depths = _checked_depths(self.depths_m)
        object.__setattr__(self, "depths_m", depths)
        if self.layer_land is None:
            layers = np.broadcast_to(land, (len(depths), *self.shape)).copy()
        else:
            layers = np.array(self.layer_land, bool)
            if layers.shape != (len(depths), *self.shape):
                raise ValueError(f"layer land masks have shape {layers.shape}, the grid's volume "
                                 f"is {(len(depths), *self.shape)} (layers, nx, ny)")
            if not land_given:
                land = layers[0].copy()
                land.setflags(write=False)
                object.__setattr__(self, "land", land)
            elif not np.array_equal(layers[0], land):
                raise ValueError("the first layer's land mask differs from the grid's land mask")
        layers.setflags(write=False)
        object.__setattr__(self, "layer_land", layers)

    # -- shape ------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """Shape ``(nx, ny)`` of every per-cell array."""
        return (self.nx, self.ny)

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny

    @property
    def ocean(self) -> np.ndarray:
        """Boolean ``(nx, ny)`` mask of the cells that are sea (part of the model)."""
        return ~self.land

    @property
    def ocean_flat_indices(self) -> np.ndarray:
        """Flat indices of the sea cells, ascending."""
        return np.flatnonzero(~self.land.ravel())

    def with_land(self, land: np.ndarray | None = None,
                  layer_land: np.ndarray | None = None) -> MissionGrid:
        """The same grid with another land mask: ``land`` for every layer alike, or
        ``layer_land`` ``(n_layers, nx, ny)``, one per layer."""
        if layer_land is not None:
            layer_land = np.asarray(layer_land, bool)
            land = layer_land[0] if land is None else land
        return MissionGrid(
            self.centre_lat_deg, self.centre_lon_deg, self.nx, self.ny, self.cell_size_m,
            land,  # type: ignore[arg-type]  # None: __post_init__ derives it
            self.depths_m,
            layer_land,  # type: ignore[arg-type]
        )

    @property
    def volume_shape(self) -> tuple[int, int, int]:
        """Shape ``(n_layers, nx, ny)`` of every per-layer array of a volume."""
        return (len(self.depths_m), self.nx, self.ny)

    @property
    def layer_ocean(self) -> np.ndarray:
        """Boolean ``(n_layers, nx, ny)`` mask of the sea cells of every layer."""
        return ~self.layer_land

    def is_ocean_at(self, cell: Cell, layer: int) -> bool:
        """Whether ``cell`` is sea at depth layer ``layer`` (False off the grid)."""
        return (self.contains(cell) and 0 <= int(layer) < self.n_layers
                and not bool(self.layer_land[int(layer)][cell]))

    # -- depth layers -------------------------------------------------------------------------
    @property
    def n_layers(self) -> int:
        return len(self.depths_m)

    def layer_of_depth(self, depth_m: float) -> int:
        """The layer nearest a depth (the shallower one at a tie).

        With one layer every depth maps to it (a vehicle may hold its own depth while the map
        is at the grid's). With several, a depth between two layers is always within half their
        spacing of one; a depth above the first layer or below the last by more than half the
        spacing next to it is refused.
        """
        d = float(depth_m)
        if not math.isfinite(d):
            raise ValueError(f"depth {depth_m!r} m is not a finite depth")
        depths = self.depths_m
        if len(depths) == 1:
            return 0
        top_m = depths[0] - (depths[1] - depths[0]) / 2.0
        bottom_m = depths[-1] + (depths[-1] - depths[-2]) / 2.0
        if not top_m <= d <= bottom_m:
            raise ValueError(f"depth {d:g} m lies on no layer of the grid (layer depths "
                             f"{', '.join(f'{x:g}' for x in depths)} m)")
        return min(range(len(depths)), key=lambda j: abs(depths[j] - d))

    def layers_of_depths(self, depths_m: Any) -> np.ndarray:
        """:meth:`layer_of_depth` of each of an array of depths (the same layers), -1 where it
        refuses the depth (not finite, or on no layer)."""
        d = np.asarray(depths_m, dtype=float)
        depths = self.depths_m
        finite = np.isfinite(d)
        if len(depths) == 1:
            return np.where(finite, 0, -1)
        top_m = depths[0] - (depths[1] - depths[0]) / 2.0
        bottom_m = depths[-1] + (depths[-1] - depths[-2]) / 2.0
        z = np.asarray(depths, dtype=float)
        # the first of equally near layers, as min() takes it: the shallower at a tie
        nearest = np.abs(z[None, :] - d.reshape(-1, 1)).argmin(axis=1).reshape(d.shape)
        with np.errstate(invalid="ignore"):
            on_a_layer = finite & (top_m <= d) & (d <= bottom_m)
        return np.where(on_a_layer, nearest, -1)

    def check_layers(self, layers: Any) -> None:
        """Raise ValueError unless every layer index given is one of this grid's layers."""
        if type(layers) is int and 0 <= layers < self.n_layers:
            return
        arr = np.asarray(layers)
        if arr.size == 0:
            return
        if not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"depth layers must be integers, got {arr.dtype} {arr.ravel()[:3]}")
        bad = arr[(arr < 0) | (arr >= self.n_layers)]
        if bad.size:
            raise ValueError(f"depth layer {int(bad.ravel()[0])} is not a layer of the grid: it "
                             f"has {self.n_layers} (layer depths "
                             f"{', '.join(f'{x:g}' for x in self.depths_m)} m)")

    def contains(self, cell: Cell) -> bool:
        ix, iy = cell
        return 0 <= ix < self.nx and 0 <= iy < self.ny

    def is_ocean(self, cell: Cell) -> bool:
        return self.contains(cell) and not bool(self.land[cell])

    def flat_index(self, cell: Cell) -> int:
        return int(cell[0]) * self.ny + int(cell[1])

    def cell_of_flat(self, index: int) -> Cell:
        return (int(index) // self.ny, int(index) % self.ny)

    def cells(self) -> Iterator[Cell]:
        """Every cell, in flat-index order."""
        for ix in range(self.nx):
            for iy in range(self.ny):
                yield (ix, iy)

    def neighbours(self, cell: Cell, diagonal: bool = True) -> list[Cell]:
        """Cells adjacent to ``cell`` inside the grid (land included)."""
        steps = _DIAGONAL_STEPS if diagonal else _DIAGONAL_STEPS[:4]
        out = []
        for dx, dy in steps:
            nb = (cell[0] + dx, cell[1] + dy)
            if self.contains(nb):
                out.append(nb)
        return out

    # -- local metric frame (origin at the grid centre, east and north in metres) -------------
    def cell_east_north_m(self, ix: Any, iy: Any) -> tuple[np.ndarray, np.ndarray]:
        """East and north of cell centres relative to the grid centre, in metres."""
        ix = np.asarray(ix, float)
        iy = np.asarray(iy, float)
        east_m = (self.nx / 2.0 - ix - 0.5) * self.cell_size_m
        north_m = (iy + 0.5 - self.ny / 2.0) * self.cell_size_m
        return east_m, north_m

    def cell_coords_m(self) -> np.ndarray:
        """``(n_cells, 2)`` array of (east_m, north_m) of every cell centre in flat order."""
        ix, iy = np.indices(self.shape)
        east_m, north_m = self.cell_east_north_m(ix.ravel(), iy.ravel())
        return np.column_stack([east_m, north_m])

    def cell_position(self, east_m: Any, north_m: Any) -> tuple[np.ndarray, np.ndarray]:
        """Local positions in cell units: cell ``(ix, iy)`` spans ``[ix, ix + 1) x [iy, iy +
        1)``, its centre at ``(ix + 0.5, iy + 0.5)``."""
        fx = self.nx / 2.0 - np.asarray(east_m, float) / self.cell_size_m
        fy = np.asarray(north_m, float) / self.cell_size_m + self.ny / 2.0
        return fx, fy

    def cell_of_east_north(self, east_m: Any, north_m: Any) -> tuple[Any, Any]:
        """Integer cell indices containing local positions (may fall outside the grid): numpy
        integers of one position, arrays of arrays."""
        if type(east_m) in _SCALARS and type(north_m) in _SCALARS:
            fx = self.nx / 2.0 - float(east_m) / self.cell_size_m
            fy = float(north_m) / self.cell_size_m + self.ny / 2.0
            if abs(fx) < 1e15 and abs(fy) < 1e15:  # not NaN, nor beyond int64 (as numpy)
                return np.int64(math.floor(fx)), np.int64(math.floor(fy))
        cell_x, cell_y = self.cell_position(east_m, north_m)
        return np.floor(cell_x).astype(int), np.floor(cell_y).astype(int)

    # -- WGS84 -----------------------------------------------------------------------------
    def latlon_to_east_north_m(self, lat_deg: Any, lon_deg: Any) -> tuple[Any, Any]:
        """Local east/north in metres of WGS84 positions (numpy floats of one position, arrays of
        arrays)."""
        r_n, r_e, coslat = _plane(self.centre_lat_deg)
        if type(lat_deg) in _SCALARS and type(lon_deg) in _SCALARS:
            # one position (a fix, a state): the same operations in the same order on floats
            dlat_s = (float(lat_deg) - self.centre_lat_deg) * _DEG_TO_RAD
            dlon_s = ((float(lon_deg) - self.centre_lon_deg + 180.0) % 360.0 - 180.0) * \
                _DEG_TO_RAD
            return np.float64(dlon_s * r_e * coslat), np.float64(dlat_s * r_n)
        dlat = np.radians(np.asarray(lat_deg, float) - self.centre_lat_deg)
        dlon_deg = (np.asarray(lon_deg, float) - self.centre_lon_deg + 180.0) % 360.0 - 180.0
        dlon = np.radians(dlon_deg)
        return dlon * r_e * coslat, dlat * r_n

    def east_north_m_to_latlon(self, east_m: Any, north_m: Any) -> tuple[Any, Any]:
        """WGS84 latitude and longitude in degrees of local east/north positions (numpy floats of
        one position, arrays of arrays)."""
        r_n, r_e, coslat = _plane(self.centre_lat_deg)
        if type(east_m) in _SCALARS and type(north_m) in _SCALARS:
            return (np.float64(self.centre_lat_deg + float(north_m) / r_n * _RAD_TO_DEG),
                    np.float64(self.centre_lon_deg
                               + float(east_m) / (r_e * coslat) * _RAD_TO_DEG))
        lat = self.centre_lat_deg + np.degrees(np.asarray(north_m, float) / r_n)
        lon = self.centre_lon_deg + np.degrees(np.asarray(east_m, float) / (r_e * coslat))
        return lat, lon

    def cell_centre_latlon(self, cell: Cell) -> tuple[float, float]:
        """WGS84 (lat_deg, lon_deg) of one cell centre."""
        lat, lon = self.east_north_m_to_latlon(*self.cell_east_north_m(cell[0], cell[1]))
        return float(lat), float(lon)

    def cell_centres_latlon(self) -> tuple[np.ndarray, np.ndarray]:
        """``(nx, ny)`` arrays of the latitude and longitude of every cell centre."""
        ix, iy = np.indices(self.shape)
        return self.east_north_m_to_latlon(*self.cell_east_north_m(ix, iy))

    def cell_of_latlon(self, lat_deg: float, lon_deg: float) -> Cell | None:
        """The cell holding a WGS84 position, or None when it lies outside the grid."""
        ix, iy = self.cell_of_east_north(*self.latlon_to_east_north_m(lat_deg, lon_deg))
        cell = (int(ix), int(iy))
        return cell if self.contains(cell) else None

    # -- serialisation ---------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description (land mask as a list of land cells)."""
        return {
            "centre_lat_deg": self.centre_lat_deg,
            "centre_lon_deg": self.centre_lon_deg,
            "nx": self.nx,
            "ny": self.ny,
            "cell_size_m": self.cell_size_m,
            "depths_m": list(self.depths_m),
            "cell_convention": "cell (ix, iy): ix counts west from the east edge, iy north from "
            "the south edge; (0, 0) is the south-east corner",
            "land_cells": [list(map(int, c)) for c in np.argwhere(self.land)],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], depth_m: float = DEFAULT_DEPTH_M) -> MissionGrid:
        """The grid of :meth:`to_dict`; one written without ``depths_m`` maps one layer at
        ``depth_m``."""
        nx, ny = int(data["nx"]), int(data["ny"])
        land = np.zeros((nx, ny), bool)
        for ix, iy in data.get("land_cells", []):
            land[ix, iy] = True
        return cls(
            float(data["centre_lat_deg"]),
            float(data["centre_lon_deg"]),
            nx,
            ny,
            float(data["cell_size_m"]),
            land,
            tuple(data.get("depths_m", (depth_m,))),
        )
