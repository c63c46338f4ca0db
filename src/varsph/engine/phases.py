"""Wall time per phase of an evaluation, for the benchmarks (``varsph bench``'s breakdown).

The engine marks its phases: functions with :func:`timed`, blocks with :func:`phase`. Nothing
is measured unless a caller opens :func:`recording`; then each marked phase adds its wall
time [s] to the caller's dictionary under its name. A phase inside another phase's function
counts in both: mark disjoint pieces.
"""

from __future__ import annotations

import contextlib
import functools
import time
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_OPEN: list[dict[str, float]] = []
"""The dictionaries of the recordings open now (innermost last)."""


@contextlib.contextmanager
def recording(acc: dict[str, float]) -> Iterator[dict[str, float]]:
    """Add the wall time [s] of each marked phase run inside the block to ``acc[phase]``."""
    _OPEN.append(acc)
    try:
        yield acc
    finally:
        _OPEN.remove(acc)


def _add(name: str, seconds: float) -> None:
    for acc in _OPEN:
        acc[name] = acc.get(name, 0.0) + seconds


@contextlib.contextmanager
def phase(name: str) -> Iterator[None]:
    """Mark the block as (part of) phase ``name``."""
    if not _OPEN:
        yield
        return
    t = time.perf_counter()
    try:
        yield
    finally:
        _add(name, time.perf_counter() - t)


def timed(name: str) -> Callable[[F], F]:
    """Mark every call of the decorated function as (part of) phase ``name``."""
    def decorate(f: F) -> F:
        @functools.wraps(f)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            if not _OPEN:
                return f(*args, **kwargs)
            t = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                _add(name, time.perf_counter() - t)
        return wrapper  # type: ignore[return-value]
    return decorate
