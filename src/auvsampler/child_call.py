"""Running one call in a short-lived child process, so its libraries never load in the caller.

A vehicle's actor stays small by leaving the decoding of netCDF files (netCDF4, HDF5, the
file's arrays) to a child: a fresh interpreter (``python -m auvsampler.child_call``) started for the
call and gone after it. The call and its result, or its exception, travel pickled over the
child's standard input and output; the warnings it raised are raised again in the caller. The
child ignores Ctrl-C (it reaches the whole process group): the caller is interrupted, and its
child is then killed.
"""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import warnings
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")


def call_apart(fn: Callable[..., T], *args: Any, what: str) -> T:
    """``fn(*args)`` in a child process (``fn`` importable at module level, ``args`` and the
    result picklable). Raises what ``fn`` raises; RuntimeError naming ``what`` when the child
    cannot run or dies."""
    try:
        done = subprocess.run([sys.executable, "-m", __name__],
                              input=pickle.dumps((fn, args)), capture_output=True, check=False)
    except OSError as exc:
        raise RuntimeError(f"the process {what} could not start ({exc})") from None
    try:
        ok, value, caught = pickle.loads(done.stdout)
    except Exception:  # no answer: the child died (killed, out of memory, crashed)
        lines = done.stderr.decode("utf-8", "replace").strip().splitlines()
        last = f": {lines[-1]}" if lines else ""
        raise RuntimeError(f"the process {what} ended with status {done.returncode}"
                           f"{last}") from None
    for message, category in caught:
        warnings.warn(message, category, stacklevel=2)
    if ok:
        return value
    raise value


def _answer(fn: Callable[..., Any], args: tuple[Any, ...]) -> bytes:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            outcome: tuple[bool, Any] = (True, fn(*args))
        except Exception as exc:  # handed to the caller, which raises it
            outcome = (False, exc)
    raised = [(str(w.message), w.category) for w in caught]
    try:
        return pickle.dumps((*outcome, raised))
    except Exception as exc:  # a result or exception that does not pickle
        failure = RuntimeError(f"{type(outcome[1]).__name__}: {outcome[1]} (not picklable: "
                               f"{exc})")
        return pickle.dumps((False, failure, raised))


def _serve() -> None:
    """The child's side: read the call, answer on the original standard output (whatever the
    call prints goes to standard error)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    answer_fd = os.dup(1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    fn, args = pickle.load(sys.stdin.buffer)
    with os.fdopen(answer_fd, "wb") as out:
        out.write(_answer(fn, args))


if __name__ == "__main__":
    _serve()
