"""The actor's allocator settings: freed memory leaves the resident set (glibc)."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

# "dynamic"/"fixed": a large block is freed (glibc's threshold then grows past it), a second one
# is taken and freed below a small live block; prints how much of it stays resident, MB.
# "trimmed": 10 MB of small blocks freed between live ones; prints how much free() and then
# release_free_heap() give back, MB.
FREED_AND_RESIDENT = """
import ctypes, sys
from pathlib import Path
from auvsampler.actor.memory import fix_mmap_threshold, release_free_heap

def rss_mb():
    line = [x for x in Path("/proc/self/status").read_text().splitlines() if x.startswith("VmRSS")]
    return int(line[0].split()[1]) / 1024

if sys.argv[1] == "fixed":
    assert fix_mmap_threshold()
libc = ctypes.CDLL(None)
libc.malloc.restype = ctypes.c_void_p
libc.free.argtypes = [ctypes.c_void_p]
if sys.argv[1] == "trimmed":  # small blocks freed between live ones: holes in the heap
    blocks, pins = [], []
    for _ in range(160):
        blocks.append(libc.malloc(64 << 10))
        ctypes.memset(blocks[-1], 1, 64 << 10)
        pins.append(libc.malloc(16 << 10))
    before = rss_mb()
    for b in blocks:
        libc.free(b)
    freed = rss_mb()
    assert release_free_heap()
    print(before - freed, before - rss_mb())
    sys.exit()
size = 8 << 20
first = libc.malloc(size)
ctypes.memset(first, 1, size)
libc.free(first)
before = rss_mb()
second = libc.malloc(size)
ctypes.memset(second, 1, size)
small = libc.malloc(64)
libc.free(second)
print(rss_mb() - before)
"""


def _figures_mb(mode: str) -> list[float]:
    done = subprocess.run([sys.executable, "-c", FREED_AND_RESIDENT, mode], capture_output=True,
                          text=True, timeout=60, check=True)
    return [float(x) for x in done.stdout.split()]


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's allocator only")
def test_a_fixed_mmap_threshold_returns_freed_arrays_to_the_system():
    assert _figures_mb("dynamic")[0] > 6.0  # resident after free: glibc's default keeps it
    assert _figures_mb("fixed")[0] < 1.0


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's allocator only")
def test_releasing_the_free_heap_returns_the_holes_small_blocks_left():
    given_back_by_free, released = _figures_mb("trimmed")  # of 10 MB in blocks of 64 KiB
    # free() alone gives nothing back: the holes lie below live blocks
    assert given_back_by_free < 1.0 and released > 8.0
