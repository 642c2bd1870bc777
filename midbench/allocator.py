"""glibc's allocator told to keep what a process frees (:func:`keep_freed_memory`), applied when
``midbench`` is imported; ``MIDBENCH_KEEP_FREED_MEMORY=0`` leaves the allocator as it was.

Why: a PPO update allocates and frees buffers of megabytes many times a second (the convolutions'
unfolded inputs and gradients of a 256-observation minibatch). By default glibc hands large
blocks back to the kernel on free (memory above ``M_TRIM_THRESHOLD`` at the top of the heap, and
every block it served with its own mmap), so the next update page-faults them in and the kernel
zeroes them again: on a 2-core AVX2 machine a third of a scratch run's time was spent in the kernel.
Keeping freed memory for reuse changes no number a run computes; a process's resident memory
then stays at its peak instead of shrinking between updates. Measured by
``midbench bench-train --task MidNav --agents scratch --frames 4096 --repeats 1`` (one run each way,
AVX2 AMD EPYC): fp32 73 -> 130 frames/s, bf16 109 -> 145 frames/s.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt's parameters (malloc.h)
MMAP_THRESHOLD = 1 << 30  # blocks below 1 GiB come from the heap, which keeps them when freed
TRIM_THRESHOLD = 2**31 - 1  # the largest value mallopt takes: the heap's top is never given back
ENVIRONMENT_SWITCH = "MIDBENCH_KEEP_FREED_MEMORY"


def keep_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds for this process; False where there is no glibc
    (musl, macOS, Windows) or where ``MIDBENCH_KEEP_FREED_MEMORY=0`` says not to."""
    if os.environ.get(ENVIRONMENT_SWITCH, "1") == "0":
        return False
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
        if not hasattr(libc, "gnu_get_libc_version"):  # another C library's mallopt takes other parameters
            return False
    except (OSError, AttributeError, TypeError):
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
