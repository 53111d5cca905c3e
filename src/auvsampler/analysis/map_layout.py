"""Layout of figures of equal-aspect grid maps: panels per row, figure size, axis labels on the
outer panels only, and the colour bar."""

from __future__ import annotations

from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure

from auvsampler.analysis.style import latlon_axes
from auvsampler.runs import RunFolder


def panel_columns(n_panels: int) -> int:
    """Panels per row: all in one row up to three, 2 x 2 for four, else rows of three."""
    return n_panels if n_panels <= 3 else (2 if n_panels == 4 else 3)


def map_axes(fig: Figure, n: int) -> list[Axes]:
    """``n`` map panels in rows of :func:`panel_columns`; spare cells of the last row hidden."""
    cols = panel_columns(n)
    rows = -(-n // cols)
    flat = list(fig.subplots(rows, cols, squeeze=False).ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return flat[:n]


def map_figure(run: RunFolder, n_panels: int, panel_width_in: float = 4.0) -> Figure:
    """A figure sized so that ``n_panels`` equal-aspect maps fill it (no wasted gaps)."""
    cols = panel_columns(n_panels)
    rows = -(-n_panels // cols)
    aspect = run.grid.ny / run.grid.nx
    panel_height_in = min(panel_width_in * aspect, 6.0)
    width = cols * (panel_height_in / aspect + 0.45) + 1.25
    height = rows * (panel_height_in + 1.3) + 0.45
    return Figure(figsize=(width, height), layout="constrained")


def label_map_axes(axes: list[Axes], cols: int) -> None:
    """Axis labels on the outer panels only; latitude ticks on the last column only."""
    n = len(axes)
    for k, ax in enumerate(axes):
        ax.set_xlabel("km east of grid centre" if k >= n - cols else "")
        ax.set_ylabel("km north of grid centre" if k % cols == 0 else "")
        geo = latlon_axes(ax)
        last_column = k % cols == cols - 1 or k == n - 1
        if "latitude axis" in geo and not last_column:
            geo["latitude axis"].set_visible(False)
        if "longitude axis" in geo and k >= cols:
            geo["longitude axis"].set_xlabel("")


def add_colorbar(fig: Figure, mappable: ScalarMappable | None, axes: Axes | list[Axes],
                 label: str) -> None:
    """One colour bar beside ``axes`` (none when no panel drew a field: ``mappable`` None)."""
    if mappable is None:
        return
    fig.colorbar(mappable, ax=axes, label=label, shrink=0.9, pad=0.015)
