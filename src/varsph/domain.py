"""The computational domain: dimension, box and periodic axes, minimum-image displacement."""

from __future__ import annotations

from collections.abc import Sequence

import numba as nb
import numpy as np

from .errors import ConfigError, StateError


class Domain:
    """Dimension, box and boundary type of each axis.

    Parameters
    ----------
    dimension:
        1, 2 or 3.
    box:
        ``None`` (no box: all axes open), a sequence of ``d`` box lengths (lower corner at the
        origin), or a ``(2, d)`` array ``[lower corner, upper corner]``. Length units.
    periodic:
        ``True``/``False`` for all axes, or a sequence of ``d`` booleans. A periodic axis needs a box.
        Open axes ignore the box: particles move freely there.
    """

    def __init__(
        self,
        dimension: int,
        box: Sequence[float] | np.ndarray | None = None,
        periodic: bool | Sequence[bool] = False,
    ) -> None:
        if dimension not in (1, 2, 3) or isinstance(dimension, bool):
            raise ConfigError(f"dimension must be 1, 2 or 3, got {dimension!r}")
        d = int(dimension)
        self.dimension = d
        if isinstance(periodic, (bool, np.bool_, int)) and not isinstance(periodic, np.ndarray):
            per = np.full(d, bool(periodic))
        else:
            per = np.asarray(periodic, dtype=bool).ravel()
            if per.size != d:
                raise ConfigError(f"periodic needs {d} entries (one per axis), got {per.size}")
        self.periodic = per
        if box is None:
            if per.any():
                raise ConfigError("periodic axes need a box (box=None was given)")
            self.lower = np.zeros(d)
            self.upper = np.full(d, np.inf)
        else:
            b = np.asarray(box, dtype=np.float64)
            if b.shape == (d,):
                lower, upper = np.zeros(d), b.copy()
            elif b.shape == (2, d):
                lower, upper = b[0].copy(), b[1].copy()
            else:
                raise ConfigError(f"box must have shape ({d},) or (2, {d}), got {b.shape}")
            if not np.all(np.isfinite(lower)) or np.any(~np.isfinite(upper) & per):
                raise ConfigError(f"box corners must be finite, got {b.tolist()}")
            if np.any(upper <= lower):
                raise ConfigError(f"box lengths must be positive, got {(upper - lower).tolist()}")
            self.lower, self.upper = lower, upper
        self.length = np.where(per, self.upper - self.lower, np.inf)

    @property
    def box(self) -> np.ndarray:
        """``(2, d)`` array of the lower and upper box corners (``inf`` upper for open axes)."""
        return np.stack([self.lower, self.upper])

    @property
    def periodic_int(self) -> np.ndarray:
        """Periodic flags as an int64 array, for compiled code."""
        return self.periodic.astype(np.int64)

    def check_inside(self, positions: np.ndarray) -> None:
        """Raise :class:`StateError` naming the first particle outside a periodic box."""
        for k in np.flatnonzero(self.periodic):
            x = positions[:, k]
            bad = np.flatnonzero((x < self.lower[k]) | (x >= self.upper[k]))
            if bad.size:
                i = int(bad[0])
                raise StateError(
                    f"particle {i} lies outside the periodic box along axis {k}: "
                    f"x={x[i]!r} not in [{self.lower[k]}, {self.upper[k]})"
                )

    def wrap(self, positions: np.ndarray) -> None:
        """Map positions ``(N, d)`` on periodic axes back into ``[lower, upper)`` in place."""
        if self.periodic.any():
            _wrap(positions, self.lower, self.length, self.upper, self.periodic_int)

    def displacement(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Minimum-image displacement ``a - b`` (arrays of shape ``(..., d)``)."""
        dx = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
        L = np.where(self.periodic, self.length, 1.0)
        return np.where(self.periodic, dx - L * np.round(dx / L), dx)

    def to_dict(self) -> dict:
        """Plain description for snapshots and configuration files."""
        return {
            "dimension": self.dimension,
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "periodic": self.periodic.tolist(),
        }

    def __repr__(self) -> str:
        return (f"Domain(dimension={self.dimension}, box={self.box.tolist()}, "
                f"periodic={self.periodic.tolist()})")


@nb.njit(cache=True, parallel=True)
def _wrap(pos, lower, length, upper, periodic):
    for i in nb.prange(pos.shape[0]):
        for k in range(pos.shape[1]):
            if periodic[k]:
                x = (pos[i, k] - lower[k]) % length[k]
                if x >= length[k]:  # the remainder of a tiny negative number can round up to L
                    x = 0.0
                x += lower[k]
                if x >= upper[k]:  # adding the lower corner back can round up to the upper one
                    x = lower[k]
                pos[i, k] = x


@nb.njit(cache=True, inline="always")
def nearest_image(dx: float, length: float, inv_length: float) -> float:
    """The minimum image of a separation ``dx`` along a periodic axis of ``length`` (with
    ``inv_length = 1 / length``), without branches; ``length = inv_length = 0`` on an open axis
    leaves ``dx`` unchanged (the form the pair loops vectorise)."""
    return dx - length * np.floor(dx * inv_length + 0.5)


@nb.njit(cache=True, inline="always")
def min_image(pos: np.ndarray, i: int, j: int, length: np.ndarray, periodic: np.ndarray,
              dx: np.ndarray) -> float:
    """Fill ``dx`` with the minimum-image ``r_i - r_j`` and return its norm (compiled)."""
    r2 = 0.0
    for k in range(pos.shape[1]):
        t = pos[i, k] - pos[j, k]
        # (the division only for the few pairs across a periodic boundary)
        if periodic[k] and abs(t) > 0.5 * length[k]:
            t -= length[k] * np.floor(t / length[k] + 0.5)
        dx[k] = t
        r2 += t * t
    return np.sqrt(r2)
