"""Equations of state.

Newtonian (SPEC §4): the ideal (Gamma-law) gas :class:`IdealGas`. Units: density
[mass/length^d], specific internal energy u [velocity^2], pressure [mass/(length^(d-2) time^2)],
entropy function ``A = P / rho**gamma``.

Special relativistic (SPEC §6.1, c = 1), given per unit *base quantity* (the quantity ``nu_a``
each particle carries):

* :class:`SRIdealGas`: Gamma-law gas, baryon base, rest mass 1. ``n`` is the rest-frame baryon
  density, ``u`` the specific internal energy (in units of the rest mass), ``P`` the pressure
  (in units of rest-mass density), ``K = P / n**Gamma`` the entropy constant.
* :class:`ConformalGas`: ``mu = 0`` conformal fluid, entropy base: ``eps = 3 P = f T**4``.
  Natural units (hbar = c = k_B = 1): ``T`` is an energy, ``eps`` and ``P`` are energy**4 and
  the entropy density ``s`` is energy**3 (for GeV and fm: divide ``eps`` by ``(hbar c)**3`` to get
  GeV/fm^3).

Besides the vectorised numpy methods, the scalar compiled kernels used by the primitive
recovery (``varsph.formulations.relativistic``) live here: :func:`sr_ideal_enthalpy` and
:func:`conformal_temperature`.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..errors import ConfigError


class IdealGas:
    """Ideal gas ``P = (gamma - 1) rho u``; isentropic ``P = A rho**gamma`` (SPEC §4).

    Parameters
    ----------
    gamma:
        Adiabatic index, ``gamma > 1``.
    """

    def __init__(self, gamma: float = 5.0 / 3.0) -> None:
        try:
            g = float(gamma)
        except (TypeError, ValueError):
            raise ConfigError(f"gamma must be a number, got {gamma!r}") from None
        if not np.isfinite(g) or g <= 1.0:
            raise ConfigError(f"gamma must be > 1, got {gamma!r}")
        self.gamma = g

    def pressure(self, rho: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``P = (gamma - 1) rho u``."""
        return (self.gamma - 1.0) * rho * u

    def pressure_from_entropy(self, rho: np.ndarray, A: np.ndarray) -> np.ndarray:
        """``P = A rho**gamma``."""
        return A * rho**self.gamma

    def internal_energy_from_entropy(self, rho: np.ndarray, A: np.ndarray) -> np.ndarray:
        """``u = A rho**(gamma - 1) / (gamma - 1)``."""
        return A * rho ** (self.gamma - 1.0) / (self.gamma - 1.0)

    def entropy_from_internal_energy(self, rho: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``A = (gamma - 1) u / rho**(gamma - 1)``."""
        return (self.gamma - 1.0) * u / rho ** (self.gamma - 1.0)

    def sound_speed(self, rho: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Adiabatic sound speed ``c = sqrt(gamma P / rho)``."""
        return np.sqrt(self.gamma * P / rho)

    def to_dict(self) -> dict:
        return {"eos": "ideal_gas", "gamma": self.gamma}

    def __repr__(self) -> str:
        return f"IdealGas(gamma={self.gamma!r})"


def _number(name: str, value: object) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(x):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    return x


@nb.njit(cache=True, inline="always")
def sr_ideal_enthalpy(n: float, K: float, gamma: float) -> tuple[float, float]:
    """Isentropic Gamma-law gas: ``(w, w - 1)`` at rest-frame density ``n`` and entropy ``K``.

    ``w - 1 = Gamma u = Gamma K n**(Gamma - 1) / (Gamma - 1)``; returned separately so that
    callers need not form ``w - 1`` by cancellation. Scalars; compiled, for use in kernels.
    """
    h = gamma / (gamma - 1.0) * K * n ** (gamma - 1.0)
    return 1.0 + h, h


@nb.njit(cache=True, inline="always")
def conformal_temperature(s: float, kappa: float) -> float:
    """Conformal gas: temperature from entropy density, ``T = (s / (4 kappa))**(1/3)``. Scalars."""
    return np.cbrt(s / (4.0 * kappa))


class SRIdealGas:
    """Special-relativistic Gamma-law gas per baryon, rest mass 1 (SPEC §6.1).

    ``E = 1 + u``, ``P = (Gamma - 1) n u``; isentropic ``P = K n**Gamma``; ``w = 1 + Gamma u``;
    ``c_s**2 = Gamma (Gamma - 1) u / (1 + Gamma u)``. All methods take and return arrays (or
    scalars) of one common broadcast shape.

    Parameters
    ----------
    gamma:
        Adiabatic index ``Gamma`` in ``(1, 2]``. Above 2 the sound speed can exceed 1 and the
        entropy-form recovery (SPEC §6.4) loses its monotonicity, so it is rejected.
    """

    def __init__(self, gamma: float = 5.0 / 3.0) -> None:
        g = _number("gamma", gamma)
        if not 1.0 < g <= 2.0:
            raise ConfigError(f"SR Gamma-law gamma must be in (1, 2], got {gamma!r}")
        self.gamma = g

    def pressure(self, n: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``P = (Gamma - 1) n u`` [rest-mass density]."""
        return (self.gamma - 1.0) * n * u

    def energy_per_baryon(self, u: np.ndarray) -> np.ndarray:
        """Rest-frame energy per baryon ``E = 1 + u`` (rest mass included)."""
        return 1.0 + u

    def energy_density(self, n: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Rest-frame energy density ``eps = n (1 + u)``."""
        return n * (1.0 + u)

    def enthalpy(self, u: np.ndarray) -> np.ndarray:
        """Specific enthalpy per baryon ``w = (eps + P) / n = 1 + Gamma u``."""
        return 1.0 + self.gamma * u

    def sound_speed(self, u: np.ndarray) -> np.ndarray:
        """Sound speed ``c_s = sqrt(Gamma (Gamma - 1) u / (1 + Gamma u))`` (units of c)."""
        g = self.gamma
        return np.sqrt(g * (g - 1.0) * u / (1.0 + g * u))

    def pressure_from_entropy(self, n: np.ndarray, K: np.ndarray) -> np.ndarray:
        """Isentropic ``P = K n**Gamma``."""
        return K * n**self.gamma

    def internal_energy_from_entropy(self, n: np.ndarray, K: np.ndarray) -> np.ndarray:
        """``u = K n**(Gamma - 1) / (Gamma - 1)``."""
        return K * n ** (self.gamma - 1.0) / (self.gamma - 1.0)

    def entropy_from_internal_energy(self, n: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``K = (Gamma - 1) u / n**(Gamma - 1)``."""
        return (self.gamma - 1.0) * u / n ** (self.gamma - 1.0)

    def to_dict(self) -> dict:
        return {"eos": "sr_ideal_gas", "gamma": self.gamma}

    def __repr__(self) -> str:
        return f"SRIdealGas(gamma={self.gamma!r})"


HBARC = 0.1973269804
"""``hbar c`` [GeV fm]: ``T [GeV] = HBARC T [1/fm]``, ``eps [GeV/fm**3] = HBARC eps [1/fm**4]``."""

CONFORMAL_F_DEFAULT = np.pi**2 / 30.0 * 42.25
"""Default ``f`` of ``eps = f T**4``: the Stefan-Boltzmann value ``pi**2/30 * g`` with
``g = 2 (Nc**2 - 1) + 7/8 * 4 Nc Nf = 42.25`` for ``Nc = 3``, ``Nf = 2.5`` (VALIDATION.md,
heavy-ion section)."""


class ConformalGas:
    """Conformal ``mu = 0`` fluid per unit entropy: ``eps = 3 P = f T**4`` (SPEC §6.1).

    In SPEC's notation ``P = kappa T**4`` with ``kappa = f / 3``; then ``s = (eps + P) / T =
    4 kappa T**3``, ``E = eps / s = 3 T / 4``, ``w = (eps + P) / s = T`` and ``c_s**2 = 1/3``.
    The base quantity is entropy, so the rest-frame density of the base is ``n = s``. Natural
    units (see the module docstring). Methods are vectorised over arrays of one shape.

    Parameters
    ----------
    f:
        Coefficient of ``eps = f T**4``, ``f > 0``; default :data:`CONFORMAL_F_DEFAULT`.
    """

    def __init__(self, f: float = CONFORMAL_F_DEFAULT) -> None:
        x = _number("f", f)
        if x <= 0.0:
            raise ConfigError(f"conformal EOS coefficient f must be > 0, got {f!r}")
        self.f = x

    @property
    def kappa(self) -> float:
        """``kappa = f / 3`` of ``P = kappa T**4``."""
        return self.f / 3.0

    def temperature(self, s: np.ndarray) -> np.ndarray:
        """``T = (s / (4 kappa))**(1/3)`` from the entropy density ``s``."""
        return np.cbrt(s / (4.0 * self.kappa))

    def temperature_from_energy_density(self, eps: np.ndarray) -> np.ndarray:
        """``T = (eps / f)**(1/4)``."""
        return np.sqrt(np.sqrt(eps / self.f))

    def entropy_of_energy_density(self, eps: np.ndarray) -> np.ndarray:
        """``s(eps) = 4 kappa T**3`` at ``T = (eps / f)**(1/4)`` (the interface
        :class:`~varsph.physics.qcd_eos.TabulatedEOS` shares)."""
        return self.entropy_density(self.temperature_from_energy_density(eps))

    def entropy_density(self, T: np.ndarray) -> np.ndarray:
        """``s = 4 kappa T**3``."""
        return 4.0 * self.kappa * T**3

    def pressure(self, T: np.ndarray) -> np.ndarray:
        """``P = kappa T**4 = f T**4 / 3``."""
        return self.kappa * T**4

    def energy_density(self, T: np.ndarray) -> np.ndarray:
        """``eps = f T**4 = 3 P``."""
        return self.f * T**4

    def energy_per_entropy(self, T: np.ndarray) -> np.ndarray:
        """``E = eps / s = 3 T / 4``."""
        return 0.75 * T

    def enthalpy(self, T: np.ndarray) -> np.ndarray:
        """Enthalpy per unit entropy ``w = (eps + P) / s = T``."""
        return np.asarray(T, dtype=np.float64).copy()

    def sound_speed(self, T: np.ndarray) -> np.ndarray:
        """``c_s = 1 / sqrt(3)`` at every ``T`` (units of c)."""
        return np.full(np.shape(T), 1.0 / np.sqrt(3.0))

    def to_dict(self) -> dict:
        return {"eos": "conformal", "f": self.f}

    def __repr__(self) -> str:
        return f"ConformalGas(f={self.f!r})"
