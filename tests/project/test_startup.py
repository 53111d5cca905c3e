"""A command line builds only the parser of the command it runs: the first word of `sim` comes
before the GP stack, imcpy and the ocean server are imported."""

from __future__ import annotations

import subprocess
import sys

from auvsampler.cli import build_parser, command_modules, command_summaries

HEAVY = ("scipy", "imcpy", "netCDF4", "matplotlib", "auvsampler.gp")


def _imported_after(code: str) -> set[str]:
    out = subprocess.run(
        [sys.executable, "-c", f"{code}\nimport sys\nprint(' '.join(sys.modules))"],
        capture_output=True, text=True, check=True).stdout.split()
    return {m for m in out if m.split(".")[0] in HEAVY or m.startswith("auvsampler.gp")}


def test_a_subcommand_line_imports_that_command_only() -> None:
    assert _imported_after("from auvsampler.cli import build_parser\n"
                           "build_parser(['sim', '--hours', '1'])") == set()


def test_the_list_of_commands_imports_none_of_them() -> None:
    assert _imported_after("from auvsampler.cli import build_parser\n"
                           "build_parser(['--help']).format_help()") == set()


def test_the_list_of_commands_is_the_full_parsers() -> None:
    assert command_summaries() == [(m.NAME, m.HELP) for m in command_modules()]
    for argv in (["--help"], [], ["simx"], ["--debug"]):
        assert build_parser(argv).format_help() == build_parser().format_help()


def test_the_one_command_parser_parses_as_the_full_one() -> None:
    argv = ["--debug", "sim", "volume", "--hours", "2.5", "--seed", "3", "--no-progress"]
    one, full = build_parser(argv).parse_args(argv), build_parser().parse_args(argv)
    assert vars(one) == vars(full)


def test_every_command_is_found_by_its_name() -> None:
    for module in command_modules():
        assert command_modules(module.NAME) == [module]
    assert len(command_modules("vehicle_sim")) == len(command_modules())  # not a command name
