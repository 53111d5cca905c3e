"""The folder where auvsampler keeps what it fetches once and reuses (data files, specs)."""

from __future__ import annotations

import os
from pathlib import Path

CACHE_ENV = "AUVSAMPLER_CACHE"


def cache_dir(cache: str | os.PathLike | None = None) -> Path:
    """The cache folder: ``cache``, else ``$AUVSAMPLER_CACHE``, else ``~/.cache/auvsampler``."""
    if cache is not None:
        return Path(cache).expanduser()
    env = os.environ.get(CACHE_ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "auvsampler"
