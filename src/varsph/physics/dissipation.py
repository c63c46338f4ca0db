"""Artificial viscosity, artificial conductivity and the viscosity switch (SPEC §7, Newtonian).

Pair means: ``rho_ab = (rho_a + rho_b) / 2``, ``alpha_ab = (alpha_a + alpha_b) / 2`` and
``gradW_ab = (Y_ab(H_a) + Y_ab(H_b)) / 2 = Fbar r_ab`` (antisymmetric, radial, ``e.gradW <= 0``).

Viscosity (Monaghan 1997 signal velocity, GADGET-2 normalisation), only for approaching pairs
(``v_r = v_ab . e_ab < 0``)::

    Pi_ab = -alpha_ab / 2 * v_sig * v_r / rho_ab  (>= 0),   v_sig = c_a + c_b - 3 v_r
    dv_a/dt += -sum_b m_b Pi_ab gradW_ab
    du_a/dt += 1/2 sum_b m_b Pi_ab v_ab . gradW_ab   (>= 0 for every particle)

Conductivity (Price 2008), all pairs::

    du_a/dt += sum_b m_b alpha_u / 2 * v_u (u_a - u_b) / rho_ab * e_ab . gradW_ab,
    v_u = sqrt(|P_a - P_b| / rho_ab)

Switch (Morris & Monaghan 1997 with the Rosswog 2000 source)::

    dalpha_a/dt = -(alpha_a - alpha_min) / tau_a + max(-div v_a, 0) (alpha_max - alpha_a),
    tau_a = h_a / (0.1 c_a),  h_a = H_a / 2

For a volume weight ``x != m`` the density in these terms is ``rho = m y / x`` (SPEC §7).

Special relativity (SPEC §7, c = 1): :func:`sr_dissipation_pair`, the positive-definite SR
viscosity and the SR conductivity, per unit base quantity ``nu`` (lab-frame density ``N``,
enthalpy per base ``w``, rest-frame sound speed ``c``). With ``v_par_k = v_k . e_ab``,
``gamma*_k = (1 - v_par_k**2)**(-1/2)`` and ``lambda_k = max |(v_par_k +- c_k) / (1 +- v_par_k c_k)|``,
only for approaching pairs::

    Pi_ab = alpha_ab / 2 * v_sig * w_ab * (gamma*_b v_par_b - gamma*_a v_par_a) / N_ab  (>= 0),
    v_sig = max(lambda_a, lambda_b) <= 1
    nu_a dS_a/dt += -sum_b nu_a nu_b Pi_ab gradW_ab
    nu_a de_a/dt += -sum_b nu_a nu_b Pi_ab (v_a + v_b) / 2 . gradW_ab
    heating: nu_a (de_a/dt - v_a . dS_a/dt) = 1/2 sum_b nu_a nu_b Pi_ab v_ab . gradW_ab  (>= 0)

and, for all pairs, with ``u = E - 1`` (Gamma-law) or ``u = E`` (conformal), ``E = eps / n``::

    nu_a de_a/dt += sum_b nu_a nu_b alpha_u / 2 * v_u (u_a - u_b) / N_ab * e_ab . gradW_ab,
    v_u = min(1, sqrt(|P_a - P_b| / mean(eps + P)))

The switch is the Newtonian one (:meth:`Dissipation.alpha_rate`) with the lab-frame divergence
``-(1/N) dN/dt`` (SPEC §7).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from ..errors import ConfigError

IDEAL, VISCOUS, DISSIPATIVE = 0, 1, 2
"""``opt & TERMS`` of the force passes' pair terms: no dissipation, viscosity only, viscosity
and conduction (the terms left out are exact zeros; the other bits of ``opt`` are the
formulations' flags)."""
TERMS = 3


def terms_option(diss: Dissipation | None) -> int:
    """``IDEAL``, ``VISCOUS`` or ``DISSIPATIVE`` for the settings ``diss`` (``None``: ideal flow;
    ``alpha_u = 0``: no conduction)."""
    return IDEAL if diss is None else VISCOUS if diss.alpha_u == 0.0 else DISSIPATIVE


@nb.njit(cache=True, inline="always")
def dissipation_pair(r, inv_r, vr, Fbar, mm, rho_ab, alpha_ab, c_sum, dP, du, alpha_u,
                     conduct=True):
    """One pair's dissipation (module docstring): returns ``(fv, heat, q)``.

    The viscous force on ``a`` is ``-fv r_ab`` (on ``b`` the opposite), ``heat`` is ``m du/dt``
    from viscosity on both, ``q`` the conduction ``m du/dt`` on ``a`` (``-q`` on ``b``).
    ``inv_r = 1 / max(r, tiny)``, ``vr = v_ab . r_ab``, ``Fbar`` the mean kernel factor,
    ``mm = m_a m_b``, ``c_sum = c_a + c_b``, ``dP = P_a - P_b``, ``du = u_a - u_b``. All zero
    for ``r = 0``. ``conduct=False`` (a compile-time constant of the caller) leaves the
    conduction out (``q = 0``, as for ``alpha_u = 0``, without computing it).
    """
    # without branches (the pair loops compile to vector code): v_r = 0 for receding pairs
    v_r = min(vr, 0.0) * inv_r
    v_sig = c_sum - 3.0 * v_r
    i_rho = 1.0 / rho_ab
    Pi = -0.5 * alpha_ab * v_sig * v_r * i_rho
    fv = mm * Pi * Fbar
    heat = 0.5 * mm * Pi * Fbar * vr  # >= 0: Fbar <= 0 and vr < 0 (0 when receding)
    q = 0.0
    if conduct:
        v_u = np.sqrt(abs(dP) * i_rho)
        q = mm * 0.5 * alpha_u * v_u * du * i_rho * Fbar * r
    return fv, heat, q


@dataclass(frozen=True)
class Dissipation:
    """Settings of the artificial viscosity and conductivity.

    Attributes
    ----------
    alpha_min, alpha_max:
        Bounds of the per-particle viscosity parameter (SPEC §7: 0.1 and 1).
    switch:
        Evolve ``alpha`` with the Morris-Monaghan switch; ``False`` keeps ``alpha = alpha_max``.
    alpha_u:
        Conductivity parameter (0 turns conduction off).
    decay:
        Decay-rate constant of the switch: ``tau = h / (decay c)`` (SPEC §7: 0.1).
    """

    alpha_min: float = 0.1
    alpha_max: float = 1.0
    switch: bool = True
    alpha_u: float = 1.0
    decay: float = 0.1

    def __post_init__(self) -> None:
        for name in ("alpha_min", "alpha_max", "alpha_u", "decay"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ConfigError(f"{name} must be a finite number >= 0, got {v!r}")
        if self.alpha_min > self.alpha_max:
            raise ConfigError(f"alpha_min={self.alpha_min} exceeds alpha_max={self.alpha_max}")
        if self.decay <= 0:
            raise ConfigError(f"decay must be positive, got {self.decay!r}")

    def initial_alpha(self, n: int) -> np.ndarray:
        """Starting ``alpha``: ``alpha_min`` with the switch, else ``alpha_max``."""
        return np.full(n, self.alpha_min if self.switch else self.alpha_max)

    def alpha_rate(self, alpha: np.ndarray, div_v: np.ndarray, H: np.ndarray,
                   c: np.ndarray) -> np.ndarray:
        """``dalpha/dt`` of the switch (zero without it)."""
        if not self.switch:
            return np.zeros_like(alpha)
        tau = 0.5 * H / (self.decay * c)
        return -(alpha - self.alpha_min) / tau + np.maximum(-div_v, 0.0) * (self.alpha_max - alpha)

    def clip(self, alpha: np.ndarray) -> np.ndarray:
        """Clip ``alpha`` to ``[alpha_min, alpha_max]`` (SPEC §7)."""
        return np.clip(alpha, self.alpha_min, self.alpha_max)

    def to_dict(self) -> dict:
        return {"alpha_min": self.alpha_min, "alpha_max": self.alpha_max, "switch": self.switch,
                "alpha_u": self.alpha_u, "decay": self.decay}


# --------------------------------------------------------------------------------------------
# special relativity (SPEC §7), c = 1

@nb.njit(cache=True, inline="always")
def sr_lambda(vpar, c):
    """Largest characteristic speed ``max |(v_par +- c) / (1 +- v_par c)|`` along the pair (SPEC §7)."""
    return max(abs((vpar + c) / (1.0 + vpar * c)), abs((vpar - c) / (1.0 - vpar * c)))


@nb.njit(cache=True, inline="always")
def sr_dissipation_pair(r, inv_r, va_r, vb_r, Fbar, nn, N_ab, w_ab, alpha_ab, c_a, c_b, dP,
                        epsP_ab, du, alpha_u, conduct=True):
    """One pair's SR viscosity and conductivity (module docstring, SPEC §7): returns
    ``(fc, de, heat, q)``.

    ``nu_a dS_a/dt`` gets ``-fc r_ab`` (``b`` the opposite), ``nu_a de_a/dt`` gets ``de`` from
    the viscosity (``b``: ``-de``) and ``q`` from the conduction (``b``: ``-q``); ``heat`` is
    the viscous heating ``nu_a (de_a/dt - v_a . dS_a/dt)``, the same ``>= 0`` on both.
    ``inv_r = 1 / max(r, tiny)``, ``va_r = v_a . r_ab``, ``vb_r = v_b . r_ab``, ``Fbar`` the mean
    kernel factor (``<= 0``), ``nn = nu_a nu_b``, ``N_ab``, ``w_ab``, ``alpha_ab``, ``epsP_ab``
    pair means, ``dP = P_a - P_b``, ``du = u_a - u_b``. Every expression is symmetric under
    ``a <-> b`` up to the sign of ``r_ab``. ``conduct=False`` (a compile-time constant of the
    caller) leaves the conduction out (``q = 0``).
    """
    vpa = va_r * inv_r
    vpb = vb_r * inv_r
    # gamma*_b v_par_b - gamma*_a v_par_a, with gamma* = (1 - v_par**2)**(-1/2)
    jump = vpb / np.sqrt((1.0 - vpb) * (1.0 + vpb)) - vpa / np.sqrt((1.0 - vpa) * (1.0 + vpa))
    vr = va_r - vb_r  # v_ab . r_ab
    v_sig = max(sr_lambda(vpa, c_a), sr_lambda(vpb, c_b))
    # approaching only (both tests, so that Pi > 0 and the heating >= 0); without a branch
    Pi = 0.5 * alpha_ab * v_sig * w_ab * jump / N_ab if (vr < 0.0 and jump > 0.0) else 0.0
    fc = nn * Pi * Fbar
    de = -0.5 * fc * (va_r + vb_r)  # -nu nu Pi (v_a + v_b)/2 . gradW_ab
    heat = 0.5 * fc * vr  # >= 0: Fbar <= 0, vr < 0
    q = 0.0
    if conduct:
        v_u = min(1.0, np.sqrt(abs(dP) / epsP_ab))
        q = nn * 0.5 * alpha_u * v_u * du / N_ab * Fbar * r
    return fc, de, heat, q
