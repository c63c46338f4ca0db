"""Returning freed memory to the operating system, and keeping the pages a step reuses.

A step allocates and frees many particle-sized temporaries. glibc serves arrays below its
(dynamic) mmap threshold, up to 32 MB, from the heap and keeps the freed heap pages resident, so
without help the process's resident size at the step's peak includes them (measurements:
docs/engine.md#heap-trims). :func:`release_free_memory` hands those pages back
(``malloc_trim``); the Newtonian formulation calls it where the large per-pass buffers are
about to be allocated (before the H solve's neighbour lists and before the force table).

glibc's thresholds move with what the process frees (an mmap threshold raised to the largest
mapping freed, up to 32 MB, a trim threshold twice that), so other code's allocations between
two evaluations can leave them where the heap's top is returned after each evaluation and
faulted in again by the next (measurements: docs/engine.md#pinned-heap-thresholds).
:func:`pin_heap_thresholds` therefore pins them at glibc's own maxima, unless the user has set
them (``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_``, ``MALLOC_TOP_PAD_`` or their
``GLIBC_TUNABLES``).

Both act on the whole process, so in the Python API they are opt-in: until
:func:`manage_process_heap` is called, :func:`release_free_memory` does nothing and no
threshold is touched. The ``varsph`` command and the benchmarks (``varsph bench``,
:mod:`varsph.bench`, ``benchmarks/pysph_compare.py``) turn them on, as their process is
varsph's own. A script whose process runs varsph alone can do the same, once before the
first step: ``varsph.engine.memory.manage_process_heap()`` (the trims act from :data:`TRIM_ABOVE`
particles on). The buffers of :func:`kept_buffer` are
varsph's own memory and need no opt-in.
"""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Callable, Mapping

import numpy as np

TRIM_ABOVE = 1 << 18
"""Release only for systems of at least this many particles: below it the pages kept are small
next to the interpreter's own memory, and the calls (their time proportional to N) and the page
faults of reusing the pages would cost more than they save (measurements:
docs/engine.md#heap-trims). Also the size from which nothing is kept by :func:`kept_buffer`."""


def _c_function(name: str, argtypes: list):
    """The C library's function ``name`` with ``argtypes`` and an ``int`` result, or ``None``
    where the process's C library has none."""
    try:
        f = getattr(ctypes.CDLL(None), name, None)
    except (OSError, TypeError):  # pragma: no cover - no handle on this platform (Windows)
        return None
    if f is not None:
        f.argtypes = argtypes
        f.restype = ctypes.c_int
    return f


_malloc_trim = _c_function("malloc_trim", [ctypes.c_size_t])  # glibc only
_mallopt = (_c_function("mallopt", [ctypes.c_int, ctypes.c_int])
            if _malloc_trim is not None else None)  # (glibc only: musl's does nothing)

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
"""``mallopt`` parameters (glibc's ``malloc.h``)."""

MMAP_THRESHOLD = 32 << 20
"""Pinned mmap threshold [bytes]: glibc's largest dynamic one on 64-bit systems
(``DEFAULT_MMAP_THRESHOLD_MAX``). Arrays of this size or more get their own mapping,
returned when freed (at N = 1e6: the neighbour lists' buffer and the force table)."""

TRIM_THRESHOLD = 2 * MMAP_THRESHOLD
"""Pinned trim threshold [bytes]: free memory at the heap's top beyond this is returned
when an array is freed (glibc's dynamic rule: twice the mmap threshold). ``malloc_trim``
(:func:`release_free_memory`) still returns all of it for large systems."""

_SETTINGS = ("mmap_threshold", "trim_threshold", "top_pad")
"""glibc's malloc settings that, set by the user, leave the thresholds to them: tunables
``glibc.malloc.<name>`` (``GLIBC_TUNABLES``), environment variables ``MALLOC_<NAME>_``."""
_USER_SETTINGS = tuple(f"MALLOC_{k.upper()}_" for k in _SETTINGS)


class ProcessHeap:
    """The C allocator's process-wide settings that varsph may change: the pinned thresholds
    and the trims (the module's :func:`pin_heap_thresholds`, :func:`manage_process_heap` and
    :func:`release_free_memory` act on :data:`PROCESS_HEAP`, this process's own).

    ``mallopt`` and ``malloc_trim`` are the C library's functions of those names (``None``: it
    has none: not glibc); ``environ`` is where the user's threshold settings are looked up
    (``None``: :data:`os.environ` at the time of the pinning). Another instance, with a
    recording stand-in for the C functions or another environment, runs the same logic without
    touching the process's allocator (for tests, or a C library loaded otherwise).
    """

    def __init__(self, mallopt: Callable[[int, int], int] | None,
                 malloc_trim: Callable[[int], int] | None,
                 environ: Mapping[str, str] | None = None) -> None:
        self.mallopt = mallopt
        self.malloc_trim = malloc_trim
        self.environ = environ
        self.pinned: bool | None = None
        """Outcome of :meth:`pin_thresholds` (``None``: not tried yet)."""
        self.managed = False
        """Whether :meth:`manage` has turned the process-wide settings on."""

    def pin_thresholds(self) -> bool:
        """:func:`pin_heap_thresholds` of this heap."""
        if self.pinned is None:
            env = os.environ if self.environ is None else self.environ
            tunables = env.get("GLIBC_TUNABLES", "")
            user = (any(v in env for v in _USER_SETTINGS)
                    or any(f"glibc.malloc.{k}" in tunables for k in _SETTINGS))
            self.pinned = (self.mallopt is not None and not user
                           and bool(self.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD))
                           and bool(self.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)))
        return self.pinned

    def manage(self, enabled: bool = True) -> bool:
        """:func:`manage_process_heap` of this heap."""
        self.managed = bool(enabled)
        return self.pin_thresholds() if self.managed else bool(self.pinned)

    def release_free_memory(self, n_particles: int) -> None:
        """:func:`release_free_memory` of this heap."""
        if self.managed and self.malloc_trim is not None and n_particles >= TRIM_ABOVE:
            self.malloc_trim(0)


PROCESS_HEAP = ProcessHeap(_mallopt, _malloc_trim)
"""This process's C heap (glibc's ``mallopt`` and ``malloc_trim``, where it has them)."""


def pin_heap_thresholds() -> bool:
    """Fix glibc's mmap and trim thresholds at :data:`MMAP_THRESHOLD` and
    :data:`TRIM_THRESHOLD`, the values its dynamic rule reaches once a 32 MB array is freed, so
    that the heap pages an evaluation frees stay resident for the next, whatever other code
    allocates in between. Process-wide, done once (by :func:`manage_process_heap`; nothing
    else in varsph calls it); left alone where the user has set the
    thresholds (the environment variables ``MALLOC_MMAP_THRESHOLD_``,
    ``MALLOC_TRIM_THRESHOLD_``, ``MALLOC_TOP_PAD_``, or ``GLIBC_TUNABLES`` naming
    ``glibc.malloc``'s ``mmap_threshold``, ``trim_threshold`` or ``top_pad``) and on other C
    libraries. Returns whether the thresholds are pinned."""
    return PROCESS_HEAP.pin_thresholds()


def manage_process_heap(enabled: bool = True) -> bool:
    """Let varsph change the C allocator's process-wide behaviour (``enabled``), or stop it.

    Enabled: the heap's thresholds are pinned now (:func:`pin_heap_thresholds`: once per
    process, and not where the user has set them), and :func:`release_free_memory` returns the
    heap's free pages to the OS (``malloc_trim``) before an evaluation's large buffers. Off (the
    default of the Python API, as both act on the whole process, the caller's own allocations
    included): :func:`release_free_memory` does nothing. Turning it off again stops the trims;
    thresholds already pinned stay so (glibc has no way back to its dynamic rule). The
    ``varsph`` command and the benchmarks turn it on. Returns whether the thresholds are pinned.
    """
    return PROCESS_HEAP.manage(enabled)


def release_free_memory(n_particles: int) -> None:
    """Return the C heap's free pages to the OS (glibc's ``malloc_trim``), where
    :func:`manage_process_heap` has turned that on; a no-op otherwise, on other C libraries and
    for systems of fewer than :data:`TRIM_ABOVE` particles. Changes no data."""
    PROCESS_HEAP.release_free_memory(n_particles)


_KEPT: dict[str, np.ndarray] = {}
"""The buffers of :func:`kept_buffer`, by name (each owns its memory)."""

_KEPT_ROOM = 1.1
"""A new kept buffer's size over the one asked for (the next builds' sizes vary a little)."""


def kept_buffer(name: str, size: int, dtype: np.dtype | type, n_particles: int) -> np.ndarray:
    """A 1-D array of ``size`` entries of ``dtype``, contents undefined, for the per-build
    buffer ``name``: for systems of fewer than :data:`TRIM_ABOVE` particles a view of the buffer
    kept from the last call, when it is large enough and no array refers to it any more (no
    view of it is alive), else of a new buffer (``_KEPT_ROOM`` times larger), which is then
    the one kept; for larger systems a new array, and nothing is kept (the peak memory there
    is the lists after their compaction, which shrinks them in place: an owned array, whose
    ``base`` is None). A result, and every view of it, stays valid while held: the buffer it
    views is then not reused."""
    dtype = np.dtype(dtype)
    if n_particles >= TRIM_ABOVE:
        _KEPT.pop(name, None)
        return np.empty(size, dtype=dtype)
    buf = _KEPT.pop(name, None)  # (held here alone while it is checked: one reference)
    # (the references: `buf` and getrefcount's argument; every view of it holds one more)
    if buf is None or buf.dtype != dtype or buf.size < size or sys.getrefcount(buf) > 2:
        buf = np.empty(int(_KEPT_ROOM * size) + 1, dtype=dtype)
    _KEPT[name] = buf
    return buf[:size]
