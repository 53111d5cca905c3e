"""The `auvsampler` command: one entry point, one module per subcommand.

Every command answers the same way: bad input is one line ``auvsampler CMD: error: ...``
naming the option or file and exit status 2; a failure at run time exit status 1; Ctrl-C 130.
An unexpected exception prints one line and where its traceback was written (``--debug``
prints the traceback instead). Python warnings are printed as one ``warning: ...`` line each.
"""

from __future__ import annotations

import argparse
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


def command_modules() -> list[ModuleType]:
    """The subcommand modules: every public module of :mod:`auvsampler.commands`."""
    modules = []
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        modules.append(importlib.import_module(f"{commands.__name__}.{info.name}"))
    return modules


def _add_debug(parser: argparse.ArgumentParser, default: object) -> None:
    parser.add_argument("--debug", action="store_true", default=default,
                        help="print the full traceback of an unexpected error")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = Parser(
        prog="auvsampler",
        description="Adaptive ocean sampling with fleets of LAUVs (IMC/DUNE) and a fast simulator.",
    )
    parser.add_argument("--version", action="version", version=f"auvsampler {__version__}")
    _add_debug(parser, False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in command_modules():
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
        parser = build_parser()  # imports every subcommand: a second or two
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
    from auvsampler.mission import ConfigError
    from auvsampler.runs import RunFolderError
    from oceanserver.sinmod import SinmodFormatError

    def say(kind: str, message: object) -> None:
        sys.stderr.flush()
        print(f"{prog}: {kind}: {' '.join(str(message).split())}", file=sys.stderr)

    try:
        return int(run(args) or 0)
    except CommandError as exc:
        say("interrupted" if exc.exit_status == EXIT_INTERRUPTED else "error", exc)
        return exc.exit_status
    except (ConfigError, RunFolderError, SinmodFormatError) as exc:
        say("error", exc)  # mission files, run folders and data files: input errors
        return EXIT_USAGE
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
        if args.debug:
            traceback.print_exc()
            say("error", f"unexpected {type(exc).__name__}: {exc}")
            return EXIT_FAILURE
        report = _crash_report(prog, argv, exc)
        where = (f"; the full traceback is in {report}" if report is not None
                 else "; rerun with --debug for the full traceback")
        say("error", f"unexpected {type(exc).__name__}: {exc}{where}")
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
