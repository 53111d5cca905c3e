"""Opening any supported ocean-model file: the layout is detected from its metadata.

* SINMOD "samples" files: an ``xc``/``yc`` grid with ``gridLats``/``gridLons`` or ``zc``/
  ``LayerDepths`` (``oceanserver.sinmod``);
* CF z-level files (NorKyst-800m, ROMS z-level output, CMEMS, ...): temperature or salinity found
  by standard name or common name, a time axis, latitude/longitude (``oceanserver.cf_zlevel``).
"""

from __future__ import annotations

import os
import pathlib
from typing import Any

from oceanserver.cf_layout import NotCF, find_layout
from oceanserver.cf_zlevel import CFZLevelField
from oceanserver.field import FieldFormatError, OceanField
from oceanserver.gridded import GriddedField
from oceanserver.ncdecode import read_dataset
from oceanserver.sinmod import SinmodField, is_sinmod
from oceanserver.stencils import check_interpolation

#: What ``open_field`` accepts, for help texts.
ACCEPTED = "SINMOD samples or CF z-level netCDF file (NorKyst-800m, ROMS z-levels, CMEMS)"


def _dispatch(ds: Any, path: pathlib.Path) -> GriddedField:
    if is_sinmod(ds):
        return SinmodField.from_dataset(ds, path)
    try:
        find_layout(ds)
    except NotCF as exc:
        raise FieldFormatError(
            f"{path}: neither a SINMOD samples file (no xc/yc grid with gridLats/gridLons or zc) "
            f"nor a CF z-level file ({exc})") from None
    return CFZLevelField.from_dataset(ds, path)


def detect_layout(path: str | os.PathLike) -> str:
    """``"sinmod"`` or ``"cf-zlevel"``; FieldFormatError when the file is neither."""
    def kind(ds: Any, p: pathlib.Path) -> str:
        if is_sinmod(ds):
            return "sinmod"
        try:
            find_layout(ds)
        except NotCF as exc:
            raise FieldFormatError(f"{p}: neither a SINMOD samples file nor a CF z-level file "
                                   f"({exc})") from None
        return "cf-zlevel"

    return read_dataset(path, kind)


def open_field(path: str | os.PathLike, interpolation: str = "linear") -> OceanField:
    """Read and decode an ocean-model file of any supported layout, sampled with the horizontal
    ``interpolation`` (``"linear"``: bilinear, or ``"cubic"``; see :mod:`oceanserver.stencils`).

    Raises :class:`FieldFormatError` (one line, naming the file and what is wrong or missing)
    for missing, corrupt and non-netCDF files and files of neither layout.
    """
    kind = check_interpolation(interpolation)
    field = read_dataset(path, _dispatch)
    field.set_interpolation(kind)
    return field
