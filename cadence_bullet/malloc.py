"""Keep freed memory in the process (glibc): PyTorch's CPU training frees and allocates the same
large activation buffers every step; glibc hands each one above its mmap threshold back to the
kernel and faults it in again, page by page, on the next step. On the quick depth network that was
a third of the CPU time in the kernel (1.5 M page faults in 15 s) and training ran 1.2-1.4x slower
(``python -m cadence_bullet.bench network`` measures it).
"""

from __future__ import annotations

import ctypes
import ctypes.util

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_RETAINED = False


def retain_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds (1 GiB, 2 GiB - 1) for the rest of the process, so
    freed buffers are reused rather than unmapped. Idempotent; returns False where the C library is
    not glibc (nothing changes there). The peak resident memory stays what it was; memory freed
    after the peak stays with the process until it exits."""
    global _RETAINED
    if _RETAINED:
        return True
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    _RETAINED = bool(mallopt(_M_MMAP_THRESHOLD, 1 << 30)) and bool(mallopt(_M_TRIM_THRESHOLD, (1 << 31) - 1))
    return _RETAINED
