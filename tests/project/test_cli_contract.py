"""Every command answers help, and answers bad input with one line, exit 2 and nothing written.

Subcommands are discovered the way the dispatcher finds them, so a new one is covered by the
help and option checks without editing this file; the table below adds the cases that need
knowledge of a command (missing inputs, corrupt files, out-of-range values, ...).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
from demo_run import write_demo_run

from auvsampler.cli import build_parser, command_modules, main
from auvsampler.runs.layout import FIELDS_FILE

ROOT = Path(__file__).resolve().parents[2]
NAMES = [m.NAME for m in command_modules()]
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(
    [str(ROOT / "src"), str(ROOT), os.environ.get("PYTHONPATH", "")]))


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _tree(*roots: Path) -> dict[str, tuple[int, int]]:
    """Every file and folder below the roots, with size and modification time."""
    out: dict[str, tuple[int, int]] = {}
    for root in roots:
        for p in [root, *root.rglob("*")]:
            st = p.stat()
            out[str(p)] = (st.st_size if p.is_file() else -1, st.st_mtime_ns)
    return out


@pytest.fixture(scope="module")
def places(tmp_path_factory) -> dict[str, str]:
    """Paths the bad inputs point at, made once: a run folder, a plain file, a corrupt file..."""
    base = tmp_path_factory.mktemp("inputs")
    run = write_demo_run(base / "demo-run", nx=8, ny=7, legs=3, n_snapshots=2)
    nofields = base / "run-without-fields"
    shutil.copytree(run, nofields)
    (nofields / FIELDS_FILE).unlink()
    (base / "plain.txt").write_text("not a folder\n")
    (base / "corrupt.nc").write_bytes(b"\x89HDF\r\n garbage, not a netCDF file")
    (base / "a-folder").mkdir()
    (base / "full").mkdir()
    (base / "full" / "old.txt").write_text("an earlier run\n")
    (base / "unknown-keys.toml").write_text(
        'name = "x"\nfoo = 1\nbar = 2\n[grid]\nnxx = 3\n'
        '[[vehicles]]\nname = "a"\nstart_cell = [0, 0]\n')
    return {
        "run": str(run), "nofields": str(nofields), "file": str(base / "plain.txt"),
        "corrupt": str(base / "corrupt.nc"), "dir": str(base / "a-folder"),
        "full": str(base / "full"), "missing": str(base / "does-not-exist"),
        "under": str(base / "plain.txt" / "below"), "toml": str(base / "unknown-keys.toml"),
        "base": str(base),
    }


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _assert_one_line_error(name: str, err: str, *fragments: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"auvsampler {name}: error: "), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert "Traceback" not in err


# -- help ---------------------------------------------------------------------------------------
def test_top_level_help_and_no_command(capsys):
    for argv in (["--help"], ["-h"]):
        code, out, _ = _run(argv, capsys)
        assert code == 0 and out.startswith("usage: auvsampler")
        for name in NAMES:
            assert name in out
    code, out, _ = _run([], capsys)
    assert code == 2 and "usage: auvsampler" in out
    code, _, err = _run(["no-such-command"], capsys)
    assert code == 2 and err.startswith("auvsampler: error: ") and err.count("\n") == 1


@pytest.mark.parametrize("name", NAMES)
def test_every_command_has_help(name, capsys):
    code, out, err = _run([name, "--help"], capsys)
    assert code == 0 and out.startswith(f"usage: auvsampler {name}"), err
    assert "--debug" in out


def test_the_installed_entry_point_answers_help():
    for argv in (["--help"], []):
        res = subprocess.run([sys.executable, "-m", "auvsampler", *argv], capture_output=True,
                             text=True, timeout=60, env=ENV)
        assert "Traceback" not in res.stderr
        assert res.returncode == (0 if argv else 2)
        assert "sweep" in res.stdout


# -- every option, found from the parser --------------------------------------------------------
def _numeric_options(parser: argparse.ArgumentParser) -> list[str]:
    """Options whose type turns "7" into a number: each must refuse words, NaN and infinity."""
    out = []
    for action in parser._actions:
        if not action.option_strings or action.type in (None, str, Path):
            continue
        try:
            value = action.type("7")
        except (argparse.ArgumentTypeError, ValueError, TypeError):
            continue
        if isinstance(value, int | float) and not isinstance(value, bool):
            out.append(action.option_strings[-1])
    return out


NUMERIC = [(name, opt) for name, parser in _subparsers().items()
           for opt in _numeric_options(parser)]


@pytest.mark.parametrize("name,option", NUMERIC)
@pytest.mark.parametrize("value", ["seven", "nan", "inf", "-inf", ""])
def test_numeric_options_refuse_words_nan_and_infinity(name, option, value, capsys, tmp_path,
                                                       monkeypatch):
    monkeypatch.chdir(tmp_path)
    parser = _subparsers()[name]
    with pytest.raises(SystemExit) as stop:  # refused by the parser: nothing can start
        parser.parse_known_args([f"{option}={value}"])
    assert stop.value.code == 2
    capsys.readouterr()
    code, _, err = _run([name, f"{option}={value}"], capsys)
    assert code == 2
    _assert_one_line_error(name, err, option)
    assert not any(tmp_path.iterdir())


def _path_options(parser: argparse.ArgumentParser, kind: str) -> list[argparse.Action]:
    return [a for a in parser._actions
            if a.metavar and kind in str(a.metavar) and a.nargs in (None, "?", "+", 1)]


BASELINE = {  # (positionals, options) enough to start; the option under test is added or replaced
    "sim": ([], ["--no-progress", "--hours", "0.05"]),
    "sweep": (["default"], ["--seeds", "1", "--hours", "0.05", "--out", "{base}/sweep-out"]),
    "plot": (["{run}"], ["--dpi", "30"]),
    "report": (["{run}"], ["--dpi", "30"]),
    "compare": (["{run}"], []),
    "premission": ([], ["--out", "{base}/premission-out"]),
    "fit": ([], ["--max-points", "20", "--kernel", "exponential", "--method", "trend"]),
    "run": ([], ["--vehicle", "lauv-simulator-1", "--hours", "0.001"]),
    "vehicle-sim": ([], ["--duration", "0.5"]),
    "oceanserver": ([], ["--port", "0"]),
    "neptus-log": (["{run}"], []),
}


def _argv(name: str, action: argparse.Action, value: str, places: dict[str, str]) -> list[str]:
    positionals, options = BASELINE.get(name, ([], []))
    positionals = [a.format(**places) for a in positionals]
    options = [a.format(**places) for a in options]
    if not action.option_strings:
        return [name, value, *options]
    opt = action.option_strings[-1]
    if opt in options:
        k = options.index(opt)
        del options[k:k + 2]
    return [name, *positionals, *options, opt, value]


PATHS = [(name, action.option_strings[-1] if action.option_strings else action.metavar, kind)
         for name, parser in _subparsers().items()
         for kind in ("FILE", "DIR")
         for action in _path_options(parser, kind)]


@pytest.mark.parametrize("name,option,kind", PATHS)
def test_file_and_folder_options_refuse_the_wrong_kind(name, option, kind, places, capsys,
                                                       tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    parser = _subparsers()[name]
    action = next(a for a in _path_options(parser, kind)
                  if (a.option_strings[-1] if a.option_strings else a.metavar) == option)
    wrong = places["dir"] if kind == "FILE" else places["file"]
    for value in (wrong, places["under"]):
        before = _tree(Path(places["base"]), tmp_path)
        code, _, err = _run(_argv(name, action, value, places), capsys)
        assert code == 2, err
        _assert_one_line_error(name, err)
        assert option.split("/")[0] in err or value in err
        assert _tree(Path(places["base"]), tmp_path) == before, "something was written"


# -- what each command knows ----------------------------------------------------------------------
CASES = [
    # sim
    (["sim", "no-such-scenario"], "no built-in scenario"),
    (["sim", "{missing}.toml"], "does not exist"),
    (["sim", "{toml}"], "foo, bar, grid.nxx"),
    (["sim", "--data", "{missing}"], "--data"),
    (["sim", "--data", "{corrupt}"], "netCDF"),
    (["sim", "--data", "/tmp"], "is a folder"),
    (["sim", "--hours", "-1"], "--hours"),
    (["sim", "--hours", "0"], "--hours"),
    (["sim", "--seed", "-1"], "--seed"),
    (["sim", "--seed", "1.5"], "--seed"),
    (["sim", "--out", "{full}"], "--overwrite"),
    # sweep
    (["sweep", "default", "--seeds", "1", "--out", "{base}/s", "--data", "{corrupt}"], "--data"),
    (["sweep", "default", "--seeds", "0", "--out", "{base}/s"], "--seeds"),
    (["sweep", "default", "--seeds", "-2", "--out", "{base}/s"], "--seeds"),
    (["sweep", "default", "--noise-sd-c", "-1", "--out", "{base}/s"], "--noise-sd-c"),
    (["sweep", "default", "--start-jitter-cells", "-1", "--out", "{base}/s"], "--start-jitter"),
    (["sweep", "default", "--workers", "0", "--out", "{base}/s"], "--workers"),
    (["sweep", "default", "--seeds", "1"], "--out"),
    (["sweep", "{toml}", "--seeds", "1", "--out", "{base}/s"], "foo, bar"),
    (["sweep", "--aggregate-only", "{missing}"], "--aggregate-only"),
    (["sweep", "--aggregate-only", "{dir}"], "not a sweep folder"),
    # plot, report, compare
    (["plot", "{missing}"], "does not exist"),
    (["plot", "{dir}"], "not a run folder"),
    (["plot", "{run}", "--animate", "--fps", "0", "--out", "{base}/figs"], "--fps"),
    (["plot", "{run}", "--fps", "-4", "--out", "{base}/figs"], "--fps"),
    (["plot", "{run}", "--dpi", "5"], "--dpi"),
    (["plot", "{run}", "--format", "gif"], "--animate"),
    (["report", "{missing}"], "does not exist"),
    (["report", "{run}", "--dpi", "0"], "--dpi"),
    (["compare", "{run}", "--plot", "{base}/mae.xyz"], "unsupported file type"),
    (["compare", "{run}", "{missing}"], "does not exist"),
    # fit
    (["fit", "--run", "{nofields}"], "no prior"),
    (["fit", "--run", "{missing}"], "--run"),
    (["fit", "--data", "{corrupt}"], "--data"),
    (["fit", "--max-points", "5"], "--max-points"),
    (["fit", "--seed", "-1"], "--seed"),
    (["fit", "--nx", "100000", "--ny", "100000"], "--nx"),
    (["fit", "--cell-size-m", "0"], "--cell-size-m"),
    (["fit", "--depth-m", "-1"], "--depth-m"),
    (["fit", "--centre", "95,7"], "--centre"),
    # premission
    (["premission", "--out", "{base}/p", "--nx", "100000", "--ny", "100000"], "--nx"),
    (["premission", "--out", "{base}/p", "--data", "{corrupt}"], "--data"),
    (["premission", "--out", "{base}/p", "--centre", "10,10"], "no sea cell"),
    (["premission", "--out", "{base}/p", "--centre", "nan,7"], "--centre"),
    (["premission", "--out", "{base}/p", "--start", "a=100,100"], "--start"),
    (["premission", "--out", "{base}/p", "--start", "a=-1,0"], "--start"),
    (["premission", "--out", "{base}/p", "--truth-time", "soon"], "--truth-time"),
    (["premission", "--out", "{base}/p", "--depth-m", "-0.5"], "--depth-m"),
    (["premission", "--out", "{base}/p", "--depths-m", "0.5,5,10", "--depth-m", "3"],
     "--depth-m 3 is not one of --depths-m 0.5,5,10"),
    # run
    (["run", "--vehicle", "nobody", "--out", "{base}/r"], "lauv-simulator-1"),
    (["run", "--vehicle", "lauv-simulator-1", "--data", "{corrupt}", "--out", "{base}/r"],
     "--data"),
    (["run", "--vehicle", "lauv-simulator-1", "--announce-to", "8.8.8.8:30100"],
     "loopback"),
    (["run", "--vehicle", "lauv-simulator-1", "--hours", "-2"], "--hours"),
    (["run", "--vehicle", "lauv-simulator-1", "--out", "{full}"], "--resume"),
    (["run", "--vehicle", "lauv-simulator-1", "--resume", "--out", "{dir}"], "--resume"),
    (["run", "--vehicle", "lauv-simulator-1", "--imc-port", "70000"], "--imc-port"),
    (["run", "--vehicle", "lauv-simulator-1", "--config", "{toml}"], "foo, bar"),
    # vehicle-sim
    (["vehicle-sim", "--lat", "63.4"], "--lon"),
    (["vehicle-sim", "--lon", "7.5"], "--lat"),
    (["vehicle-sim", "--lat", "95", "--lon", "7.5"], "--lat"),
    (["vehicle-sim", "--announce-to", "8.8.8.8:30100"], "loopback"),
    (["vehicle-sim", "--speed-factor", "0"], "--speed-factor"),
    (["vehicle-sim", "--max-speed", "-1"], "--max-speed"),
    (["vehicle-sim", "--duration", "-1"], "--duration"),
    (["vehicle-sim", "--imc-id", "0"], "--imc-id"),
    (["vehicle-sim", "--port", "-1"], "--port"),
    (["vehicle-sim", "--lsf", "{base}/x.txt"], "--lsf"),
    # oceanserver
    (["oceanserver", "--data", "{corrupt}"], "--data"),
    (["oceanserver", "--data", "{missing}"], "--data"),
    (["oceanserver", "--port", "70000"], "--port"),
    (["oceanserver", "--port", "-1"], "--port"),
    (["oceanserver", "--max-line-bytes", "10"], "--max-line-bytes"),
    # export
    (["export", "{missing}"], "does not exist"),
    (["export", "{file}"], "is a file"),
    (["export", "{dir}"], "grid.json is missing"),
    # neptus-log
    (["neptus-log", "{missing}"], "does not exist"),
    (["neptus-log", "{file}"], "is a file"),
    (["neptus-log", "{run}"], "holds no IMC log folder"),
    (["neptus-log", "{run}", "--imc-xml", "{missing}"], "--imc-xml"),
    (["neptus-log", "{run}", "--imc-xml", "{dir}"], "is a folder"),
    # scenarios
    (["scenarios", "--paths", "extra"], "unrecognized arguments"),
    # dune-config
    (["dune-config"], "--dune PATH"),
    (["dune-config", "--etc", "{dir}"], "not DUNE's etc folder"),
    (["dune-config", "--etc", "{missing}"], "--etc"),
    (["dune-config", "--dune", "{file}"], "no executable dune"),
    (["dune-config", "--dune", "{missing}"], "--dune"),
    (["dune-config", "--etc", "{dir}", "--out", "{file}"], "--out"),
    (["dune-config", "--etc", "{dir}", "--imc-id", "0xFFFF"], "--imc-id"),
    (["dune-config", "--etc", "{dir}", "--udp-port", "0"], "--udp-port"),
]


@pytest.mark.parametrize("argv,fragment", CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_input_is_one_line_exit_2_and_nothing_written(argv, fragment, places, capsys,
                                                          tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # default output folders (runs/...) land here
    before = _tree(Path(places["base"]), tmp_path)
    code, _, err = _run([a.format(**places) for a in argv], capsys)
    assert code == 2, err
    _assert_one_line_error(argv[0], err, fragment)
    assert _tree(Path(places["base"]), tmp_path) == before, "something was written"


def test_every_command_has_cases_in_the_table():
    """New commands get the generic checks above; this table should grow with them."""
    assert set(NAMES) <= {argv[0] for argv, _ in CASES}


RERUNS = [  # a command given the file it wrote the first time
    (["report", "{run}", "--dpi", "30", "--out", "{out}/report.html"], "report.html"),
    (["compare", "{run}", "--plot", "{out}/mae.png"], "mae.png"),
    (["compare", "{run}", "--json", "{out}/compare.json"], "compare.json"),
    (["fit", "--max-points", "20", "--kernel", "exponential", "--method", "trend",
      "--json", "{out}/fit.json"], "fit.json"),
]


@pytest.mark.parametrize("argv,written", RERUNS, ids=[c[0][0] + " " + c[1] for c in RERUNS])
def test_a_command_run_again_onto_its_own_output_overwrites_it(argv, written, places, capsys,
                                                               tmp_path):
    argv = [a.format(out=tmp_path, **places) for a in argv]
    for _ in range(2):
        code, _, err = _run(argv, capsys)
        assert code == 0, err
        assert (tmp_path / written).stat().st_size > 0


def test_an_existing_output_file_may_be_overwritten_and_a_file_above_it_is_refused(tmp_path):
    from auvsampler.commands._errors import UsageError
    from auvsampler.commands._paths import output_file

    old = tmp_path / "track.lsf"
    old.write_bytes(b"an earlier log")
    assert output_file(old, "--lsf", "x.lsf", suffixes=(".lsf",)) == old
    with pytest.raises(UsageError, match="is a file, so nothing can be written under it"):
        output_file(old / "below.lsf", "--lsf", "x.lsf", suffixes=(".lsf",))


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write in any folder")
def test_an_unwritable_folder_is_refused(places, capsys, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        code, _, err = _run(["report", places["run"], "--out", str(locked / "r.html")], capsys)
        assert code == 2
        _assert_one_line_error("report", err, "permission denied")
    finally:
        locked.chmod(0o700)


# -- after an early error the same command works; run-time convention ----------------------------
def test_a_refused_sim_leaves_nothing_and_the_retry_works(tmp_path, capsys):
    out = tmp_path / "run"
    code, _, err = _run(["sim", "--hours", "inf", "--out", str(out), "--no-progress"], capsys)
    assert code == 2 and not out.exists()
    code, _, err = _run(["sim", "--hours", "0.05", "--out", str(out), "--no-progress"], capsys)
    assert code == 0, err
    assert (out / "summary.json").exists()


def test_seed_note_when_it_changes_nothing(tmp_path, capsys):
    code, _, err = _run(["sim", "--hours", "0.02", "--seed", "3", "--no-progress", "--out",
                         str(tmp_path / "r")], capsys)
    assert code == 0
    assert "--seed 3 gives the same run as any other seed" in err


def _patch_run(monkeypatch, behaviour):
    from auvsampler.commands import scenarios

    monkeypatch.setattr(scenarios, "run", behaviour)


def test_an_unexpected_exception_is_one_line_and_a_traceback_file(monkeypatch, capsys):
    def boom(args):
        raise KeyError("internal detail")

    _patch_run(monkeypatch, boom)
    code, _, err = _run(["scenarios"], capsys)
    assert code == 1
    _assert_one_line_error("scenarios", err, "unexpected KeyError")
    path = Path(err.rsplit("traceback is in ", 1)[1].strip())
    try:
        text = path.read_text()
        assert "Traceback" in text and "internal detail" in text
    finally:
        path.unlink()
    code, _, err = _run(["scenarios", "--debug"], capsys)
    assert code == 1 and "Traceback" in err and "internal detail" in err


def test_ctrl_c_and_warnings(monkeypatch, capsys):
    def interrupted(args):
        raise KeyboardInterrupt

    _patch_run(monkeypatch, interrupted)
    code, _, err = _run(["scenarios"], capsys)
    assert code == 130 and err.startswith("auvsampler scenarios: interrupted") \
        and err.count("\n") == 1

    def warns(args):
        warnings.warn("something odd\nover two lines", RuntimeWarning, stacklevel=1)
        return 0

    _patch_run(monkeypatch, warns)
    code, _, err = _run(["scenarios"], capsys)
    assert code == 0 and err == "warning: something odd over two lines\n"


def test_ctrl_c_on_a_simulation_exits_130_with_one_line(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "auvsampler", "sim", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    deadline = time.monotonic() + 60
    while not (out / "config.toml").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    last = [line for line in err.splitlines() if line.strip()][-1]
    assert last.startswith("auvsampler sim: interrupted: ") and "--overwrite" in last
    assert "Traceback" not in err
