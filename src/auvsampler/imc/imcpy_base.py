"""imcpy's actor base class, imported without pandas.

``imcpy.actors`` imports pandas whenever it is installed (for its log playback actor, which
auvsampler does not use), and pandas alone would double a vehicle actor's imports. The import
below hides pandas from it when pandas is not loaded yet; a process that has pandas (a
notebook) keeps it, and so does imcpy there.
"""

from __future__ import annotations

import importlib.abc
import sys


class _NoPandas(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):  # noqa: ANN001, ANN201
        if fullname == "pandas" or fullname.startswith("pandas."):
            raise ImportError("pandas is not loaded for imcpy's actors")
        return None


def _import_imcbase() -> type:
    if "pandas" in sys.modules or "imcpy.actors" in sys.modules:
        from imcpy.actors import IMCBase

        return IMCBase
    finder = _NoPandas()
    sys.meta_path.insert(0, finder)
    try:
        from imcpy.actors import IMCBase
    finally:
        sys.meta_path.remove(finder)
    return IMCBase


IMCBase = _import_imcbase()
