"""One BLAS thread for a block of small products, without finding the libraries each time.

``threadpoolctl.threadpool_limits`` looks through every shared library of the process each
time it is entered (2 ms on a quiet machine, up to 20 ms on a busy one; a look-ahead decision
enters it once, the 13 h look-ahead mission 376 times). :func:`one_blas_thread` keeps the
libraries found and looks again only when a module was imported since (a new extension may
bring its own BLAS); the limit it sets, and restores at the end of the block, is the same.
"""

from __future__ import annotations

import sys
from contextlib import AbstractContextManager
from typing import Any, cast

from threadpoolctl import ThreadpoolController

_found: tuple[int, ThreadpoolController] | None = None
"""The modules imported when the libraries were last found, and what was found."""


def one_blas_thread() -> AbstractContextManager[Any]:
    """A context manager: BLAS and OpenMP pools limited to one thread inside the block."""
    global _found
    modules = len(sys.modules)
    if _found is None or _found[0] != modules:
        _found = (modules, ThreadpoolController())
    return cast(AbstractContextManager[Any], _found[1].limit(limits=1))
