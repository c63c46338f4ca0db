"""Thread count used by compiled loops (numba's thread pool).

Small systems run on one thread: there the cost of waking the pool for every loop exceeds the
work, and on a loaded machine a parallel loop waits for descheduled workers (measurements:
docs/engine.md#one-thread-for-small-systems).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numba as nb

SERIAL_BELOW = 5000
"""Systems with fewer particles than this run their compiled loops on one thread."""


def n_threads() -> int:
    """The number of threads compiled loops use now (``numba.get_num_threads()``)."""
    return int(nb.get_num_threads())


def set_threads(n: int) -> None:
    """Set the number of threads for compiled loops (at most ``numba.config.NUMBA_NUM_THREADS``)."""
    nb.set_num_threads(int(n))


@contextmanager
def threads_for(n_particles: int) -> Iterator[None]:
    """Use one thread inside the block when ``n_particles < SERIAL_BELOW``."""
    if n_particles >= SERIAL_BELOW or nb.get_num_threads() == 1:
        yield
        return
    old = nb.get_num_threads()
    nb.set_num_threads(1)
    try:
        yield
    finally:
        nb.set_num_threads(old)
