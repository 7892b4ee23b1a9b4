"""Keep freed memory in the process heap across cost evaluations (glibc only).

Every cost evaluation allocates and frees numpy temporaries, 101 times a cycle. With glibc's
defaults, free() hands the top of the heap back to the kernel as soon as more than
M_TRIM_THRESHOLD (128 KiB) is free, and blocks above M_MMAP_THRESHOLD are fresh mmaps, so the
next evaluation faults every page back in (``tests/unit/test_heap.py`` counts the faults; the
figures are in ``docs/performance.md``). Raising M_TRIM_THRESHOLD also freezes
M_MMAP_THRESHOLD at 128 KiB, so that one is raised too.

The cost is that the process keeps up to ``RETAINED_BYTES`` of freed memory mapped.
"""

from __future__ import annotations

import ctypes
import functools
import platform

M_TRIM_THRESHOLD = -1  # glibc <malloc.h>
M_MMAP_THRESHOLD = -3
RETAINED_BYTES = 64 * 1024 * 1024
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024  # glibc's own upper limit for the dynamic threshold


@functools.cache
def retain_freed_memory() -> bool:
    """Raise glibc's trim and mmap thresholds once per process; False where not glibc."""
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    # mallopt returns 1 on success, 0 on error.
    trim = mallopt(M_TRIM_THRESHOLD, RETAINED_BYTES)
    mmap = mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
    return bool(trim and mmap)
