"""The QCD equation of state at ``mu_B = 0`` (SPEC_MILNE §5): the HotQCD 2014 lattice
parametrisation, a hadron resonance gas from the PDG list, their join through the trace
anomaly, and its table in ``ln s`` for compiled O(1) lookup (:class:`TabulatedEOS`).

Dimensionless functions of ``T`` [GeV]: ``p = P/T**4``, the trace anomaly ``I = (eps - 3P)/T**4
= T dp/dT``, ``eps/T**4 = I + 3p``, ``s/T**3 = I + 4p`` and
``c_s**2 = (s/T**3) / (3 s/T**3 + dI/dlnT + 4 I)``. The table and everything the hydrodynamics
reads are in the units of the Milne formulation: ``T`` in 1/fm, ``s`` in 1/fm**3, ``P`` in
1/fm**4 (``hbar = c = 1``; :data:`~varsph.physics.eos.HBARC` converts).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import zipfile
from typing import Any

import numba as nb
import numpy as np

from ..cache import cache_dir, save_npz
from ..errors import ConfigError, StateError
from .eos import HBARC

# ---------------------------------------------------------------------------- HotQCD 2014
HOTQCD_TC = 0.154
"""``T_c`` [GeV] of the HotQCD 2014 parametrisation."""
_HOTQCD = {"ct": 3.8706, "t0": 0.9761, "an": -8.7704, "bn": 3.9200, "cn": 0.0, "dn": 0.3419,
           "ad": -1.2600, "bd": 0.8425, "cd": 0.0, "dd": -0.0475}
"""Bazavov et al., PRD 90 094503 (2014), Eq. (16) and Table II (SPEC_MILNE §5.1)."""
_P_ID = 95.0 * np.pi**2 / 180.0


def hotqcd_p(T: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(p, dp/dt, d2p/dt2)`` of the HotQCD 2014 parametrisation (SPEC_MILNE §5.1) at
    ``t = T / T_c``, ``T`` [GeV]; analytic. Valid for ``T >~ 0.13`` GeV."""
    c = _HOTQCD
    t = np.asarray(T, dtype=np.float64) / HOTQCD_TC
    th = np.tanh(c["ct"] * (t - c["t0"]))
    g = 0.5 * (1.0 + th)
    g1 = 0.5 * c["ct"] * (1.0 - th * th)
    g2 = -c["ct"] ** 2 * th * (1.0 - th * th)

    def poly(a0, a, b, cc, d):
        f = a0 + a / t + b / t**2 + cc / t**3 + d / t**4
        f1 = -a / t**2 - 2.0 * b / t**3 - 3.0 * cc / t**4 - 4.0 * d / t**5
        f2 = 2.0 * a / t**3 + 6.0 * b / t**4 + 12.0 * cc / t**5 + 20.0 * d / t**6
        return f, f1, f2

    N, N1, N2 = poly(_P_ID, c["an"], c["bn"], c["cn"], c["dn"])
    D, D1, D2 = poly(1.0, c["ad"], c["bd"], c["cd"], c["dd"])
    R = N / D
    R1 = (N1 * D - N * D1) / D**2
    R2 = (N2 * D - N * D2) / D**2 - 2.0 * D1 * (N1 * D - N * D1) / D**3
    return g * R, g1 * R + g * R1, g2 * R + 2.0 * g1 * R1 + g * R2


def hotqcd(T: np.ndarray) -> dict[str, np.ndarray]:
    """The HotQCD 2014 EOS at ``T`` [GeV]: ``p = P/T**4``, ``I``, ``e = eps/T**4``,
    ``s = s/T**3``, ``cs2`` and ``dI_dlnT`` (SPEC_MILNE §5.1), dimensionless."""
    t = np.asarray(T, dtype=np.float64) / HOTQCD_TC
    p, p1, p2 = hotqcd_p(T)
    I = t * p1
    dI = t * p1 + t * t * p2  # dI/dln T
    return _thermo(p, I, dI)


def _thermo(p, I, dI):
    s = I + 4.0 * p
    return {"p": p, "I": I, "e": I + 3.0 * p, "s": s, "cs2": s / (3.0 * s + dI + 4.0 * I),
            "dI_dlnT": dI}


# ---------------------------------------------------------------------------- hadron gas
HRG_MASS_CUT = 2.0
"""Default mass cut-off [GeV] of the hadron resonance gas's species."""


def pdg_hadrons(mass_cut: float = HRG_MASS_CUT) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(masses [GeV], degeneracies 2J + 1, statistics +1 boson / -1 fermion)`` of the PDG
    hadrons lighter than ``mass_cut`` in the ``particle`` package's table: every hadron with
    a mass and a spin, particles and antiparticles and each charge state counted once, the
    mixtures K0_S and K0_L left out (K0 and its antiparticle are there)."""
    try:
        from particle import Particle  # (imported when used: the table loads in 0.2 s)
    except ImportError:  # pragma: no cover - a dependency
        raise ConfigError("the hadron resonance gas needs the 'particle' package") from None
    found = Particle.findall(lambda q: q.pdgid.is_hadron and q.mass is not None
                             and q.mass < 1000.0 * mass_cut and q.J is not None
                             and abs(int(q.pdgid)) not in (130, 310))
    m = np.array([q.mass / 1000.0 for q in found])
    g = np.array([2.0 * q.J + 1.0 for q in found])
    eta = np.array([-1.0 if q.pdgid.is_baryon else 1.0 for q in found])
    return m, g, eta


def hadron_gas(T: np.ndarray, species: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
               terms: int = 60) -> dict[str, np.ndarray]:
    """The ideal hadron resonance gas at ``T`` [GeV] (zero-width resonances, quantum
    statistics as ``terms`` terms of the Bessel series):
    ``p = sum g/(2 pi**2) sum_k eta**(k+1) (m/T)**2 / k**2 K_2(k m/T)``,
    ``I = sum g/(2 pi**2) sum_k eta**(k+1) (m/T)**3 / k K_1(k m/T)``, and the rest as
    :func:`hotqcd` (``dI/dlnT`` from ``dK_1``)."""
    from scipy.special import kv

    m, g, eta = pdg_hadrons() if species is None else species
    T = np.atleast_1d(np.asarray(T, dtype=np.float64))
    x = m[:, None] / T[None, :]  # (species, T)
    p = np.zeros(T.shape)
    I = np.zeros(T.shape)
    dI = np.zeros(T.shape)
    x_min = x.min(axis=1)
    for k in range(1, terms + 1):
        use = k * x_min < 40.0  # (exp(-40): the later terms of this species are below rounding)
        if not use.any():
            break
        x_k = x[use]
        sign = eta[use][:, None] ** (k + 1)
        kx = k * x_k
        w = g[use][:, None] * sign / (2.0 * np.pi**2)
        k1 = kv(1, kx)
        p += np.sum(w * x_k**2 / k**2 * kv(2, kx), axis=0)
        I += np.sum(w * x_k**3 / k * k1, axis=0)
        # d/dlnT of x**3 K_1(k x) with dx/dlnT = -x: -3 x**3 K_1 - x**3 k x K_1'(kx),
        # K_1'(z) = -K_0(z) - K_1(z) / z
        dI += np.sum(w / k * (-3.0 * x_k**3 * k1 + x_k**3 * kx * (kv(0, kx) + k1 / kx)), axis=0)
    return _thermo(p, I, dI)


# ---------------------------------------------------------------------------- the join
JOIN_WINDOW = (0.165, 0.200)
"""Default join window ``[T_a, T_b]`` [GeV] (Bernhard/Duke, SPEC_MILNE §5.3)."""


class JoinedQCD:
    """The HRG below ``T_a`` joined to HotQCD 2014 above ``T_b`` through the trace anomaly
    (SPEC_MILNE §5.3): ``I`` from the HRG for ``T < T_a``, from HotQCD for ``T > T_b``, and on
    the window the polynomial matching the value and the first derivatives of each at
    its end (a Krogh/Hermite interpolant; ``derivatives`` of them, default 2: the Duke EOS
    matches 4, which with this hadron gas makes ``I`` overshoot and fall again in the window,
    ``dI/dT`` down to -4.9 /GeV, and gives ``c_s**2`` a spurious bump to 0.22 at 0.19 GeV;
    with 2 ``I`` rises monotonically through it); then ``p(T) = p_HRG(T_min) + int I/T dT`` with one
    cubic spline of ``I/T`` and its exact antiderivative, so that ``s = dP/dT`` and
    ``eps = T s - P`` hold by construction.

    Parameters
    ----------
    window:
        ``(T_a, T_b)`` [GeV], ``0.1 <= T_a < T_b <= 0.3``.
    mass_cut:
        Heaviest hadron of the HRG [GeV].
    T_range:
        ``(T_min, T_max)`` [GeV] of the spline (and of the table made from it).
    """

    def __init__(self, window: tuple[float, float] = JOIN_WINDOW,
                 mass_cut: float = HRG_MASS_CUT,
                 T_range: tuple[float, float] = (0.05, 1.0), nodes: int = 3000,
                 derivatives: int = 2) -> None:
        from scipy.interpolate import CubicSpline, KroghInterpolator

        Ta, Tb = (float(v) for v in window)
        if not (0.1 <= Ta < Tb <= 0.3):
            raise ConfigError(f"join window must satisfy 0.1 <= T_a < T_b <= 0.3 GeV, got {window!r}")
        T_lo, T_hi = (float(v) for v in T_range)
        if not (0.0 < T_lo < Ta and Tb < T_hi):
            raise ConfigError(f"T_range {T_range!r} must contain the join window {window!r}")
        self.window, self.mass_cut, self.T_range = (Ta, Tb), float(mass_cut), (T_lo, T_hi)
        species = pdg_hadrons(self.mass_cut)
        self.species_count = int(species[0].size)

        def hrg_I(T):
            return hadron_gas(T, species)["I"]

        def lat_I(T):
            return hotqcd(T)["I"]

        # value and derivatives at each end from a local polynomial fit (both analytic)
        def derivs_exact(f, T0):
            h = 0.004
            u = np.linspace(-h, h, 41)
            c = np.polynomial.polynomial.polyfit(u, f(T0 + u), 10)
            fact = [1.0, 1.0, 2.0, 6.0, 24.0]
            return [fact[j] * float(c[j]) for j in range(5)]

        if derivatives not in (1, 2, 3, 4):
            raise ConfigError(f"derivatives matched at the join must be 1-4, got {derivatives!r}")
        k = derivatives + 1
        self.derivatives = int(derivatives)
        da, db = derivs_exact(hrg_I, Ta)[:k], derivs_exact(lat_I, Tb)[:k]
        krogh = KroghInterpolator([Ta] * k + [Tb] * k, da + db)
        T = np.geomspace(T_lo, T_hi, nodes)
        I = np.empty(T.shape)
        lo, mid, hi = T < Ta, (T >= Ta) & (T <= Tb), T > Tb
        I[lo] = hrg_I(T[lo])
        I[mid] = krogh(T[mid])
        I[hi] = lat_I(T[hi])
        self._g = CubicSpline(T, I / T)  # (I / T = dp/dT)
        self._G = self._g.antiderivative()
        self._p0 = float(hadron_gas(np.array([T_lo]), species)["p"][0])

    def __call__(self, T: np.ndarray) -> dict[str, np.ndarray]:
        """``p, I, e, s, cs2, dI_dlnT`` at ``T`` [GeV] (as :func:`hotqcd`)."""
        T = np.asarray(T, dtype=np.float64)
        lo, hi = self.T_range
        if np.any((T < lo) | (T > hi)):
            raise ConfigError(f"T outside the joined EOS's range [{lo}, {hi}] GeV")
        p = self._p0 + self._G(T)
        g = self._g(T)
        I = T * g
        dI = T * (g + T * self._g(T, 1))  # d(T g)/dln T
        return _thermo(p, I, dI)

    def parameters(self) -> dict[str, Any]:
        return {"window": list(self.window), "mass_cut": self.mass_cut,
                "T_range": list(self.T_range), "species": self.species_count,
                "derivatives": self.derivatives}


# ---------------------------------------------------------------------------- the table
_HEADER = 4  # tab = [x0, dx, n, c_floor, lnT(n), cs2(n), lnP(n), dlnP(n)]


@nb.njit(cache=True, inline="always")
def _hermite(f, m, dx, j, t):
    """Cubic Hermite interpolant of the nodes' values ``f`` and slopes ``m`` (per unit ``x``)
    in cell ``j`` at ``t = (x - x_j) / dx`` in ``[0, 1)``: its value and its ``d/dx``."""
    t2 = t * t
    t3 = t2 * t
    f0, f1, m0, m1 = f[j], f[j + 1], m[j] * dx, m[j + 1] * dx
    val = (2 * t3 - 3 * t2 + 1) * f0 + (t3 - 2 * t2 + t) * m0 + (-2 * t3 + 3 * t2) * f1 \
        + (t3 - t2) * m1
    der = ((6 * t2 - 6 * t) * f0 + (3 * t2 - 4 * t + 1) * m0 + (-6 * t2 + 6 * t) * f1
           + (3 * t2 - 2 * t) * m1) / dx
    return val, der


@nb.njit(cache=True, inline="always")
def table_lnT(x, tab):
    """``(ln T, c_s**2 = d ln T / d ln s)`` at ``x = ln s`` from the packed table ``tab``
    (cubic Hermite in the cell; above the table ``T ~ s**(1/3)``, below it ``T ~ s**c`` with
    ``c = tab[3]``, see :class:`TabulatedEOS`)."""
    x0, dx, n = tab[0], tab[1], int(tab[2])
    f = tab[_HEADER:_HEADER + n]
    m = tab[_HEADER + n:_HEADER + 2 * n]
    u = (x - x0) / dx
    if u <= 0.0:
        return f[0] + tab[3] * (x - x0), tab[3]
    if u >= n - 1:
        return f[n - 1] + (x - x0 - (n - 1) * dx) / 3.0, 1.0 / 3.0
    j = int(u)
    return _hermite(f, m, dx, j, u - j)


@nb.njit(cache=True)
def _table_eval(x, tab):
    """``(ln T, c_s**2, ln P)`` at each ``x = ln s`` (arrays)."""
    n = int(tab[2])
    x0, dx = tab[0], tab[1]
    off = _HEADER + 2 * n
    f = tab[off:off + n]  # (ln P and its slope)
    m = tab[off + n:off + 2 * n]
    lnT = np.empty(x.size)
    cs2 = np.empty(x.size)
    lnP = np.empty(x.size)
    for i in range(x.size):
        lnT[i], cs2[i] = table_lnT(x[i], tab)
        u = (x[i] - x0) / dx
        if u <= 0.0:  # (below: P = r s T with r = c / (1 + c), see TabulatedEOS)
            c = tab[3]
            lnP[i] = np.log(c / (1.0 + c)) + x[i] + lnT[i]
        elif u >= n - 1:  # (above: conformal continuation, P = P_n + T s / 4 - T_n s_n / 4)
            xe = x0 + (n - 1) * dx
            sT = np.exp(x[i] + lnT[i])
            sTe = np.exp(xe + tab[_HEADER + n - 1])
            lnP[i] = np.log(np.exp(f[n - 1]) + 0.25 * (sT - sTe))
        else:
            j = int(u)
            lnP[i] = _hermite(f, m, dx, j, u - j)[0]
    return lnT, cs2, lnP


class TabulatedEOS:
    """A ``mu_B = 0`` EOS tabulated on a uniform grid in ``x = ln s`` (SPEC_MILNE §5.4): per
    node ``ln T``, ``c_s**2 = d ln T / dx``, ``ln P`` and ``d ln P / dx = s T c_s**2 / P``; cubic
    Hermite per cell, the cell found as ``floor((x - x0) / dx)`` (compiled: :func:`table_lnT`).
    ``c_s**2`` is the derivative of the interpolated ``ln T``, so the recovery's Newton
    derivative is exact. Above the table the gas continues conformally (``T ~ s**(1/3)``).
    Below it (the dilute edge of a collision) it continues as ``T = T_0 (s / s_0)**c`` and
    ``P = r s T`` with ``r = P_0 / (s_0 T_0)`` of the first node and ``c = r / (1 - r)``: the
    first law ``dP = s dT`` holds, ``T`` and ``P`` are continuous and vanish with ``s``, and
    ``c_s**2`` steps from the node's value to ``c``. Units: ``s`` [1/fm**3], ``T`` [1/fm],
    ``P`` [1/fm**4].

    Use :func:`qcd_eos` to make one; ``TabulatedEOS(name, x0, dx, lnT, cs2, lnP, dlnP, info)``
    takes the arrays.
    """

    def __init__(self, name: str, x0: float, dx: float, lnT: np.ndarray, cs2: np.ndarray,
                 lnP: np.ndarray, dlnP: np.ndarray, info: dict[str, Any] | None = None) -> None:
        arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (lnT, cs2, lnP, dlnP)]
        n = arrays[0].size
        if n < 4 or any(a.shape != (n,) for a in arrays) or not dx > 0.0:
            raise ConfigError("an EOS table needs >= 4 nodes of lnT, cs2, lnP, dlnP and dx > 0")
        if not all(np.isfinite(a).all() for a in arrays) or np.any(arrays[1] <= 0.0):
            raise ConfigError("an EOS table must be finite with c_s^2 > 0 at every node")
        self.name = str(name)
        self.x0, self.dx = float(x0), float(dx)
        self.lnT, self.cs2, self.lnP, self.dlnP = arrays
        self.info = dict(info or {})
        r = float(np.exp(arrays[2][0] - self.x0 - arrays[0][0]))  # P0 / (s0 T0)
        if not 0.0 < r < 0.5:
            raise ConfigError(f"EOS table: P/(sT) = {r!r} at its first node (must be in (0, 1/2))")
        self.floor_exponent = r / (1.0 - r)
        """``c`` of the continuation below the table, ``T ~ s**c``."""
        self.tab = np.concatenate([[self.x0, self.dx, float(n), self.floor_exponent], *arrays])
        """The packed table the compiled code reads: ``[x0, dx, n, c, lnT, cs2, lnP, dlnP]``."""

    @property
    def nodes(self) -> int:
        return self.lnT.size

    def _eval(self, s: np.ndarray):
        s = np.asarray(s, dtype=np.float64)
        if np.any(~(s > 0.0)):
            raise StateError("the EOS table needs entropy densities s > 0")
        lnT, cs2, lnP = _table_eval(np.log(s).ravel(), self.tab)
        return lnT.reshape(s.shape), cs2.reshape(s.shape), lnP.reshape(s.shape)

    def temperature(self, s: np.ndarray) -> np.ndarray:
        """``T(s)`` [1/fm] at entropy densities ``s`` [1/fm**3]."""
        return np.exp(self._eval(s)[0])

    def pressure_of_entropy(self, s: np.ndarray) -> np.ndarray:
        """``P(s)`` [1/fm**4]."""
        return np.exp(self._eval(s)[2])

    def sound_speed(self, s: np.ndarray) -> np.ndarray:
        """``c_s(s)`` [c]."""
        return np.sqrt(self._eval(s)[1])

    def energy_density(self, s: np.ndarray) -> np.ndarray:
        """``eps(s) = T s - P`` [1/fm**4] (``mu_B = 0``)."""
        lnT, _, lnP = self._eval(s)
        return np.exp(lnT) * np.asarray(s) - np.exp(lnP)

    def entropy_of_energy_density(self, eps: np.ndarray) -> np.ndarray:
        """``s(eps)`` [1/fm**3] for ``eps`` [1/fm**4] > 0: Newton in ``ln s`` with
        ``d eps / d ln s = s T`` (the first law)."""
        eps = np.asarray(eps, dtype=np.float64)
        if np.any(~(eps > 0.0)):
            raise StateError("the EOS table needs energy densities eps > 0")
        x = np.log(2.6) + 0.75 * np.log(eps)  # (start: the conformal s = (4/3) f**(1/4) eps**(3/4))
        for _ in range(200):
            s = np.exp(x)
            lnT, _, lnP = self._eval(s)
            T = np.exp(lnT)
            step = (T * s - np.exp(lnP) - eps) / (s * T)
            step = np.clip(step, -2.0, 2.0)
            x = x - step
            if np.all(np.abs(step) <= 1e-15 * np.maximum(1.0, np.abs(x))):
                break
        return np.exp(x)

    def entropy_density(self, T: np.ndarray) -> np.ndarray:
        """``s(T)`` [1/fm**3], the inverse of :meth:`temperature` (Newton in ``ln s``); ``T``
        [1/fm] must be finite and > 0."""
        T = np.asarray(T, dtype=np.float64)
        if np.any(~(np.isfinite(T) & (T > 0.0))):
            raise ConfigError("temperatures must be finite and > 0")
        lnT_target = np.log(T)
        x = np.full(lnT_target.shape, self.x0 + 0.5 * self.dx * (self.nodes - 1))
        for _ in range(100):
            lnT, cs2, _ = self._eval(np.exp(x))
            step = (lnT - lnT_target) / cs2
            x = x - step
            if np.all(np.abs(step) <= 1e-15 * np.maximum(1.0, np.abs(x))):
                break
        return np.exp(x)

    def to_dict(self) -> dict:
        return {"eos": self.name, **self.info}

    def __repr__(self) -> str:
        return f"TabulatedEOS({self.name!r}, {self.nodes} nodes)"


def table_from(joined: JoinedQCD, name: str, nodes: int = 4000,
               T_range: tuple[float, float] = (0.06, 0.95)) -> TabulatedEOS:
    """Tabulate ``joined`` on ``nodes`` points uniform in ``ln s`` for ``T`` in ``T_range``
    [GeV]. SPEC_MILNE §5.4 takes 2000 nodes; with this hadron gas the join is sharper
    (``c_s**2`` of the table 2.0e-7 from the EOS at 2000 nodes, 4.9e-8 at 4000), hence 4000."""
    from scipy.optimize import brentq

    def s_of(T):  # [1/fm^3]
        return joined(np.asarray(T))["s"] * np.asarray(T) ** 3 / HBARC**3

    xa, xb = np.log(s_of(T_range[0])), np.log(s_of(T_range[1]))
    x = np.linspace(xa, xb, nodes)
    T = np.array([brentq(lambda t, xi=xi: np.log(s_of(t)) - xi, 0.999 * T_range[0],
                         1.001 * T_range[1], xtol=1e-16, rtol=1e-15) for xi in x])
    th = joined(T)
    T_fm = T / HBARC
    P = th["p"] * T_fm**4
    s = np.exp(x)
    cs2 = th["cs2"]
    info = {**joined.parameters(), "nodes": nodes, "table_T_range": list(T_range)}
    return TabulatedEOS(name, x[0], x[1] - x[0], np.log(T_fm), cs2, np.log(P), s * T_fm * cs2 / P,
                        info)


QCD_EOS_NAMES = ("hotqcd",)


def qcd_eos(name: str = "hotqcd", window: tuple[float, float] = JOIN_WINDOW,
            mass_cut: float = HRG_MASS_CUT, nodes: int = 4000, cache: bool = True) -> TabulatedEOS:
    """The tabulated QCD EOS ``name`` (``"hotqcd"``: HotQCD 2014 joined to the PDG hadron gas
    through ``window``), read from the on-disk cache (``$VARSPH_CACHE``, default
    ``~/.cache/varsph``) or built (a few seconds) and written there."""
    if name not in QCD_EOS_NAMES:
        raise ConfigError(f"unknown QCD EOS {name!r} (known: {', '.join(QCD_EOS_NAMES)})")
    try:  # (the PDG list the hadron gas is built from comes with the package's version)
        pdg = importlib.metadata.version("particle")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - a dependency
        pdg = "none"
    key = json.dumps({"name": name, "window": [float(w) for w in window],
                      "mass_cut": float(mass_cut), "nodes": int(nodes), "version": 2,
                      "particle": pdg}, sort_keys=True)
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    path = cache_dir() / f"eos_{name}_{digest}.npz"
    if cache and path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                info = json.loads(str(z["info"]))
                return TabulatedEOS(name, float(z["x0"]), float(z["dx"]), z["lnT"], z["cs2"],
                                    z["lnP"], z["dlnP"], info)
        except (OSError, ValueError, KeyError, zipfile.BadZipFile, ConfigError):
            pass  # (a damaged cache file is rebuilt)
    eos = table_from(JoinedQCD(window, mass_cut), name, nodes)
    eos.info.update({"window": [float(w) for w in window], "mass_cut": float(mass_cut)})
    if cache:
        save_npz(path, x0=eos.x0, dx=eos.dx, lnT=eos.lnT, cs2=eos.cs2, lnP=eos.lnP,
                 dlnP=eos.dlnP, info=json.dumps(eos.info))
    return eos
