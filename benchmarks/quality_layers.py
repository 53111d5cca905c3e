"""Depth layers of a mission area, so that a volume scenario can be placed in any area.

The rule (:func:`area_layer_depths_m`): the layers run from the data file's shallowest level
down to its deepest level, at most :data:`MAX_LAYER_DEPTH_M`, under which :data:`SEA_SHARE`
(all) of the area's surface sea is still sea at every level (a yo-yo over the layers may be
flown from any sea cell, and a sample in a cell that is land at its layer has no place in the
map). Of the file's levels in that range, :data:`N_LAYERS` are taken spread evenly by index
(the levels of ocean models thicken with depth, so the layers do too); where the range holds
fewer levels, the widest gaps between them are split at their midpoints. Every layer is thus
a file level or lies between two adjacent ones: the truth there is the file's value or
interpolated between two levels only.

:class:`LayeredArea` places a scenario in an area (its ``prepare``) and then sets those layers:
``[grid] depths_m``, ``[grid] depth_m`` and every vehicle's ``depth_m`` (the shallowest layer).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from auvsampler.mission import ConfigError, MissionConfig, mission_from_dict, mission_grid
from oceanserver import OceanField, open_field

N_LAYERS = 6
"""Layers of an area's volume (the ``volume`` scenario's number)."""
MAX_LAYER_DEPTH_M = 50.0
"""The deepest layer an area gets (a few yo-yos of a LAUV per kilometre at 15 degrees pitch)."""
SEA_SHARE = 1.0
"""The share of the surface's sea cells that must be sea at the deepest layer."""


def _spread(levels: Sequence[float], n: int) -> list[float]:
    """``n`` of ``levels`` spread evenly by index (both ends kept), or ``levels`` with the
    widest gaps split at their midpoints until there are ``n``."""
    out = [float(v) for v in levels]
    if len(out) >= n:
        return [out[round(k * (len(out) - 1) / (n - 1))] for k in range(n)]
    while len(out) < n:
        gaps = np.diff(out)
        k = int(np.argmax(gaps))
        out.insert(k + 1, round((out[k] + out[k + 1]) / 2.0, 3))
    return out


def area_layer_depths_m(field: OceanField, mission: MissionConfig, n_layers: int = N_LAYERS,
                        max_depth_m: float = MAX_LAYER_DEPTH_M, sea_share: float = SEA_SHARE
                        ) -> tuple[float, ...]:
    """The layer depths (m, shallowest first) of ``mission``'s grid on ``field`` by the rule of
    the module docstring. Raises :class:`ConfigError` when the file has no depth axis or sea at
    its shallowest level only."""
    levels = [float(v) for v in np.asarray(field.layer_centres_m, float) if v <= max_depth_m]
    g = mission.grid
    if len(levels) < 2:
        raise ConfigError(f"{field.path} has {len(levels)} depth level(s) down to "
                          f"{max_depth_m:g} m: no volume of layers to map")
    grid = mission_grid(field, g.nx, g.ny, g.cell_size_m, g.centre_latlon_deg, levels[0],
                        depths_m=levels)
    surface = grid.layer_ocean[0]
    if not surface.any():
        raise ConfigError(f"no sea cell at {levels[0]:g} m in the grid at "
                          f"{grid.centre_lat_deg:.4f} N {grid.centre_lon_deg:.4f} E")
    share = (grid.layer_ocean & surface).sum(axis=(1, 2)) / surface.sum()
    bottom = 0
    while bottom + 1 < len(levels) and share[bottom + 1] >= sea_share:
        bottom += 1
    if bottom == 0:
        raise ConfigError(f"the grid at {grid.centre_lat_deg:.4f} N {grid.centre_lon_deg:.4f} E "
                          f"has sea under {sea_share:.0%} of its surface sea at {levels[0]:g} m "
                          "only: no volume of layers to map")
    return tuple(_spread(levels[:bottom + 1], n_layers))


def with_layers(mission: MissionConfig, depths_m: Sequence[float]) -> MissionConfig:
    """``mission`` mapping the layers ``depths_m``; the vehicles start at (and a one-depth
    lawnmower holds) the shallowest."""
    depths = [float(d) for d in depths_m]
    placed = mission.with_setting("grid.depths_m", depths)
    raw = copy.deepcopy(placed.raw)
    raw["grid"]["depth_m"] = depths[0]
    for entry in raw["vehicles"]:
        entry["depth_m"] = depths[0]
    return mission_from_dict(raw, source=placed.source, base_dir=placed.base_dir)


@dataclass(frozen=True)
class LayeredArea:
    """An area whose missions map ``depths_m``: ``place`` puts a scenario in the area, then
    :func:`with_layers` sets the layers."""

    name: str
    depths_m: tuple[float, ...]
    place: Callable[[MissionConfig], MissionConfig]

    def prepare(self, mission: MissionConfig) -> MissionConfig:
        return with_layers(self.place(mission), self.depths_m)


def layered_area(name: str, place: Callable[[MissionConfig], MissionConfig],
                 scenario: MissionConfig, field: OceanField | None = None) -> LayeredArea:
    """The area ``place`` lays missions in, with its layers by :func:`area_layer_depths_m` on
    ``scenario``'s grid there (``field``: the area's data file, already open)."""
    placed = place(scenario)
    if field is not None:
        return LayeredArea(name, area_layer_depths_m(field, placed), place)
    with open_field(placed.data_path()) as own:
        return LayeredArea(name, area_layer_depths_m(own, placed), place)
