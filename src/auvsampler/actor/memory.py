"""The allocator settings of the actor's process: freed memory goes back to the system (glibc).

glibc serves a request above its mmap threshold with a mapping of its own, unmapped when it is
freed. The threshold starts at 128 KiB but rises (up to 32 MiB) each time such a block is freed;
from then on arrays of that size come from the heap, whose free space stays resident. Over a
mission's refits the model's arrays (the factor backend's blocks of observation rows, a
rebuild's temporaries) would so keep some 30 MB more resident than they use. Fixing the
threshold (``mallopt(M_MMAP_THRESHOLD)``, which also stops its growth) keeps the resident set at
what is in use; the cost is a mapping per large temporary, negligible at the actor's rate.
Smaller blocks freed during the start-up (decoding the ocean file, the pre-mission fit) leave
holes in the heap that :func:`release_free_heap` hands back once (about 4 MB).
"""

from __future__ import annotations

import ctypes

#: ``mallopt`` parameter number of the mmap threshold (glibc's ``malloc.h``).
M_MMAP_THRESHOLD = -3

#: Blocks of at least this many bytes are mapped on their own (glibc's initial threshold).
MMAP_THRESHOLD_BYTES = 128 * 1024


def _glibc() -> ctypes.CDLL | None:
    try:
        libc = ctypes.CDLL(None)
    except OSError:
        return None
    return libc if hasattr(libc, "gnu_get_libc_version") else None  # else: its own allocator


def fix_mmap_threshold(threshold_bytes: int = MMAP_THRESHOLD_BYTES) -> bool:
    """Fix glibc's mmap threshold for this process; False where the C library is not glibc."""
    libc = _glibc()
    return libc is not None and bool(libc.mallopt(M_MMAP_THRESHOLD, int(threshold_bytes)))


def release_free_heap() -> bool:
    """Hand the free pages of every heap back to the system (``malloc_trim``); False where
    the C library is not glibc or nothing could be released."""
    libc = _glibc()
    return libc is not None and bool(libc.malloc_trim(0))
