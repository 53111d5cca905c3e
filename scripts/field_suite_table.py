"""The field suite's table, measured on the NorKyst-800m subset; ``--scan`` ranks candidates.

    python3 scripts/field_suite_table.py            # the table of auvsampler.field_suite areas
    python3 scripts/field_suite_table.py --scan     # candidate 10 km windows by character
    python3 scripts/field_suite_table.py --forecast-error   # each area's forecast-error variant
    python3 scripts/field_suite_table.py --interpolation    # bilinear against cubic truths

The table's statistics are those stored in ``SUITE_AREAS``; the script says so or names the
differences. The scan lays the 50 x 50 mission grid of 200 m cells at every third model node,
keeps windows inside the domain, clear of the embedded field's area (model nodes Y 46:78,
X 369:401) and with sea at the default start cells' corners, and lists per character the best
windows: sharpest fronts (95th percentile of the surface-temperature gradient), smoothest water
(lowest sd), coast (sea fraction 0.55-0.9), most change between steps (prior MAE), filaments
(highest gradient with a moderate sd), each at least 10 km from the ones listed before it.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from auvsampler.field_suite import SUITE_AREAS, measure_area, norkyst_subset_path
from auvsampler.mission.mission_fields import build_mission_fields
from oceanserver import OceanField, open_field

EMBEDDED_NODES = ((369, 401), (46, 78))   # (X range, Y range) of the embedded field's cut
NX = NY = 50
CELL_M = 200.0


def grid_nodes(field: OceanField, centre: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Model node indices of the mission grid's cell centres."""
    from auvsampler.grid import MissionGrid

    grid = MissionGrid(centre[0], centre[1], NX, NY, CELL_M)
    lat, lon = grid.cell_centres_latlon()
    return field.grid_index(lat, lon)


def usable(field: OceanField, centre: tuple[float, float]) -> bool:
    fi, fj = grid_nodes(field, centre)
    inside = fi.min() >= 0 and fj.min() >= 0 and fi.max() <= field.nx - 1 and \
        fj.max() <= field.ny - 1
    (x0, x1), (y0, y1) = EMBEDDED_NODES
    overlap = np.any((fi >= x0 - 0.5) & (fi <= x1 - 0.5) & (fj >= y0 - 0.5) & (fj <= y1 - 0.5))
    return bool(inside and not overlap)


def front_c_per_km(truth: np.ndarray) -> float:
    gx, gy = np.gradient(truth, CELL_M / 1000.0)
    mag = np.hypot(gx, gy)
    mag = mag[np.isfinite(mag)]
    return float(np.percentile(mag, 95)) if mag.size else 0.0


def scan(field: OceanField, step: int) -> list[dict]:
    rows = []
    for j in range(0, field.ny, step):
        for i in range(0, field.nx, step):
            lat, lon = (float(v) for v in field.grid_position_latlon_deg(i, j))
            if not usable(field, (lat, lon)):
                continue
            try:
                mf = build_mission_fields(field, NX, NY, CELL_M, (lat, lon), 0.5)
            except ValueError:
                continue
            sea = mf.grid.ocean
            if sea.mean() < 0.5 or mf.grid.land[0, 0] or mf.grid.land[0, NY - 1]:
                continue
            truth = mf.truth_c[sea]
            rows.append({"i": i, "j": j, "lat": lat, "lon": lon, "sea": float(sea.mean()),
                         "sd": float(np.std(truth)), "range": float(np.ptp(truth)),
                         "mae": mf.prior_mae_c(), "front": front_c_per_km(mf.truth_c)})
    return rows


def _apart(row: dict, chosen: list[dict], cells: float = 12.5) -> bool:
    return all(np.hypot(row["i"] - c["i"], row["j"] - c["j"]) >= cells for c in chosen)


def kinds(rows: list[dict]) -> list[tuple[str, list[dict]]]:
    """Candidate windows ranked per character, in the order the selection takes them."""
    full = [r for r in rows if r["sea"] == 1.0]
    coast = [r for r in rows if 0.55 <= r["sea"] <= 0.9]
    return [
        ("sharp front", sorted(full, key=lambda r: -r["front"])),
        ("smooth water", sorted(full, key=lambda r: r["sd"])),
        ("coast, front", sorted(coast, key=lambda r: -r["sd"])),
        ("coast, calm", sorted(coast, key=lambda r: r["sd"])),
        ("changing between steps", sorted(full, key=lambda r: -r["mae"])),
        ("filaments", sorted([r for r in full if r["range"] < 1.0],
                             key=lambda r: -r["front"] / max(r["sd"], 1e-6))),
        ("high variance", sorted(full, key=lambda r: -r["sd"])),
        ("moderate, like the embedded field", sorted(full, key=lambda r: abs(r["sd"] - 0.18)
                                                     + abs(r["mae"] - 0.025) * 4)),
        ("low variance, some structure", sorted([r for r in full if r["sd"] < 0.06],
                                                key=lambda r: -r["front"])),
        ("coast, moderate", sorted(coast, key=lambda r: abs(r["sd"] - 0.3))),
    ]


def print_scan(rows: list[dict]) -> None:
    chosen: list[tuple[str, dict]] = []
    print(f"{len(rows)} usable windows")
    for label, ranked in kinds(rows):
        print(f"\n{label}")
        shown = 0
        for r in ranked:
            if shown == 3:
                break
            if not _apart(r, [c for _, c in chosen]):
                continue
            shown += 1
            if shown == 1:
                chosen.append((label, r))
            print(f"  node X {r['i']:3d} Y {r['j']:3d}  ({r['lat']:.4f}, {r['lon']:.4f})  sea "
                  f"{r['sea']:.2f}  sd {r['sd']:.3f}  range {r['range']:.3f}  prior MAE "
                  f"{r['mae']:.4f}  front {r['front']:.3f} C/km")
    print("\nselection (first of each character, 10 km apart from the ones before)")
    for label, r in chosen:
        print(f"  ({r['lat']:.4f}, {r['lon']:.4f})  node X {r['i']:3d} Y {r['j']:3d}  {label}")


def print_table(field: OceanField) -> int:
    print(f"{'name':<18} {'centre':^17}  {'sea':>5} {'sd C':>6} {'range C':>7} "
          f"{'prior MAE C':>11}  character")
    differs = []
    for a in SUITE_AREAS:
        m = measure_area(field, a.centre_latlon_deg)
        lat, lon = a.centre_latlon_deg
        print(f"{a.name:<18} {lat:8.4f},{lon:8.4f}  {m['sea_fraction']:5.3f} {m['sd_c']:6.3f} "
              f"{m['range_c']:7.3f} {m['prior_mae_c']:11.4f}  {a.character}")
        stored = (a.sea_fraction, a.sd_c, a.range_c, a.prior_mae_c)
        measured = (round(m["sea_fraction"], 3), round(m["sd_c"], 3), round(m["range_c"], 3),
                    round(m["prior_mae_c"], 4))
        if stored != measured or not usable(field, a.centre_latlon_deg):
            differs.append(a.name)
    if differs:
        print(f"stored statistics differ or the area is unusable: {', '.join(differs)}")
        return 1
    print(f"{len(SUITE_AREAS)} areas; the stored statistics are the measured ones")
    return 0


def print_forecast_error(data: str | None) -> int:
    """Each area's forecast-error variant: how far its water is moved, its sea fraction (land
    in the forecast or the truth), and the prior's errors beside the model-truth variant's."""
    from auvsampler.field_suite import DISPLACEMENTS_M, area_mission, forecast_error_mission
    from auvsampler.mission.assembly import open_mission
    from auvsampler.mission.scenarios import load_scenario
    from auvsampler.mission.summary import prior_metrics

    base = load_scenario("default")
    print(f"{'name':<16} {'moved E, N km':>14} {'sea':>5}  {'prior MAE C':>11} "
          f"{'(model truth)':>13} {'front MAE C':>11} {'front m':>7} {'excursion':>9}")
    for a in SUITE_AREAS:
        setup = open_mission(forecast_error_mission(base, a, data_path=data))
        model = open_mission(area_mission(base, a, data_path=data))
        p = prior_metrics(setup.fields, setup.features)
        east, north = DISPLACEMENTS_M[a.name]
        print(f"{a.name:<16} {east / 1e3:6.2f}, {north / 1e3:5.2f} "
              f"{float(setup.grid.ocean.mean()):5.3f}  {p['mae_prior']:11.4f} "
              f"{model.fields.prior_mae_c():13.4f} {p['mae_front_prior']:11.4f} "
              f"{p['front_position_prior_m']:7.0f} {p['excursion_error_prior']:9.3f}")
    print("forecast: the 00 and 01 UTC steps; truth: the 02 UTC step with the water moved; "
          "(model truth): the prior of all three steps against the 02 UTC step as it is")
    return 0


def print_interpolation(data: str | None) -> int:
    """How far each area's truth and prior move between a bilinear and a cubic reading of the
    same model nodes (``[data] interpolation``): the part of the field below the model's node
    spacing that is the interpolation's, not the ocean's."""
    from auvsampler.field_suite import area_mission, forecast_error_mission
    from auvsampler.mission.assembly import open_mission
    from auvsampler.mission.scenarios import load_scenario

    def fields(mission):
        setup = open_mission(mission)
        try:
            return setup.fields.truth_c, setup.fields.prior_c, setup.grid.land
        finally:
            setup.field.close()

    base = load_scenario("default")
    print(f"{'name':<16} {'truth, forecast error':>21} {'prior, forecast error':>21} "
          f"{'truth, model':>12} {'prior, model':>12}   (mean |bilinear - cubic|, 1e-3 C)")
    for a in SUITE_AREAS:
        row = []
        for make in (forecast_error_mission, area_mission):
            lin_t, lin_p, land = fields(make(base, a, data_path=data))
            cub = make(base.with_setting("data.interpolation", "cubic"), a, data_path=data)
            cub_t, cub_p, cub_land = fields(cub)
            sea = ~(land | cub_land)
            row += [float(np.abs(lin_t - cub_t)[sea].mean()) * 1e3,
                    float(np.abs(lin_p - cub_p)[sea].mean()) * 1e3]
        print(f"{a.name:<16} {row[0]:21.2f} {row[1]:21.2f} {row[2]:12.2f} {row[3]:12.2f}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scan", action="store_true", help="rank candidate windows")
    parser.add_argument("--step", type=int, default=3, help="scan every STEP-th node")
    parser.add_argument("--forecast-error", action="store_true",
                        help="each area's forecast-error variant and its prior error")
    parser.add_argument("--interpolation", action="store_true",
                        help="each area's truth and prior read bilinearly against cubically")
    parser.add_argument("--data", default=None, help="the NorKyst subset (default: the cache)")
    args = parser.parse_args()
    if args.forecast_error:
        return print_forecast_error(args.data)
    if args.interpolation:
        return print_interpolation(args.data)
    with open_field(args.data or norkyst_subset_path()) as field:
        if args.scan:
            print_scan(scan(field, args.step))
            return 0
        return print_table(field)


if __name__ == "__main__":
    sys.exit(main())
