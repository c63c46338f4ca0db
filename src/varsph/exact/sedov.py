r"""Sedov-Taylor point-blast similarity solution, uniform ambient density, any gamma and dimension.

An energy ``E`` released at the origin of a cold gas of uniform density ``rho0`` drives a strong
shock at ``R(t) = xi0 (E t^2 / rho0)^(1/(d+2))`` in ``d = 1`` (planar), 2 (cylindrical) or 3
(spherical) dimensions. With ``lambda = r / R`` and ``U = dR/dt = 2 R / ((d+2) t)`` we write

    v = U lambda F(lambda),   rho = rho0 g(lambda),   P = rho0 U^2 h(lambda).

Derivation (this module's own; L. I. Sedov, *Similarity and Dimensional Methods in Mechanics*,
1959, chapter IV, and J. R. Kamm & F. X. Timmes, LA-UR-07-2849, 2007, derive the same solution).
Substituting into the Euler equations (continuity, momentum, entropy) gives, with ``' = d/dlambda``
and ``f = lambda F``,

    (f - lambda) g' + g f' + (d-1) g f / lambda = 0,
    (f - lambda) f' + h' / g = (d/2) f,
    (f - lambda) (h'/h - gamma g'/g) = d,

with the strong-shock values ``F(1) = 2/(gamma+1)``, ``g(1) = (gamma+1)/(gamma-1)``,
``h(1) = 2/(gamma+1)``. The energy inside ``r = lambda R(t)`` does not change with time, so the
energy flux through that surface vanishes; this first integral is algebraic,

    h = (gamma-1) lambda^2 (1-F) g F^2 / (2 (gamma F - 1)).

It reduces the system to two quadratures in ``F``:

    d ln(lambda)/dF = Den(F) / ((F - 1/gamma) F n(F)),
    d ln(g)/dF = d F / ((1-F) (F - 1/gamma) F n(F)) Den(F) + 1/(1-F),

with ``Den(F) = (F - 1/gamma)(1-F) - (gamma-1) F^2/2`` (negative for every ``F``: the flow behind
the shock is subsonic) and ``n(F) = (k F - (d+2))/2``, ``k = d (gamma-1) + 2``. Both are rational
functions and are integrated exactly by partial fractions (poles at ``F = 0, 1/gamma, 1`` and
``F_n = (d+2)/k``), which gives ``lambda``, ``g`` and ``h`` as products of powers of linear
functions of ``F``. Three regimes follow from the sign of ``n(F(1))``, i.e. of
``(d-2) gamma - 3 d + 2``:

* standard (always for d = 1, 2; d = 3 with gamma < 7): ``F`` falls from ``2/(gamma+1)`` at the
  shock to ``1/gamma`` at the centre, where ``rho ~ lambda^(d/(gamma-1))`` and ``P -> const``;
* singular (d = 3, gamma = 7): ``F = 1/4`` everywhere, ``rho ~ lambda``, ``P ~ lambda^3``;
* vacuum (d = 3, gamma > 7): ``F`` rises to 1 at ``lambda_v > 0``; ``r < lambda_v R`` is empty.

The parameter along the solution is ``sigma = ln((F - 1/gamma)/(F_s - 1/gamma))`` (standard) or
``sigma = ln((1-F)/(1-F_s))`` (vacuum); writing every logarithm in terms of it avoids the
cancellation that a plain ``F`` would suffer near the centre (or the vacuum edge). ``xi0`` follows
from ``E = int (rho v^2/2 + P/(gamma-1)) dV`` over the blast, with ``dV = sigma_d r^(d-1) dr``,
``sigma_d = 2, 2 pi, 4 pi``: for d = 1 ``E`` is the energy per unit area of the whole slab
(both sides of the plane ``x = 0``), for d = 2 the energy per unit length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError
from ._common import real as _real

__all__ = ["sedov_xi0", "sedov_shock_radius", "sedov_solution"]

_SURFACE = {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}
_SIGMA_MIN = -700.0  # e^-700 ~ 1e-304: the parameter range kept in floating point
_NEWTON = 100


def _check_gamma_dim(gamma: Any, dimension: Any) -> tuple[float, int]:
    g = _real("gamma", gamma)
    if g <= 1.0:
        raise ConfigError(f"gamma must be > 1, got {g!r}")
    if isinstance(dimension, bool) or dimension not in (1, 2, 3):
        raise ConfigError(f"dimension must be 1, 2 or 3, got {dimension!r}")
    return g, int(dimension)


def _log1p_over(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``log1p(x) / x`` with its limit 1 at ``x = 0``."""
    small = np.abs(x) < 1e-8
    safe = np.where(small, 1.0, x)
    return np.where(small, 1.0 - 0.5 * x, np.log1p(safe) / safe)


@dataclass(frozen=True)
class _Sedov:
    """The dimensionless solution ``F, g, h`` as functions of ``lambda`` for one ``(gamma, d)``."""

    gamma: float
    d: int

    # ---- constants ---------------------------------------------------------------------------
    @property
    def k(self) -> float:
        return self.d * (self.gamma - 1.0) + 2.0

    @property
    def Fs(self) -> float:
        return 2.0 / (self.gamma + 1.0)

    @property
    def Fn(self) -> float:
        return (self.d + 2.0) / self.k

    @property
    def gap(self) -> float:
        """``F_n - F_s`` without cancellation."""
        g, d = self.gamma, self.d
        return ((3.0 * d - 2.0) - (d - 2.0) * g) / (self.k * (g + 1.0))

    @property
    def case(self) -> str:
        rel = self.gap / self.Fs
        if abs(rel) < 1e-12:
            return "singular"
        return "standard" if rel > 0.0 else "vacuum"

    def _den(self, F: Any) -> Any:
        g = self.gamma
        return (F - 1.0 / g) * (1.0 - F) - 0.5 * (g - 1.0) * F * F

    # ---- profiles along the parameter sigma --------------------------------------------------
    def along(self, sigma: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """``F``, ``s = ln lambda``, ``ln g``, ``ln h`` and ``ds/dsigma`` at parameter values ``sigma``."""
        g, d, k, Fs, Fn = self.gamma, self.d, self.k, self.Fs, self.Fn
        us = Fs - 1.0 / g  # = (gamma-1)/(gamma (gamma+1))
        A = (g - 1.0) / (d + 2.0 * g - 2.0)  # residue of d s/dF at F = 1/gamma
        B = -2.0 / (d + 2.0)  # ... at F = 0
        Cn = 2.0 / k * self._den(Fn) / ((Fn - 1.0 / g) * Fn)  # ... at F = F_n
        r1 = d / (2.0 * g + d - 2.0)  # residues of the density integrand: F = 1/gamma
        delta = d * (g - 2.0) / k  # 1 - F_n
        if self.case == "standard":
            u = us * np.exp(sigma)  # F - 1/gamma
            F = 1.0 / g + u
            one_m_F = (1.0 - 1.0 / g) - u
            Fn_m_F = self.gap + us * (-np.expm1(sigma))  # F_n - F > 0
            s = A * sigma + B * np.log(F / Fs) + Cn * np.log1p(us * (-np.expm1(sigma)) / self.gap)

            # density: -ln(1-F) + r1 ln u + (r2+r3) ln(Fn-F) + r3 ln((1-F)/(Fn-F)),
            # with r3 = (d gamma/k)/delta; the last term is written without the 1/delta
            def lng_part(F_: Any, omF: Any, u_: Any, fnf: Any) -> Any:
                r23 = 2.0 * d / k * (1.0 + (g * Fn - 1.0 - Fn) / (2.0 * (Fn - 1.0 / g)))
                r3p = d * g / k
                return (-np.log(omF) + r1 * np.log(u_) + r23 * np.log(fnf)
                        + r3p * _log1p_over(delta / fnf) / fnf)

            lng = (math.log((g + 1.0) / (g - 1.0)) + lng_part(F, one_m_F, u, Fn_m_F)
                   - lng_part(Fs, 1.0 - Fs, us, self.gap))
            ln_u = math.log(us) + sigma
            dF_dsigma = u
            ds_dsigma = -2.0 * self._den(F) / (k * F * Fn_m_F)  # (ds/dF) * u
        elif self.case == "vacuum":
            ws = 1.0 - Fs
            w = ws * np.exp(sigma)  # 1 - F
            F = 1.0 - w
            one_m_F = w
            u = (1.0 - 1.0 / g) - w  # F - 1/gamma
            F_m_Fn = -self.gap + ws * (-np.expm1(sigma))  # F - F_n > 0
            s = (A * np.log(u / us) + B * np.log(F / Fs)
                 + Cn * np.log1p(ws * (-np.expm1(sigma)) / (-self.gap)))
            r2 = 2.0 * d / k * self._den(Fn) / (delta * (Fn - 1.0 / g))
            r3 = g / (g - 2.0)

            def lng_part(omF: Any, u_: Any, ffn: Any) -> Any:
                return -np.log(omF) + r1 * np.log(u_) + r2 * np.log(ffn) + r3 * np.log(omF)

            lng = (math.log((g + 1.0) / (g - 1.0)) + lng_part(w, u, F_m_Fn)
                   - lng_part(ws, us, -self.gap))
            ln_u = np.log(u)
            dF_dsigma = -w
            ds_dsigma = 2.0 * self._den(F) / (k * u * F * F_m_Fn) * dF_dsigma
        else:  # pragma: no cover - the singular case is handled by the callers
            raise AssertionError("singular case has no parameter")
        lnh = math.log((g - 1.0) / (2.0 * g)) + 2.0 * s + np.log(one_m_F) + lng + 2.0 * np.log(F) - ln_u
        return {"F": F, "s": s, "lng": lng, "lnh": lnh, "ds": ds_dsigma, "dF": dF_dsigma}

    # ---- sampling in lambda --------------------------------------------------------------------
    @cached_property
    def _ends(self) -> dict[str, float]:
        end = self.along(np.array([_SIGMA_MIN]))
        return {key: float(val[0]) for key, val in end.items()}

    @cached_property
    def _table(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Parameter values (log-spaced towards the shock) and their ``s = ln lambda``."""
        sig = np.concatenate([-np.geomspace(-_SIGMA_MIN, 1e-18, 1500), [0.0]])
        return sig, self.along(sig)["s"]

    def profiles(self, lam: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """``(F, g, h)`` at ``0 <= lam <= 1`` (1-D array)."""
        g, d = self.gamma, self.d
        F = np.zeros_like(lam)
        gg = np.zeros_like(lam)
        hh = np.zeros_like(lam)
        if self.case == "singular":
            a = d * self.Fs / (1.0 - self.Fs)
            F[:] = self.Fs
            gg[:] = (g + 1.0) / (g - 1.0) * lam ** a
            hh[:] = 2.0 / (g + 1.0) * lam ** (2.0 + a)
            return F, gg, hh
        end = self._ends
        lam_end = math.exp(end["s"])
        inner = lam <= lam_end
        outer = ~inner
        if np.any(inner) and self.case == "standard":  # asymptotic centre: F=1/gamma, rho ~ lam^p
            li = lam[inner]
            F[inner] = 1.0 / g
            gg[inner] = math.exp(end["lng"]) * (li / lam_end) ** (d / (g - 1.0))
            hh[inner] = math.exp(end["lnh"])
        # (vacuum case: lam <= lambda_v stays empty, F = g = h = 0)
        if np.any(outer):
            target = np.log(lam[outer])
            sig_tab, s_tab = self._table
            # bracket from the table (s rises with sigma in both cases), then safeguarded Newton
            idx = np.clip(np.searchsorted(s_tab, target), 1, sig_tab.size - 1)
            lo, hi = sig_tab[idx - 1], sig_tab[idx]
            sig = np.interp(target, s_tab, sig_tab)
            for _ in range(_NEWTON):
                p = self.along(sig)
                res = p["s"] - target
                lo = np.where(res < 0.0, sig, lo)
                hi = np.where(res < 0.0, hi, sig)
                with np.errstate(divide="ignore", invalid="ignore"):
                    new = sig - res / p["ds"]
                bad = ~((new >= lo) & (new <= hi))
                new = np.where(bad, 0.5 * (lo + hi), new)
                done = (np.abs(res) <= 1e-15 * np.maximum(1.0, np.abs(target))) | (
                    np.abs(new - sig) <= 1e-15 * np.maximum(1.0, np.abs(sig)))
                sig = np.where(res == 0.0, sig, new)
                if np.all(done):
                    break
            prof = self.along(sig)
            F[outer] = prof["F"]
            gg[outer] = np.exp(prof["lng"])
            hh[outer] = np.exp(prof["lnh"])
        return F, gg, hh

    def energy_integral(self) -> float:
        """``I = int_0^1 (g lambda^2 F^2 / 2 + h/(gamma-1)) lambda^(d-1) dlambda``."""
        from scipy import integrate  # (imported when used: scipy is heavy)
        g, d = self.gamma, self.d
        if self.case == "singular":
            a = d * self.Fs / (1.0 - self.Fs)
            gs, hs = (g + 1.0) / (g - 1.0), 2.0 / (g + 1.0)
            return (0.5 * gs * self.Fs ** 2 + hs / (g - 1.0)) / (d + 2.0 + a)

        def integrand(sig: float) -> float:
            p = self.along(np.array([sig]))
            lam = math.exp(float(p["s"][0]))
            val = (0.5 * math.exp(float(p["lng"][0])) * lam ** 2 * float(p["F"][0]) ** 2
                   + math.exp(float(p["lnh"][0])) / (g - 1.0))
            return val * lam ** d * float(p["ds"][0])

        total = 0.0
        # near the singular case the solution changes over |sigma| ~ |F_n - F_s| / |F_s - F_end|
        scale = abs(self.gap) / abs(self.Fs - (1.0 / g if self.case == "standard" else 1.0))
        low = max(math.floor(math.log10(max(scale, 1e-300))) - 3, -40)
        fine = [-(10.0 ** j) for j in range(low, 0)]
        edges = sorted({_SIGMA_MIN, -300.0, -100.0, -30.0, -10.0, -3.0, -1.0, 0.0, *fine})
        for a_, b_ in zip(edges[:-1], edges[1:], strict=True):
            part, _ = integrate.quad(integrand, a_, b_, epsabs=1e-16, epsrel=1e-12, limit=400)
            total += part
        if self.case == "standard":  # analytic centre below lambda(SIGMA_MIN)
            end = self._ends
            lam_end = math.exp(end["s"])
            p = d / (g - 1.0)
            total += (math.exp(end["lng"]) * end["F"] ** 2 * lam_end ** (d + 2) / (2.0 * (d + 2 + p))
                      + math.exp(end["lnh"]) * lam_end ** d / (d * (g - 1.0)))
        return total

    @property
    def lambda_vacuum(self) -> float:
        """Inner edge ``lambda_v`` of the shell in the vacuum case (0 otherwise)."""
        return math.exp(self._ends["s"]) if self.case == "vacuum" else 0.0


@lru_cache(maxsize=64)
def _model(gamma: float, d: int) -> tuple[_Sedov, float]:
    model = _Sedov(gamma, d)
    delta = 2.0 / (d + 2.0)
    xi0 = (delta ** 2 * _SURFACE[d] * model.energy_integral()) ** (-1.0 / (d + 2.0))
    return model, xi0


def sedov_xi0(gamma: float, dimension: int) -> float:
    """Dimensionless Sedov constant ``xi0`` in ``R_s(t) = xi0 (E t^2 / rho0)^(1/(d+2))``.

    Computed from the similarity solution (see the module docstring) and the energy integral
    ``E = int (rho v^2/2 + P/(gamma-1)) dV``; for ``dimension = 1`` ``E`` is the energy per unit
    area of the whole slab (both sides of the plane), for 2 the energy per unit length.

    Parameters
    ----------
    gamma:
        Adiabatic index, ``> 1``.
    dimension:
        1 (planar), 2 (cylindrical) or 3 (spherical).

    Returns
    -------
    float
        ``xi0`` (dimensionless). Examples: spherical gamma = 1.4 -> 1.0328, spherical 5/3 -> 1.1517.

    Reference: Sedov (1959), chapter IV; Kamm & Timmes (2007).
    """
    g, d = _check_gamma_dim(gamma, dimension)
    return _model(g, d)[1]


def _check_positive(name: str, value: Any) -> float:
    v = _real(name, value)
    if v <= 0.0:
        raise ConfigError(f"{name} must be > 0, got {v!r}")
    return v


def sedov_shock_radius(t: ArrayLike, E: float = 1.0, rho0: float = 1.0, gamma: float = 5.0 / 3.0,
                       dimension: int = 3) -> Any:
    """Shock radius ``R_s(t) = xi0 (E t^2 / rho0)^(1/(d+2))``.

    Parameters
    ----------
    t:
        Time(s) since the explosion, ``>= 0`` (scalar or array).
    E:
        Blast energy (total; per unit length in 2-D, per unit area of the slab in 1-D), ``> 0``.
    rho0:
        Ambient density, ``> 0``.
    gamma, dimension:
        As in :func:`sedov_xi0`.

    Returns
    -------
    float or ndarray
        ``R_s`` in the length unit implied by ``E``, ``rho0`` and ``t``; a float for scalar ``t``.

    Reference: Sedov (1959).
    """
    g, d = _check_gamma_dim(gamma, dimension)
    E_ = _check_positive("E", E)
    r0 = _check_positive("rho0", rho0)
    ta = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(ta)) or np.any(ta < 0.0):
        raise ConfigError(f"t must be finite and >= 0, got {t!r}")
    R = _model(g, d)[1] * (E_ * ta ** 2 / r0) ** (1.0 / (d + 2.0))
    return float(R) if R.ndim == 0 else R


def sedov_solution(r: ArrayLike, t: float, E: float = 1.0, rho0: float = 1.0,
                   gamma: float = 5.0 / 3.0,
                   dimension: int = 3) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                NDArray[np.float64]]:
    """Radial profiles ``(rho, v, P)`` of the Sedov-Taylor blast at radii ``r`` and time ``t``.

    Parameters
    ----------
    r:
        Distances from the centre (any shape), ``>= 0``; for ``dimension = 1`` signed positions
        ``x`` are accepted and ``v`` is then the signed velocity ``v_x``.
    t:
        Time since the explosion, ``>= 0``; at ``t = 0`` the ambient state is returned.
    E, rho0, gamma, dimension:
        As in :func:`sedov_shock_radius`.

    Returns
    -------
    (rho, v, P):
        Arrays with the shape of ``r``: density, radial velocity and pressure. Behind the shock
        (``r <= R_s``) the similarity solution; ahead of it the cold ambient gas ``(rho0, 0, 0)``.
        Immediately behind the shock ``rho = rho0 (gamma+1)/(gamma-1)``,
        ``v = 2 U/(gamma+1)``, ``P = 2 rho0 U^2/(gamma+1)``, ``U = dR_s/dt``. In the vacuum case
        (spherical, gamma > 7) the centre ``r < lambda_v R_s`` is empty (zeros).

    Reference: Sedov (1959), chapter IV; Kamm & Timmes (2007).
    """
    g, d = _check_gamma_dim(gamma, dimension)
    E_ = _check_positive("E", E)
    r0 = _check_positive("rho0", rho0)
    tt = _real("t", t)
    if tt < 0.0:
        raise ConfigError(f"t must be >= 0, got {tt!r}")
    ra = np.asarray(r, dtype=float)
    if not np.all(np.isfinite(ra)):
        raise ConfigError("r must contain only finite values")
    if d > 1 and np.any(ra < 0.0):
        raise ConfigError("r must be >= 0 (a distance from the centre) for dimension 2 or 3")
    rho = np.full(ra.shape, r0)
    v = np.zeros(ra.shape)
    P = np.zeros(ra.shape)
    if tt == 0.0:
        return rho, v, P
    model, xi0 = _model(g, d)
    R = xi0 * (E_ * tt ** 2 / r0) ** (1.0 / (d + 2.0))
    U = 2.0 * R / ((d + 2.0) * tt)
    lam = np.abs(ra) / R
    inside = lam <= 1.0
    if np.any(inside):
        li = lam[inside]
        F, gg, hh = model.profiles(li)
        rho[inside] = r0 * gg
        v[inside] = U * li * F * np.where(ra[inside] < 0.0, -1.0, 1.0)
        P[inside] = r0 * U * U * hh
    return rho, v, P
