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


def _gubser_T_and_derivatives(tau: np.ndarray, r: np.ndarray, q: float, T_hat0: float
                              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(T, dT/dtau, dT/dr)`` of :func:`gubser_ideal` [1/fm, 1/fm**2]: with ``S = sinh rho``,
    ``C = cosh rho``, ``dS/dtau = (1 + q**2 tau**2 + q**2 r**2) / (2 q tau**2)``, ``dS/dr =
    -q r / tau`` and ``d ln T = -d ln tau - (2/3) (S / C**2) dS``."""
    S = -(1.0 - (q * tau) ** 2 + (q * r) ** 2) / (2.0 * q * tau)
    C2 = 1.0 + S * S
    T = T_hat0 / C2 ** (1.0 / 3.0) / tau
    dS_dtau = (1.0 + (q * tau) ** 2 + (q * r) ** 2) / (2.0 * q * tau**2)
    dS_dr = -q * r / tau
    k = -(2.0 / 3.0) * T * S / C2
    return T, -T / tau + k * dS_dtau, k * dS_dr


def gubser_freezeout_edge(T_sw: float, q: float = 1.0, T_hat0: float = 1.2,
                          tau0: float = 1.0) -> float:
    """The radius ``r0`` [fm] where the ideal Gubser flow has ``T(tau0, r0) = T_sw`` (``T_sw``
    [1/fm]): the edge of the isotherm ``tau_f(r)`` of :func:`gubser_freezeout`; outside it the
    fluid starts below ``T_sw`` (the ``tau = tau0`` face of the switching surface, SPEC_MILNE
    §8.3). For ``q = 1``/fm, ``T_hat0 = 1.2``, ``tau0 = 1`` fm and ``T_sw = 0.15`` GeV:
    ``r0 = 1.8509`` fm (§8.4). ``T(tau0, r)`` falls with ``r`` beyond ``r_m = sqrt(max(0,
    tau0**2 - 1/q**2))``, where it peaks; ``r0`` is sought there (bisection to rounding)."""
    T_sw, q = _positive("T_sw", T_sw), _positive("q", q)
    T_hat0, tau0 = _positive("T_hat0", T_hat0), _positive("tau0", tau0)
    lo = np.sqrt(max(0.0, tau0**2 - 1.0 / q**2))
    T_max = float(gubser_ideal(tau0, lo, q, T_hat0)[0])
    if T_max < T_sw:
        raise ConfigError(f"T_sw = {T_sw!r}/fm is above the maximum temperature {T_max!r}/fm "
                          f"of the Gubser flow at tau0 = {tau0!r} fm: nothing freezes out later")
    hi = max(2.0 * lo, 1.0 / q)
    while float(gubser_ideal(tau0, hi, q, T_hat0)[0]) >= T_sw:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if float(gubser_ideal(tau0, mid, q, T_hat0)[0]) >= T_sw:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def gubser_freezeout(r: np.ndarray | float, T_sw: float, q: float = 1.0, T_hat0: float = 1.2,
                     tau0: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The isotherm ``T(tau_f(r), r) = T_sw`` of the ideal Gubser flow (:func:`gubser_ideal`)
    for ``tau >= tau0`` and its normal: ``(tau_f (M,) [fm], n (M, 2) [1/fm**2])`` with the
    covariant normal ``n_mu = -(d_tau T, d_r T)`` at ``(tau_f, r)`` (SPEC_MILNE §8.3; ``n_tau
    > 0``); the surface ``tau = tau_f(r)`` has ``dtau_f/dr = -n_r / n_tau`` and the element
    ``dSigma_mu = tau_f r (1, -dtau_f/dr) dr dphi`` per unit rapidity.

    ``r`` [fm] must lie in ``[0, r0]`` (:func:`gubser_freezeout_edge`: ``T(tau0, r) >=
    T_sw``); ``T_sw`` in 1/fm (``0.15 / HBARC`` for 0.15 GeV). The root is bracketed from
    ``tau0`` and found by bisection to rounding (``T`` falls with ``tau`` there). For
    ``q = 1``/fm, ``T_hat0 = 1.2``, ``T_sw = 0.15`` GeV: ``tau_f(0) = 1.497281`` fm (§8.4).
    """
    T_sw, q = _positive("T_sw", T_sw), _positive("q", q)
    T_hat0, tau0 = _positive("T_hat0", T_hat0), _positive("tau0", tau0)
    r = np.atleast_1d(np.asarray(r, dtype=np.float64))
    if not np.all(np.isfinite(r) & (r >= 0.0)):
        raise ConfigError("r must be finite and >= 0 fm")
    T_start = gubser_ideal(tau0, r, q, T_hat0)[0]
    outside = T_start < T_sw
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        raise ConfigError(f"r = {r[i]!r} fm is outside the isotherm T = T_sw (r0 = "
                          f"{gubser_freezeout_edge(T_sw, q, T_hat0, tau0):.6g} fm): the fluid "
                          f"there is below T_sw at tau0 = {tau0!r} fm")
    lo = np.full(r.shape, tau0)
    hi = np.full(r.shape, 2.0 * tau0)
    for _ in range(200):
        above = gubser_ideal(hi, r, q, T_hat0)[0] >= T_sw
        if not above.any():
            break
        hi = np.where(above, 2.0 * hi, hi)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.all((mid == lo) | (mid == hi)):
            break
        up = gubser_ideal(mid, r, q, T_hat0)[0] >= T_sw
        lo = np.where(up, mid, lo)
        hi = np.where(up, hi, mid)
    tau_f = 0.5 * (lo + hi)
    _, dT_dtau, dT_dr = _gubser_T_and_derivatives(tau_f, r, q, T_hat0)
    return tau_f, -np.column_stack([dT_dtau, dT_dr])


def gubser_freezeout_surface(T_sw: float, q: float = 1.0, T_hat0: float = 1.2,
                             tau0: float = 1.0, nodes: int = 200
                             ) -> dict[str, np.ndarray]:
    """The isotherm of :func:`gubser_freezeout` as rings for a Cooper-Frye integral over the
    azimuth: Gauss-Legendre nodes ``r`` in ``[0, r0]`` (:func:`gubser_freezeout_edge`), each
    ring one element at azimuth 0 holding its ``2 pi r dr``.

    Returns ``r`` [fm], ``tau`` (``tau_f``) [fm], ``dSigma`` ``(nodes, 3)`` covariant per unit
    rapidity [fm**3]: ``2 pi w r tau_f (1, -dtau_f/dr, 0)`` (``w`` the node's weight), and
    ``v`` ``(nodes, 2)``: ``(v_r(tau_f, r), 0)``. A spectrum integrated over the azimuth does
    not depend on where each ring's element sits in azimuth (the flow is radial)."""
    nodes = int(nodes)
    if nodes < 2:
        raise ConfigError(f"nodes must be >= 2, got {nodes!r}")
    r0 = gubser_freezeout_edge(T_sw, q, T_hat0, tau0)
    x, w = np.polynomial.legendre.leggauss(nodes)
    r = 0.5 * r0 * (x + 1.0)
    w = 0.5 * r0 * w
    tau_f, n = gubser_freezeout(r, T_sw, q, T_hat0, tau0)
    area = 2.0 * np.pi * w * r * tau_f
    dSigma = np.column_stack([area, area * n[:, 1] / n[:, 0], np.zeros(nodes)])
    v_r = gubser_ideal(tau_f, r, q, T_hat0)[1]
    return {"r": r, "tau": tau_f, "dSigma": dSigma,
            "v": np.column_stack([v_r, np.zeros(nodes)])}
