"""Constraints on where a vehicle may go: region assignment, peer exclusions, safety radius.

Fixed partitions (``halves_ns``, ``halves_ew``, ``quadrants``, ``strips_ns``, ``strips_ew``) split
the index ranges; their parts are numbered in index order (``ix`` grows westwards, ``iy``
northwards) and named where a name is natural:

- ``halves_ns``: 0 ``south`` (iy < ny // 2), 1 ``north``;
- ``halves_ew``: 0 ``east`` (ix < nx // 2), 1 ``west``;
- ``quadrants``: 0 ``south_east``, 1 ``north_east``, 2 ``south_west``, 3 ``north_west``;
- ``strips_ns``: one band per vehicle stacked from south to north (0 southernmost);
- ``strips_ew``: one band per vehicle side by side from east to west (0 easternmost).

``voronoi`` gives each vehicle the sea cells nearer to it than to any peer's last known position.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from auvsampler.grid import Cell, MissionGrid

PART_NAMES: dict[str, tuple[str, ...]] = {
    "halves_ns": ("south", "north"),
    "halves_ew": ("east", "west"),
    "quadrants": ("south_east", "north_east", "south_west", "north_west"),
}


def n_parts(partition: str, n_vehicles: int) -> int:
    """How many parts a fixed partition has (strips: one per vehicle)."""
    if partition in PART_NAMES:
        return len(PART_NAMES[partition])
    if partition in ("strips_ns", "strips_ew"):
        return max(1, n_vehicles)
    raise ValueError(f"{partition!r} is not a fixed partition")


def resolve_part(partition: str, part: str | int | None, vehicle_index: int,
                 n_vehicles: int) -> int:
    """Index of a vehicle's part: the configured name/index, else vehicle_index mod parts."""
    count = n_parts(partition, n_vehicles)
    if part is None:
        return vehicle_index % count
    if isinstance(part, str):
        names = PART_NAMES.get(partition, ())
        if part in names:
            return names.index(part)
        if part.isdigit():
            part = int(part)
        else:
            known = ", ".join(names) if names else f"0..{count - 1}"
            raise ValueError(f"planner.region_part must be one of {known} for partition "
                             f"{partition!r}, got {part!r}")
    if not 0 <= int(part) < count:
        raise ValueError(f"planner.region_part must be in 0..{count - 1} for partition "
                         f"{partition!r}, got {part}")
    return int(part)


def _bands(n: int, k: int) -> np.ndarray:
    """Band number (0..k-1) of each of n indices split into k nearly equal bands."""
    return np.minimum((np.arange(n) * k) // n, k - 1)


def partition_mask(grid: MissionGrid, partition: str, part: int, n_vehicles: int) -> np.ndarray:
    """Boolean (nx, ny) mask of one part of a fixed partition."""
    nx, ny = grid.shape
    ix, iy = np.indices((nx, ny))
    if partition == "halves_ns":
        labels = (iy >= ny // 2).astype(int)
    elif partition == "halves_ew":
        labels = (ix >= nx // 2).astype(int)
    elif partition == "quadrants":
        labels = 2 * (ix >= nx // 2) + (iy >= ny // 2)
    elif partition == "strips_ns":
        labels = _bands(ny, n_parts(partition, n_vehicles))[iy]
    elif partition == "strips_ew":
        labels = _bands(nx, n_parts(partition, n_vehicles))[ix]
    else:
        raise ValueError(f"{partition!r} is not a fixed partition")
    return labels == part


def quadrant_mask(grid: MissionGrid, cell: Cell) -> np.ndarray:
    """Mask of the quadrant (2 x 2 split at nx // 2, ny // 2) holding ``cell``."""
    part = 2 * int(cell[0] >= grid.nx // 2) + int(cell[1] >= grid.ny // 2)
    return partition_mask(grid, "quadrants", part, 1)


def _distances_m(coords_m: np.ndarray, point_m: tuple[float, float]) -> np.ndarray:
    return np.hypot(coords_m[:, 0] - point_m[0], coords_m[:, 1] - point_m[1])


def voronoi_mask(grid: MissionGrid, own_m: tuple[float, float],
                 peers_m: Iterable[tuple[float, float]]) -> np.ndarray:
    """Cells at least as near to ``own_m`` as to every peer position (ties belong to both)."""
    coords = grid.cell_coords_m()
    own = _distances_m(coords, own_m)
    mask = np.ones(own.shape, bool)
    for peer in peers_m:
        mask &= own <= _distances_m(coords, peer)
    return mask.reshape(grid.shape)


def peer_radius_mask(grid: MissionGrid, points_m: Iterable[tuple[float, float]],
                     radius_m: float) -> np.ndarray:
    """Cells whose centre lies within ``radius_m`` of any of the points."""
    coords = grid.cell_coords_m()
    mask = np.zeros(grid.n_cells, bool)
    for point in points_m:
        mask |= _distances_m(coords, point) <= radius_m
    return mask.reshape(grid.shape)


def safety_mask(grid: MissionGrid, start: Cell, peers_m: Iterable[tuple[float, float]],
                radius_m: float) -> tuple[np.ndarray, bool]:
    """Cells closer than ``radius_m`` to a peer's last known position, and whether relaxed.

    If the vehicle is itself already inside a peer's radius, only the cells nearer to that
    peer than the vehicle is are blocked, so it can move away or sideways. If that leaves the
    vehicle no free neighbour (cornered against land or the grid edge), only the cells within
    one cell size of the peers are blocked and the second value is True.
    """
    peers = [(float(p[0]), float(p[1])) for p in peers_m]
    if radius_m <= 0 or not peers:
        return np.zeros(grid.shape, bool), False
    coords = grid.cell_coords_m()
    start_m = coords[grid.flat_index(start)]
    mask = np.zeros(grid.n_cells, bool)
    near = np.zeros(grid.n_cells, bool)
    for point in peers:
        d = _distances_m(coords, point)
        d_start = float(np.hypot(start_m[0] - point[0], start_m[1] - point[1]))
        mask |= d < min(radius_m, d_start)
        near |= d < min(radius_m, d_start, grid.cell_size_m)
    mask = mask.reshape(grid.shape)
    free = [nb for nb in grid.neighbours(start) if not grid.land[nb] and not mask[nb]]
    if free:
        return mask, False
    return near.reshape(grid.shape), True
