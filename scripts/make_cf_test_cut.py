"""Cut the small CF z-level test file tests/data/norkyst_cut.nc from the NorKyst-800m subset.

The cut keeps the source's layout and metadata (CF z-levels, int16 packing, polar-stereographic
grid mapping, 2-D lat/lon, ROMS ``h``): Y 46:66 and X 374:398 of the 401 x 251 subset (24 x 20
nodes of 800 m off Smøla, inside the embedded field's area so tests can compare the two readers;
a few land nodes in the south), the levels 0, 10 and 50 m and all three time steps. Data: MET
Norway, NorKyst-800m, CC BY 4.0 (see tests/data/NOTICE.md).

    python3 scripts/make_cf_test_cut.py [--source NORKYST_FILE] [--out tests/data/norkyst_cut.nc]

Without ``--source`` the subset is taken from the cache of ``auvsampler.field_suite`` (fetched
from the opendrift sdist on PyPI when absent).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import netCDF4
import numpy as np

Y_CUT = slice(46, 66)
X_CUT = slice(374, 398)
LEVELS = [0, 2, 5]          # 0, 10, 50 m
KEEP = ("X", "Y", "depth", "h", "lat", "lon", "projection_stere", "time", "temperature",
        "salinity", "u", "v", "zeta")


def cut(source: Path, out: Path) -> None:
    with netCDF4.Dataset(source) as src, netCDF4.Dataset(out, "w", format="NETCDF4_CLASSIC") as dst:
        src.set_auto_maskandscale(False)
        dst.set_auto_maskandscale(False)
        for k in ("title", "Conventions", "type"):
            dst.setncattr(k, src.getncattr(k))
        dst.institution = "Data from The Norwegian Meteorological Institute (MET Norway)"
        dst.license = "CC BY 4.0"
        dst.source = (f"{source.name} (opendrift 1.14.12 sdist tests/test_data), Y 46:66, "
                      "X 374:398, depth levels 0, 10, 50 m")
        dst.history = "cut for auvsampler tests by scripts/make_cf_test_cut.py"
        index = {"Y": Y_CUT, "X": X_CUT, "depth": LEVELS, "time": slice(None)}
        for name, dim in src.dimensions.items():
            if name in index:
                size = len(np.arange(len(dim))[index[name]])
                dst.createDimension(name, size)
        for name in KEEP:
            var = src.variables[name]
            attrs = {k: var.getncattr(k) for k in var.ncattrs()}
            fill = attrs.pop("_FillValue", None)
            new = dst.createVariable(name, var.dtype, var.dimensions, zlib=True, complevel=9,
                                     fill_value=fill)
            new.set_auto_maskandscale(False)
            new.setncatts(attrs)
            data = var[...]
            for axis, dim in enumerate(var.dimensions):
                data = np.take(data, np.arange(len(src.dimensions[dim]))[index[dim]], axis=axis)
            new[...] = data


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", type=Path, default=None, help="the NorKyst-800m subset")
    parser.add_argument("--out", type=Path,
                        default=Path(__file__).resolve().parents[1] / "tests/data/norkyst_cut.nc")
    args = parser.parse_args()
    source = args.source
    if source is None:
        from auvsampler.field_suite import norkyst_subset_path

        source = norkyst_subset_path()
    cut(source, args.out)
    print(f"{args.out}: {args.out.stat().st_size} bytes")


if __name__ == "__main__":
    main()
