"""A run's summary as the short text table ``auvsampler sim`` prints."""

from __future__ import annotations

import math
from typing import Any

_HEAD = (f"{'model':<20} {'MAE C':>9} {'RMSE C':>9} {'hotspot C':>10} {'time-mean':>10} "
         f"{'front C':>9} {'front m':>8} {'excur.':>7} {'cells':>6} {'km':>7}  stop")


def _num(value: Any, width: int, spec: str) -> str:
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        return f"{'-':>{width}}"
    return f"{value:>{width}{spec}}"


def _features(v: dict[str, Any], when: str) -> str:
    return (f"{_num(v.get(f'mae_front_{when}'), 9, '.5f')} "
            f"{_num(v.get(f'front_position_{when}_m'), 8, '.0f')} "
            f"{_num(v.get(f'excursion_error_{when}'), 7, '.3f')}")


def truth_line(summary: dict[str, Any]) -> str | None:
    """Where the truth came from, when it is not simply the forecast file's last step."""
    truth = summary.get("truth")
    if not isinstance(truth, dict):
        return None
    moved = [float(v) for v in truth.get("displace_m") or (0.0, 0.0)]
    own_file = truth.get("from_forecast_file", True)
    if own_file and not any(moved) and truth.get("prior_until") is None:
        return None
    parts = [f"truth {truth.get('file')} at {truth.get('time')}"]
    if any(moved):
        parts.append(f"water moved {moved[0]:g} m east, {moved[1]:g} m north")
    steps = truth.get("forecast_steps") or []
    if steps:
        parts.append(f"forecast {summary.get('data_file')}, {len(steps)} step"
                     f"{'s' if len(steps) != 1 else ''} {steps[0]} to {steps[-1]}")
    return "; ".join(parts)


def format_summary(summary: dict[str, Any]) -> str:
    """Human-readable summary: the combined map first, then each vehicle's onboard model.

    ``front C`` is the MAE over the truth's front, ``front m`` the front position error,
    ``excur.`` the fraction of sea cells on the wrong side of the excursion threshold."""
    lines = [
        f"scenario {summary['scenario']}  seed {summary['seed']}  "
        f"communication {summary.get('communication', '?')}",
        f"simulated {summary['sim_seconds'] / 3600:.1f} h in {summary['wall_seconds']:.2f} s "
        f"wall ({summary.get('speedup_vs_real_time', 0):,.0f} x real time)",
    ]
    truth = truth_line(summary)
    if truth:
        lines.append(truth)
    lines += [
        "",
        _HEAD,
        f"{'prior':<20} {summary['mae_prior']:>9.5f} {summary['rmse_prior']:>9.5f} "
        f"{'':>10} {'':>10} {_features(summary, 'prior')}",
        f"{'combined':<20} {summary['mae_final']:>9.5f} {summary['rmse_final']:>9.5f} "
        f"{summary['mae_hotspot_final']:>10.5f} {summary['mae_time_mean']:>10.5f} "
        f"{_features(summary, 'final')} "
        f"{summary['cells_sampled']:>6d} {summary['distance_m'] / 1000:>7.1f}",
    ]
    for name, v in summary["per_vehicle"].items():
        lines.append(
            f"{name:<20} {v['mae_final']:>9.5f} {v['rmse_final']:>9.5f} "
            f"{v['mae_hotspot_final']:>10.5f} {v['mae_time_mean']:>10.5f} "
            f"{_features(v, 'final')} "
            f"{v['cells_sampled']:>6d} {v['distance_m'] / 1000:>7.1f}  {v['stop_reason']}"
        )
    return "\n".join(lines)
