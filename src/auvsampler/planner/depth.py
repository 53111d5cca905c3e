"""Depth plans on a grid of several depth layers: at which depths each leg is flown.

A planner chooses the leg (where to go) on the layers' columns: a volume score of the
objective becomes the best layer's score in each column (:func:`column_max`), a volume sd or
mean its average over the column's sea layers (:func:`column_mean`). :class:`DepthPlanning`
then gives the chosen leg a depth plan, one of

* hold layer ``k`` (the waypoint's ``depth_m`` is ``depths_m[k]``), for every layer that is
  sea in every cell of the leg;
* a yo-yo over the layers' span (``yoyo_m = (shallowest, deepest)``, the deepest being the
  deepest layer that is sea all along the leg).

Each plan is flown from the depth the vehicle is at when the leg starts, changing depth at
the vehicle's pitch limit (:func:`~auvsampler.depth_profile.leg_profile`); the 3-D
cells (cell, layer) its track passes are what it samples (one observation per 3-D cell and
visit). ``[planner] depth = "adaptive"`` scores each plan: for ``variance_reduction`` /
``sd_reduction`` by the joint reduction of those cells (``path_variance_reductions``, the
covariance of all plans' cells read at once), for the other objectives by the sum over them of
the volume score less its lowest value. The best held layer is taken (ties keep the layer the
vehicle is at, then the shallower layer) unless the yo-yo scores at least ``yoyo_gain_factor``
(default 1: the plan that scores best) times as much. A yo-yo always scores at least the best
hold when it passes every layer in every cell (an observation of each layer in each cell,
against one layer's), so by default a layer is held where a yo-yo cannot pass every layer (a
bottom too shallow along the leg) or gains nothing over it; a larger factor holds a layer
where one layer explains the others (a long vertical correlation range). ``"yoyo"`` always
flies the yo-yo, ``"layer"`` (no depth plan) holds the vehicle's ``depth_m``. A leg starts at
the state's ``depth_m`` (the shallowest layer when None). When the yo-yo's 3-D cells include
every hold's, a variance or sd reduction cannot score a hold above it and, with a factor of at
most 1, it is taken without scoring (:meth:`DepthChooser.yoyo_covers_holds`).

Three settings give the surface more time or let the learned model shorten the yo-yo:
``yoyo_dwell_m`` flies every yo-yo that far level at its shallow depth after each climb;
``yoyo_span_tolerance`` offers yo-yos from the surface down to each shallower layer too and
flies the shallowest whose reduction is within that share of the full one's;
``surface_hold_share`` holds the surface layer instead of the chosen yo-yo where that removes at
least that share of the yo-yo's reduction. Either of the last two has every plan scored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from auvsampler.depth_profile import DepthPlan, LegProfile, leg_profile
from auvsampler.grid import Cell, MissionGrid
from auvsampler.model import FieldModel
from auvsampler.planner.objectives import (
    Objective,
    SdReductionObjective,
    VarianceReductionObjective,
)
from auvsampler.planner.state import Decision, Planner, PlannerState


def column_max(values: np.ndarray) -> np.ndarray:
    """A volume (n_layers, nx, ny) as its best layer's value per column (NaN where no layer
    is finite); a 2-D array as it is."""
    arr = np.asarray(values, float)
    if arr.ndim == 2:
        return arr
    finite = np.isfinite(arr)
    best = np.where(finite, arr, -np.inf).max(axis=0)
    return np.where(finite.any(axis=0), best, np.nan)


def column_mean(values: np.ndarray) -> np.ndarray:
    """A volume as the mean of each column's finite values (NaN where none); 2-D as it is."""
    arr = np.asarray(values, float)
    if arr.ndim == 2:
        return arr
    finite = np.isfinite(arr)
    n = finite.sum(axis=0)
    total = np.where(finite, arr, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, total / np.maximum(n, 1), np.nan)


@dataclass(frozen=True)
class DepthOption:
    """One way to fly a leg, a candidate: its depth ``plan``, the 3-D cells
    (``cells``/``layers``) its track passes, and ``gain``, its objective value."""

    label: str
    plan: DepthPlan
    cells: tuple[Cell, ...]
    layers: tuple[int, ...]
    gain: float = 0.0


class DepthChooser:
    """Depth plans of legs on one grid, scored by an objective (see the module docstring)."""

    def __init__(self, grid: MissionGrid, objective: Objective, mode: str,
                 max_pitch_deg: float, yoyo_gain_factor: float = 1.0,
                 yoyo_dwell_m: float = 0.0, yoyo_span_tolerance: float = 0.0,
                 surface_hold_share: float = 0.0) -> None:
        if grid.n_layers < 2:
            raise ValueError("depth plans need a grid of several depth layers")
        if not 0.0 < max_pitch_deg <= 90.0:
            raise ValueError(f"max_pitch_deg={max_pitch_deg} must be in (0, 90]")
        if not (math.isfinite(yoyo_dwell_m) and yoyo_dwell_m >= 0.0):
            raise ValueError(f"yoyo_dwell_m={yoyo_dwell_m} must be a distance >= 0 m")
        if not 0.0 <= yoyo_span_tolerance < 1.0:
            raise ValueError(f"yoyo_span_tolerance={yoyo_span_tolerance} must be in [0, 1)")
        if not 0.0 <= surface_hold_share <= 1.0:
            raise ValueError(f"surface_hold_share={surface_hold_share} must be in [0, 1]")
        self.surface_hold_share = float(surface_hold_share)
        self.yoyo_dwell_m = float(yoyo_dwell_m)
        self.yoyo_span_tolerance = float(yoyo_span_tolerance)
        self.grid = grid
        self.objective = objective
        self.mode = mode
        self.max_pitch_deg = float(max_pitch_deg)
        self.yoyo_gain_factor = float(yoyo_gain_factor)
        self.depths_m = np.asarray(grid.depths_m, float)
        self.deepest = grid.layer_ocean.sum(axis=0) - 1
        """Index of each column's deepest sea layer (-1 on land): sea layers are contiguous
        from the surface, land below the bottom."""
        gaps = np.diff(self.depths_m)
        slope = math.sin(math.radians(self.max_pitch_deg))
        self._step_m = min(grid.cell_size_m / 4.0, float(gaps.min()) / slope / 2.0)

    def plans(self, start: Cell, end: Cell, start_depth_m: float) -> list[DepthOption]:
        """The leg's candidate plans, in tie-break order (the layer of ``start_depth_m``
        first, the other layers shallow to deep, then with a span tolerance the yo-yos from
        the surface to a shallower layer, shallow to deep, and the full yo-yo last)."""
        track, s_m = self._track(start, end)
        sea = ~self.grid.land[track[:, 0], track[:, 1]]
        deepest = int(self.deepest[track[sea, 0], track[sea, 1]].min()) if sea.any() else 0
        deepest = max(deepest, 0)
        here = self._nearest_layer(start_depth_m)
        length_m = float(s_m[-1])
        out = []
        if self.mode == "adaptive" or deepest == 0:
            for k in sorted(range(deepest + 1), key=lambda k: (k != here, k)):
                d = float(self.depths_m[k])
                profile = leg_profile(start_depth_m, d, None, length_m, self.max_pitch_deg)
                out.append(self._plan(f"layer {k} ({d:g} m)", d, None, profile, track, s_m))
        narrow = self.mode == "adaptive" and self.yoyo_span_tolerance > 0.0
        for bottom in range(1 if narrow else deepest, deepest + 1):
            yoyo = (float(self.depths_m[0]), float(self.depths_m[bottom]))
            profile = leg_profile(start_depth_m, yoyo[0], yoyo, length_m, self.max_pitch_deg,
                                  dwell_m=self.yoyo_dwell_m)
            out.append(self._plan(f"yo-yo {yoyo[0]:g}-{yoyo[1]:g} m", profile.end_depth_m,
                                  yoyo, profile, track, s_m))
        return out

    def choose(self, model: FieldModel, visited: np.ndarray, start: Cell, end: Cell,
               start_depth_m: float) -> DepthOption:
        """The plan of the leg from ``start`` to ``end``: the best held layer (first of equals)
        unless the yo-yo scores ``yoyo_gain_factor`` times as much; with a span tolerance
        that yo-yo is the one of the shallowest deep turn that scores at least ``1 -
        yoyo_span_tolerance`` times the full yo-yo."""
        plans = self.plans(start, end, start_depth_m)
        if len(plans) == 1:
            return plans[0]
        if self.yoyo_covers_holds(plans):
            # a volume GP folds the observations it holds into its posterior when first read:
            # reading it here, as scoring would, keeps those folds (and the map's round-off)
            model.sd_grid()
            return plans[-1]
        scored = [replace(p, gain=g)
                  for p, g in zip(plans, self._gains(model, visited, plans), strict=True)]
        holds = [p for p in scored if p.plan.yoyo_m is None]
        yoyos = [p for p in scored if p.plan.yoyo_m is not None]
        if not holds:
            return self._yoyo_within_tolerance(yoyos)
        best = holds[0]
        for p in holds[1:]:
            if p.gain > best.gain * (1.0 + 1e-9) + 1e-300:
                best = p
        if yoyos:
            yoyo = self._yoyo_within_tolerance(yoyos)
            if yoyo.gain >= self.yoyo_gain_factor * best.gain:
                surface = next((p for p in holds if p.plan.depth_m == self.depths_m[0]), None)
                if (self.surface_hold_share > 0.0 and surface is not None
                        and surface.gain >= self.surface_hold_share * yoyo.gain):
                    return surface
                return yoyo
        return best

    def _yoyo_within_tolerance(self, yoyos: list[DepthOption]) -> DepthOption:
        """The first (shallowest-turning) of ``yoyos`` scoring at least ``1 -
        yoyo_span_tolerance`` times the last (the full span)."""
        floor = (1.0 - self.yoyo_span_tolerance) * yoyos[-1].gain
        return next(p for p in yoyos if p.gain >= floor)

    def yoyo_covers_holds(self, plans: list[DepthOption]) -> bool:
        """Whether the yo-yo of ``plans`` (the last) is chosen without scoring: the objective
        is a variance or sd reduction, ``yoyo_gain_factor <= 1`` and every held layer's 3-D
        cells are among the yo-yo's. Observing more cells removes at least as much variance
        (and sd) from a GP posterior, so the yo-yo scores at least every hold and is the
        plan :meth:`choose` takes after scoring them all."""
        if (self.yoyo_gain_factor > 1.0 or self.yoyo_span_tolerance > 0.0
                or self.surface_hold_share > 0.0 or plans[-1].plan.yoyo_m is None):
            return False
        if not isinstance(self.objective, VarianceReductionObjective | SdReductionObjective):
            return False
        yoyo = set(zip(plans[-1].cells, plans[-1].layers, strict=True))
        return all(yoyo.issuperset(zip(p.cells, p.layers, strict=True)) for p in plans[:-1])

    # -- internals ----------------------------------------------------------------------------
    def _nearest_layer(self, depth_m: float) -> int:
        return int(np.abs(self.depths_m - float(depth_m)).argmin())

    def _track(self, start: Cell, end: Cell) -> tuple[np.ndarray, np.ndarray]:
        """The (ix, iy) of points every ``_step_m`` along the leg (its start too) and their
        distances from the start (m)."""
        e0, n0 = (float(v) for v in self.grid.cell_east_north_m(*start))
        e1, n1 = (float(v) for v in self.grid.cell_east_north_m(*end))
        length_m = math.hypot(e1 - e0, n1 - n0)
        f = np.linspace(0.0, 1.0, max(2, int(math.ceil(length_m / self._step_m)) + 1))
        ix, iy = self.grid.cell_of_east_north(e0 + f * (e1 - e0), n0 + f * (n1 - n0))
        ix = np.clip(np.asarray(ix, int), 0, self.grid.nx - 1)
        iy = np.clip(np.asarray(iy, int), 0, self.grid.ny - 1)
        return np.stack([ix, iy], axis=1), f * length_m

    def _plan(self, label: str, depth_m: float, yoyo_m: tuple[float, float] | None,
              profile: LegProfile, track: np.ndarray, s_m: np.ndarray) -> DepthOption:
        layer = np.abs(profile.depth_at(s_m)[:, None] - self.depths_m[None, :]).argmin(axis=1)
        sea = self.grid.layer_ocean[layer, track[:, 0], track[:, 1]]
        pairs = dict.fromkeys(zip(track[sea, 0].tolist(), track[sea, 1].tolist(),
                                  layer[sea].tolist(), strict=True))
        cells = tuple((ix, iy) for ix, iy, _ in pairs)
        layers = tuple(k for _, _, k in pairs)
        dwell_m = self.yoyo_dwell_m if yoyo_m is not None else 0.0
        return DepthOption(label, DepthPlan(float(depth_m), yoyo_m, float(profile.end_depth_m),
                                            dwell_m), cells, layers)

    def _gains(self, model: FieldModel, visited: np.ndarray, plans: list[DepthOption]
               ) -> list[float]:
        """The value of each plan on the model as it stands."""
        objective = self.objective
        if isinstance(objective, VarianceReductionObjective | SdReductionObjective):
            reduce = (model.path_variance_reductions
                      if isinstance(objective, VarianceReductionObjective)
                      else model.path_sd_reductions)
            gains = reduce([(p.cells, p.layers) for p in plans], objective.noise_var_c2)
            return [max(0.0, float(g)) for g in gains]
        scores = np.asarray(objective.score_grid(model, visited), float)
        finite = np.isfinite(scores)
        floor = float(scores[finite].min()) if finite.any() else 0.0
        per_cell = np.where(finite, scores - floor, 0.0)
        out = []
        for plan in plans:
            ix, iy = zip(*plan.cells, strict=True) if plan.cells else ((), ())
            out.append(float(per_cell[list(plan.layers), list(ix), list(iy)].sum()))
        return out


class DepthPlanning:
    """A planner whose legs get depth plans: it asks ``inner`` where to go, then
    :class:`DepthChooser` how deep (see the module docstring)."""

    def __init__(self, inner: Planner, chooser: DepthChooser) -> None:
        self.inner = inner
        self.chooser = chooser

    @property
    def plans_ahead(self) -> bool:
        return bool(getattr(self.inner, "plans_ahead", True))

    def decide(self, state: PlannerState) -> Decision:
        decision = self.inner.decide(state)
        if decision.waypoint is None:
            return decision
        start = (int(state.cell[0]), int(state.cell[1]))
        depth = (self.chooser.grid.depths_m[0] if state.depth_m is None
                 else float(state.depth_m))
        option = self.chooser.choose(state.model, state.visited, start, decision.waypoint,
                                     depth)
        return replace(decision, depth_plan=option.plan,
                       notes=(*decision.notes, f"depth: {option.label}"))
