"""Returning freed memory to the operating system.

A step allocates and frees many particle-sized temporaries. glibc serves arrays below its
(dynamic) mmap threshold, up to 32 MB, from the heap and keeps the freed heap pages resident, so
without help the process's resident size at the step's peak includes them: about 150 B per
particle at N = 1e6 (measured with ``varsph bench``). :func:`release_free_memory` hands those
pages back (``malloc_trim``); the formulations call it where the large per-pass buffers are about
to be allocated (the neighbour lists and the force table).
"""

from __future__ import annotations

import ctypes

_TRIM_ABOVE = 1 << 18
"""Release only for systems of at least this many particles: below it the pages kept (about
40 MB at this size) are small next to the interpreter's ~170 MB, and each call (about 2.5 ms at
N = 1e5, proportional to N) and the page faults of reusing the pages would cost ~1 % a step."""


def _find_trim():
    try:
        f = getattr(ctypes.CDLL(None), "malloc_trim", None)  # glibc only
    except (OSError, TypeError):  # pragma: no cover - no handle on this platform (Windows)
        return None
    if f is not None:
        f.argtypes = [ctypes.c_size_t]
        f.restype = ctypes.c_int
    return f


_malloc_trim = _find_trim()


def release_free_memory(n_particles: int) -> None:
    """Return the C heap's free pages to the OS (glibc's ``malloc_trim``; a no-op on other C
    libraries and for systems of fewer than ``_TRIM_ABOVE`` particles). Changes no data."""
    if _malloc_trim is not None and n_particles >= _TRIM_ABOVE:
        _malloc_trim(0)
