"""Smooth Cooper-Frye spectra of a boost-invariant 2+1-D switching surface, Boltzmann
statistics, ideal (no ``delta f``) (``SPEC_MILNE.md`` §8.4: the semi-analytic spectrum of the
freeze-out check).

For a hadron of mass ``m`` and degeneracy ``g``, an element with covariant ``dSigma_mu =
(dSigma_tau, dSigma_x, dSigma_y)`` per unit space-time rapidity (the factor ``tau`` included,
§8.3) and flow ``u = gamma (1, v_x, v_y)`` at temperature ``T`` contributes

``E dN/d^3p = g / (2 pi)**3 int d eta  p^mu dSigma_mu  exp(-p . u / T)``

with ``p^mu = (m_T cosh(y - eta), p_T cos phi, p_T sin phi)`` and ``p . u = gamma m_T
cosh(y - eta) - gamma p_T |v| cos(phi - phi_v)``. The ``eta`` integral gives ``2 K_1(a)`` and
``2 K_0(a)``, the ``phi`` integral ``2 pi I_0(b)`` and ``2 pi I_1(b) (cos, sin) phi_v``, with
``a = gamma m_T / T``, ``b = gamma |v| p_T / T``, so that, integrated over the azimuth,

``dN / (dy p_T dp_T) = g / (2 pi**2 (hbar c)**3) sum_elements [m_T K_1(a) I_0(b) dSigma_tau
+ p_T K_0(a) I_1(b) (dSigma_x v_x + dSigma_y v_y) / |v|]``

[GeV**-2; ``p_T``, ``m``, ``T`` in GeV, ``dSigma`` in fm**3]: independent of ``y``. The azimuthal
integral is done per element, exactly (the spec averaged the SPH surface over 16 azimuths;
the integral over all of them is this). Numerically the products are taken with the
exponentially scaled Bessel functions, ``K_1(a) I_0(b) = k1e(a) i0e(b) exp(b - a)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import i0e, i1e, k0e, k1e

from ..errors import ConfigError
from .eos import HBARC


@dataclass(frozen=True)
class Hadron:
    """A hadron species of the smooth Cooper-Frye integral: ``mass`` [GeV], spin-isospin
    ``degeneracy`` of the one charge state."""

    name: str
    mass: float
    degeneracy: int = 1


PI_PLUS = Hadron("pi+", 0.13957039)
"""The positive pion (PDG 2022 mass)."""
K_PLUS = Hadron("K+", 0.493677)
"""The positive kaon."""
PROTON = Hadron("p", 0.93827209, 2)
"""The proton (spin 1/2)."""


def _elements(dSigma: np.ndarray, v: np.ndarray, T: np.ndarray | float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    dSigma = np.asarray(dSigma, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if dSigma.ndim != 2 or dSigma.shape[1] != 3:
        raise ConfigError(f"dSigma must be (N, 3) (covariant tau, x, y), got shape {dSigma.shape}")
    if v.shape != (dSigma.shape[0], 2):
        raise ConfigError(f"v must be (N, 2) like dSigma's {dSigma.shape[0]} rows, got {v.shape}")
    T = np.broadcast_to(np.asarray(T, dtype=np.float64), (dSigma.shape[0],))
    if not np.all(np.isfinite(T) & (T > 0.0)):
        raise ConfigError("T (the elements' temperatures [GeV]) must be finite and > 0")
    if not np.all(np.sum(v * v, axis=1) < 1.0):
        raise ConfigError("v must be below the speed of light at every element")
    return dSigma, v, T


def boltzmann_spectrum(pT: np.ndarray, dSigma: np.ndarray, v: np.ndarray,
                       T: np.ndarray | float, hadron: Hadron = PI_PLUS,
                       chunk: int = 2_000_000) -> np.ndarray:
    """``dN / (dy p_T dp_T)`` [GeV**-2] at the transverse momenta ``pT`` ``(P,)`` [GeV] of a
    boost-invariant surface, Boltzmann, integrated over the azimuth (the formula of the
    module, SPEC_MILNE §8.4).

    Parameters
    ----------
    pT:
        ``(P,)`` transverse momenta [GeV], ``>= 0``.
    dSigma:
        ``(N, 3)`` covariant surface elements per unit rapidity [fm**3] (``tau`` included).
    v:
        ``(N, 2)`` transverse flow velocities ``u^i / u^tau``.
    T:
        ``(N,)`` or a scalar: the elements' temperatures [GeV].
    hadron:
        The species (:data:`PI_PLUS`, :data:`K_PLUS`, :data:`PROTON`, or a :class:`Hadron`).
    chunk:
        Elements times momenta evaluated at once (memory).
    """
    pT = np.atleast_1d(np.asarray(pT, dtype=np.float64))
    if pT.ndim != 1 or not np.all(np.isfinite(pT) & (pT >= 0.0)):
        raise ConfigError("pT must be a 1-D array of finite momenta >= 0 [GeV]")
    if not (np.isfinite(hadron.mass) and hadron.mass > 0.0):
        raise ConfigError(f"hadron mass must be finite and > 0 GeV, got {hadron.mass!r}")
    dSigma, v, T = _elements(dSigma, v, T)
    m = hadron.mass
    speed = np.sqrt(np.sum(v * v, axis=1))
    gamma = 1.0 / np.sqrt(1.0 - speed**2)
    sigma_v = np.sum(dSigma[:, 1:] * v, axis=1)  # (dSigma_x v_x + dSigma_y v_y)
    out = np.empty(pT.size)
    rows = max(1, int(chunk) // max(1, dSigma.shape[0]))
    for i0 in range(0, pT.size, rows):
        p = pT[i0:i0 + rows, None]
        mT = np.sqrt(p * p + m * m)
        a = gamma * mT / T
        b = gamma * speed * p / T
        scale = np.exp(b - a)
        # I_1(b) / |v| = (I_1(b) / b) gamma p_T / T, with I_1(b) / b -> 1/2 at b = 0
        with np.errstate(invalid="ignore", divide="ignore"):
            i1_b = np.where(b > 1e-8, i1e(b) / b, 0.5)
        term = (mT * k1e(a) * i0e(b) * dSigma[:, 0]
                + p * k0e(a) * i1_b * (gamma * p / T) * sigma_v)
        out[i0:i0 + rows] = np.sum(term * scale, axis=1)
    return hadron.degeneracy / (2.0 * np.pi**2 * HBARC**3) * out
