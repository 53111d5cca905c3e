"""An ocean field whose water is moved horizontally: the same values, kilometres away.

Forecasts place fronts, plumes and eddies kilometres from where they are. :class:`DisplacedField`
wraps any :class:`~oceanserver.field.OceanField` so that the water found at a position is what
the wrapped file holds ``east_m`` metres west and ``north_m`` metres south of it: the whole field
(land and bottom included) moved by ``(east_m, north_m)``. Used as the truth of a mission whose
forecast is the unmoved file, it is a forecast-error experiment with a known error; served by the
ocean server (``--displace-m``) it is the same water over TCP.

The move is a local one (a flat tangent plane at each position, sphere of radius 6 371 km), exact
to well under a metre for moves of a few kilometres.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from oceanserver.field import FieldSample, OceanField

EARTH_RADIUS_M = 6_371_000.0


class DisplacedField:
    """``field`` with its water moved ``east_m`` east and ``north_m`` north (metres)."""

    def __init__(self, field: OceanField, east_m: float, north_m: float) -> None:
        if not (math.isfinite(east_m) and math.isfinite(north_m)):
            raise ValueError(f"a displacement must be finite metres, got ({east_m}, {north_m})")
        self.wrapped = field
        self.east_m = float(east_m)
        self.north_m = float(north_m)

    # the water at (lat, lon) came from (lat, lon) moved back by the displacement
    def _source(self, lat_deg: Any, lon_deg: Any, sign: float = -1.0
                ) -> tuple[np.ndarray, np.ndarray]:
        lat = np.asarray(lat_deg, float)
        lon = np.asarray(lon_deg, float)
        dlat = np.degrees(sign * self.north_m / EARTH_RADIUS_M)
        coslat = np.maximum(np.cos(np.radians(lat)), 1e-9)
        dlon = np.degrees(sign * self.east_m / (EARTH_RADIUS_M * coslat))
        return lat + dlat, lon + dlon

    @property
    def path(self) -> pathlib.Path:
        return self.wrapped.path

    @property
    def time_posix_s(self) -> np.ndarray:
        return self.wrapped.time_posix_s

    @property
    def layer_centres_m(self) -> np.ndarray:
        return self.wrapped.layer_centres_m

    @property
    def bathymetry_m(self) -> np.ndarray:
        return self.wrapped.bathymetry_m

    @property
    def variables(self) -> tuple[str, ...]:
        return self.wrapped.variables

    @property
    def units(self) -> dict[str, str]:
        return self.wrapped.units

    @property
    def nx(self) -> int:
        return self.wrapped.nx

    @property
    def ny(self) -> int:
        return self.wrapped.ny

    @property
    def global_attributes(self) -> dict[str, str]:
        return self.wrapped.global_attributes

    def sample(self, variables: Sequence[str], lat_deg: Any, lon_deg: Any, depth_m: Any,
               time_posix_s: Any) -> FieldSample:
        """The wrapped field's values where the water at the given positions came from."""
        lat, lon = self._source(lat_deg, lon_deg)
        if np.ndim(lat) == 0:
            return self.wrapped.sample(variables, float(lat), float(lon), depth_m, time_posix_s)
        return self.wrapped.sample(variables, lat, lon, depth_m, time_posix_s)

    def centre_latlon_deg(self) -> tuple[float, float]:
        lat, lon = self._source(*self.wrapped.centre_latlon_deg(), sign=1.0)
        return float(lat), float(lon)

    def node_latlon_deg(self) -> tuple[np.ndarray, np.ndarray]:
        return self._source(*self.wrapped.node_latlon_deg(), sign=1.0)

    def grid_index(self, lat_deg: Any, lon_deg: Any) -> tuple[np.ndarray, np.ndarray]:
        return self.wrapped.grid_index(*self._source(lat_deg, lon_deg))

    def grid_position_latlon_deg(self, fi: Any, fj: Any) -> tuple[np.ndarray, np.ndarray]:
        return self._source(*self.wrapped.grid_position_latlon_deg(fi, fj), sign=1.0)

    def close(self) -> None:
        self.wrapped.close()

    def __enter__(self) -> DisplacedField:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"DisplacedField({self.wrapped!r}, east_m={self.east_m:g}, "
                f"north_m={self.north_m:g})")


def displaced(field: OceanField, east_m: float, north_m: float) -> OceanField:
    """``field`` moved by ``(east_m, north_m)``; the field itself when both are 0."""
    if east_m == 0 and north_m == 0:
        return field
    return DisplacedField(field, east_m, north_m)  # type: ignore[return-value]
