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

Azimuthal harmonics (:func:`harmonics`): with ``exp(b cos(phi - phi_v)) = sum_k I_k(b)
e^{ik(phi - phi_v)}``, the ``n``-th Fourier coefficient of ``dN / (dy p_T dp_T dphi)`` is

``V_n = g / (2 pi**2 (hbar c)**3) sum_elements [m_T K_1(a) I_n(b) dSigma_tau e^{i n phi_v}
+ p_T K_0(a) / 2 ((dSigma_x - i dSigma_y) I_{n+1}(b) e^{i(n+1) phi_v}
+ (dSigma_x + i dSigma_y) I_{n-1}(b) e^{i(n-1) phi_v})]``

so that ``V_0 = dN / (dy p_T dp_T)`` (the formula above) and the flow coefficient relative
to a plane ``Psi_n`` is ``v_n = Re(V_n e^{-i n Psi_n}) / V_0`` (``dN/dphi ~ 1 + 2 sum v_n
cos(n (phi - Psi_n))``). Bose-Einstein and Fermi-Dirac statistics (``Hadron.statistics`` +1,
-1) expand ``1 / (e^x -+ 1) = sum_{j>=1} (+-1)^(j+1) e^{-j x}``: term ``j`` is the Boltzmann
integrand at ``T / j``, summed until it adds less than ``1e-12`` of the total. Ideal fluid
only: the Grad ``delta f`` of a viscous surface is not included.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import i0e, i1e, ive, k0e, k1e

from ..errors import ConfigError, ConvergenceError
from .eos import HBARC


@dataclass(frozen=True)
class Hadron:
    """A hadron species of the smooth Cooper-Frye integral: ``mass`` [GeV], spin-isospin
    ``degeneracy`` of the one charge state, ``statistics`` +1 (bosons) or -1 (fermions)."""

    name: str
    mass: float
    degeneracy: int = 1
    statistics: int = 1


PI_PLUS = Hadron("pi+", 0.13957039)
"""The positive pion (PDG 2022 mass)."""
K_PLUS = Hadron("K+", 0.493677)
"""The positive kaon."""
PROTON = Hadron("p", 0.93827209, 2, -1)
"""The proton (spin 1/2)."""

HADRONS = {h.name: h for h in (PI_PLUS, K_PLUS, PROTON)}
"""The built-in species by name."""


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


def harmonics(pT: np.ndarray, dSigma: np.ndarray, v: np.ndarray, T: np.ndarray | float,
              hadron: Hadron = PI_PLUS, orders: tuple[int, ...] = (0, 2, 3),
              statistics: str = "quantum", chunk: int = 1_000_000,
              max_terms: int = 400) -> dict[int, np.ndarray]:
    """The Fourier coefficients ``V_n(p_T)`` [GeV**-2], complex ``(P,)`` for each ``n`` of
    ``orders`` (the module's formula; ``V_0 = dN / (dy p_T dp_T)``), of a boost-invariant
    surface: ``dSigma (N, 3)`` covariant per unit rapidity [fm**3], ``v (N, 2)``, ``T`` [GeV]
    per element or a scalar, ``pT (P,)`` [GeV].

    ``statistics``: ``"quantum"`` (the hadron's Bose-Einstein or Fermi-Dirac statistics, as
    the series of the module docstring) or ``"boltzmann"``. Raises
    :class:`~varsph.errors.ConvergenceError` if the series needs more than ``max_terms``.
    """
    pT = np.atleast_1d(np.asarray(pT, dtype=np.float64))
    if pT.ndim != 1 or not np.all(np.isfinite(pT) & (pT >= 0.0)):
        raise ConfigError("pT must be a 1-D array of finite momenta >= 0 [GeV]")
    if statistics not in ("quantum", "boltzmann"):
        raise ConfigError(f"statistics must be 'quantum' or 'boltzmann', got {statistics!r}")
    if any(int(n) != n or n < 0 for n in orders):
        raise ConfigError(f"orders must be integers >= 0, got {orders!r}")
    dSigma, v, T = _elements(dSigma, v, T)
    m = hadron.mass
    speed = np.sqrt(np.sum(v * v, axis=1))
    gamma = 1.0 / np.sqrt(1.0 - speed**2)
    phase = np.exp(1j * np.arctan2(v[:, 1], v[:, 0]))  # e^{i phi_v}
    minus = dSigma[:, 1] - 1j * dSigma[:, 2]
    plus = dSigma[:, 1] + 1j * dSigma[:, 2]
    sign = 0 if statistics == "boltzmann" else int(hadron.statistics)
    out = {int(n): np.zeros(pT.size, dtype=np.complex128) for n in orders}
    needed = sorted({k for n in out for k in (n, n + 1, abs(n - 1))})  # (orders of I_k)
    powers = {k: phase**k for k in {k for n in out for k in (n, n + 1, n - 1)}}
    rows = max(1, int(chunk) // max(1, dSigma.shape[0]))
    for i0 in range(0, pT.size, rows):
        p = pT[i0:i0 + rows, None]
        mT = np.sqrt(p * p + m * m)
        total = {n: np.zeros(p.shape[0], dtype=np.complex128) for n in out}
        # (term j of an element is ~ exp(-j (a - b)) of term 1: an element whose smallest
        # a - b times j exceeds 45 adds < 3e-20 of its first term and is left out from then on)
        gap = np.min(gamma * (mT - speed * p) / T, axis=0)  # (N,)
        keep = np.arange(dSigma.shape[0])
        for j in range(1, int(max_terms) + 1):
            if j > 1:
                keep = keep[j * gap[keep] <= 45.0]
            g, sp, t = gamma[keep], speed[keep], T[keep]
            a = j * g * mT / t
            b = j * g * sp * p / t
            scale = np.exp(b - a) * (1.0 if j == 1 else float(sign) ** (j + 1))
            K1, K0 = mT * k1e(a) * scale, 0.5 * p * k0e(a) * scale
            bessel = {k: ive(k, b) for k in needed}
            added = 0.0
            for n in out:
                term = ((K1 * bessel[n]) @ (dSigma[keep, 0] * powers[n][keep])
                        + (K0 * bessel[n + 1]) @ (minus[keep] * powers[n + 1][keep])
                        + (K0 * bessel[abs(n - 1)]) @ (plus[keep] * powers[n - 1][keep]))
                total[n] += term
                if n == min(out):
                    added = float(np.max(np.abs(term) / np.maximum(np.abs(total[n]), 1e-300)))
            if sign == 0 or added < 1e-12 or keep.size == 0:
                break
        else:
            raise ConvergenceError(f"the {hadron.name} quantum-statistics series did not converge in "
                                   f"{max_terms} terms (flow close to the speed of light?)")
        for n in out:
            out[n][i0:i0 + rows] = total[n]
    norm = hadron.degeneracy / (2.0 * np.pi**2 * HBARC**3)
    return {n: norm * c for n, c in out.items()}
