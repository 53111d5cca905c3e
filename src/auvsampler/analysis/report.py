"""One self-contained HTML page per run: configuration, summary tables and every figure.

Figures are inlined as base64 PNG and the style sheet is embedded, so the page needs no network
and can be mailed or archived as a single file.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

import numpy as np

from auvsampler import __version__
from auvsampler.analysis.layer_numbers import LayerNumbers, layer_numbers
from auvsampler.analysis.plots import figure_png, render_figures
from auvsampler.runs import RunFolder

CAPTIONS = {
    "fields": "Prior (the model mean the vehicles start from) and the true field used for "
              "evaluation, on one colour scale.",
    "samples": "Every raw sample at its position, coloured by the measured temperature.",
    "tracks": "Vehicle tracks over the true field; outlined squares are the cells each vehicle "
              "sampled (circle: start, triangle: end).",
    "prediction": "Final GP posterior mean of the combined model and of each onboard model.",
    "sd": "Final GP posterior standard deviation, with the tracks up to that time.",
    "error": "Prediction minus truth (red: predicted too warm, blue: too cold).",
    "metrics": "MAE, RMSE and mean posterior standard deviation over mission time; the dotted "
               "line is the prior's error.",
    "measured": "The temperature each vehicle measured against mission time (a volume run: "
                "coloured by the sample's depth).",
    "calibration": "The final map against the truth at every sea cell: predicted against true "
                   "with the 1:1 line (grey: the prior), and the error in units of the map's "
                   "posterior sd against the standard normal, which an honest sd follows.",
    "salinity": "Salinity of the water the vehicles sampled, read again from the ocean data "
                "file (the vehicles map temperature only): the truth water at the first depth "
                "layer with the tracks, and along each vehicle's track against mission time.",
    "layers": "Each depth layer: the true field, the final estimate of the combined map (each "
              "row on its own temperature scale) and its error, estimate minus truth, on one "
              "scale for every layer (red: too warm, blue: too cold).",
    "sections": "Vertical sections along each vehicle's track (distance along the track against "
                "depth) of the final estimate and the truth; the dots are the vehicle's samples "
                "at their depths, on the same colour scale.",
    "profiles": "The depths each vehicle sampled over mission time (the first hour of a "
                "longer mission), every sample's temperature against its depth with the "
                "truth's mean per layer, and the MAE per layer of the prior and of the final "
                "estimate.",
}
VOLUME_KEYS = ("mae_prior", "rmse_prior", "mae_final", "rmse_final", "mae_hotspot_final",
               "mean_sd_final", "mae_time_mean")
"""Summary keys that a volume run takes over every layer's sea cells."""

_STYLE = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 2em auto;
       max-width: 1200px; padding: 0 1em; color: #1d2327; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.92em; }
th, td { border: 1px solid #d0d4d8; padding: 0.25em 0.6em; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
th { background: #eef2f5; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; height: auto; }
figcaption { color: #4a5560; font-size: 0.9em; }
pre { background: #f5f7f9; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
.note { color: #6a737d; }
"""


def format_value(key: str, value: Any) -> str:
    """A summary value as text: temperatures to 5 decimals, distances in m, times in s."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return f"{value:,}" if key.endswith(("_m", "_s", "seconds")) else str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        if key == "speedup_vs_real_time":
            return f"{value:,.0f} x"
        if key.startswith(("mae", "rmse", "mean_sd")) or key.endswith("_c"):
            return f"{value:.5f}"
        if key.endswith("_m"):
            return f"{value:,.0f}"
        if key.endswith(("_s", "seconds")):
            return f"{value:,.1f}"
        return f"{value:.6g}"
    if isinstance(value, list | tuple):
        return ", ".join(format_value(key, v) for v in value)
    if isinstance(value, dict):
        return "; ".join(f"{k}: {format_value(str(k), v)}" for k, v in value.items())
    return str(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _td(key: str, value: Any) -> str:
    cls = ' class="num"' if _is_number(value) else ""
    return f"<td{cls}>{html.escape(format_value(key, value))}</td>"


LABELS = {
    "scenario": "scenario",
    "data_file": "ocean data file",
    "seed": "random seed",
    "vehicles": "vehicles",
    "sim_seconds": "mission time [s]",
    "wall_seconds": "wall-clock time [s]",
    "cells_sampled": "cells sampled",
    "distance_m": "distance travelled [m]",
    "mae_prior": "MAE of the prior [\N{DEGREE SIGN}C]",
    "mae_final": "MAE at the end [\N{DEGREE SIGN}C]",
    "rmse_final": "RMSE at the end [\N{DEGREE SIGN}C]",
    "mae_hotspot_final": "hotspot MAE at the end [\N{DEGREE SIGN}C]",
    "mae_time_mean": "MAE averaged over mission time [\N{DEGREE SIGN}C]",
    "rmse_prior": "RMSE of the prior [\N{DEGREE SIGN}C]",
    "mean_sd_final": "mean posterior sd at the end [\N{DEGREE SIGN}C]",
    "description": "description",
    "communication": "communication",
    "speedup_vs_real_time": "speed-up over real time",
    "messages_sent": "messages sent",
    "messages_lost": "messages lost",
    "observations": "cell observations assimilated",
    "samples": "raw samples",
    "decisions": "decisions",
    "planning_time_s": "planning time [s]",
    "waypoints_reached": "waypoints reached",
    "peer_cells_received": "peer cells received",
    "stop_reason": "stop reason",
    "truth_time_clamped": "truth time outside the data's time axis (nearest step used)",
    "sampling_time_clamped": "sampling times outside the data's time axis (nearest step used)",
    "gp.kernel": "GP kernel",
    "gp.variance_c2": "GP variance [\N{DEGREE SIGN}C\N{SUPERSCRIPT TWO}]",
    "gp.range_m": "GP practical range [m]",
    "gp.noise_var_c2": "GP noise variance [\N{DEGREE SIGN}C\N{SUPERSCRIPT TWO}]",
    "gp.fitted": "GP hyperparameters fitted to the data",
    "resumes": "resumes after a restart",
    "plan_restarts": "plan restarts",
    "ocean_samples_missing": "ocean samples missed",
    "mae_hotspot_prior": "hotspot MAE of the prior [\N{DEGREE SIGN}C]",
    "mae_front_prior": "front MAE of the prior [\N{DEGREE SIGN}C]",
    "mae_front_final": "front MAE at the end [\N{DEGREE SIGN}C]",
    "front_position_prior_m": "front position error of the prior [m]",
    "front_position_final_m": "front position error at the end [m]",
    "excursion_error_prior": "excursion-set error of the prior (fraction of sea cells)",
    "excursion_error_final": "excursion-set error at the end (fraction of sea cells)",
    "truth.file": "truth: the water sampled, from",
    "truth.time": "truth: time",
    "truth.displace_m": "truth: water moved east, north [m]",
    "truth.from_forecast_file": "truth from the forecast's own file",
    "truth.forecast_steps": "forecast steps the prior and pre-mission choices use",
    "truth.prior_until": "forecast steps up to",
    "truth.interpolation": "the data files read between their nodes",
    "truth.excursion_threshold_c": "excursion-set threshold [\N{DEGREE SIGN}C]",
    "truth.excursion_side": "excursion set: the water",
}
_UNITS = {"_c2": " [\N{DEGREE SIGN}C\N{SUPERSCRIPT TWO}]", "_c": " [\N{DEGREE SIGN}C]",
          "_m": " [m]", "_s": " [s]", "_m_s": " [m/s]"}


def human_label(key: str) -> str:
    """The label a reader sees for a summary key: from LABELS, else the key in words with its
    unit suffix as a unit (``peer_latency_s`` -> ``peer latency [s]``)."""
    if key in LABELS:
        return LABELS[key]
    words = key.replace(".", " ")
    for suffix in sorted(_UNITS, key=len, reverse=True):
        if words.endswith(suffix):
            return words[: -len(suffix)].replace("_", " ") + _UNITS[suffix]
    return words.replace("_", " ")


def _label(key: str, volume: bool = False) -> str:
    label = human_label(key)
    if volume and key.rpartition(".")[2] in VOLUME_KEYS:
        label = label.replace(" [", ", over the volume [", 1)
    return f'<th title="{html.escape(key)}">{html.escape(label)}</th>'


def _caption(name: str) -> str:
    """A figure's caption (``layers-A-B`` takes the caption of ``layers``)."""
    return CAPTIONS.get(name) or CAPTIONS.get(name.partition("-")[0], name)


def _flat_items(summary: dict[str, Any]) -> list[tuple[str, Any]]:
    """Summary items with one level of tables spread into rows (``gp`` -> ``gp.kernel``, ...)."""
    out: list[tuple[str, Any]] = []
    for key, value in summary.items():
        if isinstance(value, dict):
            out.extend((f"{key}.{sub}", v) for sub, v in value.items())
        else:
            out.append((key, value))
    return out


GP_PARAMETERS = {  # a hyperparameter's key in the summary -> its words (unit from the key)
    "variance_c2": "variance",
    "range_m": "practical range",
    "vertical_range_m": "vertical practical range",
    "noise_var_c2": "noise variance",
    "amplitude_exponent": "amplitude exponent",
    "offset_c": "mean offset (estimated, not added to the map)",
}


def _gp_parameter_label(key: str, source: str) -> str:
    """``GP variance, learned [degC^2]`` from ``variance_c2`` and ``learned``."""
    unit = human_label(key).partition(" [")[2]
    words = GP_PARAMETERS.get(key, key.replace("_", " "))
    return f"GP {words}, {source}" + (f" [{unit}" if unit else "")


def _gp_rows(gp: dict[str, Any]) -> list[tuple[str, str, Any]]:
    """(key, label, value) rows of the model: with online learning the learned values first,
    then the pre-mission start and the refits; the fixed values only when they were used."""
    rows: list[tuple[str, str, Any]] = [("gp.kernel", human_label("gp.kernel"), gp.get("kernel"))]
    learned, start = gp.get("learned"), gp.get("premission")
    if gp.get("learning") == "online" and isinstance(learned, dict):
        rows.append(("gp.learning", "GP hyperparameters", "learned online from the samples"))
        for part, source, values in (("learned", "learned", learned),
                                     ("premission", "pre-mission estimate", start)):
            if isinstance(values, dict):
                rows.extend((f"gp.{part}.{k}", _gp_parameter_label(k, source), v)
                            for k, v in values.items())
        refits = gp.get("refits")
        if isinstance(refits, list):
            rows.append(("gp.refits", "GP refits during the mission", len(refits)))
        return rows
    known = {"kernel", "learning", "learned", "premission", "refits"}
    rows.extend((f"gp.{k}", human_label(f"gp.{k}"), v) for k, v in gp.items() if k not in known)
    return rows


def _summary_table(summary: dict[str, Any], volume: bool = False) -> str:
    """The summary's rows; for a volume the per-layer lists are left to the layer table."""
    shown = {k: v for k, v in summary.items()
             if k != "per_vehicle" and not (volume and k.endswith("_layers"))}
    rows: list[str] = []
    for k, v in shown.items():
        if k == "gp" and isinstance(v, dict):
            rows.extend(f'<tr><th title="{html.escape(key)}">{html.escape(label)}</th>'
                        f"{_td(key.rpartition('.')[2], value)}</tr>"
                        for key, label, value in _gp_rows(v))
        else:
            rows.extend(f"<tr>{_label(key, volume)}{_td(key, value)}</tr>"
                        for key, value in _flat_items({k: v}))
    if not rows:
        return '<p class="note">summary.json is missing or empty.</p>'
    return "<table>" + "".join(rows) + "</table>"


def _per_vehicle_table(per_vehicle: Any, volume: bool = False) -> str:
    """One column per vehicle, one row per quantity (reads well for a handful of vehicles)."""
    if not isinstance(per_vehicle, dict) or not per_vehicle:
        return '<p class="note">No per-vehicle summary.</p>'
    keys: list[str] = []
    for stats in per_vehicle.values():
        if isinstance(stats, dict):
            keys.extend(k for k in stats
                        if k not in keys and not (volume and k.endswith("_layers")))
    names = list(per_vehicle)
    head = "<tr><th></th>" + "".join(f"<th>{html.escape(str(n))}</th>" for n in names) + "</tr>"
    body = []
    for key in keys:
        cells = []
        for name in names:
            stats = per_vehicle[name] if isinstance(per_vehicle[name], dict) else {}
            cells.append(_td(key, stats.get(key)))
        body.append(f"<tr>{_label(key, volume)}{''.join(cells)}</tr>")
    return "<table>" + head + "".join(body) + "</table>"


def _layers_table(numbers: LayerNumbers) -> str:
    """One row per depth layer: its depth, sea cells, the prior's MAE and each model's final
    MAE there."""
    models = list(numbers.mae_final_c)
    names = ["combined" if m == "combined" else f"onboard {m}" for m in models]
    head = ("<tr><th>layer</th><th>depth [m]</th><th>sea cells</th>"
            "<th>MAE of the prior [\N{DEGREE SIGN}C]</th>"
            + "".join(f"<th>final MAE, {html.escape(n)} [\N{DEGREE SIGN}C]</th>"
                      for n in names) + "</tr>")
    body = []
    for k, depth in enumerate(numbers.depths_m):
        cells = [_td("layer", k), _td("depth", depth), _td("sea_cells", numbers.sea_cells[k]),
                 _td("mae_prior", numbers.mae_prior_c[k])]
        cells += [_td("mae_final", numbers.mae_final_c[m][k]) for m in models]
        body.append("<tr>" + "".join(cells) + "</tr>")
    return "<table>" + head + "".join(body) + "</table>"


def _decisions_table(run: RunFolder) -> str:
    if not run.decisions:
        return '<p class="note">decisions.jsonl is missing or empty.</p>'
    by_vehicle: dict[str, list[dict[str, Any]]] = {}
    for d in run.decisions:
        by_vehicle.setdefault(str(d.get("vehicle")), []).append(d)
    rows = ["<tr><th>vehicle</th><th>decisions</th><th>mean planning time [s]</th>"
            "<th>max planning time [s]</th></tr>"]
    for name, ds in sorted(by_vehicle.items()):
        times = np.array([d["planning_time_s"] for d in ds
                          if _is_number(d.get("planning_time_s"))], float)
        mean_t = f"{times.mean():.4f}" if times.size else "-"
        max_t = f"{times.max():.4f}" if times.size else "-"
        rows.append(f"<tr><th>{html.escape(name)}</th><td class=\"num\">{len(ds)}</td>"
                    f"<td class=\"num\">{mean_t}</td><td class=\"num\">{max_t}</td></tr>")
    return "<table>" + "".join(rows) + "</table>"


def _contents_table(run: RunFolder) -> str:
    items: list[tuple[str, int | str]] = [
        ("samples", len(run.samples) if run.raw_samples else "not written"),
        ("assimilated cells", len(run.cells)),
        ("track fixes", len(run.tracks)), ("decisions", len(run.decisions)),
        ("metrics rows", len(run.metrics)), ("GP snapshots", len(run.snapshots))]
    g = run.grid
    items.append(("grid", f"{g.nx} x {g.ny} cells of {g.cell_size_m:.0f} m, "
                          f"{int(g.land.sum())} land cells, centre {g.centre_lat_deg:.5f}, "
                          f"{g.centre_lon_deg:.5f}"))
    rows = []
    for key, value in items:
        text = f"{value:,}" if _is_number(value) else str(value)
        cls = ' class="num"' if _is_number(value) else ""
        rows.append(f"<tr><th>{html.escape(key)}</th><td{cls}>{html.escape(text)}</td></tr>")
    return "<table>" + "".join(rows) + "</table>"


def _config_text(text: str | None) -> str:
    """config.toml as a mission file reads: arrays on one line, no empty table headers (the
    file as it is when it does not parse)."""
    if not text:
        return "(no config.toml)"
    import tomllib

    from auvsampler.mission import dumps

    try:
        return dumps(tomllib.loads(text))
    except (tomllib.TOMLDecodeError, TypeError):
        return text


def _truth_note(summary: dict[str, Any]) -> list[str]:
    """A line saying where the truth came from when the forecast has not seen it."""
    from auvsampler.mission import truth_line

    line = truth_line(summary)
    return [] if line is None else [f'<p class="note">{html.escape(line)}.</p>']


def build_report(run: RunFolder, *, dpi: int = 100) -> str:
    """The HTML text of the report page."""
    title = f"auvsampler run: {run.scenario}"
    numbers = layer_numbers(run)
    volume = numbers is not None
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{_STYLE}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f'<p class="note">Run folder <code>{html.escape(str(run.path.resolve()))}</code>; '
        f"{len(run.vehicles)} vehicle(s): {html.escape(', '.join(run.vehicles) or '-')}; "
        f"communication: {html.escape(run.communication_mode)}; report by auvsampler "
        f"{html.escape(__version__)}.</p>",
        *_truth_note(run.summary),
        "<h2>Summary</h2>",
        _summary_table(run.summary, volume),
    ]
    if numbers is not None:
        parts += ['<h2 id="layers">Depth layers</h2>',
                  f'<p class="note">The map is a volume of {len(numbers.depths_m)} depth '
                  f"layers; the summary's MAE, RMSE and sd are over every layer's sea cells, "
                  f"the MAE of each layer is below.</p>",
                  _layers_table(numbers)]
    parts += [
        "<h2>Per vehicle</h2>",
        _per_vehicle_table(run.summary.get("per_vehicle"), volume),
        "<h2>Decisions</h2>",
        _decisions_table(run),
        "<h2>Figures</h2>",
    ]
    skipped = []
    for name, fig in render_figures(run).items():
        if isinstance(fig, str):
            skipped.append(f"<li>{html.escape(name)}: {html.escape(fig)}</li>")
            continue
        data = base64.b64encode(figure_png(fig, dpi=dpi)).decode("ascii")
        caption = _caption(name)
        parts.append(f'<figure id="fig-{name}"><img alt="{html.escape(name)}" '
                     f'src="data:image/png;base64,{data}">'
                     f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    if skipped:
        parts.append('<p class="note">Figures left out:</p><ul>' + "".join(skipped) + "</ul>")
    parts += [
        "<h2>Run folder contents</h2>",
        _contents_table(run),
        "<h2>Configuration (config.toml)</h2>",
        f"<pre>{html.escape(_config_text(run.config_text))}</pre>",
        "</body></html>",
    ]
    return "\n".join(parts) + "\n"


def write_report(run: RunFolder, out_file: str | Path, *, dpi: int = 100) -> Path:
    """Write the report page; returns its path."""
    out = Path(out_file)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(build_report(run, dpi=dpi), encoding="utf-8")
    return out
