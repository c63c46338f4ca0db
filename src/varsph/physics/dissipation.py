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

Switch (Morris & Monaghan 1997 with the Rosswog 2000 source; ``switch = True``)::

    dalpha_a/dt = -(alpha_a - alpha_min) / tau_a + max(-div v_a, 0) (alpha_max - alpha_a),
    tau_a = h_a / (0.1 c_a),  h_a = H_a / 2

Switch ``"cullen_dehnen"`` (Cullen & Dehnen 2010, MNRAS 408, 669, their eqs. 8, 13-18; Newtonian
only; :func:`cullen_dehnen_local`). From the linear-exact gradients ``V_ij = d_i v_j`` and
``A_ij = d_i a_j`` of a gather pass over the velocities and the accelerations of the force pass::

    D_t(div v)_a = tr A_a - tr(V_a V_a)                        [1/time^2]
    xi_a = |2 (1 - R_a)^4 div v_a|^2 / (|2 (1 - R_a)^4 div v_a|^2 + tr(S_a S_a^T))
    A_a = xi_a max(-D_t(div v)_a, 0),   alpha_loc_a = alpha_max A_a / (A_a + v_sig_a^2 / H_a^2)

with ``S`` the traceless symmetric part of ``V``, ``R_a = sum_b sign(div v_b) x_b W_ab(H_a) / y_a``
(in [-1, 1]; -1 where every neighbour converges), ``v_sig_a = max_b [(c_a + c_b) / 2 -
min(0, v_ab . e_ab)]`` and ``H_a`` the support radius (CD's ``h``). ``alpha`` jumps up to
``alpha_loc`` and otherwise decays towards it::

    dalpha_a/dt = (alpha_loc_a - alpha_a) / tau_rise_a          if alpha_loc_a > alpha_a,
                = -(alpha_a - max(alpha_loc_a, alpha_min)) / tau_a   otherwise,
    tau_rise_a = RISE H_a / v_sig_a (about one time step),  tau_a = h_a / (decay c_a)

(the jump as a fast relaxation, since the leapfrog integrates ``alpha`` through its rate).
The pair terms are the same as for the other switches, so momentum and energy stay exact to
rounding and the heating ``>= 0``.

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

SWITCHES = {True: "morris_monaghan", False: "constant", "cullen_dehnen": "cullen_dehnen"}
"""The values of :attr:`Dissipation.switch` and their names: ``True`` the Morris-Monaghan switch
(SPEC §7), ``False`` a constant ``alpha = alpha_max``, ``"cullen_dehnen"`` the Cullen & Dehnen
(2010) switch (module docstring; Newtonian formulation only)."""

RISE = 0.15
"""``tau_rise = RISE H / v_sig`` of the Cullen-Dehnen switch: with the CFL step ``dt = C min H /
v_dt`` (``v_dt ~ 2 v_sig``, ``C = 0.3``), ``dt / tau_rise <= ~1``, so ``alpha`` reaches
``alpha_loc`` within one or two steps without overshooting in the predictor."""


def switch_value(value) -> bool | str:
    """The :attr:`Dissipation.switch` that ``value`` names: ``True``/``False`` (also the strings
    true/false, yes/no, on/off, 1/0, ``"morris_monaghan"``, ``"constant"``) or
    ``"cullen_dehnen"``; :class:`~varsph.errors.ConfigError` for anything else."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, str):
        v = value.strip().lower().replace("-", "_")
        if v in ("true", "yes", "on", "1", "morris_monaghan"):
            return True
        if v in ("false", "no", "off", "0", "constant"):
            return False
        if v == "cullen_dehnen":
            return "cullen_dehnen"
    raise ConfigError(f"switch must be true (Morris-Monaghan), false (constant alpha) or "
                      f"'cullen_dehnen', got {value!r}")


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
        ``True``: evolve ``alpha`` with the Morris-Monaghan switch; ``False``: keep
        ``alpha = alpha_max``; ``"cullen_dehnen"``: the Cullen & Dehnen (2010) switch (module
        docstring; Newtonian only). Strings are read by :func:`switch_value`.
    alpha_u:
        Conductivity parameter (0 turns conduction off).
    decay:
        Decay-rate constant of the switch: ``tau = h / (decay c)`` (SPEC §7: 0.1).
    """

    alpha_min: float = 0.1
    alpha_max: float = 1.0
    switch: bool | str = True
    alpha_u: float = 1.0
    decay: float = 0.1

    def __post_init__(self) -> None:
        object.__setattr__(self, "switch", switch_value(self.switch))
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

    @property
    def cullen_dehnen(self) -> bool:
        """Whether the switch is the Cullen-Dehnen one (:func:`cullen_dehnen_local`)."""
        return self.switch == "cullen_dehnen"

    def alpha_rate(self, alpha: np.ndarray, div_v: np.ndarray, H: np.ndarray,
                   c: np.ndarray) -> np.ndarray:
        """``dalpha/dt`` [1/time] of the Morris-Monaghan switch (zero without a switch), for
        ``(N,)`` arrays ``alpha``, ``div v`` [1/time], ``H`` [length], ``c`` [length/time]."""
        if not self.switch:
            return np.zeros_like(alpha)
        if self.cullen_dehnen:
            raise ConfigError("the Cullen-Dehnen switch needs the velocity and acceleration "
                              "gradients of the Newtonian formulation (cullen_dehnen_rate); "
                              "it is not available in this regime")
        tau = 0.5 * H / (self.decay * c)
        return -(alpha - self.alpha_min) / tau + np.maximum(-div_v, 0.0) * (self.alpha_max - alpha)

    def cullen_dehnen_rate(self, alpha: np.ndarray, alpha_loc: np.ndarray, H: np.ndarray,
                           c: np.ndarray, v_sig: np.ndarray) -> np.ndarray:
        """``dalpha/dt`` [1/time] of the Cullen-Dehnen switch (module docstring): a rise to
        ``alpha_loc`` over ``tau_rise = RISE H / v_sig`` where ``alpha_loc > alpha``, else the
        decay towards ``max(alpha_loc, alpha_min)`` over ``tau = (H/2) / (decay c)``. All
        ``(N,)``: ``H`` [length], ``c`` and ``v_sig`` [length/time]."""
        rise = (alpha_loc - alpha) * v_sig / (RISE * H)
        decay = -(alpha - np.maximum(alpha_loc, self.alpha_min)) * (self.decay * c) / (0.5 * H)
        return np.where(alpha_loc > alpha, rise, decay)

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


# --------------------------------------------------------------------------------------------
# the Cullen-Dehnen indicator (Newtonian)

@nb.njit(cache=True, inline="always")
def _solve_gradient(G, o, Dinv, d):
    """``M = G D^-1`` for the ``d x d`` blocks (row-major, 3 x 3 storage from column ``o`` of
    ``G``), ``Dinv`` the inverse of ``D``: ``M[i, k] = sum_j G[i, j] Dinv[j, k]``."""
    M = np.zeros((3, 3))
    for i in range(d):
        for k in range(d):
            acc = 0.0
            for j in range(d):
                acc += G[o + 3 * i + j] * Dinv[j, k]
            M[i, k] = acc
    return M


@nb.njit(cache=True, inline="always")
def correction_inverse(g, d):
    """``(D^-1, ok)`` for the correction matrix ``D`` in ``g[0:9]`` (row-major 3 x 3, the
    ``d x d`` block used; :func:`cullen_dehnen_local`); ``ok`` false (and ``D^-1 = 0``) where
    ``D`` is singular to ``1e-10`` relative (too few neighbours)."""
    Dinv = np.zeros((3, 3))
    if d == 1:
        det = g[0]
        ok = abs(det) > 0.0
        if ok:
            Dinv[0, 0] = 1.0 / det
    elif d == 2:
        det = g[0] * g[4] - g[1] * g[3]
        scale = abs(g[0] * g[4]) + abs(g[1] * g[3])
        ok = abs(det) > 1e-10 * scale
        if ok:
            Dinv[0, 0] = g[4] / det
            Dinv[0, 1] = -g[1] / det
            Dinv[1, 0] = -g[3] / det
            Dinv[1, 1] = g[0] / det
    else:
        c00 = g[4] * g[8] - g[5] * g[7]
        c01 = g[5] * g[6] - g[3] * g[8]
        c02 = g[3] * g[7] - g[4] * g[6]
        det = g[0] * c00 + g[1] * c01 + g[2] * c02
        scale = abs(g[0] * g[4] * g[8]) + abs(g[1] * g[5] * g[6]) + abs(g[2] * g[3] * g[7])
        ok = abs(det) > 1e-10 * scale
        if ok:
            Dinv[0, 0] = c00 / det
            Dinv[1, 0] = c01 / det
            Dinv[2, 0] = c02 / det
            Dinv[0, 1] = (g[2] * g[7] - g[1] * g[8]) / det
            Dinv[1, 1] = (g[0] * g[8] - g[2] * g[6]) / det
            Dinv[2, 1] = (g[1] * g[6] - g[0] * g[7]) / det
            Dinv[0, 2] = (g[1] * g[5] - g[2] * g[4]) / det
            Dinv[1, 2] = (g[2] * g[3] - g[0] * g[5]) / det
            Dinv[2, 2] = (g[0] * g[4] - g[1] * g[3]) / det
    return Dinv, ok


@nb.njit(cache=True)
def cullen_dehnen_local(sums, R, v_sig, H, alpha_max, d):
    """The Cullen & Dehnen (2010) indicator per particle (module docstring), a compiled loop.

    ``sums`` ``(N, >= 27)``: per particle ``D_ij = sum_b V_b (r_b - r_a)_i (grad_a W_ab)_j``
    (columns 0-8, row-major 3 x 3), ``G^v_ij = sum_b V_b (v_b - v_a)_i (grad_a W_ab)_j`` (9-17)
    and ``G^a_ij`` of the accelerations (18-26), ``V_b = m_b / rho_b`` [length^d], so that
    ``d_j v_i = (G^v D^-1)_ij`` exactly for a linear field. ``R`` ``(N,)`` the neighbours'
    divergence sign mean (in [-1, 1]), ``v_sig`` ``(N,)`` [length/time], ``H`` ``(N,)`` the
    support radii [length], ``d`` the dimension. Returns ``(alpha_loc, div_v, ddiv_dt, xi)``:
    ``alpha_loc`` in ``[0, alpha_max]``, ``div v`` [1/time], ``D_t div v`` [1/time^2] and
    the limiter ``xi`` in ``[0, 1]``. A particle whose ``D`` is singular (too few neighbours)
    gets all four zero.
    """
    n = sums.shape[0]
    alpha_loc = np.zeros(n)
    div_v = np.zeros(n)
    ddiv = np.zeros(n)
    xi = np.zeros(n)
    for a in range(n):
        g = sums[a]
        Dinv, ok = correction_inverse(g, d)
        if not ok:
            continue
        V = _solve_gradient(g, 9, Dinv, d)   # V[i, k] = d v_i / d x_k
        A = _solve_gradient(g, 18, Dinv, d)  # A[i, k] = d a_i / d x_k
        dv = 0.0
        tr_a = 0.0
        tr_vv = 0.0
        for i in range(d):
            dv += V[i, i]
            tr_a += A[i, i]
            for k in range(d):
                tr_vv += V[i, k] * V[k, i]
        ss = 0.0  # tr(S S^T), S the traceless symmetric part of V
        for i in range(d):
            for k in range(d):
                s_ik = 0.5 * (V[i, k] + V[k, i]) - (dv / d if i == k else 0.0)
                ss += s_ik * s_ik
        dd = tr_a - tr_vv  # CD eq. 8: D_t (div v) = div a - tr(V V)
        one_r = 1.0 - R[a]
        f = 2.0 * one_r * one_r * one_r * one_r * dv
        lim = f * f / (f * f + ss) if f * f + ss > 0.0 else 0.0  # CD eq. 18
        A_a = lim * max(-dd, 0.0)
        vh = v_sig[a] / H[a]
        alpha_loc[a] = alpha_max * A_a / (A_a + vh * vh) if A_a > 0.0 else 0.0  # CD eq. 13
        div_v[a] = dv
        ddiv[a] = dd
        xi[a] = lim
    return alpha_loc, div_v, ddiv, xi


@nb.njit(cache=True)
def pressure_gradient(sums, d):
    """Linear-exact ``grad P`` ``(N, 3)`` (zero beyond ``d``) from ``D`` (``sums[:, 0:9]``, as in
    :func:`cullen_dehnen_local`) and ``G^P_j = sum_b V_b (P_b - P_a) (grad_a W_ab)_j``
    (``sums[:, 9:12]``): ``grad P = G^P D^-1`` [pressure/length] (zero where ``D`` is singular)."""
    n = sums.shape[0]
    out = np.zeros((n, 3))
    for a in range(n):
        Dinv, ok = correction_inverse(sums[a], d)
        if ok:
            for k in range(d):
                acc = 0.0
                for j in range(d):
                    acc += sums[a, 9 + j] * Dinv[j, k]
                out[a, k] = acc
    return out
