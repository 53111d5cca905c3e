"""A run's summary as the short text table ``auvsampler sim`` prints."""

from __future__ import annotations

from typing import Any


def format_summary(summary: dict[str, Any]) -> str:
    """Human-readable summary: the combined map first, then each vehicle's onboard model."""
    lines = [
        f"scenario {summary['scenario']}  seed {summary['seed']}  "
        f"communication {summary.get('communication', '?')}",
        f"simulated {summary['sim_seconds'] / 3600:.3g} h in {summary['wall_seconds']:.2f} s "
        f"wall ({summary.get('speedup_vs_real_time', 0):,.0f} x real time)",
        "",
        f"{'model':<20} {'MAE C':>9} {'RMSE C':>9} {'hotspot C':>10} {'time-mean':>10} "
        f"{'cells':>6} {'km':>7}  stop",
        f"{'prior':<20} {summary['mae_prior']:>9.5f} {summary['rmse_prior']:>9.5f}",
        f"{'combined':<20} {summary['mae_final']:>9.5f} {summary['rmse_final']:>9.5f} "
        f"{summary['mae_hotspot_final']:>10.5f} {summary['mae_time_mean']:>10.5f} "
        f"{summary['cells_sampled']:>6d} {summary['distance_m'] / 1000:>7.1f}",
    ]
    for name, v in summary["per_vehicle"].items():
        lines.append(
            f"{name:<20} {v['mae_final']:>9.5f} {v['rmse_final']:>9.5f} "
            f"{v['mae_hotspot_final']:>10.5f} {v['mae_time_mean']:>10.5f} "
            f"{v['cells_sampled']:>6d} {v['distance_m'] / 1000:>7.1f}  {v['stop_reason']}"
        )
    return "\n".join(lines)
