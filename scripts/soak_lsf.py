"""What an actor's IMC logs show of how its vehicle followed the references (see soak.py)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import imcpy

from auvsampler.imc.lsf import read_lsf

_FRS = imcpy.FollowRefState.StateEnum
_PC = imcpy.PlanControl.TypeEnum
IGNORED_STOP = "no plan is running"
"""A vehicle's FAILURE reply to a STOP when it runs no plan (the actor's clean start and end)."""


def _quantile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    ordered = sorted(values)
    return round(ordered[min(len(ordered) - 1, int(q * len(ordered)))], 2)


def lsf_figures(run_dir: Path, vehicle: str) -> tuple[dict[str, Any], list[str]]:
    """Figures of the FollowRefState, the plan replies and the cross-track distance of the
    path controller (DUNE's PathControlState ``y``; a vehicle-sim sends none) from ``vehicle``
    over every ``imc-*.lsf`` of a run folder, and the text of its FAILURE replies (but those to
    a STOP with no plan running). Other systems' messages in the log are left out."""
    frs = frs_timeout = 0
    failures: list[str] = []
    cross_m: list[float] = []
    for path in sorted(run_dir.glob("imc-*.lsf")):
        messages = list(read_lsf(path))
        ids = {m.src for m in messages if isinstance(m, imcpy.Announce) and m.sys_name == vehicle}
        for msg in messages:
            if msg.src not in ids:
                continue
            if isinstance(msg, imcpy.FollowRefState):
                frs += 1
                frs_timeout += msg.state == _FRS.TIMEOUT
            elif isinstance(msg, imcpy.PathControlState) and math.isfinite(msg.y):
                cross_m.append(abs(msg.y))
            elif isinstance(msg, imcpy.PlanControl) and msg.type == _PC.FAILURE \
                    and IGNORED_STOP not in msg.info:
                failures.append(msg.info)
    figures = {"FollowRefState msgs": frs, "FollowRefState TIMEOUT": frs_timeout,
               "plan FAILURE replies": len(failures),
               "cross-track median m": _quantile(cross_m, 0.5),
               "cross-track p95 m": _quantile(cross_m, 0.95),
               "cross-track max m": round(max(cross_m), 2) if cross_m else None}
    return figures, failures
