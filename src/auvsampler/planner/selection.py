"""The part of a decision every planner shares: candidate cells, relaxations, paths, waypoints.

Candidates are sea cells with a finite score that are not the vehicle's cell, not visited (when
``exclude_visited``), not below the uncertainty cap, not inside a peer's safety radius, inside
the vehicle's region and outside the peers' excluded areas. A target is only chosen among
candidates the vehicle can reach (one Dijkstra over the move graph) within its distance budget.
When none qualifies, constraints are relaxed in this order, each step noted in the decision:

1. visited cells become transit (the vehicle may cross its own and its peers' tracks);
2. the peer-destination exclusion is dropped;
3. the region is dropped (if ``leave_region_when_done``).

Only when nothing is left does the planner stop, saying why (see ``state.STOP_*``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from auvsampler.grid import Cell, MissionGrid
from auvsampler.planner.config import PlannerConfig
from auvsampler.planner.depth import column_max
from auvsampler.planner.paths import AStar, MoveGraph, Reach, path_length_m
from auvsampler.planner.regions import (
    peer_radius_mask,
    quadrant_mask,
    safety_mask,
    voronoi_mask,
)
from auvsampler.planner.state import (
    STOP_BUDGET,
    STOP_NO_PATH,
    STOP_NOTHING_LEFT,
    Decision,
    PlannerState,
)

NOTE_TRANSIT = "visited cells used as transit"
NOTE_PEER_RELAXED = "peer destination exclusion relaxed: nothing left outside it"
NOTE_REGION_RELAXED = "left its region: nothing left in it"


@dataclass
class Tier:
    """One level of relaxation: candidate mask and the notes that describe it."""

    candidates: np.ndarray
    notes: tuple[str, ...]


@dataclass
class DecisionContext:
    """Per-decision masks and searches (built by :func:`build_context`)."""

    grid: MissionGrid
    config: PlannerConfig
    state: PlannerState
    graph: MoveGraph
    astar: AStar
    visited: np.ndarray
    hard: np.ndarray
    soft: np.ndarray
    base: np.ndarray
    region: np.ndarray
    peer_excluded: np.ndarray
    start: Cell
    t0: float
    notes: list[str] = field(default_factory=list)
    _reach: dict[bool, Reach] = field(default_factory=dict)

    @property
    def budget_m(self) -> float | None:
        return self.state.distance_left_m

    def reach(self, transit: bool) -> Reach:
        """Dijkstra from the vehicle's cell, with visited cells as obstacles unless transit."""
        if transit not in self._reach:
            soft = np.zeros_like(self.soft) if transit else self.soft
            self._reach[transit] = self.graph.search(self.start, self.hard, soft)
        return self._reach[transit]

    def soft_for(self, transit: bool) -> np.ndarray:
        return np.zeros_like(self.soft) if transit else self.soft

    def tiers(self, scores: np.ndarray) -> list[Tier]:
        """Candidate masks from strictest to most relaxed."""
        base = self.base & np.isfinite(scores)
        out = [Tier(base & self.region & ~self.peer_excluded, ())]
        if (self.peer_excluded & base & self.region).any():
            out.append(Tier(base & self.region, (NOTE_PEER_RELAXED,)))
        if self.config.leave_region_when_done and (base & ~self.region).any():
            out.append(Tier(base, (NOTE_REGION_RELAXED,)))
        return out

    def transit_options(self) -> tuple[bool, ...]:
        if self.config.allow_transit and self.soft.any():
            return (False, True)
        return (False,)

    def within_budget(self, dist_m: np.ndarray) -> np.ndarray:
        if self.budget_m is None:
            return np.isfinite(dist_m)
        return dist_m <= self.budget_m + 1e-6


def validate_state(state: PlannerState, grid: MissionGrid) -> None:
    """Raise ValueError when a state cannot describe a vehicle on this grid."""
    try:
        cell = tuple(state.cell)
    except TypeError:
        raise ValueError(f"vehicle cell must be (ix, iy), got {state.cell!r}") from None
    if len(cell) != 2 or not all(
        isinstance(v, int | np.integer) and not isinstance(v, bool) for v in cell
    ):
        raise ValueError(f"vehicle cell must be two integers (ix, iy), got {state.cell!r}")
    if not grid.contains((int(cell[0]), int(cell[1]))):
        raise ValueError(f"vehicle cell {state.cell!r} is outside the {grid.nx} x {grid.ny} grid")
    visited = np.asarray(state.visited)
    if visited.shape != grid.shape:
        raise ValueError(f"visited has shape {visited.shape}, grid is {grid.shape}")
    if isinstance(state.iteration, bool) or not isinstance(state.iteration, int | np.integer):
        raise ValueError(f"iteration must be an integer, got {state.iteration!r}")
    if state.iteration < 0:
        raise ValueError(f"iteration must be non-negative, got {state.iteration}")
    if state.distance_left_m is not None and not math.isfinite(state.distance_left_m):
        raise ValueError(f"distance_left_m must be finite or None, got {state.distance_left_m}")
    model_grid = getattr(state.model, "grid", None)
    if model_grid is not None and tuple(model_grid.shape) != grid.shape:
        raise ValueError(f"model grid {tuple(model_grid.shape)} does not match {grid.shape}")


def check_grid_array(name: str, values: np.ndarray, grid: MissionGrid) -> np.ndarray:
    values = np.asarray(values, float)
    if values.shape != grid.shape:
        raise ValueError(f"model {name} has shape {values.shape}, grid is {grid.shape}")
    return values


def build_context(
    state: PlannerState,
    config: PlannerConfig,
    grid: MissionGrid,
    graph: MoveGraph,
    astar: AStar,
    region_fixed: np.ndarray | None,
) -> DecisionContext:
    """Masks for one decision; ``region_fixed`` is the vehicle's part of a fixed partition."""
    t0 = time.perf_counter()
    validate_state(state, grid)
    start = (int(state.cell[0]), int(state.cell[1]))
    notes: list[str] = []
    visited = np.asarray(state.visited, bool)
    peers_m = _peer_positions(state, notes)
    safety, relaxed = safety_mask(grid, start, peers_m, config.safety_radius_m)
    if relaxed:
        notes.append("safety radius relaxed to one cell: the vehicle is cornered by a peer")
    hard = grid.land | safety
    soft = visited.copy() if config.visited_as_obstacles else np.zeros(grid.shape, bool)
    base = grid.ocean & ~safety
    if config.exclude_visited:
        base &= ~visited
    if config.uncertainty_cap_sd_c > 0:
        sd = check_grid_array("sd_grid", column_max(state.model.sd_grid()), grid)
        base &= np.nan_to_num(sd, nan=-np.inf) >= config.uncertainty_cap_sd_c
    base[start] = False

    if config.partition == "voronoi":
        own_e, own_n = grid.cell_east_north_m(*start)
        region = voronoi_mask(grid, (float(own_e), float(own_n)), peers_m)
    elif region_fixed is not None:
        region = region_fixed
    else:
        region = np.ones(grid.shape, bool)

    peer_excluded = np.zeros(grid.shape, bool)
    if config.peer_exclusion != "none" and state.iteration >= config.peer_exclusion_from_iteration:
        destinations = []
        for name, dest in state.peer_destinations.items():
            if dest is None:
                continue
            try:
                if len(dest) != 2 or any(isinstance(v, float) and not float(v).is_integer()
                                         for v in dest):
                    raise ValueError
                dest = (int(dest[0]), int(dest[1]))
            except (TypeError, ValueError):
                notes.append(f"ignored destination {dest!r} of peer {name}: not a cell")
                continue
            if not grid.contains(dest):
                notes.append(f"ignored destination {dest} of peer {name}: outside the grid")
                continue
            destinations.append(dest)
        for dest in destinations:
            if config.peer_exclusion == "quadrant":
                peer_excluded |= quadrant_mask(grid, dest)
            else:
                east, north = grid.cell_east_north_m(*dest)
                peer_excluded |= peer_radius_mask(grid, [(float(east), float(north))],
                                                  config.peer_exclusion_radius_m)
    return DecisionContext(grid, config, state, graph, astar, visited, hard, soft, base, region,
                           peer_excluded, start, t0, notes)


def _peer_positions(state: PlannerState, notes: list[str]) -> list[tuple[float, float]]:
    """The peers' finite (east_m, north_m) positions; others are ignored with a note."""
    out = []
    for name, pos in state.peer_positions_m.items():
        try:
            east_m, north_m = (float(v) for v in pos)
        except (TypeError, ValueError):
            notes.append(f"ignored position {pos!r} of peer {name}: not (east_m, north_m)")
            continue
        if not (math.isfinite(east_m) and math.isfinite(north_m)):
            notes.append(f"ignored position {pos!r} of peer {name}: not finite")
            continue
        out.append((east_m, north_m))
    return out


def stop(ctx: DecisionContext, reason: str) -> Decision:
    return Decision(None, None, [], reason, None, time.perf_counter() - ctx.t0,
                    tuple(dict.fromkeys(ctx.notes)))


def opening_target(ctx: DecisionContext) -> Cell | None:
    """The opening cell while the opening phase lasts (before iteration N, not yet visited)."""
    cfg = ctx.config
    cell = cfg.opening_cell
    if cell is None or ctx.state.iteration >= cfg.opening_iterations:
        return None
    if tuple(ctx.start) == cell or ctx.visited[cell] or not ctx.grid.is_ocean(cell):
        return None
    return cell


def path_for(ctx: DecisionContext, target: Cell, transit: bool) -> list[Cell]:
    """Path to ``target`` with the configured search (A* or the Dijkstra tree)."""
    reach = ctx.reach(transit)
    if ctx.config.path_search == "astar":
        path = ctx.astar.path(ctx.start, target, ctx.hard, ctx.soft_for(transit))
        if path:
            return path
    return reach.path_to(target)


def decide_opening(ctx: DecisionContext, cell: Cell) -> Decision | None:
    """Head for the opening cell; None when it cannot be reached even as transit."""
    for transit in ctx.transit_options():
        if np.isfinite(ctx.reach(transit).dist_m[cell]):
            if transit:
                ctx.notes.append(NOTE_TRANSIT)
            ctx.notes.append(f"opening phase: heading for {cell}")
            return finish(ctx, cell, path_for(ctx, cell, transit), None)
    ctx.notes.append(f"opening cell {cell} unreachable: opening skipped")
    return None


def best_cell(scores: np.ndarray, ok: np.ndarray, dist_m: np.ndarray) -> Cell:
    """Highest score among ``ok``; ties go to the nearer cell, then the lower flat index."""
    flat = np.flatnonzero(ok.reshape(-1))
    s = scores.reshape(-1)[flat]
    d = dist_m.reshape(-1)[flat]
    order = np.lexsort((flat, d, -s))
    ny = scores.shape[1]
    best = int(flat[order[0]])
    return (best // ny, best % ny)


def choose_target(ctx: DecisionContext, scores: np.ndarray) -> Decision:
    """Greedy choice: the best reachable candidate of the strictest tier that has one."""
    tiers = ctx.tiers(scores)
    any_candidate = False
    any_reachable = False
    for tier in tiers:
        if not tier.candidates.any():
            continue
        any_candidate = True
        for transit in ctx.transit_options():
            reach = ctx.reach(transit)
            reachable = tier.candidates & reach.reachable()
            if not reachable.any():
                continue
            any_reachable = True
            ok = reachable & ctx.within_budget(reach.dist_m)
            if not ok.any():
                continue
            target = best_cell(scores, ok, reach.dist_m)
            ctx.notes.extend(tier.notes)
            if transit:
                ctx.notes.append(NOTE_TRANSIT)
            return finish(ctx, target, path_for(ctx, target, transit), float(scores[target]))
    if not any_candidate:
        return stop(ctx, STOP_NOTHING_LEFT)
    if not any_reachable:
        return stop(ctx, STOP_NO_PATH)
    return stop(ctx, STOP_BUDGET)


def first_leg_length(path: list[Cell], start: Cell) -> int:
    """Number of cells of the path's first straight run."""
    if not path:
        return 0
    step = (path[0][0] - start[0], path[0][1] - start[1])
    n = 1
    while n < len(path) and (path[n][0] - path[n - 1][0], path[n][1] - path[n - 1][1]) == step:
        n += 1
    return n


def waypoint_index(ctx: DecisionContext, path: list[Cell]) -> int:
    """How many cells of the path the next waypoint covers (0: none within the budget)."""
    k = ctx.config.step_cells or first_leg_length(path, ctx.start)
    k = min(k, len(path))
    if ctx.budget_m is not None:
        while k > 0 and path_length_m(ctx.start, path[:k], ctx.grid.cell_size_m) > (
            ctx.budget_m + 1e-6
        ):
            k -= 1
    return k


def finish(ctx: DecisionContext, target: Cell, path: list[Cell], score: float | None) -> Decision:
    """A decision driving along ``path`` towards ``target``."""
    k = waypoint_index(ctx, path)
    if k == 0:
        return stop(ctx, STOP_BUDGET if path else STOP_NO_PATH)
    return Decision(path[k - 1], target, list(path), None, score,
                    time.perf_counter() - ctx.t0, tuple(dict.fromkeys(ctx.notes)))


def budget_spent(ctx: DecisionContext) -> bool:
    """True when not even the shortest (orthogonal) step fits the remaining distance."""
    return ctx.budget_m is not None and ctx.budget_m + 1e-6 < ctx.grid.cell_size_m
