"""The ``[planner]`` table of a mission file as a validated dataclass.

Every key is optional; unknown keys and bad values raise :class:`ValueError` naming the key.
Per-vehicle overrides are further tables merged over the mission's (:meth:`from_tables`).
Keys, defaults and meaning::

    planner = "lookahead"             # "greedy" (the seed's myopic choice) or "lookahead"
    objective = "variance_reduction"  # max_temperature, min_temperature, max_abs_gradient,
                                      # max_gradient, min_gradient, variance_reduction, ucb,
                                      # expected_improvement, mix
    mix = {}                          # objective = weight, for objective = "mix"
    gradient_bearing_deg = 0.0        # bearing of the signed gradient (0 north, 90 east)
    kappa = 2.0                       # ucb: mean + kappa * sd
    ei_xi_c = 0.0                     # expected_improvement: margin over the incumbent, C
    value_seek = "max"                # ucb / expected_improvement: warm ("max") or cold ("min")
    noise_var_c2 = 2.5e-5             # noise variance assumed by variance_reduction, C^2
    uncertainty_cap_sd_c = 0.0        # cells with posterior sd below this are excluded (0: off)
    exclude_visited = true            # visited cells are not candidates
    visited_as_obstacles = true       # paths avoid visited cells (the seed's A* obstacles)
    allow_transit = true              # ...unless nothing is reachable otherwise
    partition = "none"                # none, halves_ns, halves_ew, quadrants, strips_ns,
                                      # strips_ew, voronoi
    region_part = (unset)             # part name or index; unset: vehicle_index mod parts
    leave_region_when_done = true     # sample elsewhere once the own region is exhausted
    peer_exclusion = "none"           # none, quadrant (of a peer's destination), radius
    peer_exclusion_radius_m = 1000.0  # for peer_exclusion = "radius"
    peer_exclusion_from_iteration = 0 # first decision (0-based) that applies the exclusion
    safety_radius_m = 0.0             # keep targets and paths this far from peers (0: off)
    opening_cell = (unset)            # [ix, iy] to head for first
    opening_iterations = 0            # ...during decisions 0 .. N-1, until it is visited
    step_cells = 1                    # path cells per waypoint; 0: the first straight leg
    path_search = "astar"             # astar (pathfinding package, the seed's) or dijkstra
    horizon_cells = 8                 # look-ahead: plan length, in cell sizes
    max_leg_cells = 6                 # look-ahead: longest straight leg
    beam_width = 8                    # look-ahead: plans kept per depth
    time_budget_s = 1.0               # look-ahead: planning time limit per decision (safety cap)
    max_evaluations = 2000            # look-ahead: plans scored per decision (deterministic bound)
    distance_normalised = true        # look-ahead: score plans by gain per metre
    depth = "adaptive"                # several depth layers: "adaptive" (each leg holds the
                                      # layer or flies the yo-yo that scores best), "yoyo"
                                      # (every leg a yo-yo over the layers), "layer" (hold
                                      # the vehicle's depth_m)
    yoyo_gain_factor = 1.0            # adaptive: a yo-yo must score this many times the best
                                      # held layer (1: the plan that scores best)
    residual_weight = 0.0             # sweep: lines ahead closer where the map has moved from
                                      # the forecast (weight 1 + w * u * |mean - prior| / its
                                      # region mean, u the variance left between even lines)

Iterations count this vehicle's decisions from 0, so the thesis's "from the second iteration"
is ``peer_exclusion_from_iteration = 1``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from auvsampler.grid import Cell

PLANNERS = ("greedy", "lookahead", "transects", "sweep")
OBJECTIVES = (
    "max_temperature",
    "min_temperature",
    "max_abs_gradient",
    "max_gradient",
    "min_gradient",
    "variance_reduction",
    "sd_reduction",
    "ucb",
    "expected_improvement",
    "mix",
)
MIXABLE_OBJECTIVES = tuple(name for name in OBJECTIVES if name != "mix")
PARTITIONS = ("none", "halves_ns", "halves_ew", "quadrants", "strips_ns", "strips_ew", "voronoi")
PEER_EXCLUSIONS = ("none", "quadrant", "radius")
PATH_SEARCHES = ("astar", "dijkstra")
LEG_DIRECTIONS = ("all", "axes")
TRANSECT_AXES = ("ns", "ew", "auto")
SEEKS = ("max", "min")
DEPTH_MODES = ("adaptive", "yoyo", "layer")


@dataclass(frozen=True)
class PlannerConfig:
    """How one vehicle chooses its next waypoint (see the package docstring for the semantics)."""

    planner: str = "lookahead"
    objective: str = "variance_reduction"
    mix: dict[str, float] = field(default_factory=dict)
    gradient_bearing_deg: float = 0.0
    kappa: float = 2.0
    ei_xi_c: float = 0.0
    value_seek: str = "max"
    noise_var_c2: float = 2.5e-5
    uncertainty_cap_sd_c: float = 0.0
    exclude_visited: bool = True
    visited_as_obstacles: bool = True
    allow_transit: bool = True
    partition: str = "none"
    region_part: str | int | None = None
    leave_region_when_done: bool = True
    peer_exclusion: str = "none"
    peer_exclusion_radius_m: float = 1000.0
    peer_exclusion_from_iteration: int = 0
    safety_radius_m: float = 0.0
    opening_cell: Cell | None = None
    opening_iterations: int = 0
    step_cells: int = 1
    path_search: str = "astar"
    horizon_cells: int = 8
    max_leg_cells: int = 6
    leg_directions: str = "all"
    transect_axis: str = "ns"
    pilot_spacing_factor: float = 2.0
    spacing_exponent: float = 0.5
    sweep_passes: int = 1
    beam_width: int = 8
    time_budget_s: float = 1.0
    max_evaluations: int = 2000
    distance_normalised: bool = True
    depth: str = "adaptive"
    yoyo_gain_factor: float = 1.0
    residual_weight: float = 0.0

    def __post_init__(self) -> None:
        _check_choice("planner", self.planner, PLANNERS)
        _check_choice("objective", self.objective, OBJECTIVES)
        _check_choice("value_seek", self.value_seek, SEEKS)
        _check_choice("partition", self.partition, PARTITIONS)
        _check_choice("peer_exclusion", self.peer_exclusion, PEER_EXCLUSIONS)
        _check_choice("path_search", self.path_search, PATH_SEARCHES)
        _check_choice("leg_directions", self.leg_directions, LEG_DIRECTIONS)
        _check_choice("transect_axis", self.transect_axis, TRANSECT_AXES)
        _check_choice("depth", self.depth, DEPTH_MODES)
        if not isinstance(self.mix, dict):
            raise ValueError(f"planner.mix must be a table of objective = weight, got {self.mix!r}")
        mix = {}
        for name, weight in self.mix.items():
            _check_choice("mix key", name, MIXABLE_OBJECTIVES)
            mix[name] = _as_float(f"mix.{name}", weight, minimum=0.0)
        if self.objective == "mix" and not any(w > 0 for w in mix.values()):
            raise ValueError("planner.objective = 'mix' needs planner.mix with a positive weight")
        object.__setattr__(self, "mix", mix)
        for name, minimum, strict in (
            ("gradient_bearing_deg", None, False),
            ("kappa", 0.0, False),
            ("ei_xi_c", 0.0, False),
            ("noise_var_c2", 0.0, True),
            ("uncertainty_cap_sd_c", 0.0, False),
            ("peer_exclusion_radius_m", 0.0, False),
            ("safety_radius_m", 0.0, False),
            ("time_budget_s", 0.0, False),
            ("pilot_spacing_factor", 0.0, False),
            ("spacing_exponent", 0.0, False),
            ("yoyo_gain_factor", 0.0, True),
            ("residual_weight", 0.0, False),
        ):
            value = _as_float(name, getattr(self, name), minimum=minimum, strict=strict)
            object.__setattr__(self, name, value)
        for name, minimum in (
            ("peer_exclusion_from_iteration", 0),
            ("opening_iterations", 0),
            ("step_cells", 0),
            ("horizon_cells", 1),
            ("max_leg_cells", 1),
            ("sweep_passes", 1),
            ("beam_width", 1),
            ("max_evaluations", 1),
        ):
            _check_int(name, getattr(self, name), minimum)
        if self.sweep_passes > 2:
            raise ValueError(f"planner.sweep_passes must be 1 or 2, got {self.sweep_passes}")
        for name in ("exclude_visited", "visited_as_obstacles", "allow_transit",
                     "leave_region_when_done", "distance_normalised"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"planner.{name} must be true or false, got "
                                 f"{getattr(self, name)!r}")
        if self.region_part is not None and (
            isinstance(self.region_part, bool) or not isinstance(self.region_part, str | int)
        ):
            raise ValueError(f"planner.region_part must be a part name or index, got "
                             f"{self.region_part!r}")
        if self.opening_cell is not None:
            cell = self.opening_cell
            if (
                not isinstance(cell, list | tuple)
                or len(cell) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in cell)
            ):
                raise ValueError(f"planner.opening_cell must be [ix, iy] (two integers), got "
                                 f"{cell!r}")
            object.__setattr__(self, "opening_cell", (int(cell[0]), int(cell[1])))

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, table: dict[str, Any]) -> PlannerConfig:
        """Build from a parsed TOML table; unknown keys raise ValueError naming them."""
        if not isinstance(table, dict):
            raise ValueError(f"planner must be a table, got {type(table).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            raise ValueError(
                f"planner: unknown key {unknown[0]!r} (known keys: {', '.join(sorted(known))})"
            )
        return cls(**table)

    @classmethod
    def from_tables(cls, *tables: dict[str, Any] | None) -> PlannerConfig:
        """Merge tables left to right (later keys win; ``mix`` is replaced whole) and build."""
        merged: dict[str, Any] = {}
        for table in tables:
            if table is None:
                continue
            if not isinstance(table, dict):
                raise ValueError(f"planner must be a table, got {type(table).__name__}")
            merged.update(table)
        return cls.from_dict(merged)

    def to_dict(self) -> dict[str, Any]:
        """A TOML-ready table (keys whose value is None are left out)."""
        out = asdict(self)
        if self.opening_cell is not None:
            out["opening_cell"] = list(self.opening_cell)
        return {k: v for k, v in out.items() if v is not None}


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"planner.{name} must be one of {', '.join(choices)}, got {value!r}")


def _check_int(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"planner.{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"planner.{name} must be at least {minimum}, got {value}")


def _as_float(name: str, value: Any, minimum: float | None = None, strict: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"planner.{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"planner.{name} must be finite, got {value}")
    if minimum is not None and (value <= minimum if strict else value < minimum):
        bound = "greater than" if strict else "at least"
        raise ValueError(f"planner.{name} must be {bound} {minimum:g}, got {value:g}")
    return value
