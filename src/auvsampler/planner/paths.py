"""Moves between cells, reachability and shortest paths on the mission grid.

A vehicle moves to any of its eight neighbours. Two kinds of obstacle:

- *hard* (land, cells inside a peer's safety radius): never entered, and a diagonal move may not
  cut the corner of one (both cells beside the diagonal must be free of hard obstacles);
- *soft* (cells already visited, when they are treated as obstacles, as in the seed): never
  entered, but a diagonal move may slip between two of them, as the thesis's A* allowed.

The grid edge bounds every move. :meth:`MoveGraph.search` runs one Dijkstra from the vehicle's
cell (scipy.sparse.csgraph) and gives the path length in metres to every cell, so reachability
and distances come from one search. :func:`astar_path` is the thesis's A* (the ``pathfinding``
package) under the same move rules; both return shortest paths.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np
from pathfinding.core.diagonal_movement import DiagonalMovement
from pathfinding.core.grid import Grid
from pathfinding.core.node import GridNode
from pathfinding.finder.a_star import AStarFinder
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from auvsampler.grid import Cell, MissionGrid

_STEPS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))


@dataclass(frozen=True)
class Reach:
    """Result of one search from ``start``: distance in metres (inf if unreachable)."""

    start: Cell
    dist_m: np.ndarray
    predecessors: np.ndarray
    ny: int

    def reachable(self) -> np.ndarray:
        return np.isfinite(self.dist_m)

    def path_to(self, target: Cell) -> list[Cell]:
        """Cells from start (exclusive) to ``target`` (inclusive); [] if unreachable or start."""
        if not np.isfinite(self.dist_m[target]) or tuple(target) == tuple(self.start):
            return []
        flat = self.predecessors.reshape(-1)
        node = int(target[0]) * self.ny + int(target[1])
        start = int(self.start[0]) * self.ny + int(self.start[1])
        out = []
        while node != start:
            if node < 0:
                return []
            out.append((node // self.ny, node % self.ny))
            node = int(flat[node])
        out.reverse()
        return out


class MoveGraph:
    """The eight-neighbour move graph of a grid (edges built once, masked per search).

    :meth:`of` gives the planners of one grid one graph (it is never changed): a fleet's
    planners on a 200 x 200 grid would otherwise hold 13 MB of edges each."""

    _of_grid: weakref.WeakKeyDictionary[MissionGrid, MoveGraph] = weakref.WeakKeyDictionary()

    @classmethod
    def of(cls, grid: MissionGrid) -> MoveGraph:
        """The move graph of ``grid``, made on first use and shared while the grid lives."""
        graph = cls._of_grid.get(grid)
        if graph is None:
            graph = cls._of_grid[grid] = cls(grid)
        return graph

    def __init__(self, grid: MissionGrid) -> None:
        self._grid = weakref.ref(grid)  # not kept alive by its graph: the cache is keyed by it
        nx, ny = grid.shape
        ix, iy = np.indices((nx, ny))
        src, dst, side_a, side_b, length = [], [], [], [], []
        for dx, dy in _STEPS:
            jx, jy = ix + dx, iy + dy
            inside = (jx >= 0) & (jx < nx) & (jy >= 0) & (jy < ny)
            a = (ix * ny + iy)[inside]
            b = (jx * ny + jy)[inside]
            src.append(a)
            dst.append(b)
            if dx and dy:
                # the two cells beside a diagonal step: (ix+dx, iy) and (ix, iy+dy)
                side_a.append(((ix + dx) * ny + iy)[inside])
                side_b.append((ix * ny + (iy + dy))[inside])
                length.append(np.full(a.size, math.sqrt(2.0) * grid.cell_size_m))
            else:
                side_a.append(np.full(a.size, -1))
                side_b.append(np.full(a.size, -1))
                length.append(np.full(a.size, float(grid.cell_size_m)))
        # edges sorted by (source, destination), so a masked subset is already in CSR order
        src_all, dst_all = np.concatenate(src), np.concatenate(dst)
        order = np.lexsort((dst_all, src_all))
        self._src = src_all[order]
        self._dst = dst_all[order]
        self._side_a = np.concatenate(side_a)[order]
        self._side_b = np.concatenate(side_b)[order]
        self._diagonal = self._side_a >= 0
        self._length_m = np.concatenate(length)[order]

    @property
    def grid(self) -> MissionGrid:
        grid = self._grid()
        assert grid is not None, "a move graph outlived its grid"
        return grid

    def allowed_edges(self, hard: np.ndarray, soft: np.ndarray, start: Cell) -> np.ndarray:
        """Mask of the edges a vehicle may use (``start`` itself is always free)."""
        hard_f = np.asarray(hard, bool).reshape(-1).copy()
        blocked = hard_f | np.asarray(soft, bool).reshape(-1)
        s = self.grid.flat_index(start)
        hard_f[s] = False
        blocked[s] = False
        ok = ~blocked[self._src] & ~blocked[self._dst]
        diag = self._diagonal
        ok[diag] &= ~hard_f[self._side_a[diag]] & ~hard_f[self._side_b[diag]]
        return ok

    def search(
        self,
        start: Cell,
        hard: np.ndarray,
        soft: np.ndarray,
        limit_m: float | None = None,
    ) -> Reach:
        """Shortest path lengths (m) from ``start`` to every cell under the move rules."""
        ok = self.allowed_edges(hard, soft, start)
        n = self.grid.n_cells
        indptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(self._src[ok], minlength=n), out=indptr[1:])
        graph = csr_matrix((self._length_m[ok], self._dst[ok], indptr), shape=(n, n))
        s = self.grid.flat_index(start)
        limit = np.inf if limit_m is None else float(limit_m) + 1e-6
        dist, pred = dijkstra(graph, directed=True, indices=s, return_predecessors=True,
                              limit=limit)
        shape = self.grid.shape
        return Reach((start[0], start[1]), dist.reshape(shape), pred.reshape(shape), self.grid.ny)


#: The eight moves in the order ``pathfinding`` lists a node's neighbours (x, y offsets): the
#: order breaks ties between equally short paths, so it is kept.
_LIBRARY_ORDER = ((0, -1), (1, 0), (0, 1), (-1, 0), (-1, -1), (1, -1), (1, 1), (-1, 1))


class _SeaGrid(Grid):  # type: ignore[misc]  # pathfinding has no type information
    """A ``pathfinding`` grid whose diagonal moves never cut the corner of a hard obstacle.

    Each node's eight neighbours inside the grid are listed once, in the library's order, so
    a search only filters them. A search changes only the nodes it opens (the start and
    neighbours it is given), so the reset before the next search resets those, not every node
    of the grid."""

    def __init__(self, walkable: np.ndarray, hard: np.ndarray) -> None:
        # pathfinding indexes matrix[y][x] and node(x, y): rows are ix, columns are iy,
        # so a node's y is the cell's ix and its x the cell's iy.
        super().__init__(matrix=walkable.astype(np.int8).tolist())
        for row in self.nodes:
            for node in row:
                node.weight = 1.0  # unit cost everywhere (blocked nodes were built with 0)
        self._min_weight = 1.0
        self.walkable_mask = walkable.copy()
        self.hard = hard.copy()
        self._hard_rows: list[list[bool]] = self.hard.tolist()
        self._around = [[self._inside_neighbours(x, y) for x in range(self.width)]
                        for y in range(self.height)]
        self._reached: list[GridNode] = []

    def _inside_neighbours(self, x: int, y: int) -> list[tuple[GridNode, bool]]:
        """The node's neighbours inside the grid, each with whether the move is diagonal."""
        return [(self.nodes[y + dy][x + dx], bool(dx and dy)) for dx, dy in _LIBRARY_ORDER
                if self.inside(x + dx, y + dy)]

    def cleanup(self) -> None:
        for node in self._reached:
            if node.opened:  # a node the search left as it was is clean (or listed twice)
                node.cleanup()
        self._reached = []

    def update(self, walkable: np.ndarray, hard: np.ndarray) -> None:
        """Change walkability in place (only the cells that differ are touched)."""
        for ix, iy in zip(*np.nonzero(walkable != self.walkable_mask), strict=True):
            self.nodes[ix][iy].walkable = bool(walkable[ix, iy])
        self.walkable_mask = walkable.copy()
        self.hard = hard.copy()
        self._hard_rows = self.hard.tolist()

    def neighbors(self, node: GridNode, diagonal_movement: int = DiagonalMovement.always,
                  include_non_walkables: bool = False) -> list[GridNode]:
        if include_non_walkables:  # not asked for by A*; the library's own listing
            return super().neighbors(node, DiagonalMovement.always, True)
        hard = self._hard_rows
        x, y = node.x, node.y
        keep = [nb for nb, diagonal in self._around[y][x] if nb.walkable
                and not (diagonal and (hard[nb.y][x] or hard[y][nb.x]))]
        self._reached.append(node)
        self._reached.extend(keep)
        return keep


class AStar:
    """The thesis's A* (``pathfinding`` package) under the move rules above.

    The node grid is built once and its walkability updated per search, so repeated searches
    on one mission grid cost only the search itself.
    """

    def __init__(self) -> None:
        self._grid: _SeaGrid | None = None
        self._finder = AStarFinder(diagonal_movement=DiagonalMovement.always)

    def path(self, start: Cell, target: Cell, hard: np.ndarray, soft: np.ndarray) -> list[Cell]:
        """Cells from start (exclusive) to target (inclusive); [] if none."""
        hard = np.asarray(hard, bool).copy()
        hard[start] = False
        walkable = ~(hard | np.asarray(soft, bool))
        walkable[start] = True
        if not walkable[target] or tuple(start) == tuple(target):
            return []
        if self._grid is None or self._grid.walkable_mask.shape != walkable.shape:
            self._grid = _SeaGrid(walkable, hard)
        else:
            self._grid.update(walkable, hard)
        grid = self._grid
        nodes, _ = self._finder.find_path(grid.node(start[1], start[0]),
                                          grid.node(target[1], target[0]), grid)
        return [(node.y, node.x) for node in nodes[1:]]


def astar_path(start: Cell, target: Cell, hard: np.ndarray, soft: np.ndarray) -> list[Cell]:
    """One-off A* search (see :class:`AStar`)."""
    return AStar().path(start, target, hard, soft)


def path_length_m(start: Cell, path: list[Cell], cell_size_m: float) -> float:
    """Length in metres of a path of neighbouring cells starting next to ``start``."""
    total = 0.0
    prev = start
    for cell in path:
        diagonal = cell[0] != prev[0] and cell[1] != prev[1]
        total += cell_size_m * (math.sqrt(2.0) if diagonal else 1.0)
        prev = cell
    return total
