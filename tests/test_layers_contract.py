"""The layering of the package is a contract (pyproject.toml's ``[tool.importlinter]``): a
folder imports only the folders below it, the modules of one folder import one another without
a cycle, and the ocean server imports nothing of auvsampler but the embedded data file's path.
``lint-imports`` checks it, imports inside functions included."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_import_contracts_are_kept():
    exe = shutil.which("lint-imports")
    assert exe, "lint-imports (import-linter, in the test extra) is not installed"
    res = subprocess.run([exe, "--no-cache"], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    assert "3 kept, 0 broken" in res.stdout
