"""The particle state: a plain container of numpy arrays (structure of arrays)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .domain import Domain
from .errors import StateError


@dataclass
class State:
    """Particle data. Vectors have shape ``(N, d)``, scalars ``(N,)``.

    ``thermal`` is the evolved thermal variable of the formulation: the entropy function ``A`` or
    the specific internal energy ``u`` (see :attr:`varsph.reference.Reference.thermal`).
    """

    positions: np.ndarray
    velocities: np.ndarray
    masses: np.ndarray
    thermal: np.ndarray
    smoothing_length: np.ndarray
    ids: np.ndarray
    time: float = 0.0
    step: int = 0
    alpha: np.ndarray | None = None
    """Per-particle viscosity parameter (``None`` without dissipation)."""

    @property
    def n(self) -> int:
        return int(self.masses.size)

    def copy(self) -> State:
        """A deep copy."""
        return replace(
            self,
            positions=self.positions.copy(),
            velocities=self.velocities.copy(),
            masses=self.masses.copy(),
            thermal=self.thermal.copy(),
            smoothing_length=self.smoothing_length.copy(),
            ids=self.ids.copy(),
            alpha=None if self.alpha is None else self.alpha.copy(),
        )

    def shallow_copy(self) -> State:
        """A copy that shares the arrays: a rollback point for code that replaces the state's
        arrays instead of writing into them (as the Newtonian integrators do)."""
        return replace(self)

    def particle_arrays(self) -> list[np.ndarray | None]:
        """The per-particle arrays (first axis: the particle), ``ids`` included, as a
        reordering of the particles permutes them (``alpha`` may be ``None``)."""
        return [self.positions, self.velocities, self.masses, self.thermal,
                self.smoothing_length, self.ids, self.alpha]

    def validate(self, domain: Domain, thermal_name: str = "thermal variable") -> None:
        """Raise :class:`StateError` naming the first bad particle and value."""
        validate_arrays(domain, self.positions, self.velocities, self.masses, self.thermal,
                        thermal_name)


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def validate_arrays(domain: Domain, positions: np.ndarray, velocities: np.ndarray,
                    masses: np.ndarray, thermal: np.ndarray, thermal_name: str) -> None:
    """Check shapes, finiteness, positivity and periodic containment; raise :class:`StateError`."""
    d = domain.dimension
    n = masses.shape[0] if masses.ndim == 1 else -1
    if masses.ndim != 1 or n < 1:
        raise StateError(f"masses must be a non-empty 1-D array, got shape {masses.shape}")
    for name, arr in (("positions", positions), ("velocities", velocities)):
        if arr.shape != (n, d):
            raise StateError(f"{name} must have shape ({n}, {d}), got {arr.shape}")
        bad = ~np.isfinite(arr).all(axis=1)
        if bad.any():
            i = _first(bad)
            raise StateError(f"particle {i}: {name} not finite: {arr[i].tolist()}")
    if thermal.shape != (n,):
        raise StateError(f"{thermal_name} must have shape ({n},), got {thermal.shape}")
    for name, arr in (("mass", masses), (thermal_name, thermal)):
        bad = ~np.isfinite(arr) | (arr <= 0.0)
        if bad.any():
            i = _first(bad)
            raise StateError(f"particle {i}: {name} must be finite and positive, got {arr[i]!r}")
    domain.check_inside(positions)
