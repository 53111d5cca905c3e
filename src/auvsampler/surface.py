"""A folder's public names, imported when first used.

A folder's ``__init__`` lists what callers may import from it in an ``if TYPE_CHECKING:``
block of ``from auvsampler.folder.module import name`` lines (so type checkers and readers see
every name and where it lives) and in ``__all__``, and ends with::

    __getattr__, __dir__ = public_names(__name__, __file__)

``from auvsampler.folder import name`` then imports the one module that defines ``name`` (so
importing a folder costs nothing until a name of it is used, as before). Everything not listed
is the folder's own; ``tests/project/test_public_surfaces.py`` checks that ``__all__`` and the block
agree and that every name resolves.
"""

from __future__ import annotations

import ast
import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any


def declared_names(init_file: str | Path) -> dict[str, tuple[str, str]]:
    """Public name -> (module, its name there) of the ``if TYPE_CHECKING:`` imports of a
    package's ``__init__`` (``import x as y``: a name of its own, e.g. one a module of the
    folder already has)."""
    tree = ast.parse(Path(init_file).read_text(encoding="utf-8"))
    out: dict[str, tuple[str, str]] = {}
    for node in tree.body:
        if (isinstance(node, ast.If) and isinstance(node.test, ast.Name)
                and node.test.id == "TYPE_CHECKING"):
            for stmt in node.body:
                if isinstance(stmt, ast.ImportFrom) and stmt.module:
                    for alias in stmt.names:
                        out[alias.asname or alias.name] = (stmt.module, alias.name)
    return out


def public_names(package: str, init_file: str
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module ``__getattr__`` and ``__dir__`` of a folder whose names are imported on first
    use (see the module docstring)."""
    names = declared_names(init_file)
    folder = Path(init_file).parent
    clashes = sorted(n for n in names if (folder / f"{n}.py").exists() or (folder / n).is_dir())
    if clashes:  # the import system would set the module there once it is imported
        raise ImportError(f"{package}: public names {clashes} are also its modules' names")

    def module_getattr(name: str) -> Any:
        where = names.get(name)
        if where is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(where[0]), where[1])
        importlib.import_module(package).__dict__[name] = value
        return value

    def module_dir() -> list[str]:
        return sorted(names)

    return module_getattr, module_dir
