"""The per-build buffers kept between builds (:func:`varsph.memory.kept_buffer`)."""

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
    big = kept_buffer(name, 100, np.uint32, memory._TRIM_ABOVE)
    assert big.base is None and name not in memory._KEPT  # (large systems keep nothing)
    assert len({first, second, third}) == 3
    memory._KEPT.pop(name, None)
