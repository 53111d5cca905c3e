"""Objectives: what makes a cell (or a path) worth sampling.

Every objective turns a field model into a score grid of shape (nx, ny): higher is better, NaN
where a cell cannot be scored (land). Objectives that seek a minimum negate. For planners that
score whole paths, :meth:`Objective.evaluate` also gives a :class:`PathGain`: the value of
sampling a set of cells, zero for none and never negative.

Signed gradient: ``max_gradient`` / ``min_gradient`` use the directional derivative of the
posterior mean along a compass bearing (``gradient_bearing_deg``, 0 = north, 90 = east), in
degrees Celsius per metre: positive where the water warms in that direction. The thesis's
``numpy.gradient`` summed over both index axes is, up to a factor sqrt(2), bearing 315
(north-west, since ``ix`` grows westwards).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from auvsampler.grid import Cell
from auvsampler.model import FieldModel

_SQRT_2PI = math.sqrt(2.0 * math.pi)


@dataclass(frozen=True)
class PathGain:
    """The value of sampling cells: ``gain(cells)`` >= 0; ``scale`` is the best single cell's.
    ``prefixes``, when given, scores a path grown by each of several legs at every length of
    the leg at once (sharing the work they have in common): ``prefixes(base, legs)[i][j]``
    equals ``gain(base + legs[i][:j + 1])`` to round-off."""

    gain: Callable[[Sequence[Cell]], float]
    scale: float
    prefixes: Callable[[Sequence[Cell], Sequence[Sequence[Cell]]], list[list[float]]] | None \
        = None

    def __call__(self, cells: Sequence[Cell]) -> float:
        return self.gain(cells)

    def prefix_gains(self, base: Sequence[Cell], legs: Sequence[Sequence[Cell]]
                     ) -> list[list[float]]:
        """The gain of ``base`` followed by each prefix of each leg."""
        if self.prefixes is None:
            return [[self.gain([*base, *leg[: j + 1]]) for j in range(len(leg))]
                    for leg in legs]
        return self.prefixes(base, legs)


PrefixReductions = Callable[[Sequence[Cell], Sequence[Sequence[Cell]], float],
                            list[list[float]]]
"""reduce(base, legs, noise): a model's joint reduction of ``base`` followed by each prefix of
each leg (cells, none repeated)."""


def shared_prefixes(model: FieldModel, kind: str) -> PrefixReductions | None:
    """A model's ``path_prefixes()`` (:meth:`auvsampler.gp.queries.MapQueries.path_prefixes`)
    as a function of cells: the ``kind`` (``"variance"`` or ``"sd"``) reductions of a base
    path and each prefix of its legs, sharing the base's work until the model changes. None
    when the model has none."""
    if not hasattr(model, "path_prefixes"):
        return None

    def reduce(base: Sequence[Cell], legs: Sequence[Sequence[Cell]], noise_var_c2: float
               ) -> list[list[float]]:
        r, idx = model.path_state_indices(  # type: ignore[attr-defined]
            [(base, None), *((leg, None) for leg in legs)], noise_var_c2)
        return getattr(model.path_prefixes(), kind)(idx[0], idx[1:], r)

    return reduce


class ScoredField(ABC):
    """An objective evaluated on one model state."""

    scores: np.ndarray

    @abstractmethod
    def path_gain(self, candidates: np.ndarray) -> PathGain:
        """Gain of sampling cells, counting only ``candidates`` (bool (nx, ny))."""


@dataclass
class AdditiveField(ScoredField):
    """Path gain = sum over the new candidate cells of (score - lowest candidate score)."""

    scores: np.ndarray

    def path_gain(self, candidates: np.ndarray) -> PathGain:
        usable = candidates & np.isfinite(self.scores)
        if not usable.any():
            return PathGain(lambda cells: 0.0, 0.0)
        floor = float(self.scores[usable].min())
        per_cell = np.where(usable, self.scores - floor, 0.0)

        def gain(cells: Sequence[Cell]) -> float:
            unique = set(cells)
            if not unique:
                return 0.0
            ix, iy = zip(*unique, strict=True)
            return float(per_cell[list(ix), list(iy)].sum())

        return PathGain(gain, float(per_cell.max()))


class Objective(ABC):
    """Scores cells; ``name`` is the config name."""

    name: str = ""

    @abstractmethod
    def score_grid(self, model: FieldModel, visited: np.ndarray) -> np.ndarray:
        """Score of every cell (nx, ny): higher is better, NaN where undefined."""

    def evaluate(self, model: FieldModel, visited: np.ndarray) -> ScoredField:
        """Scores plus the path gain for look-ahead planning (additive by default)."""
        return AdditiveField(self.score_grid(model, visited))


class MeanObjective(Objective):
    """Highest (sign +1) or lowest (sign -1) predicted temperature: the thesis's objective."""

    def __init__(self, sign: float = 1.0) -> None:
        self.sign = 1.0 if sign >= 0 else -1.0
        self.name = "max_temperature" if self.sign > 0 else "min_temperature"

    def score_grid(self, model: FieldModel, visited: np.ndarray) -> np.ndarray:
        return self.sign * np.asarray(model.mean_grid(), float)


class AbsGradientObjective(Objective):
    """Largest magnitude of the gradient of the predicted temperature (C/m)."""

    name = "max_abs_gradient"

    def score_grid(self, model: FieldModel, visited: np.ndarray) -> np.ndarray:
        d_ix, d_iy = model.gradient_grid()
        return np.hypot(np.asarray(d_ix, float), np.asarray(d_iy, float))


class DirectionalGradientObjective(Objective):
    """Largest (sign +1) or smallest (sign -1) rate of warming along a compass bearing (C/m)."""

    def __init__(self, bearing_deg: float = 0.0, sign: float = 1.0) -> None:
        self.bearing_deg = float(bearing_deg)
        self.sign = 1.0 if sign >= 0 else -1.0
        self.name = "max_gradient" if self.sign > 0 else "min_gradient"

    def directional_derivative(self, model: FieldModel) -> np.ndarray:
        """dT/ds along the bearing in C/m (``ix`` grows westwards, so d/d east = -d/d ix)."""
        d_ix, d_iy = model.gradient_grid()
        b = math.radians(self.bearing_deg)
        return -np.asarray(d_ix, float) * math.sin(b) + np.asarray(d_iy, float) * math.cos(b)

    def score_grid(self, model: FieldModel, visited: np.ndarray) -> np.ndarray:
        return self.sign * self.directional_derivative(model)


@dataclass
class _JointReductionField(ScoredField):
    """Path gain = a model's joint reduction over the new candidate cells (``reduce(cells,
    noise)``: its ``path_variance_reduction`` or ``path_sd_reduction``)."""

    scores: np.ndarray
    reduce: Callable[[Sequence[Cell], float], float]
    noise_var_c2: float
    reduce_prefixes: PrefixReductions | None = None

    def path_gain(self, candidates: np.ndarray) -> PathGain:
        usable = candidates & np.isfinite(self.scores)
        scale = float(self.scores[usable].max()) if usable.any() else 0.0

        def gain(cells: Sequence[Cell]) -> float:
            chosen = [c for c in dict.fromkeys(cells) if usable[c]]
            if not chosen:
                return 0.0
            return max(0.0, float(self.reduce(chosen, self.noise_var_c2)))

        reduce_prefixes = self.reduce_prefixes
        if reduce_prefixes is None:
            return PathGain(gain, scale)

        def prefixes(base: Sequence[Cell], legs: Sequence[Sequence[Cell]]
                     ) -> list[list[float]]:
            chosen = [c for c in dict.fromkeys(base) if usable[c]]
            new: list[list[Cell]] = []
            counts: list[list[int]] = []  # each leg's new candidate cells up to each cell
            for leg in legs:
                held = set(chosen)
                cells: list[Cell] = []
                upto = []
                for c in leg:
                    if usable[c] and c not in held:
                        held.add(c)
                        cells.append(c)
                    upto.append(len(cells))
                new.append(cells)
                counts.append(upto)
            values = reduce_prefixes(chosen, new, self.noise_var_c2)
            base_gain = gain(chosen) if any(upto and upto[0] == 0 for upto in counts) else 0.0
            return [[max(0.0, float(v[n - 1])) if n else base_gain for n in upto]
                    for v, upto in zip(values, counts, strict=True)]

        return PathGain(gain, scale, prefixes)


class VarianceReductionObjective(Objective):
    """Total posterior variance (C^2, summed over the grid) one observation would remove.

    Along a path the gain is the joint reduction of all its new cells, so cells that tell the
    same thing are not counted twice.
    """

    name = "variance_reduction"

    def __init__(self, noise_var_c2: float) -> None:
        if not noise_var_c2 > 0:
            raise ValueError(f"noise_var_c2 must be positive, got {noise_var_c2}")
        self.noise_var_c2 = float(noise_var_c2)

    def score_grid(self, model: FieldModel, visited: np.ndarray) -> np.ndarray:
        return np.asarray(model.variance_reduction_grid(self.noise_var_c2), float)

    def evaluate(self, model: FieldModel, visited: np.ndarray) -> ScoredField:
        return _JointReductionField(self.score_grid(model, visited),
                                    model.path_variance_reduction, self.noise_var_c2,
                                    shared_prefixes(model, "variance"))


class SdReductionObjective(Objective):
    """Summed posterior sd (C, over the grid) an observation would remove: the expected gain
    in map MAE, since a Gaussian error's mean absolute value is proportional to its sd.

    Unlike variance reduction it does not favour high-variance water quadratically. Along a
    path the gain is joint, like :class:`VarianceReductionObjective`'s.
    """

    name = "sd_reduction"

    def __init__(self, noise_var_c2: float) -> None:
        if not noise_var_c2 > 0:
            raise ValueError(f"noise_var_c2 must be positive, got {noise_var_c2}")
        self.noise_var_c2 = float(noise_var_c2)

    def score_grid(self, model: FieldModel, visited: np.ndarray) -> np.ndarray:
        return np.asarray(model.sd_reduction_grid(self.noise_var_c2), float)

    def evaluate(self, model: FieldModel, visited: np.ndarray) -> ScoredField:
        return _JointReductionField(self.score_grid(model, visited),
                                    model.path_sd_reduction,
                                    self.noise_var_c2, shared_prefixes(model, "sd"))


class UCBObjective(Objective):
    """Upper confidence bound: mean + kappa * sd (seek 'min': -mean + kappa * sd)."""

    name = "ucb"

    def __init__(self, kappa: float = 2.0, sign: float = 1.0) -> None:
        if kappa < 0:
            raise ValueError(f"kappa must be non-negative, got {kappa}")
        self.kappa = float(kappa)
        self.sign = 1.0 if sign >= 0 else -1.0

    def score_grid(self, model: FieldModel, visited: np.ndarray) -> np.ndarray:
        mean = np.asarray(model.mean_grid(), float)
        sd = np.asarray(model.sd_grid(), float)
        return self.sign * mean + self.kappa * sd


class ExpectedImprovementObjective(Objective):
    """Expected improvement (C) over the incumbent, for hotspot (or cold-spot) seeking.

    The incumbent is the best posterior mean over the visited cells (the best seen so far,
    smoothed by the model), or over all sea cells before anything was visited; ``xi_c`` is a
    margin that favours exploration.
    """

    name = "expected_improvement"

    def __init__(self, xi_c: float = 0.0, sign: float = 1.0) -> None:
        if xi_c < 0:
            raise ValueError(f"xi_c must be non-negative, got {xi_c}")
        self.xi_c = float(xi_c)
        self.sign = 1.0 if sign >= 0 else -1.0

    def incumbent(self, mean: np.ndarray, visited: np.ndarray) -> float:
        seen = visited & np.isfinite(mean)
        pool = mean[seen] if seen.any() else mean[np.isfinite(mean)]
        return float(pool.max()) if pool.size else 0.0

    def score_grid(self, model: FieldModel, visited: np.ndarray) -> np.ndarray:
        mean = self.sign * np.asarray(model.mean_grid(), float)
        sd = np.asarray(model.sd_grid(), float)
        improvement = mean - self.incumbent(mean, np.asarray(visited, bool)) - self.xi_c
        with np.errstate(divide="ignore", invalid="ignore"):
            z = improvement / sd
            ei = improvement * ndtr(z) + sd * np.exp(-0.5 * z * z) / _SQRT_2PI
        no_sd = np.isfinite(mean) & ~(sd > 0)
        ei = np.where(no_sd, np.maximum(improvement, 0.0), ei)
        return np.where(np.isfinite(mean), np.maximum(ei, 0.0), np.nan)


@dataclass
class _MixField(ScoredField):
    scores: np.ndarray
    parts: list[tuple[ScoredField, float]]

    def path_gain(self, candidates: np.ndarray) -> PathGain:
        gains = [(part.path_gain(candidates), weight) for part, weight in self.parts]
        gains = [(g, w) for g, w in gains if g.scale > 0]

        def gain(cells: Sequence[Cell]) -> float:
            return float(sum(w * g(cells) / g.scale for g, w in gains))

        def prefixes(base: Sequence[Cell], legs: Sequence[Sequence[Cell]]
                     ) -> list[list[float]]:
            terms = [(g.prefix_gains(base, legs), g.scale, w) for g, w in gains]
            return [[float(sum(w * values[i][j] / scale for values, scale, w in terms))
                     for j in range(len(leg))] for i, leg in enumerate(legs)]

        shared = any(g.prefixes is not None for g, _ in gains)
        return PathGain(gain, float(sum(w for _, w in gains)), prefixes if shared else None)


class MixObjective(Objective):
    """Weighted sum of objectives, each rescaled to [0, 1] over the unvisited sea cells.

    Path gains are each divided by their best single cell's gain before weighting, so a term's
    weight means the same for one cell and for a path.
    """

    name = "mix"

    def __init__(self, terms: Sequence[tuple[Objective, float]]) -> None:
        self.terms = [(obj, float(w)) for obj, w in terms if w > 0]
        if not self.terms:
            raise ValueError("a mix objective needs at least one term with a positive weight")

    def score_grid(self, model: FieldModel, visited: np.ndarray) -> np.ndarray:
        return self.evaluate(model, visited).scores

    def evaluate(self, model: FieldModel, visited: np.ndarray) -> ScoredField:
        visited = np.asarray(visited, bool)
        parts = [(obj.evaluate(model, visited), w) for obj, w in self.terms]
        total = None
        for part, weight in parts:
            term = weight * _unit_range(part.scores, ~visited)
            total = term if total is None else total + term
        assert total is not None  # a mix has a term (PlannerConfig checks its weights)
        return _MixField(total, parts)


def _unit_range(scores: np.ndarray, where: np.ndarray) -> np.ndarray:
    """Scores mapped to [0, 1] by their range over ``where`` (all finite cells if empty)."""
    finite = np.isfinite(scores)
    pool = scores[finite & where] if (finite & where).any() else scores[finite]
    if pool.size == 0:
        return np.full(scores.shape, np.nan)
    lo, hi = float(pool.min()), float(pool.max())
    span = hi - lo
    if span <= 0:
        return np.where(finite, 0.0, np.nan)
    return (scores - lo) / span


def make_objective(
    name: str,
    *,
    gradient_bearing_deg: float = 0.0,
    kappa: float = 2.0,
    ei_xi_c: float = 0.0,
    value_seek: str = "max",
    noise_var_c2: float = 2.5e-5,
    mix: dict[str, float] | None = None,
) -> Objective:
    """The objective called ``name`` (the names of :data:`config.OBJECTIVES`)."""
    sign = 1.0 if value_seek == "max" else -1.0
    if value_seek not in ("max", "min"):
        raise ValueError(f"value_seek must be 'max' or 'min', got {value_seek!r}")
    simple: dict[str, Callable[[], Objective]] = {
        "max_temperature": lambda: MeanObjective(+1.0),
        "min_temperature": lambda: MeanObjective(-1.0),
        "max_abs_gradient": AbsGradientObjective,
        "max_gradient": lambda: DirectionalGradientObjective(gradient_bearing_deg, +1.0),
        "min_gradient": lambda: DirectionalGradientObjective(gradient_bearing_deg, -1.0),
        "variance_reduction": lambda: VarianceReductionObjective(noise_var_c2),
        "sd_reduction": lambda: SdReductionObjective(noise_var_c2),
        "ucb": lambda: UCBObjective(kappa, sign),
        "expected_improvement": lambda: ExpectedImprovementObjective(ei_xi_c, sign),
    }
    if name == "mix":
        if not mix:
            raise ValueError("objective 'mix' needs a table of objective = weight")
        terms = []
        for term_name, weight in mix.items():
            if term_name not in simple:
                raise ValueError(f"mix term must be one of {', '.join(simple)}, got {term_name!r}")
            terms.append((simple[term_name](), weight))
        return MixObjective(terms)
    if name not in simple:
        raise ValueError(f"objective must be one of {', '.join([*simple, 'mix'])}, got {name!r}")
    return simple[name]()
