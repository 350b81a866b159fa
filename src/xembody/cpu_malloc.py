"""glibc's malloc told to keep the memory PyTorch frees on the CPU, for the next step to reuse.

PyTorch's CPU allocator caches nothing: every activation and gradient buffer of a training step
is a fresh ``malloc`` and a ``free``. glibc serves each request above its mmap threshold (128 KiB
at start, adapting up to 32 MiB) with a new ``mmap`` and returns it with ``munmap``, so the
kernel faults in and zeroes the same hundreds of MiB of pages every step: on this project's
2-core machine about a tenth of a ``cpu-small`` training step's CPU time went to the kernel.
With mmap off and a high trim threshold the freed blocks stay in the heap and the next step
reuses them (the effect of the jemalloc/tcmalloc preload that PyTorch's CPU performance guide
recommends, with no extra library). The process's resident memory then stays at its peak
instead of shrinking between steps.

It is a process-wide setting, made once; it changes no result, only where memory comes from.
Only glibc has ``mallopt``: elsewhere (macOS, musl) :func:`keep_freed_memory` does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging

log = logging.getLogger(__name__)

# mallopt parameters, from glibc's malloc.h
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
# the largest value mallopt takes (an int): freed memory at the heap's top beyond 2 GiB is trimmed
_TRIM_THRESHOLD = 2**31 - 1

_applied = False


def keep_freed_memory() -> bool:
    """Switch glibc's malloc to serving every block from the heap (``M_MMAP_MAX`` 0) and to
    keeping freed memory up to 2 GiB (``M_TRIM_THRESHOLD``). Returns True once it is in force
    (also on later calls), False where the C library is not glibc or refuses."""
    global _applied
    if _applied:
        return True
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    if not hasattr(libc, "gnu_get_libc_version"):  # mallopt's parameters below are glibc's
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    # mallopt returns 1 on success
    _applied = mallopt(_M_MMAP_MAX, 0) == 1 and mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD) == 1
    if not _applied:
        log.warning("glibc mallopt refused M_MMAP_MAX / M_TRIM_THRESHOLD; malloc keeps its defaults")
    return _applied
