"""Giving the heap's free memory back to the operating system between a large plan's stages.

glibc's allocator keeps what a process frees for its next allocations instead of returning it: on
scale_1000 in paper mode the process held 1.03 GB before the trajectory was sampled, of which
0.48 GB was free heap that ``malloc_trim`` handed back (issue 27, stop 48: the peak resident memory
fell from 1.40 to 1.31 GB). Elsewhere (another C library, another platform) there is nothing to
call and nothing is done.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
from collections.abc import Callable


@functools.lru_cache(maxsize=1)
def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim``, or None where the C library has none."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None)
        trim = libc.malloc_trim
    except (OSError, AttributeError):
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return trim


def give_back() -> bool:
    """Return the free pages of the heap to the operating system; whether any call was made."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True


__all__ = ["give_back"]
