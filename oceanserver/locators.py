"""Horizontal grid locators: (lat, lon) <-> fractional 0-based node indices (i along x, j along y).

Every locator has ``index(lat, lon)`` and ``latlon(fi, fj)`` on flat arrays; the polar-stereographic
one also has ``index_scalar`` for one point without numpy overhead.
"""

from __future__ import annotations

import math

import numpy as np


class PolarStereographic:
    """Spherical north-polar stereographic grid: (lat, lon) <-> fractional node indices."""

    def __init__(self, lon0_deg: float, lat_ts_deg: float, radius_m: float, res_m: float,
                 pole_xy: tuple[float, float], node_offset: tuple[float, float] = (1.5, 1.5)):
        self.lon0 = math.radians(lon0_deg)
        self.scale_m = radius_m * (1.0 + math.sin(math.radians(lat_ts_deg)))
        self.res_m = res_m
        self.pole_x, self.pole_y = pole_xy
        # SINMOD counts grid units from 1 with cell centres at half units, so the 0-based node k
        # sits at grid coordinate k + 1.5; refined from gridLats/gridLons when they are present.
        self.off_x, self.off_y = node_offset

    def grid_units(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, ...]:
        phi = np.radians(lat_deg)
        dlam = np.radians(lon_deg) - self.lon0
        rho = self.scale_m * np.tan(np.pi / 4.0 - phi / 2.0)
        return (rho * np.sin(dlam) / self.res_m + self.pole_x,
                -rho * np.cos(dlam) / self.res_m + self.pole_y)

    def index(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        gx, gy = self.grid_units(lat_deg, lon_deg)
        return gx - self.off_x, gy - self.off_y

    def index_scalar(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """``index`` for one point, without numpy overhead."""
        dlam = math.radians(lon_deg) - self.lon0
        rho = self.scale_m * math.tan(math.pi / 4.0 - math.radians(lat_deg) / 2.0)
        return (rho * math.sin(dlam) / self.res_m + self.pole_x - self.off_x,
                -rho * math.cos(dlam) / self.res_m + self.pole_y - self.off_y)

    def fit_offsets(self, lats: np.ndarray, lons: np.ndarray) -> tuple[float, float, float]:
        """Node offsets that best place the ``(ny, nx)`` table of node positions on this grid.

        Returns ``(off_x, off_y, err)``, ``err`` the largest misfit in cells.
        """
        gx, gy = self.grid_units(lats, lons)
        ny, nx = lats.shape
        jj, ii = np.mgrid[0:ny, 0:nx]
        off_x, off_y = float(np.median(gx - ii)), float(np.median(gy - jj))
        err = max(float(np.max(np.abs(gx - ii - off_x))), float(np.max(np.abs(gy - jj - off_y))))
        return off_x, off_y, err

    def latlon(self, fi: np.ndarray, fj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = (np.asarray(fi, float) + self.off_x - self.pole_x) * self.res_m
        y = (np.asarray(fj, float) + self.off_y - self.pole_y) * self.res_m
        rho = np.hypot(x, y)
        lat = np.degrees(np.pi / 2.0 - 2.0 * np.arctan(rho / self.scale_m))
        lon = np.degrees(self.lon0 + np.arctan2(x, -y))
        lon = (lon + 180.0) % 360.0 - 180.0
        return lat, lon


class TabulatedGrid:
    """Grid located from gridLats/gridLons alone: piecewise-linear inversion on a triangulation."""

    def __init__(self, lats: np.ndarray, lons: np.ndarray):
        from scipy.interpolate import LinearNDInterpolator

        self.lat0 = float(np.mean(lats))
        self.lon0 = float(np.mean(lons))
        ny, nx = lats.shape
        jj, ii = np.mgrid[0:ny, 0:nx]
        pts = np.column_stack(self._plane(lats.ravel(), lons.ravel()))
        self._to_index = LinearNDInterpolator(pts, np.column_stack([ii.ravel(), jj.ravel()]))
        self._lats = lats
        self._lons = lons

    def _plane(self, lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dlon = (np.asarray(lon, float) - self.lon0 + 180.0) % 360.0 - 180.0
        return (np.radians(dlon) * math.cos(math.radians(self.lat0)),
                np.radians(np.asarray(lat, float) - self.lat0))

    def index(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = self._to_index(np.column_stack(self._plane(lat_deg, lon_deg)))
        return out[:, 0], out[:, 1]

    def latlon(self, fi: np.ndarray, fj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from scipy.ndimage import map_coordinates

        coords = np.vstack([np.ravel(fj), np.ravel(fi)])
        return (map_coordinates(self._lats.astype(float), coords, order=1, mode="nearest"),
                map_coordinates(self._lons.astype(float), coords, order=1, mode="nearest"))


class AxesGrid:
    """Regular latitude/longitude grid given by 1-D axes (any spacing, increasing or not)."""

    def __init__(self, lats_deg: np.ndarray, lons_deg: np.ndarray):
        self._lat = np.asarray(lats_deg, float)
        self._lon = np.asarray(lons_deg, float)

    @staticmethod
    def _to_index(axis: np.ndarray, v: np.ndarray) -> np.ndarray:
        n = axis.size
        if n == 1:
            return np.where(np.isclose(v, axis[0]), 0.0, np.inf)
        idx = np.arange(n, dtype=float)
        a, k = (axis, idx) if axis[-1] > axis[0] else (axis[::-1], idx[::-1])
        out = np.interp(v, a, k)
        lo = v < a[0]        # linear beyond the ends (half a cell out is still inside)
        hi = v > a[-1]
        out[lo] = k[0] + (v[lo] - a[0]) * (k[1] - k[0]) / (a[1] - a[0])
        out[hi] = k[-1] + (v[hi] - a[-1]) * (k[-1] - k[-2]) / (a[-1] - a[-2])
        return out

    @staticmethod
    def _from_index(axis: np.ndarray, f: np.ndarray) -> np.ndarray:
        n = axis.size
        if n == 1:
            return np.full(np.shape(f), axis[0])
        out = np.interp(f, np.arange(n, dtype=float), axis)
        lo, hi = f < 0, f > n - 1
        out[lo] = axis[0] + f[lo] * (axis[1] - axis[0])
        out[hi] = axis[-1] + (f[hi] - (n - 1)) * (axis[-1] - axis[-2])
        return out

    def index(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lon = np.asarray(lon_deg, float)
        # bring the longitudes into the axis's own convention (0..360 or -180..180)
        lon = self._lon[0] + (lon - self._lon[0] + 180.0) % 360.0 - 180.0
        return (self._to_index(self._lon, np.atleast_1d(lon)),
                self._to_index(self._lat, np.atleast_1d(np.asarray(lat_deg, float))))

    def latlon(self, fi: np.ndarray, fj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lat = self._from_index(self._lat, np.atleast_1d(np.asarray(fj, float)))
        lon = self._from_index(self._lon, np.atleast_1d(np.asarray(fi, float)))
        return lat, (lon + 180.0) % 360.0 - 180.0
