"""Running one call in a short-lived child process, so its libraries never load in the caller.

A vehicle's actor stays small by leaving the decoding of netCDF files (netCDF4, HDF5, the
file's arrays) to a child: a fresh interpreter (``spawn``: no threads or locks copied), started
for the call and gone after it. The call's result and its exceptions come back pickled.
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

T = TypeVar("T")


def _ignore_interrupts() -> None:
    # Ctrl-C reaches the whole process group: the parent decides, the child finishes its call
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def call_apart(fn: Callable[..., T], *args: Any, what: str) -> T:
    """``fn(*args)`` in a child process (``fn`` importable at module level, ``args`` and the
    result picklable). Raises what ``fn`` raises; RuntimeError naming ``what`` when the child
    dies."""
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=context, initializer=_ignore_interrupts) as pool:
        try:
            return pool.submit(fn, *args).result()
        except BrokenProcessPool as exc:
            raise RuntimeError(f"the process {what} died ({exc})") from None
