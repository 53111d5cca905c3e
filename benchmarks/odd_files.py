"""The default mission on odd files of the same ocean: Celsius and Kelvin, time steps that differ
by a constant, with and without ``[gp] amplitude = "model-spread"``.

    python benchmarks/odd_files.py [--hours 13] [--step-c 0.03]

The ocean is the embedded field (tests/ocean_variants.py writes it): as it is ("embedded"), and
its first step repeated with every later step ``--step-c`` warmer ("constant-step": the model's
time-step spread is the same in every cell, so it says nothing about where the prior is wrong).
Each is written as float32 SINMOD files in degrees C and in K. Prints the final combined-map MAE
of each (file, units, amplitude) and the largest difference between the C and K maps.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from ocean_variants import constant_step_ocean, embedded_ocean, write_sinmod  # noqa: E402

from auvsampler.drive.simulated import Simulation  # noqa: E402
from auvsampler.mission.scenarios import load_scenario  # noqa: E402


def final_map(path: Path, amplitude: str, hours: float) -> tuple[float, np.ndarray]:
    mission = load_scenario("default")
    mission = dataclasses.replace(
        mission, duration_h=hours, data=dataclasses.replace(mission.data, file=str(path)),
        gp=dataclasses.replace(mission.gp, amplitude=amplitude))
    sim = Simulation(mission)
    summary = sim.run().summary
    return summary["mae_final"], sim.runner.combined.mean_grid()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=13.0)
    parser.add_argument("--step-c", type=float, default=0.03)
    args = parser.parse_args()
    oceans = {"embedded": embedded_ocean(), "constant-step": constant_step_ocean(args.step_c)}
    print(f"default mission, {args.hours:g} h; final combined MAE (C)")
    print(f"{'file':<14} {'amplitude':<13} {'MAE in C':>10} {'MAE in K':>10} {'max |C-K| map':>14}")
    with tempfile.TemporaryDirectory() as tmp:
        for label, ocean in oceans.items():
            files = {u: write_sinmod(ocean, Path(tmp) / f"{label}-{u}.nc", u)
                     for u in ("degC", "K")}
            for amplitude in ("model-spread", "none"):
                (mae_c, map_c), (mae_k, map_k) = (final_map(files[u], amplitude, args.hours)
                                                  for u in ("degC", "K"))
                diff = float(np.nanmax(np.abs(map_c - map_k)))
                print(f"{label:<14} {amplitude:<13} {mae_c:>10.5f} {mae_k:>10.5f} {diff:>14.2e}")


if __name__ == "__main__":
    main()
