"""The ``[planner]`` table of a mission file as a validated dataclass.

Every key is optional; unknown keys and bad values raise a ``ConfigError`` (a ValueError)
naming the key.
Per-vehicle overrides are further tables merged over the mission's (:meth:`from_tables`).
Each key is one field of :class:`PlannerConfig` declared with
:func:`~auvsampler.settings.setting` (its default, bounds and meaning); the configuration
reference (``docs/configuration.md``) is generated from them.

Iterations count this vehicle's decisions from 0, so the thesis's "from the second iteration"
is ``peer_exclusion_from_iteration = 1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from auvsampler.grid import Cell
from auvsampler.settings import (
    ConfigError,
    check_number,
    check_settings,
    read_settings,
    setting,
    settings_dict,
)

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
RESIDUAL_SIDES = ("both", "warm", "cold")
PULL_GATES = ("none", "surprise")
"""Sweep: when the measurement-driven pulls act (``pull_gate``)."""
PARTITIONS = ("none", "halves_ns", "halves_ew", "quadrants", "strips_ns", "strips_ew", "voronoi")
PEER_EXCLUSIONS = ("none", "quadrant", "radius")
PATH_SEARCHES = ("astar", "dijkstra")
LEG_DIRECTIONS = ("all", "axes")
TRANSECT_AXES = ("ns", "ew", "auto")
SEEKS = ("max", "min")
DEPTH_MODES = ("adaptive", "yoyo", "layer")


def _mix(value: Any, name: str) -> dict[str, float]:
    """``objective = weight`` for ``objective = "mix"``: mixable objectives, weights >= 0."""
    if not isinstance(value, dict):
        raise ConfigError(f"{name} must be a table of objective = weight, got {value!r}")
    mix = {}
    for key, weight in value.items():
        if key not in MIXABLE_OBJECTIVES:
            raise ConfigError(f"{name} key must be one of {', '.join(MIXABLE_OBJECTIVES)}, "
                              f"got {key!r}")
        mix[key] = check_number(weight, f"{name}.{key}", minimum=0.0)
    return mix


def _region_part(value: Any, name: str) -> str | int | None:
    if value is not None and (isinstance(value, bool) or not isinstance(value, str | int)):
        raise ConfigError(f"{name} must be a part name or index, got {value!r}")
    return value


@dataclass(frozen=True)
class PlannerConfig:
    """``[planner]``: how a vehicle chooses its next waypoint (planners.md describes each)."""

    planner: str = setting("lookahead", choices=PLANNERS, doc=""""greedy" (the thesis's myopic
        choice), "lookahead", "transects" or "sweep" (planners.md).""")
    objective: str = setting("variance_reduction", choices=OBJECTIVES,
                             doc="What a cell is worth to visit (planners.md).")
    mix: dict[str, float] = setting(default_factory=dict, parse=_mix, kind="table",
                                    doc='objective = weight, for objective = "mix".')
    gradient_bearing_deg: float = setting(0.0, doc="""Bearing of the signed gradient (0 north,
        90 east).""")
    kappa: float = setting(2.0, minimum=0, doc="ucb: mean + kappa * sd.")
    ei_xi_c: float = setting(0.0, minimum=0,
                             doc="expected_improvement: margin over the incumbent.")
    value_seek: str = setting("max", choices=SEEKS, doc="""ucb / expected_improvement: warm
        ("max") or cold ("min").""")
    noise_var_c2: float = setting(2.5e-5, above=0, default_doc="[gp] noise_var_c2",
                                  doc="Noise variance assumed by variance_reduction.")
    uncertainty_cap_sd_c: float = setting(0.0, minimum=0, doc="""Cells with posterior sd below
        this are excluded (0: off).""")
    exclude_visited: bool = setting(True, doc="Visited cells are not candidates.")
    visited_as_obstacles: bool = setting(True, doc="""Paths avoid visited cells (the thesis's A*
        obstacles).""")
    allow_transit: bool = setting(True, doc="... unless nothing is reachable otherwise.")
    partition: str = setting("none", choices=PARTITIONS, doc="How the area is split between the "
                             "vehicles.")
    region_part: str | int | None = setting(None, parse=_region_part, kind="string | whole number",
                                            default_doc="vehicle index mod parts",
                                            doc="The vehicle's part: a name or an index.")
    leave_region_when_done: bool = setting(True, doc="""Sample elsewhere once the own region is
        exhausted.""")
    peer_exclusion: str = setting("none", choices=PEER_EXCLUSIONS, doc="""Cells refused near a
        peer's destination: its quadrant, or within peer_exclusion_radius_m.""")
    peer_exclusion_radius_m: float = setting(1000.0, minimum=0,
                                             doc='For peer_exclusion = "radius".')
    peer_exclusion_from_iteration: int = setting(0, minimum=0, doc="""First decision (0-based)
        that applies the exclusion.""")
    safety_radius_m: float = setting(0.0, minimum=0, doc="""Keep targets and paths this far from
        peers (0: off).""")
    opening_cell: Cell | None = setting(None, default_doc="none", doc="A cell to head for first.")
    opening_iterations: int = setting(0, minimum=0, doc="""... during decisions 0 .. N-1, until
        it is visited.""")
    step_cells: int = setting(1, minimum=0, doc="Path cells per waypoint; 0: the first straight "
                              "leg.")
    path_search: str = setting("astar", choices=PATH_SEARCHES, doc=""""astar" (pathfinding
        package, the thesis's) or "dijkstra".""")
    horizon_cells: int = setting(8, minimum=1, unit="cells", doc="Look-ahead: plan length.")
    max_leg_cells: int = setting(6, minimum=1, unit="cells",
                                 doc="Look-ahead: longest straight leg.")
    leg_directions: str = setting("all", choices=LEG_DIRECTIONS, doc="""Look-ahead: legs in
        every direction, or along the grid's axes only.""")
    transect_axis: str = setting("ns", choices=TRANSECT_AXES, doc="""Transects and sweep: lines
        north-south, east-west, or the axis the model's variability is reconstructed best
        along ("auto").""")
    pilot_spacing_factor: float = setting(2.0, minimum=0, doc="""Transects: the pilot lines'
        spacing, in line spacings.""")
    spacing_exponent: float = setting(0.5, minimum=0, doc="""Sweep: how much the lines crowd
        where the model varies (0: even).""")
    sweep_passes: int = setting(1, minimum=1, maximum=2, doc="""Sweep: 1, or 2 (every other line
        first).""")
    beam_width: int = setting(8, minimum=1, doc="Look-ahead: plans kept per depth.")
    time_budget_s: float = setting(1.0, minimum=0, doc="""Look-ahead: planning time limit per
        decision (a safety cap).""")
    max_evaluations: int = setting(2000, minimum=1, doc="""Look-ahead: plans scored per decision
        (a deterministic bound).""")
    distance_normalised: bool = setting(True, doc="Look-ahead: score plans by gain per metre.")
    depth: str = setting("adaptive", choices=DEPTH_MODES, doc="""Several depth layers:
        "adaptive" (each leg holds the layer or flies the yo-yo that scores best), "yoyo" (every
        leg a yo-yo over the layers), "layer" (hold the vehicle's depth_m).""")
    yoyo_gain_factor: float = setting(1.0, above=0, doc="""Adaptive: a yo-yo must score this many
        times the best held layer (1: the plan that scores best).""")
    yoyo_dwell_m: float = setting(0.0, minimum=0, unit="m", doc="""Several layers: every yo-yo
        flies this far level at its shallow depth at each shallow turn (more samples of the
        surface; 0: none).""")
    yoyo_span_tolerance: float = setting(0.0, minimum=0, maximum=0.99, doc="""Adaptive: the
        yo-yo turns at the shallowest layer whose yo-yo removes at least 1 - this share of the
        full yo-yo's variance under the learned model (0: always the full span).""")
    surface_hold_share: float = setting(0.0, minimum=0, maximum=1, doc="""Adaptive: a leg the
        yo-yo would fly holds the surface layer instead where that removes at least this share
        of the yo-yo's variance under the learned model (0: never).""")
    residual_weight: float = setting(0.0, minimum=0, doc="""Sweep: lines ahead closer where the
        map has moved from the forecast (weight 1 + w * u * |mean - prior| / its region mean, u
        the variance left between even lines).""")
    hotspot_weight: float = setting(0.0, minimum=0, doc="""Sweep: lines ahead closer where the
        map says the water may be among the warmest tenth (weight 1 + u * (residual_weight * R +
        hotspot_weight * H), H the line's mean chance over its region mean).""")
    residual_side: str = setting("both", choices=RESIDUAL_SIDES, doc="""Sweep, with
        residual_weight: which departures from the forecast draw lines: "both" (|mean - prior|),
        "warm" (only water found warmer than forecast) or "cold".""")
    pull_gate: str = setting("none", choices=PULL_GATES, omit_default=True, doc="""Sweep, with
        residual_weight or hotspot_weight: "surprise" scales both pulls by min(1, max(0, S -
        1)), S the RMS departure from the forecast of the cells measured over the RMS of the
        forecast's own sd there before the mission: the pulls act where the measurements show
        the forecast wrong beyond its own spread, and the sweep covers evenly where it is right;
        "none": always.""")
    pull_min_gap_share: float = setting(0.0, minimum=0, maximum=1, omit_default=True,
                                        doc="""Sweep, with residual_weight or hotspot_weight:
        the pulls act only if, the first time they could move a line, even lines would leave
        at least this share of the variance between them (u, see residual_weight): a short
        budget follows the measurements, a dense one covers evenly to the end (0: always).""")

    def __post_init__(self) -> None:
        check_settings(self, "planner")
        if self.residual_side != "both" and not self.residual_weight > 0:
            raise ConfigError(f"planner.residual_side = {self.residual_side!r} needs "
                              "planner.residual_weight > 0")
        if self.pull_gate != "none" and not (self.residual_weight > 0
                                             or self.hotspot_weight > 0):
            raise ConfigError(f"planner.pull_gate = {self.pull_gate!r} needs "
                              "planner.residual_weight or planner.hotspot_weight > 0")
        if self.objective == "mix" and not any(w > 0 for w in self.mix.values()):
            raise ConfigError("planner.objective = 'mix' needs planner.mix with a positive "
                              "weight")

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, table: dict[str, Any]) -> PlannerConfig:
        """Build from a parsed TOML table; unknown keys raise ValueError naming them."""
        config: PlannerConfig = read_settings(cls, table, "planner")
        return config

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
        return settings_dict(self)

