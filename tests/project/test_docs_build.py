"""The documentation builds strictly (Sphinx with ``-W``: every warning, such as a broken link,
a missing heading anchor or a bad directive, is an error), offline, and its command reference
is generated from the real parsers, so a new option or command appears there by itself."""

from __future__ import annotations

import html
import re
import subprocess
import sys
from pathlib import Path

import pytest

from auvsampler import cli

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"


@pytest.fixture(scope="module")
def built_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("sphinx", reason="the docs tools are in the test extra")
    out = tmp_path_factory.mktemp("site")
    res = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-E", "-q", "-b", "html",
         "-d", str(out / ".doctrees"), str(DOCS), str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=240,
    )
    report = (res.stdout + res.stderr)[-4000:]
    assert res.returncode == 0, f"the strict docs build failed:\n{report}"
    assert "WARNING" not in report, report
    return out


def _text(page: Path) -> str:
    """The page's text: tags dropped (the usage lines are highlighted token by token)."""
    return " ".join(html.unescape(re.sub(r"<[^>]+>", "", page.read_text(encoding="utf-8"))).split())


def test_the_strict_build_makes_every_page(built_site: Path):
    pages = sorted(p.stem for p in DOCS.glob("*.md"))
    assert "index" in pages and "cli" in pages
    for name in pages:
        assert (built_site / f"{name}.html").is_file(), name


def test_the_command_reference_holds_every_command_and_option(built_site: Path):
    text = _text(built_site / "cli.html")
    parser = cli.build_parser()
    subcommands = next(a for a in parser._actions if hasattr(a, "choices") and a.choices)
    assert len(subcommands.choices) >= 10
    for name, sub in subcommands.choices.items():
        assert f"auvsampler {name}" in text, name
        for action in sub._actions:
            for option in action.option_strings:
                if option.startswith("--") and action.help != "==SUPPRESS==":
                    assert option in text, f"{name} {option}"


def test_the_guide_is_the_first_page_and_cites_the_thesis(built_site: Path):
    text = _text(built_site / "index.html")
    assert "Quick start" in text and "Your own data file" in text
    refs = _text(built_site / "references.html")
    for fact in ("Alnæs", "2020", "AUV mission planning for Multiple Vehicles using Adaptive",
                 "Norwegian University of Science and Technology"):
        assert fact in refs, fact


def test_the_readme_gives_the_commands_ci_runs():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    test_command = 'python3 -m pip install -e ".[test]" && python3 -m pytest'
    assert test_command in ci.splitlines()[-1]
    assert test_command in readme
    assert "python3 -m pip install . && auvsampler sim" in readme


def _quick_start_output(readme: str) -> list[str]:
    """The lines of the README's block of what ``auvsampler sim`` prints."""
    start = readme.index("at the end it prints:")
    block = readme[start:].split("```", 2)[1]
    return [line for line in block.splitlines() if line.strip()]


def test_the_readme_shows_what_the_default_sim_prints(tmp_path: Path, capsys):
    shown = _quick_start_output((ROOT / "README.md").read_text(encoding="utf-8"))
    assert cli.main(["sim", "--no-progress", "--out", str(tmp_path / "run")]) == 0
    printed = [line for line in capsys.readouterr().out.splitlines() if line.strip()]
    assert len(printed) == len(shown)
    for got, want in zip(printed, shown, strict=True):
        if got.startswith("simulated 13 h in "):  # the wall time is the machine's
            assert want.startswith("simulated 13 h in ")
        elif got.startswith("run folder: "):
            assert want == "run folder: runs/default-seed0"
        else:
            assert got == want
