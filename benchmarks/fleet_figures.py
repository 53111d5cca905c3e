"""Figures of a fleet's sharing, read from run folders: what `fleet_imc.py` and `relay_sim.py`
print.

A fleet is one run folder of the fast simulator (every vehicle, one clock, the combined map's
metrics rows) or one folder per actor (each on its own mission clock, started at its
``mission_start_posix_s``; the combined map is rebuilt here from every vehicle's own cells as
the simulator builds it). Times are seconds since the fleet's first vehicle began.

- bytes sent per vehicle per hour of vehicle time (the summaries' ``message_bytes_sent``);
- spread: for each cell, the time from its closing until the last vehicle held it
  (``cells.csv``: ``holder``, ``received_s``), over the cells closed at least ``settle_s``
  before the end; a cell some vehicle never got counts as never reaching the fleet;
- MAE over time of each onboard map beside the combined map's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from auvsampler.mission.assembly import open_mission
from auvsampler.mission.config_parse import load_mission
from auvsampler.mission.summary import model_metrics
from auvsampler.model import Observation
from auvsampler.runs.layout import COMBINED_MODEL, CONFIG_FILE
from auvsampler.runs.reader import RunFolder


@dataclass
class Fleet:
    """A fleet's records on one time axis."""

    vehicles: list[str]
    hours: dict[str, float]
    bytes_sent: dict[str, int]
    held: dict[str, dict[str, float]]
    """sample_id -> holder -> when the holder got it (the source: when it closed)."""
    sources: dict[str, str]
    mae: dict[str, tuple[np.ndarray, np.ndarray]]
    """model -> (times, MAE); the combined map's under "combined"."""
    end_s: float
    relayed: int = 0
    """Cells of other vehicles that came through a third vehicle."""
    received: int = 0
    """Cells of other vehicles held."""


def _held(cells: Any, offset_s: float, fleet: Fleet) -> None:
    for sid, source, holder, via, when in zip(cells["sample_id"], cells["vehicle"],
                                              cells["holder"], cells["via"],
                                              cells["received_s"], strict=True):
        fleet.sources[str(sid)] = str(source)
        slot = fleet.held.setdefault(str(sid), {})
        t = float(when) + offset_s
        slot[str(holder)] = min(t, slot.get(str(holder), math.inf))
        if holder != source:
            fleet.received += 1
            fleet.relayed += int(via != source)


def _mae(metrics: Any, model: str, offset_s: float) -> tuple[np.ndarray, np.ndarray]:
    rows = metrics.select("model", model)
    return np.asarray(rows["time_s"], float) + offset_s, np.asarray(rows["mae_c"], float)


def load_simulated(folder: Path) -> Fleet:
    """The fleet of one fast-simulator run folder."""
    run = RunFolder.load(folder)
    names = list(run.vehicles)
    per = run.summary["per_vehicle"]
    hours = float(run.summary["sim_seconds"]) / 3600.0
    fleet = Fleet(names, dict.fromkeys(names, hours),
                  {n: int(per[n]["message_bytes_sent"]) for n in names}, {}, {},
                  {m: _mae(run.metrics, m, 0.0) for m in [COMBINED_MODEL, *names]},
                  float(run.summary["sim_seconds"]))
    _held(run.cells, 0.0, fleet)
    return fleet


def load_actors(folders: dict[str, Path], combined_every_s: float | None = None) -> Fleet:
    """The fleet of one run folder per actor (vehicle name -> folder); the combined map is
    rebuilt from their own cells every ``combined_every_s`` (default: the metrics interval)."""
    runs = {n: RunFolder.load(f) for n, f in folders.items()}
    starts = {n: float(r.summary["mission_start_posix_s"]) for n, r in runs.items()}
    t0 = min(starts.values())
    offsets = {n: s - t0 for n, s in starts.items()}
    end = max(offsets[n] + float(r.summary["sim_seconds"]) for n, r in runs.items())
    fleet = Fleet(list(runs), {n: float(r.summary["sim_seconds"]) / 3600.0
                               for n, r in runs.items()},
                  {n: int(r.summary["message_bytes_sent"]) for n, r in runs.items()}, {}, {},
                  {n: _mae(run.metrics, n, offsets[n]) for n, run in runs.items()}, end)
    for n, run in runs.items():
        _held(run.cells, offsets[n], fleet)
    mission = load_mission(Path(next(iter(folders.values()))) / CONFIG_FILE)
    every = combined_every_s or mission.output.metrics_interval_s
    own = [run.cells.where(run.cells["holder"] == n) for n, run in runs.items()]
    fleet.mae[COMBINED_MODEL] = combined_mae(mission, own, [offsets[n] for n in runs],
                                             np.arange(0.0, end + 1e-9, every))
    return fleet


def combined_mae(mission: Any, own_cells: list[Any], offsets_s: list[float],
                 times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The MAE over time of one map given every vehicle's own cells as they closed (as the
    fast simulator's combined map takes them: in blocks, at each metrics time)."""
    setup = open_mission(mission)
    model = setup.model_builder()()
    obs = []
    for cells, offset in zip(own_cells, offsets_s, strict=True):
        for k in range(len(cells)):
            t = float(cells["received_s"][k]) + offset
            obs.append((t, Observation((int(cells["ix"][k]), int(cells["iy"][k])),
                                       float(cells["value_c"][k]),
                                       float(cells["noise_var_c2"][k]),
                                       str(cells["sample_id"][k]), t, str(cells["vehicle"][k]),
                                       int(cells["layer"][k]))))
    obs.sort(key=lambda item: item[0])
    k, out = 0, []
    for t in times_s:
        block = []
        while k < len(obs) and obs[k][0] <= t:
            block.append(obs[k][1])
            k += 1
        if block:
            model.assimilate(block)
        model.set_time(float(t))
        out.append(model_metrics(setup.fields, model)[2]["mae_c"])
    return np.asarray(times_s, float), np.asarray(out, float)


def bytes_per_hour(fleet: Fleet) -> dict[str, float]:
    return {n: fleet.bytes_sent[n] / max(fleet.hours[n], 1e-9) for n in fleet.vehicles}


def spread(fleet: Fleet, settle_s: float = 1800.0) -> dict[str, float]:
    """Seconds from a cell's closing until every vehicle held it: median, p90, max over the
    cells closed ``settle_s`` before the end (inf: some never reached every vehicle)."""
    delays = []
    for sid, by_holder in fleet.held.items():
        source = fleet.sources[sid]
        closed = by_holder.get(source)
        if closed is None or closed > fleet.end_s - settle_s:
            continue
        last = max((by_holder.get(v, math.inf) for v in fleet.vehicles), default=math.inf)
        delays.append(last - closed)
    if not delays:
        return {"cells": 0, "reached_all": 0, "median_s": math.nan, "p90_s": math.nan,
                "max_s": math.nan}
    d = np.sort(np.asarray(delays, float))
    return {"cells": len(d), "reached_all": int(np.isfinite(d).sum()),
            "median_s": float(np.quantile(d, 0.5, method="nearest")),
            "p90_s": float(np.quantile(d, 0.9, method="nearest")), "max_s": float(d[-1])}


def mae_rows(fleet: Fleet, every_s: float | None = None) -> list[dict[str, float]]:
    """Each map's MAE at every ``every_s`` (default: an hour, or a sixth of a shorter
    mission; the last metrics row at or before each time)."""
    if every_s is None:
        every_s = min(3600.0, max(600.0, round(fleet.end_s / 6.0 / 600.0) * 600.0))
    rows = []
    for t in np.arange(every_s, fleet.end_s + 1e-9, every_s):
        row = {"time_h": round(float(t) / 3600.0, 2)}
        for model, (times, mae) in fleet.mae.items():
            k = int(np.searchsorted(times, t + 60.0, side="right")) - 1
            row[model] = float(mae[k]) if k >= 0 else math.nan
        rows.append(row)
    return rows


def figures(fleet: Fleet, settle_s: float | None = None) -> dict[str, Any]:
    """Bytes per vehicle-hour, the spread (``settle_s``: default half an hour, or a quarter of
    a shorter mission), the share of peers' cells that came by relay and the MAE table."""
    rows = mae_rows(fleet)
    gaps = [r[n] - r[COMBINED_MODEL] for r in rows for n in fleet.vehicles
            if math.isfinite(r[n]) and math.isfinite(r[COMBINED_MODEL])]
    settle = min(1800.0, fleet.end_s / 4.0) if settle_s is None else settle_s
    return {"bytes_per_vehicle_hour": {n: round(b) for n, b in bytes_per_hour(fleet).items()},
            "spread": spread(fleet, settle), "relayed_share": fleet.relayed / max(
                fleet.received, 1), "mae": rows,
            "onboard_minus_combined_mae_mean": float(np.mean(gaps)) if gaps else math.nan}


def print_side_by_side(named: dict[str, dict[str, Any]], vehicles: list[str]) -> None:
    """The figures of several fleets (name -> :func:`figures`) as tables."""
    names = list(named)
    print("bytes sent per vehicle per hour of vehicle time")
    print(f"  {'vehicle':22s}" + "".join(f"{n:>16s}" for n in names))
    for v in vehicles:
        print(f"  {v:22s}" + "".join(f"{named[n]['bytes_per_vehicle_hour'][v]:16,d}"
                                     for n in names))
    print("time for a cell to reach every vehicle (s)")
    for key in ("cells", "reached_all", "median_s", "p90_s", "max_s"):
        print(f"  {key:22s}" + "".join(f"{_fmt(named[n]['spread'][key]):>16s}" for n in names))
    print(f"  {'peer cells by relay':22s}" + "".join(
        f"{100 * named[n]['relayed_share']:15.1f}%" for n in names))
    print("MAE (1e-3 C): combined map, then each onboard map")
    for n in names:
        print(f"  {n}")
        print(f"    {'hour':>6s}{'combined':>10s}" + "".join(f"{v[-10:]:>12s}" for v in vehicles))
        for row in named[n]["mae"]:
            print(f"    {row['time_h']:6.1f}{1e3 * row[COMBINED_MODEL]:10.3f}"
                  + "".join(f"{1e3 * row[v]:12.3f}" for v in vehicles))
        print(f"    onboard - combined, mean over rows: "
              f"{1e3 * named[n]['onboard_minus_combined_mae_mean']:.3f}")


def _fmt(value: float) -> str:
    if isinstance(value, int):
        return f"{value:,d}"
    return "never" if math.isinf(value) else f"{value:.0f}"
