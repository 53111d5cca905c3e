"""auvsampler: adaptive ocean sampling with fleets of autonomous underwater vehicles."""

from importlib.resources import files
from pathlib import Path

__version__ = "0.1.0"


def default_data_file() -> Path:
    """Path of the embedded default ocean field (MET Norway NorKyst-800m, SINMOD layout)."""
    return Path(str(files("auvsampler") / "data" / "samples_2016.01.14.nc"))
