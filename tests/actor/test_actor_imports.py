"""`auvsampler run` imports only what a vehicle needs: no plotting, statistics or cluster code,
and no netCDF libraries (the mission is laid out in a child process; the ocean server reads the
file).

A vehicle's installation has no pandas (auvsampler does not need it); this one may, for
ioos-qc, the reference the quality-control tests compare with. imcpy imports pandas whenever it
is installed (for its PlaybackActor), so the start-up runs as on a vehicle: with pandas not
importable. An import of it by auvsampler itself then fails the start-up.

A fresh interpreter goes through the command's start-up as far as it goes without a vehicle
(the command line parsed, the default mission opened, its runner and learning GP built) and
lists the modules it then holds.
"""

from __future__ import annotations

import json
import subprocess
import sys

START_UP = """
import asyncio, json, sys

class NoPandas:  # as on a vehicle, where pandas is not installed
    def find_spec(self, name, path=None, target=None):
        if name == "pandas" or name.startswith("pandas."):
            raise ImportError("pandas is not installed on a vehicle")
        return None

sys.meta_path.insert(0, NoPandas())

from auvsampler.cli import build_parser
from auvsampler.commands.run import _mission_and_out
from auvsampler.actor.mission_actor import MissionActor
from auvsampler.actor.settings import ActorSettings

args = build_parser().parse_args(["run", "--vehicle", "lauv-simulator-1", "--out", sys.argv[1]])
mission, out = _mission_and_out(args)
actor = MissionActor(ActorSettings(mission=mission, vehicle=args.vehicle, out_dir=out, lsf=False))
actor._load()
actor._prepare(asyncio.new_event_loop())
assert actor.core.model.n_observations == 0
print(json.dumps(sorted(sys.modules)))
"""

#: Packages no vehicle needs (plots, statistics, the sweep's cluster), by top-level name.
FOREIGN_PACKAGES = ("matplotlib", "PIL", "cmocean", "fontTools", "kiwisolver", "dask",
                    "distributed", "pandas", "bokeh", "netCDF4", "cftime", "h5py")

#: Modules of installed packages the actor must not load either.
FOREIGN_MODULES = ("scipy.stats", "auvsampler.analysis", "auvsampler.sweep.aggregate",
                   "auvsampler.sweep.execute", "auvsampler.sweep.figure")


def test_the_actor_start_up_loads_no_plotting_statistics_cluster_or_netcdf_module(tmp_path):
    done = subprocess.run([sys.executable, "-c", START_UP, str(tmp_path / "run")],
                          capture_output=True, text=True, timeout=120, check=True)
    modules = set(json.loads(done.stdout.splitlines()[-1]))
    assert {"auvsampler.actor.mission_actor", "auvsampler.gp.online", "imcpy"} <= modules
    foreign = sorted(m for m in modules if m.split(".")[0] in FOREIGN_PACKAGES
                     or any(m == f or m.startswith(f + ".") for f in FOREIGN_MODULES))
    assert not foreign, f"the actor's start-up imports {foreign}"
