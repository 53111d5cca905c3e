"""The layering of the package is a contract (pyproject.toml's ``[tool.importlinter]``): a
folder imports only the folders below it, the modules of one folder import one another without
a cycle, and the ocean server imports nothing of auvsampler but the embedded data file's path.
``lint-imports`` checks it, imports inside functions included; docs/architecture.md lays the
rooms out in that order."""

from __future__ import annotations

import shutil
import subprocess
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_import_contracts_are_kept():
    exe = shutil.which("lint-imports")
    assert exe, "lint-imports (import-linter, in the test extra) is not installed"
    res = subprocess.run([exe, "--no-cache"], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    assert "3 kept, 0 broken" in res.stdout


def _layout_block() -> list[str]:
    page = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = page.split("```\nsrc/auvsampler/\n", 1)[1].split("```", 1)[0]
    return block.splitlines()


def test_the_architecture_page_names_every_folder_and_module_in_the_contract_s_order():
    named: list[str] = []
    for line in _layout_block():
        if line.startswith("    ") and not line.startswith("     "):
            head = line[4:25].strip()
            named += [n.strip().rstrip("/").removesuffix(".py") for n in head.split(",")]
    tree = sorted(p.stem if p.suffix == ".py" else p.name
                  for p in (ROOT / "src" / "auvsampler").iterdir()
                  if (p.suffix == ".py" and p.stem not in ("__init__", "__main__"))
                  or (p.is_dir() and p.name != "__pycache__"))
    assert sorted(n for n in named if n in tree) == tree, "the layout block misses a room"
    with open(ROOT / "pyproject.toml", "rb") as f:
        contracts = tomllib.load(f)["tool"]["importlinter"]["contracts"]
    layers = next(c["layers"] for c in contracts if c["type"] == "layers")
    rank = {name.strip().removeprefix("auvsampler."): i for i, layer in enumerate(layers)
            for name in layer.split("|")}
    ranks = [rank[n] for n in named if n in rank]
    assert ranks == sorted(ranks), "the layout block lists the rooms out of the contract's order"
