"""Errors a subcommand raises; the dispatcher (``auvsampler.cli``) prints and maps them.

``UsageError``: bad input (an option, a file, a mission key): one line, exit 2.
``RunError``: a failure at run time (a server that cannot listen, runs that failed): exit 1.
``Interrupted``: Ctrl-C with something to say about what was left behind: exit 130.
"""

from __future__ import annotations


class CommandError(Exception):
    """A one-line message for the user and the process exit status."""

    exit_status = 1

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


class UsageError(CommandError):
    """An option, file or key the command cannot use; the message names it."""

    exit_status = 2


class RunError(CommandError):
    """The input was fine but the work failed."""

    exit_status = 1


class Interrupted(CommandError):
    """Ctrl-C (or SIGTERM), with a note on what was kept."""

    exit_status = 130
