"""The per-build buffers kept between builds (:func:`varsph.memory.kept_buffer`) and the
process-wide allocator settings, opt-in through :func:`varsph.memory.manage_process_heap`: the
pinned heap thresholds (:func:`varsph.memory.pin_heap_thresholds`) and the trims of
:func:`varsph.memory.release_free_memory`."""

from __future__ import annotations

import numpy as np

from varsph import memory
from varsph.memory import kept_buffer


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


def _fresh_pin(monkeypatch, env: dict[str, str] | None = None) -> tuple[_FakeC, _FakeC]:
    """A process where nothing is pinned or managed yet, with a recording ``mallopt`` and
    ``malloc_trim`` (returned), and none of glibc's threshold settings in the environment but
    ``env``; the settings are off again after the test."""
    for v in memory._USER_SETTINGS + ("GLIBC_TUNABLES",):
        monkeypatch.delenv(v, raising=False)
    for name, value in (env or {}).items():
        monkeypatch.setenv(name, value)
    mallopt, trim = _FakeC(), _FakeC()
    monkeypatch.setattr(memory, "_mallopt", mallopt)
    monkeypatch.setattr(memory, "_malloc_trim", trim)
    monkeypatch.setattr(memory, "_pinned", None)
    monkeypatch.setattr(memory, "_managed", False)
    return mallopt, trim


def test_allocator_settings_are_off_by_default(monkeypatch):
    """Until manage_process_heap is called, release_free_memory neither pins the thresholds
    nor trims the heap, for small and large systems alike."""
    mallopt, trim = _fresh_pin(monkeypatch)
    memory.release_free_memory(10)
    memory.release_free_memory(memory.TRIM_ABOVE)
    assert mallopt.calls == [] and trim.calls == []


def test_heap_thresholds_are_pinned_once_at_glibc_maxima(monkeypatch):
    """manage_process_heap sets the mmap threshold to 32 MiB and the trim threshold to 64 MiB
    (glibc's dynamic maxima) at once, and never again; release_free_memory then trims from
    TRIM_ABOVE particles, and stops when turned off (the thresholds stay pinned)."""
    mallopt, trim = _fresh_pin(monkeypatch)
    assert memory.manage_process_heap() is True
    assert mallopt.calls == [(memory._M_MMAP_THRESHOLD, 32 << 20),
                             (memory._M_TRIM_THRESHOLD, 64 << 20)]
    memory.release_free_memory(10)
    assert trim.calls == []
    memory.release_free_memory(memory.TRIM_ABOVE)
    assert trim.calls == [(0,)]
    assert memory.manage_process_heap() is True and memory.pin_heap_thresholds() is True
    assert len(mallopt.calls) == 2
    assert memory.manage_process_heap(False) is True  # (pinned for good)
    memory.release_free_memory(memory.TRIM_ABOVE)
    assert len(trim.calls) == 1 and len(mallopt.calls) == 2


def test_heap_thresholds_set_by_the_user_are_left_alone(monkeypatch):
    """Any of glibc's threshold settings in the environment (or no mallopt at all) leaves the
    thresholds as they are, with the settings turned on."""
    settings = [(v, "1048576") for v in memory._USER_SETTINGS]
    settings += [("GLIBC_TUNABLES", f"glibc.malloc.{k}=1048576")
                 for k in ("mmap_threshold", "trim_threshold", "top_pad")]
    for name, value in settings:
        mallopt, _ = _fresh_pin(monkeypatch, {name: value})
        assert memory.manage_process_heap() is False and mallopt.calls == [], name
    # other tunables do not count as threshold settings
    mallopt, _ = _fresh_pin(monkeypatch, {"GLIBC_TUNABLES": "glibc.malloc.arena_max=2"})
    assert memory.manage_process_heap() is True and len(mallopt.calls) == 2
    _fresh_pin(monkeypatch)
    monkeypatch.setattr(memory, "_mallopt", None)
    assert memory.manage_process_heap() is False
