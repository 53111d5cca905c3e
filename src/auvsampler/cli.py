"""The `auvsampler` command: one entry point, one module per subcommand.

Every command answers the same way: bad input is one line ``auvsampler CMD: error: ...``
naming the option or file and exit status 2; a failure at run time exit status 1; Ctrl-C 130.
An unexpected exception prints one line and where its traceback was written (``--debug``
prints the traceback instead). Python warnings are printed as one ``warning: ...`` line each.
"""

from __future__ import annotations

import argparse
import ast
import datetime as dt
import importlib
import pkgutil
import sys
import tempfile
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import NoReturn

from auvsampler import __version__, commands
from auvsampler.commands._errors import CommandError

EXIT_USAGE = 2
EXIT_FAILURE = 1
EXIT_INTERRUPTED = 130


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line: ``PROG: error: MESSAGE``."""

    def error(self, message: str) -> NoReturn:
        hint = "" if "--help" in message else f" (see {self.prog} --help)"
        self.exit(EXIT_USAGE, f"{self.prog}: error: {' '.join(message.split())}{hint}\n")


def _module_names() -> list[str]:
    return sorted(info.name for info in pkgutil.iter_modules(commands.__path__)
                  if not info.name.startswith("_"))


def command_modules(only: str | None = None) -> list[ModuleType]:
    """The subcommand modules: every public module of :mod:`auvsampler.commands` (``only``:
    the one of that command name, e.g. ``vehicle-sim``, when there is one)."""
    names = _module_names()
    module_name = None if only is None else only.replace("-", "_")
    if module_name in names:
        module = importlib.import_module(f"{commands.__name__}.{module_name}")
        if only == module.NAME:
            return [module]
    return [importlib.import_module(f"{commands.__name__}.{name}") for name in names]


def command_summaries() -> list[tuple[str, str]] | None:
    """``(NAME, HELP)`` of every subcommand module, read from its source without importing it
    (what the list of commands shows); None when one of them does not state both as literal
    strings."""
    out = []
    for name in _module_names():
        path = Path(commands.__path__[0]) / f"{name}.py"
        try:
            tree = ast.parse(path.read_text(encoding="utf-8"))
        except (OSError, SyntaxError, UnicodeDecodeError):
            return None
        found: dict[str, object] = {}
        for node in tree.body:
            if (isinstance(node, ast.Assign) and len(node.targets) == 1
                    and isinstance(node.targets[0], ast.Name)
                    and node.targets[0].id in ("NAME", "HELP")):
                try:
                    found[node.targets[0].id] = ast.literal_eval(node.value)
                except ValueError:
                    return None
        command, text = found.get("NAME"), found.get("HELP")
        if not (isinstance(command, str) and isinstance(text, str)):
            return None
        out.append((command, text))
    return out


def _command_named(argv: Sequence[str]) -> str | None:
    """The subcommand an argument list runs (None: none, or a top-level option first)."""
    for arg in argv:
        if arg in ("-h", "--help", "--version"):
            return None
        if not arg.startswith("-"):
            return arg
    return None


def _add_debug(parser: argparse.ArgumentParser, default: object) -> None:
    parser.add_argument("--debug", action="store_true", default=default,
                        help="print the full traceback of an unexpected error")


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered. Given the arguments of a known
    subcommand, with that one only (its module alone is imported: the GP stack, imcpy and the
    ocean server load when a command needs them, not for every command line); given arguments
    that run no command (``--help``, a misspelt command), with every command's name and help
    only (no module imported)."""
    parser = Parser(
        prog="auvsampler",
        description="Adaptive ocean sampling with fleets of LAUVs (IMC/DUNE) and a fast simulator.",
    )
    parser.add_argument("--version", action="version", version=f"auvsampler {__version__}")
    _add_debug(parser, False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    named = None if argv is None else _command_named(argv)
    runs_none = argv is not None and (
        named is None or named.replace("-", "_") not in _module_names())
    summaries = command_summaries() if runs_none else None
    if summaries is not None and named not in {name for name, _ in summaries}:
        for name, text in summaries:  # the list of commands, for the help or an error
            sub.add_parser(name, help=text.replace("%", "%%"), description=text)
        return parser
    for module in command_modules(named):
        # argparse %-formats help texts: a literal "%" (as in "95 % intervals") must be "%%"
        cmd = sub.add_parser(module.NAME, help=module.HELP.replace("%", "%%"),
                             description=module.HELP)
        module.add_arguments(cmd)
        _add_debug(cmd, argparse.SUPPRESS)  # `auvsampler CMD --debug` works as well
        cmd.set_defaults(_run=module.run)
    return parser


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: object = None, line: str | None = None) -> None:
    print(f"warning: {' '.join(str(message).split())}", file=sys.stderr)


def _crash_report(prog: str, argv: Sequence[str], exc: BaseException) -> Path | None:
    """Write the traceback of an unexpected exception to a file; returns its path."""
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    try:
        with tempfile.NamedTemporaryFile(
            "w", prefix=f"auvsampler-error-{stamp}-", suffix=".txt", delete=False,
            encoding="utf-8",
        ) as fh:
            fh.write(f"{prog} {' '.join(argv)}\nauvsampler {__version__}, Python "
                     f"{sys.version.split()[0]}\n\n")
            fh.write("".join(traceback.format_exception(exc)))
            return Path(fh.name)
    except OSError:
        return None


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        parser = build_parser(argv)  # imports the subcommand run (all of them for --help)
    except (KeyboardInterrupt, ImportError) as exc:
        if isinstance(exc, ImportError) and not isinstance(exc.__cause__, KeyboardInterrupt):
            raise
        print("auvsampler: interrupted: stopped by Ctrl-C", file=sys.stderr)
        return EXIT_INTERRUPTED
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # reported by the subcommand, whose options the user meant
            owner = _subparsers(parser).get(getattr(args, "command", None) or "", parser)
            owner.error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # --help, --version and usage errors
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    if not hasattr(args, "_run"):
        parser.print_help()
        return EXIT_USAGE
    prog = f"auvsampler {args.command}"
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _dispatch(prog, argv, args._run, args)


def run_single(module: ModuleType, argv: Sequence[str] | None = None,
               prog: str | None = None) -> int:
    """Run one subcommand module as a program of its own (the scripts of the thesis workflow)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    prog = prog or f"auvsampler {module.NAME}"
    parser = Parser(prog=prog, description=module.HELP)
    module.add_arguments(parser)
    _add_debug(parser, False)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _dispatch(prog, argv, module.run, args)


def _dispatch(prog: str, argv: Sequence[str], run: Callable[[argparse.Namespace], int | None],
              args: argparse.Namespace) -> int:
    def say(kind: str, message: object) -> None:
        sys.stderr.flush()
        print(f"{prog}: {kind}: {' '.join(str(message).split())}", file=sys.stderr)

    try:
        return int(run(args) or 0)
    except CommandError as exc:
        say("interrupted" if exc.exit_status == EXIT_INTERRUPTED else "error", exc)
        return exc.exit_status
    except KeyboardInterrupt:
        say("interrupted", "stopped by Ctrl-C")
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. `auvsampler compare ... | head`
        sys.stderr.close()
        return EXIT_FAILURE
    except OSError as exc:  # a file system or network failure at run time
        where = f" ({exc.filename})" if exc.filename else ""
        say("error", f"{exc.strerror or exc}{where}")
        return EXIT_FAILURE
    except Exception as exc:
        if _input_error(exc):
            say("error", exc)  # mission files, run folders and data files: input errors
            return EXIT_USAGE
        if args.debug:
            traceback.print_exc()
            say("error", f"unexpected {type(exc).__name__}: {exc}")
            return EXIT_FAILURE
        report = _crash_report(prog, argv, exc)
        where = (f"; the full traceback is in {report}" if report is not None
                 else "; rerun with --debug for the full traceback")
        say("error", f"unexpected {type(exc).__name__}: {exc}{where}")
        return EXIT_FAILURE


def _input_error(exc: Exception) -> bool:
    """Whether ``exc`` is a mission file's, a run folder's or a data file's error (imported
    here, once one happened: the modules that raise them load when a command needs them)."""
    from auvsampler.mission import ConfigError
    from auvsampler.runs import RunFolderError
    from oceanserver.sinmod import SinmodFormatError

    return isinstance(exc, ConfigError | RunFolderError | SinmodFormatError)


if __name__ == "__main__":
    sys.exit(main())
