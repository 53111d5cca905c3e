"""Each folder says what the rest of the package may import from it (``__all__`` in its
``__init__``, imported on first use): every name resolves, importing a folder imports none of
its modules, and code outside a folder imports from the folder, never from its modules."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

from auvsampler.surface import declared_names

SRC = Path(__file__).resolve().parents[2] / "src" / "auvsampler"
LAZY = ["actor", "agent", "analysis", "drive", "imc", "mission", "runs", "sweep", "vehicle_sim",
        "vehicles", "vehicles.imc"]
EAGER = ["gp", "planner"]


def _package_of(module: str) -> str | None:
    """The folder whose surface an import of ``module`` must go through (None: none)."""
    parts = module.split(".")
    if len(parts) < 3 or parts[0] != "auvsampler":
        return None
    if parts[1:3] == ["vehicles", "imc"]:
        return "vehicles.imc" if len(parts) > 3 else None
    return parts[1] if parts[1] in LAZY + EAGER else None


@pytest.mark.parametrize("folder", LAZY)
def test_every_public_name_resolves_to_where_the_folder_says(folder):
    package = importlib.import_module(f"auvsampler.{folder}")
    declared = declared_names(package.__file__)
    assert sorted(package.__all__) == sorted(declared), "__all__ and the TYPE_CHECKING block"
    for name, (module, original) in declared.items():
        assert getattr(package, name) is getattr(importlib.import_module(module), original)
    assert dir(package) == sorted(declared)
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        _ = package.no_such_name


@pytest.mark.parametrize("folder", EAGER)
def test_the_eager_surfaces_list_what_they_import(folder):
    package = importlib.import_module(f"auvsampler.{folder}")
    for name in package.__all__:
        assert hasattr(package, name), name


def test_importing_a_folder_imports_none_of_its_modules():
    code = ("import sys; import " + ", ".join(f"auvsampler.{f}" for f in LAZY) + "; "
            "print(sorted(m for m in sys.modules if m.startswith('auvsampler.') "
            "and m.count('.') >= 2 and not m.startswith('auvsampler.vehicles.imc') "
            "or m.count('.') >= 3))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60).stdout.strip()
    assert out == "[]", out


def test_code_outside_a_folder_imports_its_public_names_only():
    found = []
    for path in sorted(SRC.rglob("*.py")):
        here = "auvsampler." + path.relative_to(SRC).with_suffix("").as_posix().replace("/", ".")
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not (isinstance(node, ast.ImportFrom) and node.module):
                continue
            folder = _package_of(node.module)
            if folder is None or here.startswith(f"auvsampler.{folder}."):
                continue
            if folder == "vehicles" and here.startswith("auvsampler.vehicles."):
                continue
            names = [a.name for a in node.names]
            if folder in LAZY + EAGER:
                found.append(f"{path.relative_to(SRC)}:{node.lineno}: from {node.module} "
                             f"import {', '.join(names)}")
    assert not found, "import these from their folder (and list them in its __all__):\n" + \
        "\n".join(found)
