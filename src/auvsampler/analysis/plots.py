"""Every post-mission figure of a run folder (matplotlib, no pyplot, no screen), rendered or saved
together.

Each ``fig_*`` function takes a :class:`RunFolder` and returns a ``matplotlib.figure.Figure``, or
raises :class:`NothingToPlotError` when the run lacks the data (e.g. a real mission has no truth).
All temperature maps of a run share one colour scale, as in the thesis's figures. A volume run
(several depth layers) draws these maps at its first layer and adds :data:`VOLUME_FIGURES`: its
layers (one figure per :data:`~auvsampler.analysis.layer_maps.LAYERS_PER_FIGURE` layers, each row
on its own scale), the sections along the tracks and the profiles sampled.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from matplotlib.figure import Figure

from auvsampler.analysis.check_figures import fig_calibration, fig_measured
from auvsampler.analysis.depth_views import fig_profiles, fig_sections
from auvsampler.analysis.field_maps import fig_error, fig_fields, fig_prediction, fig_sd
from auvsampler.analysis.layer_maps import fig_layers, layer_figure_names, layer_groups
from auvsampler.analysis.metrics_figure import fig_metrics
from auvsampler.analysis.plot_data import NothingToPlotError, is_volume, temperature_scale
from auvsampler.analysis.salinity_figure import fig_salinity
from auvsampler.analysis.track_maps import fig_samples, fig_tracks
from auvsampler.runs import RunFolder

FIGURES: dict[str, Callable[..., Figure]] = {
    "fields": fig_fields,
    "samples": fig_samples,
    "tracks": fig_tracks,
    "prediction": fig_prediction,
    "sd": fig_sd,
    "error": fig_error,
    "metrics": fig_metrics,
    "measured": fig_measured,
    "calibration": fig_calibration,
    "salinity": fig_salinity,
}
VOLUME_FIGURES: dict[str, Callable[..., Figure]] = {
    "sections": fig_sections,
    "profiles": fig_profiles,
}
"""The figures a volume run adds after the layer figures (``layers``, or ``layers-A-B``)."""
_SHARED_SCALE = {"fields", "samples", "tracks", "prediction", "sections"}
"""Figures on one colour scale: the maps on their layer's (the first), sections on the
volume's."""


@dataclass
class FigureSet:
    """What :func:`save_figures` wrote, and why any figure was left out."""

    written: dict[str, Path] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)


def render_figures(run: RunFolder) -> dict[str, Figure | str]:
    """Every figure the run supports: {name: Figure} or {name: reason it was left out}."""
    norm = temperature_scale(run)  # sections span every layer
    surface = temperature_scale(run, layer=0)  # the maps draw the first layer
    makers: list[tuple[str, Callable[..., Figure], tuple]] = [
        (name, make, ()) for name, make in FIGURES.items()]
    if is_volume(run):
        n = run.grid.n_layers
        makers += [(name, fig_layers, (layers,))
                   for name, layers in zip(layer_figure_names(n), layer_groups(n), strict=True)]
        makers += [(name, make, ()) for name, make in VOLUME_FIGURES.items()]
    out: dict[str, Figure | str] = {}
    for name, make, extra in makers:
        try:
            scale = norm if name in VOLUME_FIGURES else surface
            out[name] = make(run, scale, *extra) if name in _SHARED_SCALE else make(run, *extra)
        except NothingToPlotError as exc:
            out[name] = str(exc)
    return out


def figure_png(fig: Figure, dpi: int = 110) -> bytes:
    """A figure as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def save_figures(run: RunFolder, out_dir: str | Path, dpi: int = 130) -> FigureSet:
    """Write every supported figure as ``out_dir/<name>.png``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = FigureSet()
    for name, fig in render_figures(run).items():
        if isinstance(fig, str):
            result.skipped[name] = fig
            continue
        path = out / f"{name}.png"
        fig.savefig(path, dpi=dpi)
        result.written[name] = path
    return result
