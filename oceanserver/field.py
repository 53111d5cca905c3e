"""The ocean-field interface every reader implements, its sample type and its errors.

A field is an ocean-model file decoded into memory: variables ``temperature`` (degC),
``salinity``, ``u_east``/``v_north`` (m/s, towards east and north) and ``elevation`` (m), as far as
the file has them, interpolated at (lat, lon, depth, time) by :meth:`OceanField.sample`. Open one
with :func:`oceanserver.open_field`, which detects the file's layout.
"""

from __future__ import annotations

import pathlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

#: Reasons a point has no value.
LAND = "land"
OUTSIDE_DOMAIN = "outside domain"
BELOW_BOTTOM = "below bottom"


class FieldFormatError(ValueError):
    """The file is missing, corrupt or in no layout a reader understands."""


@dataclass
class FieldSample:
    """Values at a batch of points (flat arrays, one entry per broadcast point)."""

    values: dict[str, np.ndarray]
    status: np.ndarray
    time_clamped: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """Boolean mask of the points that have values."""
        return np.equal(self.status, None)  # type: ignore[call-overload]  # elementwise


@runtime_checkable
class OceanField(Protocol):
    """What the ocean server, the simulator and the pre-mission tools use of a field."""

    path: pathlib.Path
    time_posix_s: np.ndarray             # (nt,) strictly increasing
    layer_centres_m: np.ndarray          # (nz,) positive down, increasing
    bathymetry_m: np.ndarray             # (ny, nx), NaN on land
    variables: tuple[str, ...]
    units: dict[str, str]
    nx: int
    ny: int
    global_attributes: dict[str, str]

    def sample(self, variables: Sequence[str], lat_deg: Any, lon_deg: Any, depth_m: Any,
               time_posix_s: Any) -> FieldSample:
        """Interpolate ``variables`` at points (inputs broadcast, outputs flat)."""
        ...

    def centre_latlon_deg(self) -> tuple[float, float]:
        """Latitude and longitude of the centre of the data domain."""
        ...

    def node_latlon_deg(self) -> tuple[np.ndarray, np.ndarray]:
        """``(ny, nx)`` latitude and longitude of the model nodes."""
        ...

    def grid_index(self, lat_deg: Any, lon_deg: Any) -> tuple[np.ndarray, np.ndarray]:
        """Fractional 0-based node indices (along x, along y) of positions."""
        ...

    def grid_position_latlon_deg(self, fi: Any, fj: Any) -> tuple[np.ndarray, np.ndarray]:
        """Latitude and longitude of fractional node indices (inverse of ``grid_index``)."""
        ...

    def close(self) -> None:
        """Release the arrays."""
        ...

    def __enter__(self) -> OceanField: ...

    def __exit__(self, *exc: object) -> None: ...
