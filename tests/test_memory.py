"""The per-build buffers kept between builds (:func:`varsph.engine.memory.kept_buffer`) and the
process-wide allocator settings, opt-in through :func:`varsph.engine.memory.manage_process_heap`: the
pinned heap thresholds (:func:`varsph.engine.memory.pin_heap_thresholds`) and the trims of
:func:`varsph.engine.memory.release_free_memory`."""

from __future__ import annotations

import numpy as np

from varsph.engine import memory
from varsph.engine.memory import kept_buffer


def _address(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


def test_a_kept_buffer_is_reused_only_when_nothing_refers_to_it():
    """While a view of the kept buffer is alive, the next call gets other memory (the view's
    contents stay as written); once no view is left, the next call of the same or a smaller
    size gets the kept memory back; a larger size, another dtype or a large system gets a
    new array."""
    name = "test-reuse"
    a = kept_buffer(name, 100, np.uint32, 10)
    a[:] = 7
    first = _address(a)
    b = kept_buffer(name, 100, np.uint32, 10)  # (a is alive: not its memory)
    assert not np.shares_memory(a, b)
    b[:] = 9
    assert (a == 7).all()
    second = _address(b)
    sub = b[10:20]  # (a view of a view keeps the buffer in use too)
    del b
    c = kept_buffer(name, 50, np.uint32, 10)
    assert not np.shares_memory(c, sub)
    third = _address(c)
    del c, sub
    d = kept_buffer(name, 55, np.uint32, 10)  # (nothing refers to the kept one now: 55 fit)
    assert _address(d) == third and d.shape == (55,) and d.dtype == np.uint32
    del d
    assert _address(kept_buffer(name, 1000, np.uint32, 10)) != third  # (larger: new)
    e = kept_buffer(name, 10, np.float64, 10)
    assert e.dtype == np.float64 and e.shape == (10,)
    del a
    big = kept_buffer(name, 100, np.uint32, memory.TRIM_ABOVE)
    assert big.base is None and name not in memory._KEPT  # (large systems keep nothing)
    assert len({first, second, third}) == 3
    memory._KEPT.pop(name, None)


class _FakeC:
    """Records the calls of a C function (``mallopt(param, value)``, ``malloc_trim(pad)``);
    returns 1 (success) like glibc."""

    def __init__(self) -> None:
        self.calls: list[tuple[int, ...]] = []

    def __call__(self, *args: int) -> int:
        self.calls.append(args)
        return 1


def _fresh_pin(env: dict[str, str] | None = None) -> tuple[memory.ProcessHeap, _FakeC, _FakeC]:
    """A heap where nothing is pinned or managed yet (a :class:`memory.ProcessHeap`, not the
    process's own), with a recording ``mallopt`` and ``malloc_trim`` (returned), and none of
    glibc's threshold settings in its environment but ``env``."""
    mallopt, trim = _FakeC(), _FakeC()
    return memory.ProcessHeap(mallopt, trim, environ=dict(env or {})), mallopt, trim


def test_allocator_settings_are_off_by_default():
    """Until manage_process_heap is called, release_free_memory neither pins the thresholds
    nor trims the heap, for small and large systems alike."""
    heap, mallopt, trim = _fresh_pin()
    heap.release_free_memory(10)
    heap.release_free_memory(memory.TRIM_ABOVE)
    assert mallopt.calls == [] and trim.calls == []
    assert heap.pinned is None and heap.managed is False


def test_heap_thresholds_are_pinned_once_at_glibc_maxima():
    """manage_process_heap sets the mmap threshold to 32 MiB and the trim threshold to 64 MiB
    (glibc's dynamic maxima) at once, and never again; release_free_memory then trims from
    TRIM_ABOVE particles, and stops when turned off (the thresholds stay pinned)."""
    heap, mallopt, trim = _fresh_pin()
    assert heap.manage() is True
    assert mallopt.calls == [(memory._M_MMAP_THRESHOLD, 32 << 20),
                             (memory._M_TRIM_THRESHOLD, 64 << 20)]
    heap.release_free_memory(10)
    assert trim.calls == []
    heap.release_free_memory(memory.TRIM_ABOVE)
    assert trim.calls == [(0,)]
    assert heap.manage() is True and heap.pin_thresholds() is True
    assert len(mallopt.calls) == 2
    assert heap.manage(False) is True  # (pinned for good)
    heap.release_free_memory(memory.TRIM_ABOVE)
    assert len(trim.calls) == 1 and len(mallopt.calls) == 2


def test_heap_thresholds_set_by_the_user_are_left_alone():
    """Any of glibc's threshold settings in the environment (or no mallopt at all) leaves the
    thresholds as they are, with the settings turned on."""
    settings = [(v, "1048576") for v in memory._USER_SETTINGS]
    settings += [("GLIBC_TUNABLES", f"glibc.malloc.{k}=1048576")
                 for k in ("mmap_threshold", "trim_threshold", "top_pad")]
    for name, value in settings:
        heap, mallopt, _ = _fresh_pin({name: value})
        assert heap.manage() is False and mallopt.calls == [], name
    # other tunables do not count as threshold settings
    heap, mallopt, _ = _fresh_pin({"GLIBC_TUNABLES": "glibc.malloc.arena_max=2"})
    assert heap.manage() is True and len(mallopt.calls) == 2
    assert memory.ProcessHeap(None, _FakeC(), environ={}).manage() is False


def test_the_process_heap_reads_the_process_environment(monkeypatch):
    """A heap without an ``environ`` of its own (the process's, :data:`memory.PROCESS_HEAP`)
    looks the user's settings up in ``os.environ`` when it pins."""
    mallopt = _FakeC()
    heap = memory.ProcessHeap(mallopt, _FakeC())
    monkeypatch.setenv("MALLOC_TOP_PAD_", "0")
    assert heap.manage() is False and mallopt.calls == []
    assert memory.PROCESS_HEAP.environ is None
