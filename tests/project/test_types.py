"""The type hints hold: mypy (pyproject.toml's ``[tool.mypy]``) finds no error in the package or
the ocean server, with its strict checks on the map contract (``model.py``), the mission's ports
(``mission/ports.py``), the agent, the GP, the planner and the settings tables' machinery
(``settings.py``): every function there typed, no bare generics."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_mypy_finds_no_type_error():
    res = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True,
                         text=True, timeout=280)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
    assert res.stdout.startswith("Success: no issues found"), res.stdout[-2000:]
