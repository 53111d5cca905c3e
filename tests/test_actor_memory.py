"""The actor's allocator setting: a freed large block leaves the resident set (glibc)."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

# A large block is freed (glibc's threshold then grows past it), a second one is taken and
# freed below a small live block; prints how much of it stays resident, MB.
FREED_AND_RESIDENT = """
import ctypes, sys
from pathlib import Path
from auvsampler.drive.actor_memory import fix_mmap_threshold

def rss_mb():
    line = [x for x in Path("/proc/self/status").read_text().splitlines() if x.startswith("VmRSS")]
    return int(line[0].split()[1]) / 1024

if sys.argv[1] == "fixed":
    assert fix_mmap_threshold()
libc = ctypes.CDLL(None)
libc.malloc.restype = ctypes.c_void_p
libc.free.argtypes = [ctypes.c_void_p]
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


def _resident_after_free_mb(mode: str) -> float:
    done = subprocess.run([sys.executable, "-c", FREED_AND_RESIDENT, mode], capture_output=True,
                          text=True, timeout=60, check=True)
    return float(done.stdout.split()[-1])


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's allocator only")
def test_a_fixed_mmap_threshold_returns_freed_arrays_to_the_system():
    assert _resident_after_free_mb("dynamic") > 6.0  # glibc's default keeps the block
    assert _resident_after_free_mb("fixed") < 1.0
