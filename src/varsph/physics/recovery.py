"""Special-relativistic primitive recovery (SPEC §6.4), c = 1, and its inverse, the forward
map primitive -> conserved (for initial conditions and tests).

Per-particle variables, all per unit base quantity ``nu_a`` (baryon number for
:class:`~varsph.physics.eos.SRIdealGas`, entropy for :class:`~varsph.physics.eos.ConformalGas`):

* ``N`` ``(N,)``: lab-frame density of the base quantity; ``n = N / gamma`` is the rest-frame one;
* ``S`` ``(N, d)``: canonical momentum per unit base, ``S = gamma w v``;
* ``e`` ``(N,)``: energy per unit base, ``e = gamma w - P / N = T^00 / N``. For the Gamma-law gas
  the energy formulation evolves ``e_tilde = e - 1`` so that the rest mass does not cancel;
* ``K`` ``(N,)``: the Gamma-law entropy constant ``P = K n**Gamma``, fixed in ideal flow.

Recovery solves for ``U = gamma |v|`` (entropy form) or for ``P`` (energy form) per particle in
compiled kernels; the dual-energy recovery :func:`recover_dual` picks one of the two per particle
by the explicit thermal-excess rule (energy form where ``e - sqrt(1 + S**2) >= eta e_tilde``).
Kernels return a per-particle status code; the Python wrappers raise
:class:`~varsph.errors.StateError` (unphysical or non-finite state, no root in the physical
bracket) or :class:`~varsph.errors.ConvergenceError` (iteration limit) naming the first bad
particle and its conserved values. Nothing is floored.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from ..engine.threads import SERIAL_BELOW, n_threads
from ..errors import ConfigError, ConvergenceError, StateError
from .eos import ConformalGas, SRIdealGas, conformal_temperature, sr_ideal_enthalpy
from .qcd_eos import TabulatedEOS, table_lnT

SREos = SRIdealGas | ConformalGas | TabulatedEOS

# Status codes returned by the compiled kernels (0 = recovered).
OK = 0
NON_FINITE = 1
NON_POSITIVE_DENSITY = 2
ACAUSAL = 3
BAD_ENTROPY = 4
NO_BRACKET = 5
NOT_CONVERGED = 6

_REASONS = {
    NON_FINITE: "non-finite conserved variables",
    NON_POSITIVE_DENSITY: "lab-frame density N <= 0",
    ACAUSAL: "e <= |S| or e < 1 (no subluminal state has this energy and momentum)",
    BAD_ENTROPY: "entropy constant K must be finite and >= 0",
    NO_BRACKET: "no pressure root in the physical bracket of SPEC 6.4",
    NOT_CONVERGED: "root finder did not converge",
}

_KIND_GAMMA = 0
_KIND_CONFORMAL = 1
_KIND_TABLE = 2
"""Compiled EOS kinds: Gamma-law (``par = Gamma``), conformal (``par = kappa``), tabulated
``mu_B = 0`` (``tab`` = :attr:`~varsph.physics.qcd_eos.TabulatedEOS.tab`)."""
_NO_TABLE = np.empty(0)
_EPS = np.finfo(np.float64).eps


@dataclass
class SRPrimitives:
    """Primitive variables recovered from the conserved ones. Arrays ``(N,)`` unless stated."""

    v: np.ndarray
    """Three-velocity ``(N, d)`` [c]."""
    gamma: np.ndarray
    """Lorentz factor ``(1 - v**2)**(-1/2)``."""
    U: np.ndarray
    """``gamma |v|`` (accurate also where ``1 - |v|`` is below rounding)."""
    n: np.ndarray
    """Rest-frame density of the base quantity, ``N / gamma``."""
    P: np.ndarray
    """Rest-frame pressure."""
    w: np.ndarray
    """Enthalpy per unit base quantity, ``(eps + P) / n``."""
    u: np.ndarray | None = None
    """Gamma-law: specific internal energy (rest mass excluded)."""
    T: np.ndarray | None = None
    """Conformal: temperature."""
    s: np.ndarray | None = None
    """Conformal: entropy density ``(eps + P) / T`` (equals ``n`` in the entropy form)."""
    iterations: int = 0
    """Largest number of root-finder iterations over the particles."""
    form: np.ndarray | None = None
    """Dual-energy recovery (:func:`recover_dual`): ``(N,)`` int8, 0 where the energy form was
    used, 1 where the entropy form was; ``None`` for a single-form recovery."""

    def particle_arrays(self) -> list[np.ndarray | None]:
        """The per-particle arrays (some may be ``None``)."""
        return [self.v, self.gamma, self.U, self.n, self.P, self.w, self.u, self.T, self.s,
                self.form]


@dataclass
class SRConserved:
    """Conserved variables per unit base quantity (forward map). Arrays ``(N,)`` unless stated."""

    N: np.ndarray
    """Lab-frame density ``gamma n``."""
    S: np.ndarray
    """Canonical momentum per unit base ``gamma w v``, ``(N, d)``."""
    e: np.ndarray
    """Energy per unit base ``gamma w - P / N``."""
    e_tilde: np.ndarray | None = None
    """Gamma-law: ``e - 1`` computed without cancelling the rest mass; ``None`` for conformal."""


# --------------------------------------------------------------------------------------------
# compiled kernels


@nb.njit(cache=True, inline="always")
def _norm_row(S, i):
    acc = 0.0
    for k in range(S.shape[1]):
        acc += S[i, k] * S[i, k]
    return np.sqrt(acc)


@nb.njit(cache=True, inline="always")
def _mu0_temperature(s, kind, par, tab):
    """``(T, c_s**2)`` of a ``mu = 0`` EOS at entropy density ``s`` (conformal or table)."""
    if kind == _KIND_TABLE:
        lnT, cs2 = table_lnT(np.log(s), tab)
        return np.exp(lnT), cs2
    return conformal_temperature(s, par), 1.0 / 3.0


@nb.njit(cache=True, inline="always")
def _g_entropy(U, N, s, K, kind, par, tab):
    """``g(U) = U w(N / gamma) - |S|`` and ``g'(U)`` (SPEC §6.4; SPEC_MILNE §4: ``g' = T (1 -
    v**2 c_s**2)`` at ``mu = 0``)."""
    gam = np.sqrt(1.0 + U * U)
    n = N / gam
    v2 = (U / gam) ** 2
    if kind == _KIND_GAMMA:
        w, h = sr_ideal_enthalpy(n, K, par)
        gp = w - (par - 1.0) * h * v2
    else:
        w, cs2 = _mu0_temperature(n, kind, par, tab)
        gp = w * (1.0 - v2 * cs2)
    return U * w - s, gp


@nb.njit(cache=True)
def _solve_U(N, s, K, kind, par, tab, tol, max_iter, U0):
    """Newton with bisection fallback for ``U`` on the bracket of SPEC §6.4, from ``U0`` where
    it lies inside the bracket (a nearby state's ``U``), else from the bracket's lower end.

    Returns ``(U, status, iterations)``. ``s = |S| > 0``.
    """
    if kind == _KIND_GAMMA:
        wN, _ = sr_ideal_enthalpy(N, K, par)
        lo = s / wN
        hi = s  # w >= 1
        if not hi > lo:
            return hi, OK, 0
        g_hi = 1.0
    else:
        lo = s / _mu0_temperature(N, kind, par, tab)[0]
        hi = 2.0 * lo
        g_hi, _ = _g_entropy(hi, N, s, K, kind, par, tab)
        for _ in range(2100):
            if g_hi > 0.0:
                break
            lo = hi
            hi = 2.0 * hi
            g_hi, _ = _g_entropy(hi, N, s, K, kind, par, tab)
        if not g_hi > 0.0:
            return hi, NO_BRACKET, 0
    U = U0 if lo < U0 < hi else lo
    for it in range(1, max_iter + 1):
        g, gp = _g_entropy(U, N, s, K, kind, par, tab)
        if g == 0.0:
            return U, OK, it
        if g < 0.0:
            lo = U
        else:
            hi = U
        dU = -g / gp
        Un = U + dU
        if not (lo < Un < hi):
            Un = 0.5 * (lo + hi)
            if not (lo < Un < hi):  # bracket down to adjacent floats
                return U, OK, it
        elif abs(dU) <= tol * Un:
            return Un, OK, it
        U = Un
    return U, NOT_CONVERGED, max_iter


@nb.njit(cache=True, inline="always")
def _input_status(N, s, K):
    """Status of one particle's recovery inputs: ``NON_FINITE``, ``NON_POSITIVE_DENSITY``
    (``N <= 0``), ``BAD_ENTROPY`` (``K < 0``) or ``OK``."""
    if not (np.isfinite(N) and np.isfinite(s) and np.isfinite(K)):
        return NON_FINITE
    if N <= 0.0:
        return NON_POSITIVE_DENSITY
    if K < 0.0:
        return BAD_ENTROPY
    return OK


@nb.njit(cache=True)
def _recover_entropy_rows(i0, i1, N, S, K, kind, par, tab, tol, max_iter, U0, v, lor, Uo, n,
                          q, status, iters):
    """Entropy-form recovery of the particles ``i0 <= i < i1`` (serial): fills every entry of
    their rows of ``v, gamma, U, n, q, status, iterations`` with ``q = w - 1 = Gamma u``
    (Gamma-law gas) or ``q = w = T`` (conformal gas) at the recovered ``n``. ``U0`` (``(N,)``
    or empty) starts each particle's Newton iterations."""
    d = S.shape[1]
    warm = U0.size == N.size
    for i in range(i0, i1):
        Ni = N[i]
        s = _norm_row(S, i)
        Ki = K[i]
        for k in range(d):
            v[i, k] = 0.0
        lor[i] = 1.0
        Uo[i] = 0.0
        n[i] = np.nan
        q[i] = np.nan
        iters[i] = 0
        status[i] = _input_status(Ni, s, Ki)
        if status[i] != OK:
            continue
        ni = Ni
        if s != 0.0:
            U, st, it = _solve_U(Ni, s, Ki, kind, par, tab, tol, max_iter,
                                 U0[i] if warm else 0.0)
            status[i] = st
            iters[i] = it
            gam = np.sqrt(1.0 + U * U)
            speed = U / gam
            for k in range(d):
                v[i, k] = S[i, k] / s * speed
            lor[i] = gam
            Uo[i] = U
            ni = Ni / gam
        n[i] = ni
        if kind == _KIND_GAMMA:
            q[i] = sr_ideal_enthalpy(ni, Ki, par)[1]
        else:
            q[i] = _mu0_temperature(ni, kind, par, tab)[0]


@nb.njit(cache=True, parallel=True)
def _recover_entropy_kernel(N, S, K, kind, par, tab, tol, max_iter, U0, nt, v, lor, Uo, n, q,
                            status, iters):
    """:func:`_recover_entropy_rows` for all particles on ``nt`` threads."""
    m = N.size
    chunk = (m + nt - 1) // nt
    for t in nb.prange(nt):
        _recover_entropy_rows(t * chunk, min(m, (t + 1) * chunk), N, S, K, kind, par, tab,
                              tol, max_iter, U0, v, lor, Uo, n, q, status, iters)


@nb.njit(cache=True, inline="always")
def _f_energy(P, N, s, m, et, G):
    """Energy-form residual ``f(P) = (Gamma - 1) n u - P`` of SPEC §6.4; ``m = e - |S| > 0``.

    Returns ``(f, gamma, U**2)``.
    """
    pn = P / N
    a = m + pn  # Q - |S|
    b = a + 2.0 * s  # Q + |S|
    U2 = s * s / (a * b)
    gam = np.sqrt(1.0 + U2)
    n = N / gam
    u = (et + pn) / gam - U2 / (gam * (gam + 1.0)) - pn * gam
    return (G - 1.0) * n * u - P, gam, U2


@nb.njit(cache=True)
def _brent_energy(a, b, fa, fb, N, s, m, et, G, xtol, rtol, max_iter):
    """Brent's method (the zeroin variant of scipy's ``brentq``) for :func:`_f_energy` on a
    bracket ``[a, b]`` with ``fa * fb <= 0``. Returns ``(root, status, iterations)``."""
    xpre, xcur = a, b
    fpre, fcur = fa, fb
    if fpre == 0.0:
        return xpre, OK, 0
    if fcur == 0.0:
        return xcur, OK, 0
    xblk = 0.0
    fblk = 0.0
    spre = 0.0
    scur = 0.0
    for it in range(1, max_iter + 1):
        if fpre != 0.0 and fcur != 0.0 and ((fpre < 0.0) != (fcur < 0.0)):
            xblk = xpre
            fblk = fpre
            spre = xcur - xpre
            scur = spre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = 0.5 * (xtol + rtol * abs(xcur))
        sbis = 0.5 * (xblk - xcur)
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur, OK, it
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # secant
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # inverse quadratic interpolation
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2.0 * abs(stry) < min(abs(spre), 3.0 * abs(sbis) - delta):
                spre = scur
                scur = stry
            else:
                spre = sbis
                scur = sbis
        else:
            spre = sbis
            scur = sbis
        xpre = xcur
        fpre = fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0.0 else -delta
        fcur, _, _ = _f_energy(xcur, N, s, m, et, G)
    return xcur, NOT_CONVERGED, max_iter


@nb.njit(cache=True)
def _energy_point(Ni, s, eti, G, max_iter):
    """Energy-form Gamma-law recovery of one particle (SPEC §6.4): ``(P, gamma, U**2, status,
    iterations)`` from ``N``, ``s = |S|`` and ``e_tilde``; ``N``, ``s``, ``e_tilde`` finite, ``N > 0``."""
    marg = (eti - s) + 1.0  # e - |S|, without rounding 1 + e_tilde first
    if eti < 0.0 or not marg > 0.0:
        return np.nan, 1.0, 0.0, ACAUSAL, 0
    lo = max(0.0, -Ni * marg)  # = 0 once e > |S|
    hi = (G - 1.0) * Ni * eti
    flo, _, _ = _f_energy(lo, Ni, s, marg, eti, G)
    if hi > lo:
        fhi, _, _ = _f_energy(hi, Ni, s, marg, eti, G)
    else:
        fhi = flo
    # f(hi) = 0 exactly at rest (u = e_tilde) and f(lo) = 0 for cold gas (u = 0): a
    # bracket end that misses the sign by rounding (|f| <~ eps hi) is the root itself.
    ftol = 16.0 * _EPS * hi
    if 0.0 < fhi <= ftol:
        fhi = 0.0
    if -ftol <= flo < 0.0:
        flo = 0.0
    if flo < 0.0 or fhi > 0.0 or not (np.isfinite(flo) and np.isfinite(fhi)):
        return np.nan, 1.0, 0.0, NO_BRACKET, 0
    if hi > lo:
        Pi, st, it = _brent_energy(lo, hi, flo, fhi, Ni, s, marg, eti, G, _EPS * hi, 4.0 * _EPS,
                                   max_iter)
    else:
        Pi, st, it = lo, OK, 0
    _, gam, U2 = _f_energy(Pi, Ni, s, marg, eti, G)
    return Pi, gam, U2, st, it


@nb.njit(cache=True, inline="always")
def _energy_row(i, Ni, s, eti, G, max_iter, S, v, lor, Uo, n, P, status, iters):
    """Energy-form recovery of particle ``i`` (Gamma-law, ``_energy_point``) into its rows of
    ``v, gamma, U, n, P, status, iterations`` (left as they are where there is no root)."""
    Pi, gam, U2, st, it = _energy_point(Ni, s, eti, G, max_iter)
    status[i] = st
    iters[i] = it
    if st == ACAUSAL or st == NO_BRACKET:
        return
    Q = 1.0 + eti + Pi / Ni
    for k in range(S.shape[1]):
        v[i, k] = S[i, k] / Q
    lor[i] = gam
    Uo[i] = np.sqrt(U2)
    n[i] = Ni / gam
    P[i] = Pi


@nb.njit(cache=True, parallel=True)
def _recover_energy_gamma_kernel(N, S, et, G, max_iter, nt):
    """Energy-form Gamma-law recovery: ``(v, gamma, U, n, P, status, iterations)``."""
    m_p, d = S.shape
    v = np.zeros((m_p, d))
    lor = np.ones(m_p)
    Uo = np.zeros(m_p)
    n = np.full(m_p, np.nan)
    P = np.full(m_p, np.nan)
    status = np.zeros(m_p, dtype=np.int8)
    iters = np.zeros(m_p, dtype=np.int32)
    chunk = (m_p + nt - 1) // nt
    for t in nb.prange(nt):
        for i in range(t * chunk, min(m_p, (t + 1) * chunk)):
            Ni = N[i]
            s = _norm_row(S, i)
            eti = et[i]
            status[i] = NON_FINITE if not np.isfinite(eti) else _input_status(Ni, s, 0.0)
            if status[i] != OK:
                continue
            _energy_row(i, Ni, s, eti, G, max_iter, S, v, lor, Uo, n, P, status, iters)
    return v, lor, Uo, n, P, status, iters


@nb.njit(cache=True, inline="always")
def _cold_excess(s, eti):
    """``e - sqrt(1 + |S|**2)``: the energy per base above that of dust (``P = 0``) with the same
    momentum (SPEC §6.2 with ``w = 1``: ``S = U``, ``e = gamma``), from ``s = |S|`` and
    ``e_tilde = e - 1`` without cancelling the rest mass. It is ``>= 0`` for every physical
    Gamma-law state (``e**2 - S**2 >= 1``, SPEC §6.4) and is the energy-form recovery's thermal
    signal: ``u`` is recovered to about ``eps_mach e_tilde / cold_excess`` relative."""
    return eti - s * s / (1.0 + np.sqrt(1.0 + s * s))


@nb.njit(cache=True, parallel=True)
def _recover_dual_gamma_kernel(N, S, et, K, G, eta, tol, max_iter, nt):
    """Dual-energy Gamma-law recovery (SPEC §6.4 "dual-energy switch", :func:`recover_dual`): the
    energy form where ``_cold_excess(|S|, e_tilde) >= eta e_tilde``, else the entropy form from
    ``(N, S, K)``.

    Returns ``(v, gamma, U, n, P, form, status, iterations)``; ``form`` is 0 (energy) or 1
    (entropy). There is no fallback: a particle whose chosen form fails keeps its status code.
    """
    m_p, d = S.shape
    v = np.zeros((m_p, d))
    lor = np.ones(m_p)
    Uo = np.zeros(m_p)
    n = np.full(m_p, np.nan)
    P = np.full(m_p, np.nan)
    form = np.zeros(m_p, dtype=np.int8)
    status = np.zeros(m_p, dtype=np.int8)
    iters = np.zeros(m_p, dtype=np.int32)
    chunk = (m_p + nt - 1) // nt
    for t in nb.prange(nt):
        for i in range(t * chunk, min(m_p, (t + 1) * chunk)):
            Ni = N[i]
            s = _norm_row(S, i)
            eti = et[i]
            Ki = K[i]
            status[i] = NON_FINITE if not np.isfinite(eti) else _input_status(Ni, s, Ki)
            if status[i] != OK:
                continue
            if eti < 0.0:  # e < 1: below the rest mass, no state in either form
                status[i] = ACAUSAL
                continue
            if _cold_excess(s, eti) >= eta * eti:  # hot enough: energy form (conservative)
                _energy_row(i, Ni, s, eti, G, max_iter, S, v, lor, Uo, n, P, status, iters)
                continue
            form[i] = 1  # cold and fast: entropy form from K
            if s == 0.0:
                n[i] = Ni
                P[i] = Ki * Ni**G
                continue
            U, st, it = _solve_U(Ni, s, Ki, _KIND_GAMMA, G, _NO_TABLE, tol, max_iter, 0.0)
            status[i] = st
            iters[i] = it
            gam = np.sqrt(1.0 + U * U)
            speed = U / gam
            for k in range(d):
                v[i, k] = S[i, k] / s * speed
            lor[i] = gam
            Uo[i] = U
            n[i] = Ni / gam
            P[i] = Ki * n[i] ** G
    return v, lor, Uo, n, P, form, status, iters


# --------------------------------------------------------------------------------------------
# Python wrappers


def _threads(n: int) -> int:
    return 1 if n < SERIAL_BELOW else n_threads()


def _as_state(N: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    N = np.ascontiguousarray(N, dtype=np.float64)
    S = np.ascontiguousarray(S, dtype=np.float64)
    if N.ndim != 1:
        raise ConfigError(f"N must have shape (N,), got {N.shape}")
    if S.ndim != 2 or S.shape[0] != N.shape[0] or not 1 <= S.shape[1] <= 3:
        raise ConfigError(f"S must have shape ({N.shape[0]}, d) with d in 1..3, got {S.shape}")
    return N, S


def _per_particle(name: str, x: np.ndarray, n: int) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.shape != (n,):
        raise ConfigError(f"{name} must have shape ({n},), got {x.shape}")
    return x


def _raise_first(status: np.ndarray, N: np.ndarray, S: np.ndarray, extra: dict[str, np.ndarray],
                 form: str) -> None:
    """Raise for the first particle whose status is not OK, naming its conserved values."""
    bad = np.flatnonzero(status)
    if bad.size == 0:
        return
    i = int(bad[0])
    code = int(status[i])
    values = [f"N={float(N[i])!r}", f"|S|={float(np.sqrt(np.sum(S[i] ** 2)))!r}"]
    values += [f"{k}={float(v[i])!r}" for k, v in extra.items()]
    more = f" ({bad.size - 1} more particles failed)" if bad.size > 1 else ""
    msg = (f"particle {i}: {form} primitive recovery failed: {_REASONS[code]}; "
           f"{', '.join(values)}{more}")
    if code == NOT_CONVERGED:
        raise ConvergenceError(msg)
    raise StateError(msg)


def _check_eos(eos: object) -> None:
    if not isinstance(eos, SRIdealGas | ConformalGas | TabulatedEOS):
        raise ConfigError(f"eos must be SRIdealGas, ConformalGas or TabulatedEOS, got {eos!r}")


def recover_entropy(N: np.ndarray, S: np.ndarray, eos: SREos, K: np.ndarray | None = None, *,
                    tol: float = 1e-8, max_iter: int = 100,
                    guess: np.ndarray | None = None) -> SRPrimitives:
    """Entropy-form conserved -> primitive recovery (SPEC §6.4, ideal flow).

    Solves ``g(U) = U w(N / sqrt(1 + U**2)) - |S| = 0`` for ``U = gamma |v|`` by Newton's method
    with a bisection fallback on ``[|S| / w(N), U_hi]`` (``U_hi = |S|`` for the Gamma-law gas;
    found by doubling for the conformal gas).

    Parameters
    ----------
    N:
        ``(N,)`` lab-frame density of the base quantity, ``> 0``.
    S:
        ``(N, d)`` canonical momentum per unit base quantity.
    eos:
        :class:`SRIdealGas` (then ``K`` is required) or :class:`ConformalGas` (``K`` not given;
        the base quantity is the entropy, so ``n = s``).
    K:
        ``(N,)`` entropy constants ``P = K n**Gamma``, ``>= 0``.
    tol:
        Stop when a Newton step satisfies ``|dU| <= tol U``. The step is applied: Newton's
        method converges quadratically, so the relative error is then of order ``tol**2``
        (``U g''/ g'`` is of order one for both gases), at the default ``1e-8`` rounding level;
        a tighter ``tol`` costs an iteration that changes nothing.
    max_iter:
        Iteration limit; exceeding it raises :class:`ConvergenceError`.
    guess:
        ``(N,)`` starting values of ``U`` (e.g. :attr:`SRPrimitives.U` of a nearby state: an
        integrator's previous iterate); each is used where it lies inside the bracket. The
        result is the same root to rounding (the iterations stop at ``tol``).

    Raises
    ------
    StateError
        Non-finite input, ``N <= 0`` or ``K < 0``; the message names the first such particle.
    ConvergenceError
        No convergence within ``max_iter``.
    """
    _check_eos(eos)
    N, S = _as_state(N, S)
    m = N.shape[0]
    if isinstance(eos, SRIdealGas):
        if K is None:
            raise ConfigError("recover_entropy with SRIdealGas needs the entropy constants K")
        Kp = _per_particle("K", K, m)
        kind, par, tab = _KIND_GAMMA, eos.gamma, _NO_TABLE
    else:
        if K is not None:
            raise ConfigError(f"recover_entropy with {type(eos).__name__} takes no K (n is the "
                              "entropy density)")
        Kp = np.zeros(m)
        if isinstance(eos, TabulatedEOS):
            kind, par, tab = _KIND_TABLE, 0.0, eos.tab
        else:
            kind, par, tab = _KIND_CONFORMAL, eos.kappa, _NO_TABLE
    U0 = np.empty(0) if guess is None else _per_particle("guess", guess, m)
    # (outputs allocated here and filled row by row: on one thread the serial rows function
    # itself, which is faster there than the parallel kernel, measured: docs/engine.md)
    out = (np.empty(S.shape), np.empty(m), np.empty(m), np.empty(m), np.empty(m),
           np.empty(m, dtype=np.int8), np.empty(m, dtype=np.int32))
    nt = _threads(m)
    args = (N, S, Kp, kind, par, tab, float(tol), int(max_iter), U0)
    if nt == 1:
        _recover_entropy_rows(0, m, *args, *out)
    else:
        _recover_entropy_kernel(*args, nt, *out)
    v, lor, U, n, q, status, iters = out
    _raise_first(status, N, S, {"K": Kp} if kind == _KIND_GAMMA else {}, "entropy-form")
    it = int(iters.max()) if m else 0
    if kind == _KIND_GAMMA:  # q = w - 1 = Gamma u, u = K n**(Gamma - 1) / (Gamma - 1)
        u = q / eos.gamma
        return SRPrimitives(v=v, gamma=lor, U=U, n=n, P=eos.pressure(n, u), w=1.0 + q, u=u,
                            iterations=it)
    P = eos.pressure_of_entropy(n) if kind == _KIND_TABLE else eos.pressure(q)
    return SRPrimitives(v=v, gamma=lor, U=U, n=n, P=P, w=q, T=q, s=n.copy(), iterations=it)


def recover_energy(N: np.ndarray, S: np.ndarray, eos: SREos, *, e_tilde: np.ndarray | None = None,
                   e: np.ndarray | None = None, max_iter: int = 200) -> SRPrimitives:
    """Energy-form conserved -> primitive recovery (SPEC §6.4; needed with dissipation).

    Gamma-law gas: Brent's method for the root of ``f(P) = (Gamma - 1) n u - P`` on
    ``[max(0, N(|S| - 1 - e_tilde)), (Gamma - 1) N e_tilde]``. Pass ``e_tilde = e - 1`` (the
    evolved variable; passing ``e`` instead loses ``~eps_mach / e_tilde`` of relative precision
    to the rest mass). Expected error ``~gamma**2 eps_mach`` (SPEC: 1.5e-9 for hot states); cold,
    fast states (``u << gamma - 1``) lose most digits of ``u`` and ``P``: use the entropy form.

    Conformal gas: closed form with ``x = |S| / e``: ``|v| = 3x / (2 + sqrt(4 - 3x**2))``,
    ``eps = 3 N e / (4 gamma**2 - 1)``, ``T = (eps / f)**(1/4)``; ``n = N / gamma`` is the
    density of the base label and ``s = (eps + P) / T`` the entropy density. Pass ``e``.

    Parameters
    ----------
    N, S:
        ``(N,)`` lab-frame density, ``(N, d)`` canonical momentum per unit base.
    eos:
        :class:`SRIdealGas` or :class:`ConformalGas`.
    e_tilde, e:
        ``(N,)`` energy per unit base without (``e_tilde``, Gamma-law only) or with the rest mass.
    max_iter:
        Brent iteration limit (Gamma-law); exceeding it raises :class:`ConvergenceError`.

    Raises
    ------
    StateError
        Non-finite input, ``N <= 0``, ``e <= |S|`` (or ``e < 1`` for the Gamma-law gas), or no
        root in the physical bracket; the message names the first such particle and its
        ``N, |S|, e``.
    ConvergenceError
        Brent did not converge within ``max_iter``.
    """
    _check_eos(eos)
    N, S = _as_state(N, S)
    m = N.shape[0]
    if isinstance(eos, ConformalGas):
        if e_tilde is not None or e is None:
            raise ConfigError("recover_energy with ConformalGas takes e (there is no rest mass)")
        return _recover_energy_conformal(N, S, _per_particle("e", e, m), eos)
    if (e is None) == (e_tilde is None):
        raise ConfigError("recover_energy with SRIdealGas takes exactly one of e_tilde or e")
    et = _per_particle("e_tilde", e_tilde, m) if e_tilde is not None else _per_particle("e", e, m) - 1.0
    v, lor, U, n, P, status, iters = _recover_energy_gamma_kernel(N, S, et, eos.gamma, int(max_iter),
                                                                  _threads(m))
    _raise_first(status, N, S, {"e": 1.0 + et, "e_tilde": et}, "energy-form")
    u = P / ((eos.gamma - 1.0) * n)
    return SRPrimitives(v=v, gamma=lor, U=U, n=n, P=P, w=eos.enthalpy(u), u=u,
                        iterations=int(iters.max()) if m else 0)


DUAL_ENERGY_ETA = 1e-3
"""Default threshold ``eta`` of the dual-energy switch (:func:`recover_dual`): the energy form is
used where the thermal excess is at least ``eta`` of ``e_tilde``. As in the dual-energy schemes of
grid codes (Bryan et al. 1995, ``eta_1 = 1e-3``)."""


def recover_dual(N: np.ndarray, S: np.ndarray, eos: SRIdealGas, *, e_tilde: np.ndarray,
                 K: np.ndarray, eta: float = DUAL_ENERGY_ETA, tol: float = 1e-8,
                 max_iter: int = 200) -> SRPrimitives:
    """Dual-energy conserved -> primitive recovery of the Gamma-law gas (SPEC §6.4: "use the
    entropy formulation, or a dual-energy switch, there").

    The state carries both the energy per base ``e_tilde = e - 1`` (evolved conservatively) and
    the entropy constant ``K`` (``P = K n**Gamma``, evolved by the viscous heating, SPEC §7). Per
    particle, from the conserved state alone, with the thermal excess over dust of the same
    momentum ``X = e - sqrt(1 + |S|**2)`` (``>= 0`` for physical states, SPEC §6.4):

    * ``X >= eta e_tilde``: the energy form (:func:`recover_energy`, Brent on ``f(P)``);
    * ``X < eta e_tilde``: the entropy form (:func:`recover_entropy`, ``U`` from ``(N, S, K)``).

    ``X / e_tilde`` is the fraction of ``e - 1`` that is thermal. The energy form recovers ``u``
    from that fraction, so rounding (and any truncation error of the time integration) in ``e`` is
    amplified by ``e_tilde / X``: a cold inflow with Lorentz factor ``W`` and ``u << 1`` has
    ``X / e_tilde ~ Gamma u``, and the energy form fails there (``e <= |S|``, no pressure root) once
    ``W`` is large. At rest ``X = e_tilde``, so the energy form is always used for gas at rest and
    for hot gas. For ultra-relativistic gas ``X / e_tilde`` falls like ``gamma**-2`` even when it is
    hot (``~ u / gamma**2`` for ``u << 1``, ``~ 0.1 / gamma**2`` for ``u >> 1``), so fast gas with
    ``gamma >~ 10`` is recovered in the entropy form: exact for ideal flow, and heated by the
    viscosity through ``K``. A state with ``X < 0`` (``e`` below the dust energy, which the energy
    form cannot invert; the explicit update of ``e`` lags there) is also recovered in the entropy
    form. ``eta = 0`` is the energy form wherever ``X >= 0``. There is no fallback between the
    forms: a particle whose chosen form fails raises, and so does ``e < 1``.

    Parameters
    ----------
    N, S:
        ``(N,)`` lab-frame density, ``(N, d)`` canonical momentum per unit base.
    eos:
        :class:`SRIdealGas`.
    e_tilde:
        ``(N,)`` energy per base without the rest mass, ``e - 1``.
    K:
        ``(N,)`` entropy constants, ``>= 0``.
    eta:
        Threshold of the switch, in ``[0, 1)``.
    tol, max_iter:
        Newton tolerance of the entropy form (:func:`recover_entropy`) and the iteration limit of
        either form.

    Returns
    -------
    :class:`SRPrimitives` with ``form`` set: ``(N,)`` int8, 0 where the energy form was used,
    1 where the entropy form was.

    Raises
    ------
    StateError
        Non-finite input, ``N <= 0``, ``K < 0``, or a particle whose chosen form finds no state
        (``e <= |S|``, no pressure root); the message names the first such particle.
    ConvergenceError
        No convergence within ``max_iter``.
    """
    if not isinstance(eos, SRIdealGas):
        raise ConfigError(f"recover_dual needs the Gamma-law gas (SRIdealGas), got {eos!r}")
    if not (isinstance(eta, int | float) and 0.0 <= eta < 1.0):
        raise ConfigError(f"dual_energy threshold eta must be in [0, 1), got {eta!r}")
    N, S = _as_state(N, S)
    m = N.shape[0]
    et = _per_particle("e_tilde", e_tilde, m)
    Kp = _per_particle("K", K, m)
    v, lor, U, n, P, form, status, iters = _recover_dual_gamma_kernel(
        N, S, et, Kp, eos.gamma, float(eta), float(tol), int(max_iter), _threads(m))
    bad = np.flatnonzero(status)
    if bad.size:
        i = bad[0]
        if not et[i] >= 0.0:
            chosen = "e_tilde < 0, before the switch"
        else:
            chosen = (f"{'entropy' if form[i] else 'energy'} form, chosen by e - sqrt(1 + S^2) "
                      f"{'<' if form[i] else '>='} {eta:g} e_tilde")
        _raise_first(status, N, S, {"e": 1.0 + et, "e_tilde": et, "K": Kp}, f"dual-energy ({chosen})")
    u = P / ((eos.gamma - 1.0) * n)
    return SRPrimitives(v=v, gamma=lor, U=U, n=n, P=P, w=eos.enthalpy(u), u=u,
                        iterations=int(iters.max()) if m else 0, form=form)


def _recover_energy_conformal(N: np.ndarray, S: np.ndarray, e: np.ndarray,
                              eos: ConformalGas) -> SRPrimitives:
    """Closed-form conformal recovery (SPEC §6.4), written to keep ``1 - |v|`` accurate."""
    s = np.sqrt(np.sum(S * S, axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        marg = e - s
        status = np.zeros(N.shape[0], dtype=np.int8)
        status[~(marg > 0.0)] = ACAUSAL
        status[~(N > 0.0)] = NON_POSITIVE_DENSITY
        status[~(np.isfinite(N) & np.isfinite(s) & np.isfinite(e))] = NON_FINITE
    _raise_first(status, N, S, {"e": e}, "energy-form (conformal)")
    x = s / e
    dm = marg / e  # 1 - x, without the cancellation of 1 - s/e
    R = np.sqrt(1.0 + dm * (6.0 - 3.0 * dm))  # sqrt(4 - 3 x**2)
    speed = 3.0 * x / (2.0 + R)
    # 1 - |v| = (R - 1 + 3 dm) / (2 + R), with R - 1 = 3 dm (2 - dm) / (R + 1)
    one_minus_v = 3.0 * dm * ((2.0 - dm) / (R + 1.0) + 1.0) / (2.0 + R)
    g2 = 1.0 / (one_minus_v * (1.0 + speed))
    lor = np.sqrt(g2)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.where(s[:, None] > 0.0, S / s[:, None], 0.0) * speed[:, None]
    eps = 3.0 * N * e / (4.0 * g2 - 1.0)
    T = eos.temperature_from_energy_density(eps)
    P = eps / 3.0
    return SRPrimitives(v=v, gamma=lor, U=lor * speed, n=N / lor, P=P, w=T, T=T,
                        s=eos.entropy_density(T))


def lorentz_factor(v: np.ndarray) -> np.ndarray:
    """``gamma = 1 / sqrt((1 - |v|)(1 + |v|))`` for ``(N, d)`` velocities; ``(N,)``."""
    speed = np.sqrt(np.sum(np.asarray(v, dtype=np.float64) ** 2, axis=-1))
    return 1.0 / np.sqrt((1.0 - speed) * (1.0 + speed))


def conserved_from_primitive(eos: SREos, v: np.ndarray, n: np.ndarray | None = None,
                             u: np.ndarray | None = None, T: np.ndarray | None = None) -> SRConserved:
    """Forward map primitive -> conserved (SPEC §6.2): ``N = gamma n``, ``S = gamma w v``,
    ``e = gamma w - P / N``.

    Parameters
    ----------
    eos:
        :class:`SRIdealGas` (needs ``n``, ``u``) or :class:`ConformalGas` (needs ``T``; ``n``
        defaults to the entropy density ``s(T)``, as in ideal flow with the entropy base).
    v:
        ``(N, d)`` three-velocity, ``|v| < 1``.
    n, u, T:
        ``(N,)`` rest-frame base density, specific internal energy (``>= 0``), temperature.
    """
    _check_eos(eos)
    v = np.asarray(v, dtype=np.float64)
    if v.ndim != 2:
        raise ConfigError(f"v must have shape (N, d), got {v.shape}")
    speed = np.sqrt(np.sum(v * v, axis=1))
    bad = np.flatnonzero(~(speed < 1.0))
    if bad.size:
        i = int(bad[0])
        raise StateError(f"particle {i}: speed must be < 1 (c = 1), got |v|={speed[i]!r}")
    lor = 1.0 / np.sqrt((1.0 - speed) * (1.0 + speed))
    if isinstance(eos, SRIdealGas):
        if n is None or u is None or T is not None:
            raise ConfigError("conserved_from_primitive with SRIdealGas takes n and u")
        n = np.asarray(n, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        for name, x, ok in (("n", n, n > 0.0), ("u", u, u >= 0.0)):
            bad = np.flatnonzero(~(ok & np.isfinite(x)))
            if bad.size:
                i = int(bad[0])
                raise StateError(f"particle {i}: {name} must be finite and "
                                 f"{'> 0' if name == 'n' else '>= 0'}, got {x[i]!r}")
        g = eos.gamma
        w = eos.enthalpy(u)
        P = eos.pressure(n, u)
        N = lor * n
        pN = P / N
        U2 = (lor * speed) ** 2
        e_tilde = U2 / (lor + 1.0) + lor * g * u - pN  # gamma w - P/N - 1, gamma - 1 = U^2/(gamma+1)
        return SRConserved(N=N, S=(lor * w)[:, None] * v, e=lor * w - pN, e_tilde=e_tilde)
    if T is None or u is not None:
        raise ConfigError("conserved_from_primitive with ConformalGas takes T (and optionally n)")
    T = np.asarray(T, dtype=np.float64)
    bad = np.flatnonzero(~((T > 0.0) & np.isfinite(T)))
    if bad.size:
        i = int(bad[0])
        raise StateError(f"particle {i}: T must be finite and > 0, got {T[i]!r}")
    n = eos.entropy_density(T) if n is None else np.asarray(n, dtype=np.float64)
    N = lor * n
    return SRConserved(N=N, S=(lor * T)[:, None] * v, e=lor * T - eos.pressure(T) / N)


# --------------------------------------------------------------------------------------------
