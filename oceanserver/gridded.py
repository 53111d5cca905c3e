"""Fields on a horizontal model grid with depth layers and time steps, and their interpolation.

Readers (``oceanserver.sinmod``, ``oceanserver.cf_zlevel``) decode a file into :class:`GriddedField`
(packed arrays, layer centres, bathymetry, a grid locator); this module samples it.

Interpolation rules (see ``GriddedField.sample``):

* horizontal: bilinear on the model grid in projected coordinates (``interpolation = "linear"``,
  the default), or Keys' cubic convolution on the 4 x 4 nodes around the point
  (``"cubic"``, :mod:`oceanserver.stencils`) where all 16 are wet and have data, bilinear where
  they are not (next to land and the bottom). A point is inside the domain
  when it lies within the outer cells (up to half a cell beyond the outermost nodes, where the
  edge node's value holds); further out it is ``"outside domain"``. Land, bottom and domain
  are judged by the bilinear stencil with either interpolation.
* land: a node is land when its bathymetry is missing. When the land nodes carry half or more
  of the bilinear weight the point is ``"land"``; otherwise the weights are renormalised over the
  wet nodes, so a fill value never enters a result.
* bottom: ``"below bottom"`` when the depth exceeds the bathymetry interpolated (over the wet
  nodes) at the point, or when the nodes whose own bottom is at least that deep carry less than
  half the weight. Between a node's deepest layer centre and its bottom the deepest value holds.
* vertical: linear between layer centres; above the first centre the first layer's value.
  A negative depth (above the surface) is a ``ValueError``, like non-finite coordinates.
* time: linear between steps; outside the axis the nearest step is used and flagged in
  ``FieldSample.time_clamped``.
* a variable with its own mask (currents are often masked next to the coast) follows the same
  renormalisation over the nodes where it has data; where it has none, the point is ``"land"``.

Whenever ``status`` is not ``None`` every value of that point is NaN.
"""

from __future__ import annotations

import bisect
import math
import pathlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Self

import numpy as np

from oceanserver.field import BELOW_BOTTOM, LAND, OUTSIDE_DOMAIN, FieldSample
from oceanserver.stencils import check_interpolation, cubic_stencil

MOSTLY = 0.5  # share of the bilinear weight that must be wet / have data


@dataclass
class Variable:
    """One field variable: packed array (filled down below its deepest valid layer)."""

    name: str
    file_name: str
    raw: np.ndarray          # (nt, nz, ny, nx) or (nt, ny, nx), the file's dtype
    invalid: np.ndarray      # same shape, bool: fill / missing
    scale: float
    offset: float
    units: str
    valid_layers: np.ndarray | None = None   # (ny, nx) layers with data at the first step

    @property
    def has_depth(self) -> bool:
        return self.raw.ndim == 4


def fill_down(raw: np.ndarray, invalid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Copy each node's last valid layer into the invalid layers below it (axis 1 = depth)."""
    nz = raw.shape[1]
    k = np.arange(nz).reshape(1, nz, 1, 1)
    src = np.where(invalid, -1, k)
    np.maximum.accumulate(src, axis=1, out=src)
    have = src >= 0
    src = np.maximum(src, 0)
    return np.take_along_axis(raw, src, axis=1), ~have | np.take_along_axis(invalid, src, axis=1)


class GriddedField:
    """A decoded field in memory, sampled with :meth:`sample` (see the module docstring)."""

    interpolation: str = "linear"
    """Horizontal interpolation, ``"linear"`` or ``"cubic"`` (:meth:`set_interpolation`)."""

    def __init__(self, path: pathlib.Path, time_posix_s: np.ndarray, zc_m: np.ndarray,
                 bathymetry_m: np.ndarray, locator: Any, variables: dict[str, Variable]):
        self.path = path
        self.time_posix_s = time_posix_s
        self.layer_centres_m = zc_m
        self.bathymetry_m = bathymetry_m          # (ny, nx), NaN on land
        self._locator = locator
        self._vars = variables
        self.variables: tuple[str, ...] = tuple(variables)
        self.units: dict[str, str] = {k: v.units for k, v in variables.items()}
        self.ny, self.nx = bathymetry_m.shape
        self._sea = ~np.isnan(bathymetry_m) & (bathymetry_m > 0)
        self._sea_flat = self._sea.ravel()
        # an unknown bottom (inf: surface fields only) stays finite so zero weights stay zero
        self._bathy_flat = np.where(self._sea, np.minimum(bathymetry_m, 1e12), 0.0).ravel()
        self.global_attributes: dict[str, str] = {}
        self._times = [float(t) for t in time_posix_s]
        self._zc = [float(z) for z in zc_m]
        self._closed = False

    # -- public queries --------------------------------------------------------------------
    def centre_latlon_deg(self) -> tuple[float, float]:
        """Latitude and longitude of the centre of the data domain."""
        lat, lon = self._locator.latlon(np.array([(self.nx - 1) / 2.0]),
                                        np.array([(self.ny - 1) / 2.0]))
        return float(np.ravel(lat)[0]), float(np.ravel(lon)[0])

    def node_latlon_deg(self) -> tuple[np.ndarray, np.ndarray]:
        """``(ny, nx)`` latitude and longitude of the model nodes from the grid projection."""
        jj, ii = np.mgrid[0:self.ny, 0:self.nx]
        lat, lon = self._locator.latlon(ii.ravel().astype(float), jj.ravel().astype(float))
        return np.reshape(lat, (self.ny, self.nx)), np.reshape(lon, (self.ny, self.nx))

    def grid_index(self, lat_deg: Any, lon_deg: Any) -> tuple[np.ndarray, np.ndarray]:
        """Fractional 0-based node indices (along xc, along yc) of positions."""
        lat = np.asarray(lat_deg, float)
        lon = np.asarray(lon_deg, float)
        fi, fj = self._locator.index(lat.ravel(), lon.ravel())
        return np.reshape(fi, lat.shape), np.reshape(fj, lat.shape)

    def grid_position_latlon_deg(self, fi: Any, fj: Any) -> tuple[np.ndarray, np.ndarray]:
        """Latitude and longitude of fractional 0-based node indices (inverse of grid_index)."""
        fi_a = np.asarray(fi, float)
        fj_a = np.asarray(fj, float)
        fi_a, fj_a = np.broadcast_arrays(fi_a, fj_a)
        lat, lon = self._locator.latlon(fi_a.ravel(), fj_a.ravel())
        return np.reshape(lat, fi_a.shape), np.reshape(lon, fi_a.shape)

    def set_interpolation(self, kind: str) -> None:
        """Sample with the horizontal interpolation ``kind`` from now on (``"linear"`` or
        ``"cubic"``; ValueError otherwise)."""
        self.interpolation = check_interpolation(kind)

    def _check_variables(self, variables: Sequence[str]) -> list[str]:
        if isinstance(variables, str):
            variables = [variables]
        names = list(variables)
        unknown = [v for v in names if v not in self._vars]
        if unknown:
            raise KeyError(f"unknown variable(s) {', '.join(map(repr, unknown))}; "
                           f"known: {', '.join(self.variables)}")
        return names

    def sample(self, variables: Sequence[str], lat_deg: Any, lon_deg: Any, depth_m: Any,
               time_posix_s: Any) -> FieldSample:
        """Interpolate ``variables`` at points; inputs broadcast together, outputs are flat.

        Raises KeyError for unknown variables and ValueError for non-finite inputs, latitudes
        outside [-90, 90], longitudes outside [-360, 360] or negative depths.
        """
        if self._closed:
            raise ValueError(f"{self.path}: the field is closed")
        names = self._check_variables(variables)
        cubic = self.interpolation == "cubic"
        if (not cubic and hasattr(self._locator, "index_scalar") and np.ndim(lat_deg) == 0
                and np.ndim(lon_deg) == 0 and np.ndim(depth_m) == 0 and np.ndim(time_posix_s) == 0):
            return self._sample_point(names, float(lat_deg), float(lon_deg), float(depth_m),
                                      float(time_posix_s))
        lat, lon, depth, tim = (np.ravel(a).astype(float, copy=False) for a in
                                np.broadcast_arrays(*(np.asarray(x, float) for x in
                                                      (lat_deg, lon_deg, depth_m, time_posix_s))))
        self._validate(lat, lon, depth, tim)
        n = lat.size
        status = np.full(n, None, dtype=object)
        values = {v: np.full(n, np.nan) for v in names}

        # time
        nt = self.time_posix_s.size
        clamped = (tim < self.time_posix_s[0]) | (tim > self.time_posix_s[-1])
        if nt > 1:
            ft = np.interp(tim, self.time_posix_s, np.arange(nt, dtype=float))
            t0 = np.minimum(np.floor(ft).astype(np.intp), nt - 2)
            at = ft - t0
        else:
            t0 = np.zeros(n, np.intp)
            at = np.zeros(n)

        # horizontal
        fi, fj = self._locator.index(lat, lon)
        inside = ((fi >= -0.5) & (fi <= self.nx - 0.5) & (fj >= -0.5) & (fj <= self.ny - 0.5))
        inside &= np.isfinite(fi) & np.isfinite(fj)
        status[~inside] = OUTSIDE_DOMAIN
        idx = np.flatnonzero(inside)
        if idx.size == 0:
            return FieldSample(values, status, clamped)
        i0, ax = self._cell(fi[idx], self.nx)
        j0, ay = self._cell(fj[idx], self.ny)
        i1 = np.minimum(i0 + 1, self.nx - 1)
        j1 = np.minimum(j0 + 1, self.ny - 1)
        nodes = np.stack([j0 * self.nx + i0, j0 * self.nx + i1, j1 * self.nx + i0,
                          j1 * self.nx + i1])                                   # (4, m)
        w = np.stack([(1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay])
        d = depth[idx]

        sea = self._sea_flat[nodes]
        w_sea = np.sum(w * sea, axis=0)
        is_land = w_sea < MOSTLY
        bathy_n = self._bathy_flat[nodes]
        with np.errstate(invalid="ignore", divide="ignore"):
            bathy_pt = np.sum(w * sea * bathy_n, axis=0) / w_sea
        wet = sea & (bathy_n >= d)
        w_wet = w * wet
        below = ~is_land & ((d > bathy_pt) | (np.sum(w_wet, axis=0) < MOSTLY))

        # vertical
        zc = self.layer_centres_m
        nz = zc.size
        if nz > 1:
            k0 = np.clip(np.searchsorted(zc, d, side="right") - 1, 0, nz - 2)
            az = np.clip((d - zc[k0]) / (zc[k0 + 1] - zc[k0]), 0.0, 1.0)
        else:
            k0 = np.zeros(d.size, np.intp)
            az = np.zeros(d.size)
        k1 = np.minimum(k0 + 1, max(nz - 1, 0))

        no_data = np.zeros(idx.size, bool)
        ts, tw = t0[idx], at[idx]
        if cubic:
            c_nodes, c_w = cubic_stencil(i0, ax, j0, ay, self.nx, self.ny)
            c_sea = self._sea_flat[c_nodes]
            c_wet = c_sea & (self._bathy_flat[c_nodes] >= d)
        for name in names:
            var = self._vars[name]
            val, ok = self._node_values(var, nodes, ts, tw, k0, k1, az)
            wv = (w_wet if var.has_depth else w * sea) * ok
            wsum = np.sum(wv, axis=0)
            with np.errstate(invalid="ignore", divide="ignore"):
                res = np.sum(wv * np.where(ok, val, 0.0), axis=0) / wsum
            missing = wsum < MOSTLY
            if cubic:
                cval, cok = self._node_values(var, c_nodes, ts, tw, k0, k1, az)
                full = np.all((c_wet if var.has_depth else c_sea) & cok, axis=0) & ~missing
                res = np.where(full, np.sum(c_w * np.where(cok, cval, 0.0), axis=0), res)
            res[missing] = np.nan
            no_data |= missing
            values[name][idx] = res

        st = np.full(idx.size, None, dtype=object)
        st[no_data] = LAND
        st[below] = BELOW_BOTTOM
        st[is_land] = LAND
        status[idx] = st
        bad = np.flatnonzero(~np.equal(status, None))  # type: ignore[call-overload]
        for name in names:
            values[name][bad] = np.nan
        return FieldSample(values, status, clamped)

    def _sample_point(self, names: list[str], lat: float, lon: float, d: float,
                      t: float) -> FieldSample:
        """``sample`` of a single point in plain Python (same rules, ~20x less overhead)."""
        if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(d)
                and math.isfinite(t) and abs(lat) <= 90.0 and abs(lon) <= 360.0 and d >= 0.0):
            self._validate(*(np.array([v]) for v in (lat, lon, d, t)))  # raises with a message
        times = self._times
        nt = len(times)
        clamped = t < times[0] or t > times[-1]
        if nt == 1 or t <= times[0]:
            t0, at = 0, 0.0
        elif t >= times[-1]:
            t0, at = nt - 2, 1.0
        else:
            t0 = min(bisect.bisect_right(times, t) - 1, nt - 2)
            at = (t - times[t0]) / (times[t0 + 1] - times[t0])

        def done(status: str | None, vals: dict[str, float]) -> FieldSample:
            st = np.empty(1, dtype=object)
            st[0] = status
            return FieldSample({n: np.array([vals.get(n, math.nan)]) for n in names}, st,
                               np.array([clamped]))

        fi, fj = self._locator.index_scalar(lat, lon)
        nx, ny = self.nx, self.ny
        if not (-0.5 <= fi <= nx - 0.5 and -0.5 <= fj <= ny - 0.5):
            return done(OUTSIDE_DOMAIN, {})
        i0, ax = self._cell_scalar(fi, nx)
        j0, ay = self._cell_scalar(fj, ny)
        i1, j1 = min(i0 + 1, nx - 1), min(j0 + 1, ny - 1)
        nodes = (j0 * nx + i0, j0 * nx + i1, j1 * nx + i0, j1 * nx + i1)
        w = ((1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay)
        sea = [bool(self._sea_flat.item(nd)) for nd in nodes]
        bathy = [self._bathy_flat.item(nd) for nd in nodes]
        w_sea = sum(wk for wk, sk in zip(w, sea, strict=True) if sk)
        if w_sea < MOSTLY:
            return done(LAND, {})
        bathy_pt = sum(wk * bk for wk, sk, bk in zip(w, sea, bathy, strict=True) if sk) / w_sea
        wet = [sk and bk >= d for sk, bk in zip(sea, bathy, strict=True)]
        if d > bathy_pt or sum(wk for wk, ok in zip(w, wet, strict=True) if ok) < MOSTLY:
            return done(BELOW_BOTTOM, {})
        zc = self._zc
        nz = len(zc)
        if nz > 1:
            k0 = min(max(bisect.bisect_right(zc, d) - 1, 0), nz - 2)
            az = min(max((d - zc[k0]) / (zc[k0 + 1] - zc[k0]), 0.0), 1.0)
        else:
            k0, az = 0, 0.0
        k1 = min(k0 + 1, max(nz - 1, 0))
        nxy = nx * ny
        vals: dict[str, float] = {}
        for name in names:
            var = self._vars[name]
            raw = var.raw.reshape(-1)
            inv = var.invalid.reshape(-1)
            t1 = min(t0 + 1, var.raw.shape[0] - 1)
            if var.has_depth:
                vz = var.raw.shape[1]
                corners = [((tt * vz + kk) * nxy, wt * wz) for tt, wt in ((t0, 1.0 - at), (t1, at))
                           for kk, wz in ((k0, 1.0 - az), (k1, az))]
                use = wet
            else:
                corners = [(t0 * nxy, 1.0 - at), (t1 * nxy, at)]
                use = sea
            num = wsum = 0.0
            for nd, wk, uk in zip(nodes, w, use, strict=True):
                if not uk or wk == 0.0:
                    continue
                val = 0.0
                ok = True
                for base, wc in corners:
                    val += raw.item(base + nd) * wc
                    if wc != 0.0 and inv.item(base + nd):
                        ok = False
                if ok:
                    num += wk * (val * var.scale + var.offset)
                    wsum += wk
            if wsum < MOSTLY:
                return done(LAND, {})
            vals[name] = num / wsum
        return done(None, vals)

    @staticmethod
    def _cell_scalar(f: float, n: int) -> tuple[int, float]:
        if n == 1:
            return 0, 0.0
        fc = min(max(f, 0.0), n - 1.0)
        i0 = min(int(math.floor(fc)), n - 2)
        return i0, fc - i0

    @staticmethod
    def _validate(lat: np.ndarray, lon: np.ndarray, depth: np.ndarray, tim: np.ndarray) -> None:
        for label, arr in (("latitude", lat), ("longitude", lon), ("depth", depth),
                           ("time", tim)):
            bad = ~np.isfinite(arr)
            if bad.any():
                k = int(np.argmax(bad))
                raise ValueError(f"{label} of point {k} is not a finite number ({arr[k]})")
        bad = np.abs(lat) > 90.0
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"latitude of point {k} is {lat[k]}, outside [-90, 90]")
        bad = np.abs(lon) > 360.0
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"longitude of point {k} is {lon[k]}, outside [-360, 360]")
        bad = depth < 0.0
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"depth of point {k} is {depth[k]} m: depths are positive down")

    @staticmethod
    def _cell(f: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Lower node index and fraction of fractional indices clamped to the node range."""
        if n == 1:
            return np.zeros(f.size, np.intp), np.zeros(f.size)
        fc = np.clip(f, 0.0, n - 1.0)
        i0 = np.minimum(np.floor(fc).astype(np.intp), n - 2)
        return i0, fc - i0

    def _node_values(self, var: Variable, nodes: np.ndarray, t0: np.ndarray, at: np.ndarray,
                     k0: np.ndarray, k1: np.ndarray, az: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Values (k, m) at the stencil nodes interpolated in depth and time, and validity."""
        nt = var.raw.shape[0]
        t1 = np.minimum(t0 + 1, nt - 1)
        raw = var.raw.reshape(-1)
        inv = var.invalid.reshape(-1)
        nxy = self.nx * self.ny
        if var.has_depth:
            nz = var.raw.shape[1]
            corners = []
            for tt, wt in ((t0, 1.0 - at), (t1, at)):
                for kk, wk in ((k0, 1.0 - az), (k1, az)):
                    corners.append((((tt * nz + kk) * nxy)[None, :] + nodes, wt * wk))
        else:
            corners = [((t0 * nxy)[None, :] + nodes, 1.0 - at), ((t1 * nxy)[None, :] + nodes, at)]
        val = np.zeros(nodes.shape)
        ok = np.ones(nodes.shape, bool)
        for flat, weight in corners:
            val += raw[flat] * weight
            # a corner with zero weight does not spoil the value
            ok &= ~inv[flat] | (weight == 0.0)
        return val * var.scale + var.offset, ok

    # -- lifetime --------------------------------------------------------------------------
    def close(self) -> None:
        """Release the arrays (the file itself is closed once it has been read)."""
        self._closed = True
        self._vars = {}

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({str(self.path)!r}, {self.nx}x{self.ny} nodes, "
                f"{self.layer_centres_m.size} layers, {self.time_posix_s.size} steps, "
                f"variables={self.variables})")
