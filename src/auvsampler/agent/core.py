"""The transport-agnostic decision core of one vehicle.

It is fed position fixes, samples and what the peers sent, and answers with the next waypoint.
The fast simulator and the IMC actor both drive this class, so a decision made in one is made
the same way in the other.

Plan-ahead: when the vehicle sets off to waypoint ``W[k]`` the core plans ``W[k+1]`` at once,
from ``W[k]`` (:meth:`DecisionCore.plan_ahead`), so on arrival the next waypoint is ready and the
vehicle never waits for computation. The class is not thread-safe: an actor that runs
``plan_ahead`` in an executor must run every other call through the same single worker.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import replace
from types import MappingProxyType
from typing import Any

import numpy as np

from auvsampler.agent.aggregation import CellAggregator, ClosedCell
from auvsampler.agent.along_track import AlongTrackShift
from auvsampler.agent.core_types import (
    CoreStats,
    PeerState,
    Waypoint,
    decision_record,
)
from auvsampler.agent.layer_filing import PriorShiftFiling
from auvsampler.depth_profile import DepthPlan
from auvsampler.grid import Cell, MissionGrid
from auvsampler.model import MapModel, Observation
from auvsampler.planner import Decision, Planner, PlannerState

STOP_ROUTE_DONE = "pre-planned route finished"


class DecisionCore:
    """One vehicle's brain: aggregation, its GP, its planner and what it knows of its peers."""

    def __init__(
        self,
        *,
        name: str,
        grid: MissionGrid,
        model: MapModel,
        planner: Planner | None,
        depth_m: float,
        speed_m_s: float,
        noise_var_c2: float,
        sample_noise_var_c2: float = 0.0,
        start_cell: Cell,
        first_waypoint: Cell | None = None,
        first_depth_plan: DepthPlan | None = None,
        distance_budget_m: float | None = None,
        route: Sequence[Cell] | None = None,
        route_yoyo_m: tuple[float, float] | None = None,
        on_cell: Callable[[ClosedCell], None] | None = None,
        on_decision: Callable[[dict[str, Any]], None] | None = None,
        first_sequence: int = 0,
        filing: PriorShiftFiling | None = None,
        shift_to_cell_centre: bool = False,
    ) -> None:
        if planner is None and route is None:
            raise ValueError("a vehicle needs a planner or a pre-planned route")
        if not grid.contains(start_cell):
            raise ValueError(f"start cell {list(start_cell)} is outside the grid")
        self.name = name
        self.grid = grid
        self._model = model
        self._unassimilated: list[Observation] = []
        self.planner = planner
        self.depth_m = float(depth_m)
        self._leg_end_depth_m = self.depth_m
        """The depth the vehicle is expected at when the current leg ends (its start depth
        before the first): where the next leg's depth plan starts."""
        self.speed_m_s = float(speed_m_s)
        self.start_cell = start_cell
        self.first_waypoint = first_waypoint
        self.first_depth_plan = first_depth_plan
        """The first waypoint's depth plan (None: the route's, or hold ``depth_m``); a resumed
        vehicle passes the one it was flying."""
        self.distance_budget_m = distance_budget_m
        self.route = list(route) if route is not None else None
        self.route_yoyo_m = route_yoyo_m  # the yo-yo (shallow, deep) of every leg, None: hold
        self._route_index = 0
        self._aggregator = CellAggregator(
            name, noise_var_c2, first_sequence, sample_noise_var_c2=sample_noise_var_c2,
            along_track=AlongTrackShift() if shift_to_cell_centre else None)
        self._visited = np.zeros(grid.shape, bool)
        self._peers: dict[str, PeerState] = {}
        self._stats = CoreStats()
        self.current: Waypoint | None = None
        self.target: Cell | None = None
        self.stop_reason: str | None = None
        self._planned: Decision | None = None
        self._outbox: list[Observation] = []
        self._known_ids: set[str] = set()
        self._last_fix: tuple[float, float] | None = None
        self._on_cell = on_cell
        self._on_decision = on_decision
        self._filing = filing
        """How samples between layers are shifted to the layer they are filed under (None: as
        measured)."""

    @property
    def visited(self) -> np.ndarray:
        """Cells this vehicle knows to be sampled (own and peers'), read-only."""
        view = self._visited.view()
        view.flags.writeable = False
        return view

    @property
    def stats(self) -> CoreStats:
        """The counters of the summary (a copy)."""
        return replace(self._stats)

    @property
    def distance_m(self) -> float:
        """Distance travelled, from the position fixes."""
        return self._stats.distance_m

    @property
    def peers(self) -> Mapping[str, PeerState]:
        """What this vehicle last heard from each peer (read-only)."""
        return MappingProxyType(self._peers)

    @property
    def next_sequence(self) -> int:
        """The sequence number of the vehicle's next own cell."""
        return self._aggregator.next_sequence

    @property
    def model(self) -> MapModel:
        """The vehicle's map, holding every cell given so far (cells are assimilated in blocks,
        when the map is next read: one block update costs about what one cell does)."""
        if self._unassimilated:
            pending, self._unassimilated = self._unassimilated, []
            self._model.assimilate(pending)
        return self._model

    # -- resume -------------------------------------------------------------------------------
    def restore(self, *, own: Sequence[Observation],
                peer_cells: Mapping[str, Sequence[Observation]], stats: CoreStats,
                last_fix_latlon: tuple[float, float] | None = None,
                open_samples: tuple[Sequence[float], Sequence[float], Sequence[float],
                                    Sequence[float]] | None = None,
                open_layers: int | Sequence[int] = 0,
                open_depths_m: Sequence[float] | None = None) -> None:
        """Put a fresh core (built with the logged ``first_sequence``) back where a logged
        mission left it: its own and its peers' cells held, its counters as logged, its last
        position fix, and the samples of its open cell (of depth layers ``open_layers``, taken
        at ``open_depths_m``) fed again (that cell may close now)."""
        self.merge_peer_observations(own)
        for source, cells in peer_cells.items():
            self.merge_peer_observations(cells, peer=source)
        self._stats = replace(stats)
        if last_fix_latlon is not None:
            east, north = self.grid.latlon_to_east_north_m(*last_fix_latlon)
            self._last_fix = (float(east), float(north))
        if open_samples is not None and len(open_samples[0]):
            times_s, lat_deg, lon_deg, values_c = (np.asarray(x, float) for x in open_samples)
            self.add_samples(times_s, lat_deg, lon_deg, values_c, layers=open_layers,
                             depths_m=open_depths_m)
        self._stats.samples = stats.samples

    # -- inputs -------------------------------------------------------------------------------
    def add_position(self, time_s: float, lat_deg: float, lon_deg: float, *,
                     travelled: bool = True,
                     east_north_m: tuple[float, float] | None = None) -> None:
        """A position fix; accumulates the distance travelled since the last fix
        (``travelled=False``: the vehicle was moved, placed or rebooted, and did not travel;
        ``east_north_m``: the fix on the grid, when the caller has converted it already)."""
        east, north = self.grid.latlon_to_east_north_m(lat_deg, lon_deg) \
            if east_north_m is None else east_north_m
        fix = (float(east), float(north))
        if self._last_fix is not None and travelled:
            self._stats.distance_m += math.hypot(fix[0] - self._last_fix[0],
                                                fix[1] - self._last_fix[1])
        self._last_fix = fix

    def add_sample(self, time_s: float, lat_deg: float, lon_deg: float, value_c: float,
                   layer: int = 0, depth_m: float | None = None) -> list[ClosedCell]:
        """One measurement at a position in depth ``layer`` (taken at ``depth_m``: filed under
        the layer as the core's filing says); returns the cell observations it closed.
        A sample on land or below the bottom at its layer goes to no cell; a layer the grid
        does not have raises ValueError."""
        return self.add_samples(np.array([time_s], float), np.array([lat_deg], float),
                                np.array([lon_deg], float), np.array([value_c], float),
                                layers=np.array([layer], int),
                                depths_m=None if depth_m is None else np.array([depth_m], float))

    def add_samples(self, times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray,
                    values_c: np.ndarray, layers: int | Sequence[int] | np.ndarray = 0,
                    depths_m: np.ndarray | Sequence[float] | None = None) -> list[ClosedCell]:
        """Many measurements in time order, in depth ``layers`` (one for all, or one each)
        taken at ``depths_m``; returns the cell observations they closed. A layer the grid
        lacks refuses them all.

        A sample below the bottom at its layer (over sea) goes to no cell and leaves the cell's
        other layers open; one on land or off the grid closes the cell."""
        times_s = np.asarray(times_s, float)
        if times_s.size == 0:
            return []
        self.grid.check_layers(layers)
        layer_of = np.broadcast_to(np.asarray(layers, int), times_s.shape)
        east, north = self.grid.latlon_to_east_north_m(lat_deg, lon_deg)
        ix, iy = self.grid.cell_of_east_north(east, north)
        inside = (ix >= 0) & (ix < self.grid.nx) & (iy >= 0) & (iy < self.grid.ny)
        sea = np.zeros(times_s.shape, bool)  # land, or below the bottom at the layer: no cell
        sea[inside] = ~self.grid.layer_land[layer_of[inside], ix[inside], iy[inside]]
        below_bottom = np.zeros(times_s.shape, bool)
        below_bottom[inside] = ~sea[inside] & ~self.grid.land[ix[inside], iy[inside]]
        values_c = np.broadcast_to(np.asarray(values_c, float), times_s.shape)
        if depths_m is not None and self._filing is not None:
            values_c = self._filing.values_at_layers(
                ix, iy, np.broadcast_to(np.asarray(depths_m, float), times_s.shape),
                layer_of, values_c)
        usable = np.isfinite(values_c)
        self._stats.samples += int(usable.sum())
        used = np.flatnonzero(usable & ~below_bottom)
        cell_x = cell_y = None
        if self._aggregator.wants_positions:
            cell_x, cell_y = self.grid.cell_position(east[used], north[used])
        closed_all = self._aggregator.add_many(times_s[used], ix[used], iy[used], sea[used],
                                               values_c[used], layer_of[used], cell_x, cell_y)
        self._assimilate_own(*closed_all)
        return closed_all

    def close_cell(self) -> list[ClosedCell]:
        """Close the cell being sampled (at a waypoint), one observation per layer sampled in
        it, and assimilate them."""
        closed = self._aggregator.close()
        self._assimilate_own(*closed)
        return closed

    def merge_peer_observations(self, observations: Iterable[Observation], peer: str = ""
                                ) -> int:
        """Take cells a peer sent; repeats are ignored. Returns how many were new to this vehicle.

        Several vehicles may share one model object (a perfect link makes their knowledge
        equal); a cell the model already holds then only marks the cell visited (the model
        ignores repeats).
        """
        fresh = [
            o for o in observations
            if o.sample_id not in self._known_ids and self.grid.is_ocean(o.cell)
            and 0 <= o.layer < self.grid.n_layers
        ]
        for o in fresh:
            self._known_ids.add(o.sample_id)
            self._visited[o.cell] = True
        self._unassimilated.extend(fresh)
        n = len(fresh)
        self._stats.peer_cells_received += n
        if peer:
            self._peers.setdefault(peer, PeerState()).cells_received += n
        return n

    def set_peer_state(self, peer: str, time_s: float, destination: Cell | None = None,
                       position_m: tuple[float, float] | None = None) -> None:
        """A peer's current destination and position as last heard."""
        state = self._peers.setdefault(peer, PeerState())
        if destination is not None:
            state.destination = destination
        if position_m is not None:
            state.position_m = position_m
        state.heard_time_s = max(state.heard_time_s, time_s)

    def take_outbox(self) -> list[Observation]:
        """Own cell observations not yet handed out for sharing."""
        out, self._outbox = self._outbox, []
        return out

    # -- decisions ----------------------------------------------------------------------------
    def start(self, time_s: float) -> Waypoint | None:
        """The first waypoint (the configured one, or planned from the start cell)."""
        if self.first_waypoint is not None:
            self.current = self._waypoint(self.first_waypoint, plan=self.first_depth_plan)
            self.target = self.first_waypoint
            self._log(time_s, self.start_cell, None, planned_first=True)
            return self.current
        decision = self._decide(self.start_cell, time_s)
        return self._take(decision, time_s)

    def plan_ahead(self, time_s: float) -> None:
        """Plan the waypoint after the current one (from where the current one ends)."""
        if self.current is None or self._planned is not None or self.stop_reason:
            return
        if self.planner is not None and not getattr(self.planner, "plans_ahead", True):
            return
        self._planned = self._decide(self.current.cell, time_s, extra_visited=self._leg_cells(),
                                     ahead_m=self._distance_to_current_m())

    def waypoint_reached(self, time_s: float) -> Waypoint | None:
        """The vehicle is at the current waypoint: close its cell and answer the next one.

        Returns None when the vehicle should stop (see :attr:`stop_reason`).
        """
        if self.current is None:
            return None
        self._stats.waypoints_reached += 1
        self.close_cell()
        decision = self._planned
        self._planned = None
        stale = decision is not None and decision.waypoint is not None and not (
            self._still_worth_it(decision)
        )
        if decision is None or stale:
            decision = self._decide(self.current.cell, time_s)
        return self._take(decision, time_s)

    def distance_left_m(self) -> float | None:
        if self.distance_budget_m is None:
            return None
        return max(0.0, self.distance_budget_m - self._stats.distance_m)

    # -- internals ----------------------------------------------------------------------------
    def _assimilate_own(self, *closed: ClosedCell) -> None:
        """Assimilate own cell observations (several at once as one block update)."""
        if not closed:
            return
        self._unassimilated.extend(c.observation for c in closed)
        for c in closed:
            self._known_ids.add(c.observation.sample_id)
            self._visited[c.observation.cell] = True
            self._stats.own_cells += 1
            self._outbox.append(c.observation)
            if self._on_cell is not None:
                self._on_cell(c)

    def _still_worth_it(self, decision: Decision) -> bool:
        """A plan made one leg ago stays valid unless a peer sampled its waypoint since."""
        assert decision.waypoint is not None
        if self.current is not None and decision.waypoint == self.current.cell:
            return False
        return not (self._visited[decision.waypoint] and decision.waypoint == decision.target)

    def _leg_cells(self) -> list[Cell]:
        """Cells the vehicle will cross from its last fix to the current waypoint (inclusive):
        a plan made ahead counts them as visited, since they will be by the time it is used."""
        assert self.current is not None
        end = self.current.cell
        if self._last_fix is None:
            return [end]
        east, north = self.grid.cell_east_north_m(*end)
        x0, y0 = self._last_fix
        steps = max(2, int(math.hypot(float(east) - x0, float(north) - y0)
                           / (0.25 * self.grid.cell_size_m)) + 2)
        f = np.linspace(0.0, 1.0, steps)
        ix, iy = self.grid.cell_of_east_north(x0 + f * (float(east) - x0),
                                              y0 + f * (float(north) - y0))
        inside = (ix >= 0) & (ix < self.grid.nx) & (iy >= 0) & (iy < self.grid.ny)
        cells = dict.fromkeys(zip(ix[inside].tolist(), iy[inside].tolist(), strict=True))
        cells[end] = None
        return list(cells)

    def _distance_to_current_m(self) -> float:
        """Distance from the last position fix to the current waypoint (0 without either)."""
        if self.current is None or self._last_fix is None:
            return 0.0
        east, north = self.grid.cell_east_north_m(*self.current.cell)
        return math.hypot(float(east) - self._last_fix[0], float(north) - self._last_fix[1])

    def _decide(self, cell: Cell, time_s: float, extra_visited: Sequence[Cell] = (),
                ahead_m: float = 0.0) -> Decision:
        t0 = time.perf_counter()
        self.model.set_time(time_s)  # the map as it stands now (ageing, when on)
        if self.route is not None:
            decision = self._route_step()
        else:
            assert self.planner is not None
            left = self.distance_left_m()
            visited = self._visited.copy()
            for c in extra_visited:
                visited[c] = True
            state = PlannerState(
                cell=cell,
                model=self.model,
                visited=visited,
                iteration=self._stats.decisions,
                peer_destinations={
                    p: s.destination for p, s in self._peers.items() if s.destination is not None
                },
                peer_positions_m={
                    p: s.position_m for p, s in self._peers.items() if s.position_m is not None
                },
                distance_left_m=None if left is None else max(0.0, left - ahead_m),
                depth_m=self._leg_end_depth_m,
            )
            decision = self.planner.decide(state)
        elapsed = time.perf_counter() - t0
        self._stats.decisions += 1
        self._stats.planning_time_s += elapsed
        self._log(time_s, cell, decision, planning_time_s=elapsed)
        return decision

    def _route_step(self) -> Decision:
        assert self.route is not None
        if self._route_index >= len(self.route):
            return Decision(None, None, [], STOP_ROUTE_DONE)
        cell = self.route[self._route_index]
        self._route_index += 1
        return Decision(cell, cell, [cell], None)

    def _take(self, decision: Decision, time_s: float) -> Waypoint | None:
        if decision.waypoint is None:
            self.stop_reason = decision.stop_reason or "planner gave no waypoint"
            self.current = None
            return None
        self.current = self._waypoint(decision.waypoint, decision)
        self.target = decision.target
        return self.current

    def _waypoint(self, cell: Cell, decision: Decision | None = None,
                  plan: DepthPlan | None = None) -> Waypoint:
        """The waypoint at ``cell`` with the decision's depth plan, or ``plan`` (neither: the
        route's yo-yo, or hold ``depth_m``)."""
        lat, lon = self.grid.cell_centre_latlon(cell)
        if decision is not None and decision.depth_plan is not None:
            plan = decision.depth_plan
        if plan is None:
            plan = DepthPlan(self.depth_m, self.route_yoyo_m)
        self._leg_end_depth_m = plan.depth_m if plan.end_depth_m is None else plan.end_depth_m
        return Waypoint(cell, lat, lon, replace(plan, end_depth_m=self._leg_end_depth_m),
                        self.speed_m_s)

    @property
    def leg_depth_plan(self) -> DepthPlan | None:
        """The depth plan of the leg to the current waypoint (None: no waypoint)."""
        if self.current is None:
            return None
        return self.current.depth_plan

    def _log(self, time_s: float, cell: Cell, decision: Decision | None, **extra: Any) -> None:
        if self._on_decision is not None:
            self._on_decision(decision_record(
                time_s, self.name, self._stats.decisions, cell, decision,
                self.first_waypoint or cell, **extra))
