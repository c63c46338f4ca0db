"""The particle state of every regime: a plain container of numpy arrays (structure of arrays).

The state is what the integrator advances; everything else (densities, pressures, the
relativistic primitives) is evaluated from it. Its fields are named by their role in the
Hamiltonian, the same in every regime (SPEC §4-§6):

=====================  ==========================  ==============================================
field                  Newtonian (SPEC §4-5)       special-relativistic (SPEC §6)
=====================  ==========================  ==============================================
``positions``          ``r`` [length]              ``r`` [length]
``momenta``            ``v`` (``p / m``)           ``S`` (``p / nu``) [energy per base]
``amounts``            ``m`` [mass]                ``nu`` [base quantity]
``thermal``            ``A`` or ``u``              ``K``, ``None``, ``e_tilde`` or ``e``
``smoothing_length``   ``H`` [length]              ``H`` [length]
=====================  ==========================  ==============================================

``momenta`` is the canonical momentum per unit of the particle's amount, ``p_a / amount_a``: for
the Newtonian Lagrangian ``sum m (v**2 / 2 - u)`` that is the velocity itself.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .engine.geometry import Domain
from .errors import StateError

THERMAL_RULES = ("positive", "non-negative", "finite", "absent")
"""What :meth:`State.validate` asks of ``thermal``: ``> 0`` (Newtonian ``A`` or ``u``),
``>= 0`` (SR entropy constants ``K``), finite (SR energies per base), or ``None`` (the ideal
conformal gas, whose amounts are the entropy)."""


@dataclass
class State:
    """Particle data. Vectors have shape ``(N, d)``, scalars ``(N,)`` (see the module's table).

    ``ids`` are the particles' identifiers (``None``: ``0 .. N-1`` when a simulation takes the
    state). ``alpha`` is the per-particle viscosity parameter (``None`` without dissipation),
    ``entropy`` the entropy constants ``K`` the SR dual-energy scheme carries beside the energy
    (``None`` otherwise). ``time`` and ``step`` say where the run is; ``work`` is the work
    integral of an explicitly time-dependent Lagrangian (0 otherwise).
    """

    positions: np.ndarray
    momenta: np.ndarray
    amounts: np.ndarray
    thermal: np.ndarray | None
    smoothing_length: np.ndarray
    ids: np.ndarray | None = None
    time: float = 0.0
    step: int = 0
    alpha: np.ndarray | None = None
    """Per-particle viscosity parameter (``None`` without dissipation)."""
    entropy: np.ndarray | None = None
    """SR dual-energy entropy constants ``K`` (``None`` otherwise)."""
    held_velocity: np.ndarray | None = None
    """``(N, d)``: the velocity of each held (boundary) particle, NaN rows for the fluid's
    particles; ``None`` when no particle is held. A held particle moves at this velocity and
    keeps its momenta, thermal variable, ``alpha`` and ``entropy``: no rate acts on it (the
    integrators, :func:`hold`), so a zone of them holds a far-field state (the open ends of a
    tube, :class:`varsph.boundaries.OpenBoundary`). It still acts on its neighbours."""
    boundary_momentum: np.ndarray | None = None
    """``(d,)``: the momentum the held particles have absorbed (the integral of the rates of
    momentum they were not advanced by, times their amounts), so that the total momentum plus
    it is conserved; ``None`` until some is. Units of ``amount * momenta``."""
    boundary_energy: float = 0.0
    """The energy the held particles have absorbed likewise (the integral of
    ``amount (de/dmomenta . dmomenta/dt + de/dthermal dthermal/dt)`` over them)."""
    work: float = 0.0
    """The work integral ``W = -int dH/dt dt`` of a Lagrangian that depends on the time
    explicitly (Milne coordinates, SPEC_MILNE §2.3: the longitudinal ``p dV`` work), so that
    ``H + W`` is conserved; 0 in the Newtonian and SR regimes."""

    @property
    def n(self) -> int:
        """The number of particles."""
        return int(np.shape(self.amounts)[0])

    def copy(self) -> State:
        """A deep copy."""
        return replace(self, **{name: None if arr is None else np.array(arr, copy=True)
                                for name, arr in self._arrays().items()})

    def shallow_copy(self) -> State:
        """A copy that shares the arrays: a rollback point for code that replaces the state's
        arrays instead of writing into them (as the integrators do)."""
        return replace(self)

    def _arrays(self) -> dict[str, np.ndarray | None]:
        return {"positions": self.positions, "momenta": self.momenta, "amounts": self.amounts,
                "thermal": self.thermal, "smoothing_length": self.smoothing_length,
                "ids": self.ids, "alpha": self.alpha, "entropy": self.entropy,
                "held_velocity": self.held_velocity}

    def held(self) -> np.ndarray | None:
        """``(N,)`` bool: the held particles (:attr:`held_velocity`), or ``None`` when there
        are none."""
        hv = self.held_velocity
        if hv is None:
            return None
        mask = np.isfinite(hv[:, 0])
        return mask if mask.any() else None

    def particle_arrays(self) -> list[np.ndarray | None]:
        """The per-particle arrays (first axis: the particle), ``ids`` included, as a
        reordering of the particles permutes them (some may be ``None``)."""
        return list(self._arrays().values())

    def validate(self, domain: Domain, thermal_name: str = "thermal variable",
                 thermal_rule: str = "positive", momentum_name: str = "momenta",
                 amount_name: str = "amount") -> None:
        """Raise :class:`StateError` naming the first bad particle and value.

        Shapes; finite positions, momenta; finite, positive amounts and smoothing lengths;
        ``thermal`` as ``thermal_rule`` says (:data:`THERMAL_RULES`); positions inside the
        periodic box. ``thermal_name``, ``momentum_name`` and ``amount_name`` name the fields in
        messages (e.g. ``"entropy"``, ``"velocities"``,
        ``"mass"``).
        """
        if thermal_rule not in THERMAL_RULES:
            raise ValueError(f"thermal_rule must be one of {THERMAL_RULES}, got {thermal_rule!r}")
        d = domain.dimension
        amounts = np.asarray(self.amounts)
        n = amounts.shape[0] if amounts.ndim == 1 else -1
        if amounts.ndim != 1 or n < 1:
            raise StateError(f"{amount_name} must be a non-empty 1-D array, got shape "
                             f"{amounts.shape}")
        for name, arr in (("positions", self.positions), (momentum_name, self.momenta)):
            arr = np.asarray(arr)
            if arr.shape != (n, d):
                raise StateError(f"{name} must have shape ({n}, {d}), got {arr.shape}")
            if not np.isfinite(arr).all():
                i = _first(~np.isfinite(arr).all(axis=1))
                raise StateError(f"particle {i}: {name} not finite: {arr[i].tolist()}")
        scalars = [(amount_name, amounts), ("smoothing length", self.smoothing_length)]
        if thermal_rule == "absent":
            if self.thermal is not None:
                raise StateError(f"this formulation carries no {thermal_name}; thermal must be None")
        elif self.thermal is None:
            raise StateError(f"{thermal_name} is missing (thermal is None)")
        for name, arr in (("alpha", self.alpha), ("entropy", self.entropy), ("ids", self.ids),
                          (thermal_name, self.thermal)):
            if arr is not None and np.shape(arr) != (n,):
                raise StateError(f"{name} must have shape ({n},), got {np.shape(arr)}")
        if self.held_velocity is not None:
            hv = np.asarray(self.held_velocity)
            if hv.shape != (n, d):
                raise StateError(f"held_velocity must have shape ({n}, {d}), got {hv.shape}")
            fin = np.isfinite(hv)
            bad = fin.any(axis=1) & ~fin.all(axis=1)
            if bad.any():
                raise StateError(f"particle {_first(bad)}: held_velocity must be finite (held) "
                                 f"or NaN (fluid) in every component, got {hv[_first(bad)].tolist()}")
        if np.shape(self.smoothing_length) != (n,):
            raise StateError(f"smoothing_length must have shape ({n},), got "
                             f"{np.shape(self.smoothing_length)}")
        if thermal_rule == "positive":
            scalars.append((thermal_name, self.thermal))
        for name, arr in scalars:
            arr = np.asarray(arr)
            bad = ~np.isfinite(arr) | (arr <= 0.0)
            if bad.any():
                i = _first(bad)
                raise StateError(f"particle {i}: {name} must be finite and positive, got {arr[i]!r}")
        if thermal_rule in ("non-negative", "finite"):
            arr = np.asarray(self.thermal)
            bad = ~np.isfinite(arr) | ((arr < 0.0) if thermal_rule == "non-negative" else False)
            if bad.any():
                i = _first(bad)
                need = "finite and >= 0" if thermal_rule == "non-negative" else "finite"
                raise StateError(f"particle {i}: {thermal_name} must be {need}, got {arr[i]!r}")
        domain.check_inside(np.asarray(self.positions))


def hold(rate: np.ndarray | None, held: np.ndarray | None) -> np.ndarray | None:
    """``rate`` (``(N,)`` or ``(N, d)``) with the rows of the ``held`` particles zero (a copy;
    ``rate`` itself when nothing is held or it is ``None``): what an integrator advances a
    held particle by."""
    if held is None or rate is None:
        return rate
    out = np.array(rate, copy=True)
    out[held] = 0.0
    return out


def held_drift(velocity: np.ndarray, state: State, held: np.ndarray | None) -> np.ndarray:
    """The velocities ``(N, d)`` an integrator drifts the particles with: ``velocity``, with
    the held particles' rows replaced by their :attr:`State.held_velocity`."""
    if held is None:
        return velocity
    out = np.array(velocity, copy=True)
    out[held] = state.held_velocity[held]
    return out


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def validate_arrays(domain: Domain, positions: np.ndarray, velocities: np.ndarray,
                    masses: np.ndarray, thermal: np.ndarray, thermal_name: str) -> None:
    """Check the arrays of a Newtonian state before one is built (shapes, finiteness,
    positivity, periodic containment; :meth:`State.validate`); raise :class:`StateError`."""
    n = np.shape(masses)[0] if np.ndim(masses) == 1 else 0
    State(positions, velocities, masses, thermal, np.ones(n)).validate(
        domain, thermal_name, "positive", "velocities", "mass")
