"""Exact solutions of boost-invariant ideal hydrodynamics in Milne coordinates
(``SPEC_MILNE.md`` §7.4, §9; VALIDATION.md H1-H2): Bjorken flow and Gubser flow, conformal EOS.

Units ``hbar = c = 1``, lengths and times in fm, temperatures in 1/fm (multiply by
``HBARC = 0.1973269804`` GeV fm for GeV).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not (np.isfinite(v) and v > 0.0):
        raise ConfigError(f"{name} must be finite and > 0, got {value!r}")
    return v


def bjorken_temperature(T0: float, tau0: float, tau: np.ndarray | float) -> np.ndarray:
    """Ideal Bjorken flow with a conformal EOS: ``T(tau) = T0 (tau0 / tau)**(1/3)`` (the
    entropy density falls as ``1/tau``, ``s ~ T**3``); units of ``T0``, ``tau`` in fm."""
    T0, tau0 = _positive("T0", T0), _positive("tau0", tau0)
    tau = np.asarray(tau, dtype=np.float64)
    if not np.all(np.isfinite(tau) & (tau > 0.0)):
        raise ConfigError("tau must be finite and > 0")
    return T0 * np.cbrt(tau0 / tau)


def gubser_rho(tau: np.ndarray | float, r: np.ndarray | float, q: float) -> np.ndarray:
    """Gubser's de Sitter time ``rho`` with ``sinh rho = -(1 - q**2 tau**2 + q**2 r**2) /
    (2 q tau)`` (SPEC_MILNE §7.4); ``q`` [1/fm], ``tau``, ``r`` [fm]."""
    q = _positive("q", q)
    tau = np.asarray(tau, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    return np.arcsinh(-(1.0 - (q * tau) ** 2 + (q * r) ** 2) / (2.0 * q * tau))


def gubser_ideal(tau: np.ndarray | float, r: np.ndarray | float, q: float = 1.0,
                 T_hat0: float = 1.2) -> tuple[np.ndarray, np.ndarray]:
    """Ideal conformal Gubser flow (Gubser, PRD 82 085027 (2010)): ``(T, v_r)`` at proper time
    ``tau`` and transverse radius ``r`` [fm].

    ``T = T_hat(rho) / tau`` [1/fm] with ``T_hat = T_hat0 / cosh(rho)**(2/3)`` (``T_hat0`` the
    dimensionless temperature at ``rho = 0``), and the radial velocity
    ``v_r = 2 q**2 tau r / (1 + q**2 tau**2 + q**2 r**2)`` (``u^r = gamma v_r``).
    """
    T_hat0 = _positive("T_hat0", T_hat0)
    tau = np.asarray(tau, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    rho = gubser_rho(tau, r, q)
    T = T_hat0 / np.cosh(rho) ** (2.0 / 3.0) / tau
    q2 = float(q) ** 2
    v = 2.0 * q2 * tau * r / (1.0 + q2 * tau**2 + q2 * r**2)
    return T, v
