"""Transverse entropy grids and the particles made from them (SPEC_MILNE §8.1).

A grid holds the reduced thickness ``tau0 s`` [1/fm**2], the entropy per unit rapidity and
transverse area (TRENTo's convention), on square cells of side ``step`` [fm] laid out as
TRENTo does: ``n`` cells per axis centred at ``(i + 1/2) step - n step / 2``, the array indexed
``[iy, ix]`` (rows are ``y``). Each cell above a threshold becomes one particle at its centre
with the entropy per unit rapidity ``nu = gamma tau0 s step**2`` (``gamma = 1`` without
pre-flow).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError


@dataclass
class EntropyGrid:
    """One event's transverse grid.

    Attributes
    ----------
    values:
        ``(ny, nx)`` reduced thickness ``tau0 s`` [1/fm**2], ``>= 0``.
    step:
        Cell side [fm].
    info:
        What the event's source reports: ``b`` [fm], ``npart``, ``mult``, ``e2`` ... (TRENTo's
        header), the generator's settings.
    """

    values: np.ndarray
    step: float
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        v = np.ascontiguousarray(self.values, dtype=np.float64)
        if v.ndim != 2 or min(v.shape) < 1:
            raise ConfigError(f"an entropy grid must be a non-empty 2-D array, got shape {v.shape}")
        bad = ~(np.isfinite(v) & (v >= 0.0))
        if bad.any():
            iy, ix = (int(k[0]) for k in np.nonzero(bad))
            raise ConfigError(f"entropy grid cell [{iy}, {ix}] is {v[iy, ix]!r} (must be finite, >= 0)")
        if not (np.isfinite(self.step) and self.step > 0.0):
            raise ConfigError(f"grid step must be finite and > 0, got {self.step!r}")
        self.values = v
        self.step = float(self.step)

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """``(x, y)``: the cell centres along each axis [fm], ``(nx,)`` and ``(ny,)``."""
        ny, nx = self.values.shape
        d = self.step
        return ((np.arange(nx) + 0.5) * d - nx * d / 2.0,
                (np.arange(ny) + 0.5) * d - ny * d / 2.0)

    def total(self) -> float:
        """``sum tau0 s step**2``: the entropy per unit rapidity ``dS/deta`` of the grid."""
        return float(self.values.sum() * self.step**2)

    def particles(self, threshold: float = 1e-8) -> tuple[np.ndarray, np.ndarray]:
        """``(positions (N, 2) [fm], nu (N,))``: one particle per cell whose value exceeds
        ``threshold`` times the grid's largest, ``nu = tau0 s step**2`` (at rest)."""
        if not (np.isfinite(threshold) and 0.0 <= threshold < 1.0):
            raise ConfigError(f"threshold must be in [0, 1), got {threshold!r}")
        top = float(self.values.max())
        if top <= 0.0:
            raise ConfigError("the entropy grid is empty (every cell is 0)")
        x, y = self.centres()
        iy, ix = np.nonzero(self.values > threshold * top)
        pos = np.ascontiguousarray(np.stack([x[ix], y[iy]], axis=1))
        return pos, self.values[iy, ix] * self.step**2


def eccentricities(positions: np.ndarray, weights: np.ndarray,
                   orders: tuple[int, ...] = (2, 3)) -> dict[int, tuple[float, float]]:
    """Participant-plane eccentricities ``eps_n = |sum w r**n e^{i n phi}| / sum w r**n`` about
    the weighted centre, and their angles ``Phi_n = (arg(sum w r**n e^{i n phi}) + pi) / n``,
    for each ``n`` of ``orders``; ``positions (N, 2)`` [fm], ``weights (N,) >= 0``."""
    pos = np.asarray(positions, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2 or w.shape != (pos.shape[0],) or w.sum() <= 0.0:
        raise ConfigError("eccentricities need positions (N, 2) and weights (N,) with a positive sum")
    c = (w[:, None] * pos).sum(axis=0) / w.sum()
    z = (pos[:, 0] - c[0]) + 1j * (pos[:, 1] - c[1])
    r = np.abs(z)
    out = {}
    for n in orders:
        num = np.sum(w * r**n * np.exp(1j * n * np.angle(z)))
        den = float(np.sum(w * r**n))
        out[n] = (float(abs(num)) / den if den > 0.0 else 0.0,
                  float((np.angle(num) + np.pi) / n))
    return out
