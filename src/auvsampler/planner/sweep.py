"""Adaptive sweep: a lawnmower that re-plans its lines from the budget and the model.

The vehicle sweeps its region with straight lines (north-south columns, east-west rows with
``transect_axis = "ew"``, or with ``"auto"`` the direction in which the ocean model's own
variability would be reconstructed best, see :mod:`auvsampler.planner.orientation`) from the
side it starts on to the other, like a lawnmower, but where the next line goes is decided at
each line end from the current model:

* the remaining budget fixes how many lines are left (each line costs its length, and the
  transit to the far side of the region is paid once);
* those lines are spread over the columns still ahead with a density proportional to
  ``sd ** spacing_exponent``, ``sd`` being the model's posterior standard deviation averaged
  over each column (``spacing_exponent = 0``: even spacing, a lawnmower that re-plans its
  spacing to the budget it really has left); the next line is the first of them;
* with ``residual_weight`` > 0 the density also follows what was measured: each line ahead
  weighs ``1 + residual_weight * u * R``, ``R`` the mapped field's mean distance from the prior
  along the line over that of the region (where the measurements say the forecast was wrong,
  which the GP carries as far as its range), ``u`` the share of the model's variance that even
  lines would leave half a spacing ahead. A dense budget leaves little (``u`` near 0) and the
  sweep covers evenly; a short one leaves most of it, and the lines go where the forecast
  was found wrong.

Where the learned model expects the prior to be furthest off (fronts, moving water) lines come
closer together; where peers' data or earlier lines already explain the water, they spread out.
For a map error that grows like the square of the gap between lines the spacing that minimises
it goes as ``sd ** -1/2``, hence an exponent of 0.5 when the model's sd is trusted.

With ``sweep_passes = 2`` the sweep is coarse to fine: the first pass drives every other line of
an even design that spends the budget over two passes (so the whole region is mapped coarsely
by about half time), the second sweeps back through the gaps, re-planned as above. Lines
interrupted by land are driven segment by segment; a route is driven to its end once chosen;
the last line is cut short to fit the budget. On a volume a line's sd and the mapped field
across a gap are those averaged over each column's sea layers.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr

from auvsampler.grid import Cell, MissionGrid
from auvsampler.model import FieldModel, MapModel
from auvsampler.planner.config import PlannerConfig
from auvsampler.planner.depth import column_max, column_mean
from auvsampler.planner.objectives import Objective
from auvsampler.planner.orientation import choose_line_axis
from auvsampler.planner.paths import AStar, MoveGraph, path_length_m
from auvsampler.planner.selection import (
    DecisionContext,
    budget_spent,
    build_context,
    choose_target,
    finish,
    stop,
)
from auvsampler.planner.state import STOP_BUDGET, Decision, PlannerState
from auvsampler.planner.transects import SURVEYED_FRACTION, line_segments

HOTSPOT_QUANTILE = 0.9
"""``hotspot_weight`` draws lines to the water likely above this quantile of the mapped water
(the warmest tenth, as the hotspot MAE of the default metrics)."""


class SweepPlanner:
    """Lawnmower lines placed by the model's uncertainty, re-planned at every line end."""

    plans_ahead = False

    def __init__(self, config: PlannerConfig, grid: MissionGrid, objective: Objective,
                 region: np.ndarray | None = None, steps_c: np.ndarray | None = None,
                 prior_c: np.ndarray | None = None,
                 prior_sd_c: np.ndarray | None = None) -> None:
        self.config = config
        self.grid = grid
        self.objective = objective
        self.region = np.ones(grid.shape, bool) if region is None else region
        self.graph = MoveGraph.of(grid)
        self.astar = AStar()
        self.steps_c = steps_c
        self.prior_c = prior_c
        self.prior_sd_c = prior_sd_c
        """The forecast's own sd before the mission (``pull_gate = "surprise"``)."""
        self._pulls_on: bool | None = None
        """Whether the pulls act (``pull_min_gap_share``), decided at the first pull."""
        self.axis = "ns"
        self.segments: list[list[Cell]] = []
        self.lines: list[int] = []
        if config.transect_axis != "auto":
            self._lay_lines(config.transect_axis)

    def _lay_lines(self, axis: str) -> None:
        self.axis = axis
        self.segments = line_segments(self.grid, self.region, axis)
        self.lines = sorted({self._line(s) for s in self.segments})
        self._direction: int | None = None
        self._current: int | None = None  # the line being driven (or the start's)
        self._committed: list[Cell] = []  # the rest of the route to and along it
        self._pilot: set[int] | None = None  # lines of the first pass (with two passes)
        self._infill: list[int] | None = None  # lines of the second pass, in order

    def _line(self, segment: list[Cell]) -> int:
        return segment[0][0] if self.axis == "ns" else segment[0][1]

    def _position(self, cell: Cell) -> int:
        return cell[0] if self.axis == "ns" else cell[1]

    # -- decisions --------------------------------------------------------------------------
    def decide(self, state: PlannerState) -> Decision:
        ctx = build_context(state, self.config, self.grid, self.graph, self.astar, self.region)
        if not self.segments:  # "auto": the direction is chosen with the first budget
            self._lay_lines(choose_line_axis(self.grid, self.region, self.steps_c, ctx.budget_m))
            ctx.notes.append(f"lines run {'north-south' if self.axis == 'ns' else 'east-west'}")
        if budget_spent(ctx) or not self.lines:
            return stop(ctx, STOP_BUDGET)
        rest = self._continue(ctx)
        if rest:
            return finish(ctx, rest[-1], rest, None)
        if self._direction is None or self._current is None:
            self._current = self._position(ctx.start)
            middle = (self.lines[0] + self.lines[-1]) / 2.0
            self._direction = 1 if self._current <= middle else -1
        here = self._current
        open_here = [s for s in self._open_segments(ctx) if self._line(s) == here]
        if open_here:
            target_line: int | None = here
        elif self.config.sweep_passes == 2 and self._pilot_pass(ctx):
            target_line = self.next_pilot_line(ctx)
        elif self.config.sweep_passes == 2:
            target_line = self.next_infill_line(ctx, state)
        else:
            target_line = self.next_line(ctx, state)
        if target_line is None:  # nothing left ahead (land, or the far side reached): turn
            self._direction = -self._direction
            target_line = self.next_line(ctx, state)
        if target_line is None:
            ctx.notes.append("sweep finished: greedy choice")
            scored = self.objective.evaluate(state.model, ctx.visited)
            return choose_target(ctx, column_max(scored.scores))
        path = self._route(ctx, target_line)
        if not path:
            ctx.notes.append(f"no route to line {target_line}: greedy choice")
            scored = self.objective.evaluate(state.model, ctx.visited)
            return choose_target(ctx, column_max(scored.scores))
        self._current = target_line
        self._committed = path
        return finish(ctx, path[-1], path, None)

    def _pilot_pass(self, ctx: DecisionContext) -> bool:
        """Whether the first of two passes is still on (its lines are the pilot set)."""
        if self._pilot is None:
            self._pilot = self._make_pilot(ctx)
        if not self._pilot:
            return False
        if self.next_pilot_line(ctx) is not None:
            return True
        self._pilot = set()  # first pass done: the second sweeps back through the gaps
        assert self._direction is not None
        self._direction = -self._direction
        return False

    def _make_pilot(self, ctx: DecisionContext) -> set[int]:
        """Every other line of an even design that spends the budget over two passes."""
        budget = ctx.budget_m
        if budget is None or len(self.lines) < 4:
            return set()
        cell_m = self.grid.cell_size_m
        first, last = self.lines[0], self.lines[-1]
        transit_m = 2.0 * (last - first) * cell_m
        line_m = sum(len(s) - 1 for s in self.segments) * cell_m / len(self.lines)
        n = int((budget - transit_m) // max(line_m, cell_m))
        if n < 3:
            return set()
        positions = np.linspace(first, last, min(n, len(self.lines)))
        return {int(round(x)) for x in positions[::2]}

    def next_pilot_line(self, ctx: DecisionContext) -> int | None:
        """The nearest open line of the pilot set ahead."""
        assert self._direction is not None and self._current is not None and self._pilot
        current = self._current
        open_lines = {self._line(s) for s in self._open_segments(ctx)}
        ahead = [ln for ln in self._pilot
                 if (ln - current) * self._direction > 0 and ln in open_lines]
        if not ahead:
            return None
        return min(ahead, key=lambda ln: abs(ln - current))

    def _surveyed_lines(self, ctx: DecisionContext) -> list[int]:
        return sorted({self._line(s) for s in self.segments if self._surveyed(ctx, s)})

    def gap_weights(self, model: FieldModel, gaps: list[tuple[int, int, bool]]) -> np.ndarray:
        """How much each gap between surveyed lines needs infill: its width, times (with
        ``spacing_exponent`` > 0) how much the mapped field differs across it, relative to
        the other gaps: a gradient between two lines asks for lines between them."""
        widths = np.array([(b - a) * (2.0 if edge else 1.0) for a, b, edge in gaps], float)
        if self.config.spacing_exponent == 0:
            return widths
        mean = column_mean(model.mean_grid())
        sea = self.region & self.grid.ocean & np.isfinite(mean)

        def profile(line: int) -> np.ndarray:
            line = int(np.clip(line, self.lines[0], self.lines[-1]))
            vals = mean[line, :] if self.axis == "ns" else mean[:, line]
            ok = sea[line, :] if self.axis == "ns" else sea[:, line]
            return np.where(ok, vals, np.nan)

        diffs = []
        for a, b, _ in gaps:
            d = np.abs(profile(a) - profile(b))
            diffs.append(float(np.nanmean(d)) if np.isfinite(d).any() else 0.0)
        diffs_arr = np.array(diffs)
        scale = float(diffs_arr[diffs_arr > 0].mean()) if (diffs_arr > 0).any() else 1.0
        return widths * (diffs_arr / scale + 1e-3) ** self.config.spacing_exponent

    def next_infill_line(self, ctx: DecisionContext, state: PlannerState) -> int | None:
        """Second pass: the next line of the infill plan made when the pass began (the
        budget's lines shared among the gaps between the first pass's lines by
        :meth:`gap_weights`, spread evenly within each gap, in sweep order)."""
        assert self._direction is not None and self._current is not None
        if self._infill is None:
            self._infill = self._plan_infill(ctx, state)
        open_lines = {self._line(s) for s in self._open_segments(ctx)}
        while self._infill:
            line = self._infill.pop(0)
            if (line - self._current) * self._direction > 0 and line in open_lines:
                return line
        return None

    def _plan_infill(self, ctx: DecisionContext, state: PlannerState) -> list[int]:
        assert self._direction is not None and self._current is not None
        d, here = self._direction, self._current
        done = [ln for ln in self._surveyed_lines(ctx) if (ln - here) * d > 0]
        edge = self.lines[-1] if d > 0 else self.lines[0]
        bounds = [here, *sorted(done, key=lambda ln: (ln - here) * d)]
        gaps = [(a, b, False) for a, b in zip(bounds[:-1], bounds[1:], strict=True)
                if abs(b - a) > 1]
        if abs(edge - bounds[-1]) >= 1:
            gaps.append((bounds[-1], edge, True))
        if not gaps:
            return []
        cell_m = self.grid.cell_size_m
        line_m = float(np.mean([len(s) - 1 for s in self.segments])) * cell_m
        budget = ctx.budget_m if ctx.budget_m is not None else math.inf
        n_lines = max(0, int((budget - abs(edge - here) * cell_m) // max(line_m, cell_m)))
        w = self.gap_weights(state.model, gaps)
        capacity = np.array([abs(b - a) - (0 if e else 1) for a, b, e in gaps])
        ideal = n_lines * w / w.sum()
        share = np.minimum(np.floor(ideal), capacity).astype(int)
        for k in np.argsort(-(ideal - share), kind="stable"):  # largest remainders
            if share.sum() >= min(n_lines, int(capacity.sum())):
                break
            if share[k] < capacity[k]:
                share[k] += 1
        plan: list[int] = []
        for (a, b, is_edge), k in zip(gaps, share, strict=True):
            step = (b - a) / (k + 0.5) if is_edge else (b - a) / (k + 1)
            plan.extend(int(round(a + step * (j + 1))) for j in range(k))
        return plan

    def _continue(self, ctx: DecisionContext) -> list[Cell]:
        """The rest of the route chosen earlier, when the vehicle is on it (a route around
        land takes several waypoints; each decision drives on rather than reconsidering)."""
        committed, self._committed = self._committed, []
        if ctx.start not in committed:
            return []
        rest = committed[committed.index(ctx.start) + 1:]
        if not rest or any(ctx.hard[c] for c in rest):
            return []
        self._committed = committed
        return rest

    def _open_segments(self, ctx: DecisionContext) -> list[list[Cell]]:
        """Segments not yet surveyed that the vehicle can reach (land may cut some off)."""
        reach = ctx.reach(True)
        return [s for s in self.segments if not self._surveyed(ctx, s)
                and (np.isfinite(reach.dist_m[s[0]]) or np.isfinite(reach.dist_m[s[-1]]))]

    def _surveyed(self, ctx: DecisionContext, segment: list[Cell]) -> bool:
        seen = sum(1 for c in segment if ctx.visited[c])
        return seen >= SURVEYED_FRACTION * len(segment)

    def line_weights(self, model: FieldModel, ahead: list[int]) -> np.ndarray:
        """``sd ** spacing_exponent`` of each line ahead (its sea cells' mean posterior sd)."""
        weights = self.line_means(column_mean(model.sd_grid()), ahead)
        w = np.maximum(weights, 0.0) ** self.config.spacing_exponent
        if self.config.spacing_exponent == 0:
            w = np.where(weights > 0, 1.0, 0.0)
        return w

    def gap_uncertainty(self, model: FieldModel, order: list[int], step: float) -> float:
        """How much of the water between evenly spaced lines the map would still not know:
        the model's variance half a spacing ahead over that of the farthest line ahead (near
        0 when lines are close for the correlation range, and the sweep covers; near 1 when
        they are far apart, and where they go decides what is mapped)."""
        sd = self.line_means(column_mean(model.sd_grid()),
                             [order[min(int(step / 2.0), len(order) - 1)], order[-1]])
        if not sd[1] > 0:
            return 0.0
        return float(np.clip(sd[0] / sd[1], 0.0, 1.0)) ** 2

    def line_means(self, values: np.ndarray, lines: list[int]) -> np.ndarray:
        """Per line, the mean of ``values`` (nx, ny) over its sea cells in the region."""
        sea = self.region & self.grid.ocean & np.isfinite(values)
        out = []
        for line in lines:
            cells = sea[line, :] if self.axis == "ns" else sea[:, line]
            vals = values[line, :][cells] if self.axis == "ns" else values[:, line][cells]
            out.append(float(vals.mean()) if vals.size else 0.0)
        return np.array(out)

    def residual_ratio(self, model: FieldModel, lines: list[int]) -> np.ndarray:
        """Per line, the mapped water's mean distance from the prior over its sea cells (the
        forecast's error where the measurements reach; with ``residual_side`` "warm" or "cold"
        only the water found warmer or colder), relative to that over the region."""
        assert self.prior_c is not None
        departure = column_mean(model.mean_grid() - self.prior_c)
        side = self.config.residual_side
        resid = (np.abs(departure) if side == "both"
                 else np.maximum(departure if side == "warm" else -departure, 0.0))
        sea = self.region & self.grid.ocean & np.isfinite(resid)
        # relative to the departure of either sign: a slight warm ripple beside cold water
        # found is not a reason to bunch lines
        scale = float(np.abs(departure[sea]).mean()) if sea.any() else 0.0
        if not scale > 0:
            return np.zeros(len(lines))
        return self.line_means(resid, lines) / scale

    def hotspot_ratio(self, model: FieldModel, lines: list[int]) -> np.ndarray:
        """Per line, the mean chance over its sea cells that the water is warmer than the
        mapped water's 90th percentile in the region (under the map's mean and sd), relative
        to that over the region."""
        mean, sd = column_mean(model.mean_grid()), column_mean(model.sd_grid())
        sea = self.region & self.grid.ocean & np.isfinite(mean) & np.isfinite(sd)
        if not sea.any():
            return np.zeros(len(lines))
        threshold = float(np.quantile(mean[sea], HOTSPOT_QUANTILE))
        chance = np.where(sea, ndtr((mean - threshold) / np.maximum(sd, 1e-9)), np.nan)
        scale = float(chance[sea].mean())
        if not scale > 0:
            return np.zeros(len(lines))
        return self.line_means(chance, lines) / scale

    def surprise(self, model: MapModel) -> float:
        """How far the measurements depart from the forecast against its own spread: the RMS
        of the cells' measured value - prior over the RMS of the pre-mission prior sd at the
        same cells (about 1 or less where the forecast is right to within its spread; NaN
        before any measurement)."""
        if self.prior_c is None or self.prior_sd_c is None:
            raise ValueError("the surprise needs the prior mean and the pre-mission prior sd")
        obs = model.observations
        if not obs:
            return math.nan
        where = tuple(np.array(ix) for ix in zip(*(
            ((o.layer,) if self.prior_c.ndim == 3 else ()) + tuple(o.cell) for o in obs),
            strict=True))
        departure = np.array([o.value_c for o in obs]) - self.prior_c[where]
        sd = self.prior_sd_c[where]
        ok = np.isfinite(departure) & np.isfinite(sd)
        if not ok.any() or not np.mean(sd[ok] ** 2) > 0:
            return math.nan
        return float(np.sqrt(np.mean(departure[ok] ** 2) / np.mean(sd[ok] ** 2)))

    def pull_gate(self, model: MapModel) -> float:
        """The pulls' share with ``pull_gate = "surprise"``: 0 while the measurements sit
        within the forecast's own spread (surprise <= 1), rising to 1 at twice it."""
        return self.gate_of(self.surprise(model))

    @staticmethod
    def gate_of(surprise: float) -> float:
        """:meth:`pull_gate` of a surprise (0 before any measurement)."""
        return float(np.clip(surprise - 1.0, 0.0, 1.0)) if math.isfinite(surprise) else 0.0

    def next_line(self, ctx: DecisionContext, state: PlannerState) -> int | None:
        """The first of the lines the remaining budget affords, placed by :meth:`line_weights`."""
        assert self._direction is not None and self._current is not None
        here = self._current
        segments = self._open_segments(ctx)
        open_lines = {self._line(s) for s in segments}
        ahead = [ln for ln in self.lines if (ln - here) * self._direction > 0 and ln in open_lines]
        if not ahead:
            return None
        cell_m = self.grid.cell_size_m
        far = ahead[-1] if self._direction > 0 else ahead[0]
        transit_m = abs(far - here) * cell_m
        lengths = {ln: sum(len(s) - 1 for s in segments if self._line(s) == ln) * cell_m
                   for ln in ahead}
        mean_line_m = float(np.mean(list(lengths.values())))
        budget = ctx.budget_m if ctx.budget_m is not None else math.inf
        n_lines = max(1, int((budget - transit_m) // max(mean_line_m, cell_m)))
        if n_lines >= len(ahead):
            return ahead[0] if self._direction > 0 else ahead[-1]
        order = ahead if self._direction > 0 else ahead[::-1]
        w = self.line_weights(state.model, order)
        pull = np.zeros(len(order))
        gate = 1.0
        if self.config.pull_gate == "surprise":
            surprise = self.surprise(state.model)
            gate = self.gate_of(surprise)
            ctx.notes.append(f"forecast surprise {surprise:.2f}: pulls x {gate:.2f}")
        if gate > 0 and self._pulls_on is not False:  # no work for pulls that cannot act
            if self.config.residual_weight > 0 and self.prior_c is not None:
                pull += self.config.residual_weight * self.residual_ratio(state.model, order)
            if self.config.hotspot_weight > 0:
                pull += self.config.hotspot_weight * self.hotspot_ratio(state.model, order)
            pull *= gate
        if np.ptp(pull) > 0:  # a pull alike on every line cannot move them
            step = len(order) / (n_lines + 0.5)
            u = self.gap_uncertainty(state.model, order, step)
            if self._pulls_on is None:  # the budget judged once, at the first pull
                self._pulls_on = u >= self.config.pull_min_gap_share
                if not self._pulls_on:
                    ctx.notes.append(f"budget dense (even lines leave {u:.2f} of the "
                                     "variance): lines stay even")
            if self._pulls_on:
                w = w * (1.0 + u * pull)
        if not w.sum() > 0:
            return order[0]
        # the line just driven is the centre of a share of the weight and n_lines more shares
        # lie ahead: the next line is one share on, the last half a share from the far side
        cum = np.cumsum(w) / w.sum()
        k = int(np.searchsorted(cum, 1.0 / (n_lines + 0.5)))
        return order[min(k, len(order) - 1)]

    def _route(self, ctx: DecisionContext, line: int) -> list[Cell]:
        """Transit to the nearer end of the line's nearest open segment, then along it."""
        reach = ctx.reach(True)
        best: list[Cell] = []
        best_key: tuple[float, int] | None = None
        for seg in self._open_segments(ctx):
            if self._line(seg) != line:
                continue
            for order in (seg, seg[::-1]):
                entry = order[0]
                d = float(reach.dist_m[entry])
                key = (d, -len(seg))
                if not math.isfinite(d) or (best_key is not None and key >= best_key):
                    continue
                if entry == ctx.start:
                    path = list(order[1:])
                else:
                    transit = reach.path_to(entry)
                    if not transit:
                        continue
                    path = transit + list(order[1:])
                best_key, best = key, path
        cell_m = self.grid.cell_size_m
        budget = ctx.budget_m
        if budget is not None:
            while best and path_length_m(ctx.start, best, cell_m) > budget + 1e-6:
                best = best[:-1]
        return best
