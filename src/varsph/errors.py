"""Exceptions raised by varsph.

Every message names the offending parameter or particle index and its value, so that a user can
act on it without reading a traceback. The command-line interface prints these messages and exits
with a non-zero status.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class VarsphError(Exception):
    """Base class of all errors raised on purpose by varsph."""


class ConfigError(VarsphError, ValueError):
    """An invalid configuration: unknown name, wrong type, or out-of-range parameter."""


class StateError(VarsphError, ValueError):
    """An invalid particle state: non-finite, non-positive or out-of-domain values."""


class ConvergenceError(VarsphError, RuntimeError):
    """An iterative solve (smoothing length, primitive recovery) did not converge."""


class ConservationError(VarsphError, RuntimeError):
    """The run-time conservation monitor found a drift above its threshold."""


class RunInterrupted(VarsphError):
    """A run stopped on request: SIGTERM or SIGINT arrived, the run finished the step it was
    taking, wrote a restart point and stopped (``Simulation.run(..., handle_signals=True)``).

    ``signum`` is the signal's number, ``checkpoint`` the restart point written (a path), or
    ``None`` when the run had no output folder. ``varsph run`` exits with ``128 + signum``.
    """

    def __init__(self, message: str, signum: int, checkpoint: str | None = None) -> None:
        super().__init__(message)
        self.signum = int(signum)
        self.checkpoint = checkpoint

    def __reduce__(self) -> tuple[type, tuple[str, int, str | None]]:
        # (picklable, e.g. from a worker process, although the constructor takes three arguments)
        return type(self), (str(self), self.signum, self.checkpoint)


def unknown_name(kind: str, name: str, known: Iterable[str]) -> ConfigError:
    """Build a :class:`ConfigError` for an unknown ``name`` with a did-you-mean suggestion."""
    known = sorted(known)
    close = difflib.get_close_matches(str(name), known, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    return ConfigError(f"unknown {kind} {name!r}; known: {', '.join(known)}.{hint}")
