"""An animation of a mission: the GP prediction and uncertainty evolving with the tracks.

One frame per GP snapshot of the run folder (of a volume run: its first layer). GIF is written
with Pillow; MP4 needs ffmpeg.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from matplotlib.animation import FFMpegWriter, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from tqdm import tqdm

from auvsampler.analysis.plot_data import (
    NothingToPlotError,
    is_volume,
    positions,
    temperature_scale,
)
from auvsampler.analysis.style import (
    DEGREE_C,
    draw_map,
    format_hours,
    spread_cmap,
    temperature_cmap,
    to_image,
    vehicle_colour,
)
from auvsampler.analysis.track_maps import TRACK_OUTLINE
from auvsampler.runs import COMBINED_MODEL, RunFolder

FORMATS = ("gif", "mp4")


def check_format(fmt: str) -> None:
    """Raise ``ValueError`` for an unknown format, ``RuntimeError`` for MP4 without ffmpeg."""
    if fmt not in FORMATS:
        raise ValueError(f"animation format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if fmt == "mp4" and shutil.which("ffmpeg") is None:
        raise RuntimeError("MP4 animations need ffmpeg on the PATH; install it or use --format gif")


def animation_model(run: RunFolder) -> str:
    """The model an animation shows: "combined" when present, else the first vehicle's."""
    models = run.snapshots.models
    if not models:
        raise NothingToPlotError("snapshots.npz holds no GP snapshot to animate")
    return COMBINED_MODEL if COMBINED_MODEL in models else models[0]


def animate_run(
    run: RunFolder,
    out_file: str | Path,
    *,
    fmt: str = "gif",
    fps: float = 4.0,
    dpi: int = 90,
    progress: bool = True,
) -> Path:
    """Write the animation of ``run`` to ``out_file``; returns its path.

    Raises ``ValueError`` for an unknown format and ``RuntimeError`` when MP4 is asked for but
    ffmpeg is not installed.
    """
    check_format(fmt)
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    model = animation_model(run)
    times = run.snapshots.times_s
    mean_k = run.snapshots.mean_c[model]
    sd_k = run.snapshots.sd_c[model]
    if is_volume(run):  # the first layer's maps
        mean_k, sd_k = mean_k[:, 0], sd_k[:, 0]
    norm = temperature_scale(run)
    top_sd = float(np.nanmax(sd_k)) if np.isfinite(sd_k).any() else 1.0
    sd_norm = Normalize(0.0, top_sd if top_sd > 0 else 1.0)

    grid = run.grid
    aspect = grid.ny / grid.nx
    panel_h_in = 4.2 * min(aspect, 1.0)
    fig = Figure(figsize=(2 * panel_h_in / aspect + 2.6, panel_h_in + 1.4), layout="constrained")
    FigureCanvasAgg(fig)
    ax_mean, ax_sd = fig.subplots(1, 2, sharex=True, sharey=True)
    im_mean = draw_map(ax_mean, grid, mean_k[0], cmap=temperature_cmap(), norm=norm,
                       title="GP mean")
    im_sd = draw_map(ax_sd, grid, sd_k[0], cmap=spread_cmap(), norm=sd_norm,
                     title="GP standard deviation")
    ax_sd.set_ylabel("")
    fig.colorbar(im_mean, ax=ax_mean, label=f"temperature [{DEGREE_C}]", shrink=0.85, pad=0.015)
    fig.colorbar(im_sd, ax=ax_sd, label=f"sd [{DEGREE_C}]", shrink=0.85, pad=0.015)
    vehicles = run.vehicles
    tracks = {v: positions(run, v) for v in vehicles}
    lines: dict[str, list[Line2D]] = {}
    heads: dict[str, list[Line2D]] = {}
    for v in vehicles:
        colour = vehicle_colour(vehicles, v)
        for ax in (ax_mean, ax_sd):
            (line,) = ax.plot([], [], color=colour, linewidth=1.5, zorder=4,
                              path_effects=TRACK_OUTLINE, label=v if ax is ax_mean else None)
            (head,) = ax.plot([], [], "o", color=colour, markeredgecolor="white", zorder=5)
            lines.setdefault(v, []).append(line)
            heads.setdefault(v, []).append(head)
    if vehicles:
        fig.legend(loc="outside lower center", ncol=min(6, len(vehicles)), fontsize="small",
                   frameon=False)
    what = "all vehicles (combined)" if model == COMBINED_MODEL else f"onboard {model}"
    title = fig.suptitle("", fontsize="medium")

    def draw(k: int) -> None:
        t_s = float(times[k])
        im_mean.set_data(np.ma.masked_invalid(to_image(mean_k[k])))
        im_sd.set_data(np.ma.masked_invalid(to_image(sd_k[k])))
        for v, (t, e, n) in tracks.items():
            keep = t <= t_s
            e_km, n_km = e[keep] / 1000.0, n[keep] / 1000.0
            for line, head in zip(lines[v], heads[v], strict=True):
                line.set_data(e_km, n_km)
                head.set_data(e_km[-1:], n_km[-1:])
        title.set_text(f"{run.scenario}: {what}, {format_hours(t_s)}")

    draw(len(times) - 1)  # lay the figure out once, with the widest title, then freeze it
    fig.canvas.draw()
    fig.set_layout_engine("none")
    out = Path(out_file)
    out.parent.mkdir(parents=True, exist_ok=True)
    # matplotlib's stubs say int; both writers take a rate of frames per second as a float
    writer = (PillowWriter(fps=fps) if fmt == "gif"  # type: ignore[arg-type]
              else FFMpegWriter(fps=fps))  # type: ignore[arg-type]
    with (
        writer.saving(fig, str(out), dpi),
        tqdm(total=len(times), desc="animation", unit="frame", disable=not progress) as bar,
    ):
        for k in range(len(times)):
            draw(k)
            writer.grab_frame()
            bar.update(1)
    return out
