"""The training process's heap on the CPU: freed memory is kept for the next step instead of handed back.

glibc serves every allocation above its mmap threshold (adaptive, at most 32 MiB; at 480 px batch 4 the
backbone's stride-2 maps are 88 MB each) with its own ``mmap`` and unmaps it on ``free``: the next step's
tensor of the same size page-faults again on each 4 KiB page, which the kernel zeroes first, so every
large activation, gradient and workspace of a step is paid for twice (the fault and zeroing, then the write).
:func:`keep_freed_memory` sets ``M_MMAP_MAX = 0`` (every allocation from the heap) and a high
``M_TRIM_THRESHOLD`` (the heap's top is not returned), so each step reuses the pages of the one before. It
changes no value the process computes; the process keeps its peak heap until it exits. Linux with glibc
only; elsewhere it does nothing. This module owns only that setting.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform

M_TRIM_THRESHOLD = -1
M_MMAP_MAX = -4
TRIM_THRESHOLD = 1 << 30  # bytes of free heap top kept before glibc trims it


def keep_freed_memory() -> bool:
    """Keep freed memory in the process's heap (module docstring). True if glibc took the setting."""
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    mallopt = getattr(ctypes.CDLL(name), "mallopt", None)
    if mallopt is None:
        return False
    return bool(mallopt(M_MMAP_MAX, 0)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
