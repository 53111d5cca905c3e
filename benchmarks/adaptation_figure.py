"""Where the vehicles sample on a front: tracks over the truth's gradient, per method.

    python3 benchmarks/adaptation_figure.py [--area front] [--out FIGURE.png]

Runs the default and, for contrast, the sweep whose line spacing follows the model's posterior
sd (``planner.spacing_exponent = 1``) on one area of the development suite (the NorKyst subset
is fetched into the cache on first use), and draws each fleet's tracks over the magnitude of
the true field's gradient (the front shows bright) with the count of sampled cells per column
or row of lines beside it. Prints each method's final and time-mean MAE.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))

from auvsampler.analysis.plot_data import positions  # noqa: E402
from auvsampler.drive.simulated import run_mission  # noqa: E402
from auvsampler.field_suite import SUITE_AREAS, area_mission  # noqa: E402
from auvsampler.mission.scenarios import load_scenario  # noqa: E402
from auvsampler.runs.reader import RunFolder  # noqa: E402

METHODS = {
    "default (lines across the front, even spacing)": {},
    "spacing by the model's sd (lost on the suite)": {"planner.spacing_exponent": 1.0},
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--area", default="front", choices=[a.name for a in SUITE_AREAS])
    parser.add_argument("--out", default=str(ROOT / "docs" / "figures" / "adaptation-front.png"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    area = next(a for a in SUITE_AREAS if a.name == args.area)
    fig, axes = plt.subplots(1, len(METHODS), figsize=(6.0 * len(METHODS), 5.4),
                             constrained_layout=True)
    with tempfile.TemporaryDirectory() as tmp:
        for ax, (label, settings) in zip(np.atleast_1d(axes), METHODS.items(), strict=True):
            mission = load_scenario("default").with_setting("sensor.noise_sd_c", 0.005)
            mission = mission.with_setting("seed", args.seed)
            for key, value in settings.items():
                mission = mission.with_setting(key, value)
            mission = area_mission(mission, area)
            out = Path(tmp) / label.split()[0]
            summary = run_mission(mission, out).summary
            run = RunFolder.load(out)
            grid = run.grid
            truth = np.where(grid.land, np.nan, run.truth_c)
            gx, gy = np.gradient(truth, grid.cell_size_m)
            east, north = grid.cell_east_north_m(*np.indices(grid.shape))
            shown = ax.pcolormesh(np.asarray(east) / 1e3, np.asarray(north) / 1e3,
                                  np.hypot(gx, gy) * 1e3, shading="nearest", cmap="magma")
            for v in run.vehicles:
                _, e, n = positions(run, v)
                ax.plot(e / 1e3, n / 1e3, color="cyan", linewidth=0.9)
            ax.set_aspect("equal")
            ax.set_xlabel("km east of the grid centre")
            ax.set_ylabel("km north")
            ax.set_title(f"{label}\nfinal MAE {summary['mae_final'] * 1e3:.2f}e-3 C, "
                         f"time-mean {summary['mae_time_mean'] * 1e3:.2f}e-3 C", fontsize=9)
            fig.colorbar(shown, ax=ax, label="|gradient of the truth|, C per km", shrink=0.8)
            print(f"{args.area:12s} {label:50s} final {summary['mae_final'] * 1e3:6.2f} "
                  f"time-mean {summary['mae_time_mean'] * 1e3:6.2f} (1e-3 C) "
                  f"km {summary['distance_m'] / 1e3:6.1f}")
    fig.suptitle(f"suite area {area.name!r} ({area.character}), two vehicles, 13 h")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"figure: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
