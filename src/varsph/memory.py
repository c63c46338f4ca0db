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
import sys

import numpy as np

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


_KEPT: dict[str, np.ndarray] = {}
"""The buffers of :func:`kept_buffer`, by name (each owns its memory)."""

_KEPT_ROOM = 1.1
"""A new kept buffer's size over the one asked for (the next builds' sizes vary a little)."""


def kept_buffer(name: str, size: int, dtype: np.dtype | type, n_particles: int) -> np.ndarray:
    """A 1-D array of ``size`` entries of ``dtype``, contents undefined, for the per-build
    buffer ``name``: for systems of fewer than ``_TRIM_ABOVE`` particles a view of the buffer
    kept from the last call, when it is large enough and no array refers to it any more (no
    view of it is alive), else of a new buffer (``_KEPT_ROOM`` times larger), which is then
    the one kept; for larger systems a new array, and nothing is kept (the peak memory there
    is the lists after their compaction, which shrinks them in place: an owned array, whose
    ``base`` is None). A result, and every view of it, stays valid while held: the buffer it
    views is then not reused."""
    dtype = np.dtype(dtype)
    if n_particles >= _TRIM_ABOVE:
        _KEPT.pop(name, None)
        return np.empty(size, dtype=dtype)
    buf = _KEPT.pop(name, None)  # (held here alone while it is checked: one reference)
    # (the references: `buf` and getrefcount's argument; every view of it holds one more)
    if buf is None or buf.dtype != dtype or buf.size < size or sys.getrefcount(buf) > 2:
        buf = np.empty(int(_KEPT_ROOM * size) + 1, dtype=dtype)
    _KEPT[name] = buf
    return buf[:size]
