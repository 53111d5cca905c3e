"""Every post-mission figure of a run folder (matplotlib, no pyplot, no screen), rendered or saved
together.

Each ``fig_*`` function takes a :class:`RunFolder` and returns a ``matplotlib.figure.Figure``, or
raises :class:`NothingToPlotError` when the run lacks the data (e.g. a real mission has no truth).
All temperature maps of a run share one colour scale, as in the seed's figures.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from matplotlib.figure import Figure

from auvsampler.analysis.field_maps import fig_error, fig_fields, fig_prediction, fig_sd
from auvsampler.analysis.metrics_figure import fig_metrics
from auvsampler.analysis.plot_data import NothingToPlotError, temperature_scale
from auvsampler.analysis.track_maps import fig_samples, fig_tracks
from auvsampler.runs.reader import RunFolder

FIGURES: dict[str, Callable[..., Figure]] = {
    "fields": fig_fields,
    "samples": fig_samples,
    "tracks": fig_tracks,
    "prediction": fig_prediction,
    "sd": fig_sd,
    "error": fig_error,
    "metrics": fig_metrics,
}
_SHARED_SCALE = {"fields", "samples", "tracks", "prediction"}


@dataclass
class FigureSet:
    """What :func:`save_figures` wrote, and why any figure was left out."""

    written: dict[str, Path] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)


def render_figures(run: RunFolder) -> dict[str, Figure | str]:
    """Every figure the run supports: {name: Figure} or {name: reason it was left out}."""
    norm = temperature_scale(run)
    out: dict[str, Figure | str] = {}
    for name, make in FIGURES.items():
        try:
            out[name] = make(run, norm) if name in _SHARED_SCALE else make(run)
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
