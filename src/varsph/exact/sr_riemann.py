"""Exact Riemann solver for one-dimensional special-relativistic hydrodynamics (units ``c = 1``).

The fluid is an ideal Gamma-law gas, ``P = (Gamma - 1) rho eps`` with rest-frame density ``rho``,
specific internal energy ``eps`` and specific enthalpy ``h = 1 + Gamma/(Gamma - 1) P/rho``, moving
with a normal velocity ``v_x`` and a tangential velocity ``v_t`` (Marti & Mueller 1994, J. Fluid
Mech. 258, 317; Pons, Marti & Mueller 2000, J. Fluid Mech. 422, 125, for ``v_t != 0``).

Method. The star pressure is the root of ``f(p) = v_x^L(p) - v_x^R(p)``, where ``v_x^K(p)`` is the
normal velocity behind the wave that connects state ``K`` with a state of pressure ``p``: a shock
for ``p > P_K``, a rarefaction for ``p <= P_K``. ``f`` decreases monotonically from ``f(0)`` to -2,
so the wave pattern follows from the signs of ``f(0)``, ``f(P_min)`` and ``f(P_max)`` (the
relative-velocity criteria of Rezzolla & Zanotti 2001, J. Fluid Mech. 449, 395, and Rezzolla,
Zanotti & Pons 2003, J. Fluid Mech. 479, 199); ``f(0) <= 0`` means that a vacuum is generated. The
root is bracketed in ``ln p`` and found by Brent's method to a relative tolerance of about 1e-14.

* Shocks: the Taub adiabat ``[h^2] = (h_b/rho_b + h_a/rho_a) [P]`` is solved as a quadratic for
  ``h_b - 1`` (written so that no digits cancel when ``P << rho``); the invariant mass flux is
  ``j^2 = -[P]/[h/rho]``; the shock speed follows from ``j = W_s rho_a W_a (V_s - v_x^a)``; and the
  jump conditions of x-momentum and energy give ``[h W v_x] = W_s [P]/j``, ``[h W] = V_s W_s [P]/j``,
  while ``[h W v_t] = 0``.
* Rarefactions: the fan is isentropic, ``h W v_t`` is constant through it (Pons et al. 2000) and
  ``dv_x/dP = -+ 1/(rho h W^2 c_s sqrt(1 + g))`` with ``1 + g = (1 - v^2)/(1 - v_x^2 - v_t^2 c_s^2)``.
  With the variables ``u = arccosh(sqrt(h))`` (so ``h = cosh^2 u``, ``c_s = sqrt(Gamma-1) tanh u``)
  and the rapidity ``y = artanh(v_x)`` this ODE becomes a quadrature whose integrand depends on
  ``u`` alone:

      dy/du = -+ 2/sqrt(Gamma - 1) * sqrt(1 + a^2 (1 - c_s^2)) / (1 + a^2),   a = A/h,  A = h W v_t,

  (``-`` for the left-moving wave). Without transverse velocity (``A = 0``) this is the closed-form
  Riemann invariant ``artanh v_x -+ 2/sqrt(Gamma-1) artanh(c_s/sqrt(Gamma-1))``; otherwise the
  bounded, smooth correction ``integral (psi - 1) du`` is represented by an adaptive Chebyshev
  interpolant that is converged to rounding (about 1e-15). Inside a fan the self-similarity
  condition ``x/t = lambda_-+`` is solved for ``u`` by vectorised Illinois regula falsi to
  machine precision.
* Vacuum: generated when ``f(0) <= 0`` (both fans reach zero pressure; the vacuum fronts move at
  the fans' ``v_x`` at ``u = 0``), or given as an initial state with ``rho = P = 0``.

Signs: ``x`` increases to the right, ``v_x`` is signed; ``v_t`` may be given as a signed component
or as the magnitude of the tangential velocity: only ``|v_t|`` enters the normal dynamics, and the
sampled transverse velocity keeps the sign of ``v_t`` on its side of the contact. ``P = 0`` with
``rho > 0`` is a cold gas (it can be shocked or left at rest, but cannot rarefy).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.polynomial import chebyshev as _cheb
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError, ConvergenceError
from ._common import real as _real
from ._common import sampling_args

__all__ = ["sr_riemann_star", "sr_riemann_solution"]

_XTOL = 1e-14  # absolute tolerance on ln P_star
_MAX_ITER = 300
_MAX_FAN_ITER = 200  # Illinois iterations for the fan's self-similarity condition
_CHEB_DEGREES = (16, 32, 64, 128, 256, 512, 1024, 2048)


# ------------------------------------------------------------------------------------------------
# input checks
# ------------------------------------------------------------------------------------------------
def _validate(rho_l: Any, vx_l: Any, vt_l: Any, P_l: Any, rho_r: Any, vx_r: Any, vt_r: Any, P_r: Any,
              gamma: Any) -> tuple[float, ...]:
    names = ("rho_l", "vx_l", "vt_l", "P_l", "rho_r", "vx_r", "vt_r", "P_r", "gamma")
    vals = [_real(n, v) for n, v in zip(names, (rho_l, vx_l, vt_l, P_l, rho_r, vx_r, vt_r, P_r,
                                                gamma), strict=True)]
    rl, uxl, utl, pl, rr, uxr, utr, pr, g = vals
    for name, value in (("rho_l", rl), ("P_l", pl), ("rho_r", rr), ("P_r", pr)):
        if value < 0.0:
            kind = "rest-frame density" if name.startswith("rho") else "pressure"
            raise ConfigError(f"{name} must be a non-negative {kind}, got {value!r}")
    for side, rho, P in (("l", rl, pl), ("r", rr, pr)):
        if rho == 0.0 and P > 0.0:
            raise ConfigError(f"P_{side} = {P!r} > 0 with rho_{side} = 0: a vacuum state must have "
                              "zero pressure")
    for side, ux, ut in (("l", uxl, utl), ("r", uxr, utr)):
        for name, value in ((f"vx_{side}", ux), (f"vt_{side}", ut)):
            if abs(value) >= 1.0:
                raise ConfigError(f"{name} must satisfy |{name}| < 1 (c = 1), got {value!r}")
        if ux * ux + ut * ut >= 1.0:
            raise ConfigError(f"vx_{side}, vt_{side}: the speed vx_{side}**2 + vt_{side}**2 = "
                              f"{ux * ux + ut * ut!r} must be < 1 (c = 1)")
    if not 1.0 < g <= 2.0:
        raise ConfigError(f"gamma must lie in (1, 2] (ideal gas, causal sound speed), got {g!r}")
    return rl, uxl, utl, pl, rr, uxr, utr, pr, g


# ------------------------------------------------------------------------------------------------
# one side of the problem: its state, shock curve and rarefaction curve
# ------------------------------------------------------------------------------------------------
class _Side:
    """Initial state on one side (``sign = -1`` left, ``+1`` right) and its wave curves."""

    def __init__(self, rho: float, vx: float, vt: float, P: float, g: float, sign: float) -> None:
        self.rho, self.vx, self.vt, self.P, self.g, self.s = rho, vx, vt, P, g, sign
        self.vacuum = rho == 0.0
        self.k = g / (g - 1.0)
        self.sg = math.sqrt(g - 1.0)
        self.W = 1.0 / math.sqrt((1.0 - vx * vx) - vt * vt)
        if self.vacuum:
            self.hm1 = self.h = self.A = self.u = self.cs = 0.0
            self.y = math.atanh(vx)
            return
        self.hm1 = self.k * P / rho  # h - 1, without cancellation
        self.h = 1.0 + self.hm1
        self.A = self.h * self.W * vt  # h W v_t, invariant across both waves of this side
        self.u = math.asinh(math.sqrt(self.hm1))  # h = cosh^2 u
        self.y = math.atanh(vx)
        self.cs = self.sg * math.tanh(self.u)
        self._corr: _cheb.Chebyshev | None = None
        if self.A != 0.0 and self.u > 0.0:
            self._corr = self._build_correction()

    # --- rarefaction curve ----------------------------------------------------------------------
    def _psi_m1(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """``psi(u) - 1`` with ``psi = sqrt(1 + a^2 (1 - c^2)) / (1 + a^2)``, free of cancellation."""
        a = self.A / np.cosh(u) ** 2
        c2 = (self.g - 1.0) * np.tanh(u) ** 2
        a2 = a * a
        root = np.sqrt(1.0 + a2 * (1.0 - c2))
        return -a2 * (1.0 + c2 + a2) / ((1.0 + a2) * (root + 1.0 + a2))

    def _build_correction(self) -> _cheb.Chebyshev:
        """Chebyshev interpolant of ``Phi(u) = int_{u_K}^{u} (psi - 1) du'`` on ``[0, u_K]``.

        The coefficients of ``psi - 1`` come from its values at the Chebyshev points of the first
        kind by a type-II DCT (stable at any degree); the degree is doubled until the last four
        coefficients are below 1e-15 of the largest.
        """
        from scipy.fft import dct  # (imported when used: scipy is heavy)
        for n in _CHEB_DEGREES:
            xk = np.cos(np.pi * (np.arange(n) + 0.5) / n)
            c = dct(self._psi_m1(0.5 * self.u * (xk + 1.0)), type=2) / n
            c[0] *= 0.5
            mag = np.abs(c)
            big = float(mag.max())
            if float(mag[-4:].max()) <= 1e-15 * big:
                keep = int(np.nonzero(mag > 1e-17 * big)[0][-1]) + 1  # drop the rounding-level tail
                return _cheb.Chebyshev(c[:keep], domain=[0.0, self.u]).integ(lbnd=self.u)
        raise ConvergenceError(  # pragma: no cover - psi is analytic on a neighbourhood of [0, u_K]
            f"SR Riemann solver: the rarefaction quadrature did not converge (h W v_t = {self.A!r})")

    def y_of_u(self, u: Any) -> Any:
        """Rapidity ``artanh(v_x)`` on the rarefaction curve at ``u = arccosh(sqrt(h))``."""
        ua = np.asarray(u, dtype=float)
        integral = ua - self.u
        if self._corr is not None:
            integral = integral + self._corr(ua)
        return self.y + self.s * 2.0 / self.sg * integral

    def u_of_lnp(self, lnp: float) -> float:
        """``u`` on this side's isentrope at pressure ``exp(lnp) <= P_K`` (``lnp = -inf``: vacuum).

        Works in ``ln p`` so that star pressures below the double range (near-vacuum states with
        gamma close to 1) are still resolved.
        """
        if lnp == -math.inf:
            return 0.0
        ratio = math.exp((self.g - 1.0) / self.g * (lnp - math.log(self.P)))  # (rho/rho_K)^(G-1)
        return math.asinh(math.sqrt(self.hm1 * ratio))

    def fan(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """The state on the rarefaction curve at ``u`` (array), with its characteristic speed."""
        g = self.g
        y = np.asarray(self.y_of_u(u), dtype=float)
        ch = np.cosh(u)
        hm1 = np.sinh(u) ** 2
        a = self.A / (ch * ch)
        vx = np.tanh(y)
        W = np.sqrt(1.0 + a * a) * np.cosh(y)
        vt = a / W
        rho = self.rho * (hm1 / self.hm1) ** (1.0 / (g - 1.0))
        cs = self.sg * np.tanh(u)
        return {"rho": rho, "vx": vx, "vt": vt, "P": rho * hm1 / self.k, "W": W, "eps": hm1 / g,
                "lam": _char_speed(y, a, cs, self.s)}

    # --- shock curve ----------------------------------------------------------------------------
    def shock(self, p: float) -> dict[str, float]:
        """The post-shock state at pressure ``p > P_K`` and the shock speed."""
        rho_a, P_a, vx_a, vt_a = self.rho, self.P, self.vx, self.vt
        h_a, W_a, k = self.h, self.W, self.k
        if p <= 0.0:  # cold gas, star pressure below the double range: the weak-shock limit
            return {"rho": rho_a * (self.g + 1.0) / (self.g - 1.0), "vx": vx_a, "vt": vt_a, "P": 0.0,
                    "W": W_a, "h": 1.0, "eps": 0.0, "speed": vx_a}
        dP = p - P_a
        # Taub adiabat as (1 - r) x^2 + (2 - r) x - q = 0 for x = h_b - 1
        r = dP / (k * p)
        q = self.hm1 * (h_a + 1.0) + h_a * dP / rho_a
        x = 2.0 * q / ((2.0 - r) + math.sqrt((2.0 - r) ** 2 + 4.0 * (1.0 - r) * q))
        h_b = 1.0 + x
        rho_b = k * p / x
        if P_a > 0.0:
            # j^2 = -[P]/[h/rho] with the factor [P] cancelled analytically (h/rho = h (h-1)/(k P)
            # and the Taub adiabat give h_b - h_a = [P] (h_b/rho_b + h_a/rho_a)/(h_a + h_b)), so
            # that weak shocks keep their digits
            S = h_b / rho_b + h_a / rho_a
            Bk = P_a * S * (h_a + h_b - 1.0) / (h_a + h_b) - h_a * self.hm1
            j2 = -k * P_a * p / Bk
        else:  # cold gas: the compression is at least (Gamma + 1)/(Gamma - 1), no cancellation
            j2 = dP / (1.0 / rho_a - h_b / rho_b)
        jm = math.sqrt(j2)
        D2 = (rho_a * W_a) ** 2
        # rho_a^2 W_a^2 (1 - v_x^2) = rho_a^2 (1 + W_a^2 v_t^2)
        Vs = (D2 * vx_a + self.s * jm * math.sqrt(j2 + rho_a * rho_a * (1.0 + (W_a * vt_a) ** 2))) / (
            D2 + j2)
        Ws = 1.0 / math.sqrt((1.0 - Vs) * (1.0 + Vs))
        j = self.s * jm
        hW_b = h_a * W_a + Vs * Ws * dP / j
        hWvx_b = h_a * W_a * vx_a + Ws * dP / j
        vx_b = hWvx_b / hW_b
        W_b = hW_b / h_b
        vt_b = self.A / hW_b
        return {"rho": rho_b, "vx": vx_b, "vt": vt_b, "P": p, "W": W_b, "h": h_b,
                "eps": x / self.g, "speed": Vs}

    def is_shock(self, lnp: float) -> bool:
        """Whether a star pressure ``exp(lnp)`` makes this side's wave a shock."""
        return self.P == 0.0 or lnp > math.log(self.P)

    def vx_behind(self, lnp: float) -> float:
        """Normal velocity behind this side's wave when the star pressure is ``exp(lnp)``."""
        if self.is_shock(lnp):
            return self.shock(math.exp(lnp))["vx"]
        return math.tanh(float(self.y_of_u(self.u_of_lnp(lnp))))


def _char_speed(y: Any, a: Any, cs: Any, s: float) -> Any:
    """Characteristic speed ``lambda_s`` (``s = -1``: ``lambda_-``) from rapidity ``y = artanh v_x``,
    ``a = W v_t`` and the sound speed: ``(v_x (1 - c^2) + s c sqrt((1 - v^2)(1 - v_x^2 - v_t^2 c^2)))
    / (1 - v^2 c^2)``."""
    sech2 = 1.0 / np.cosh(y) ** 2
    a2 = a * a
    c2 = cs * cs
    root = sech2 * np.sqrt(1.0 + a2 * (1.0 - c2)) / (1.0 + a2)
    return (np.tanh(y) * (1.0 - c2) + s * cs * root) / (1.0 - c2 * (1.0 - sech2 / (1.0 + a2)))


def _state_speed(st: dict[str, float], side: _Side) -> float:
    """Characteristic speed of a constant state on ``side``'s family."""
    y = math.atanh(st["vx"])
    hm1 = st["eps"] * side.g
    h = 1.0 + hm1
    cs = math.sqrt((side.g - 1.0) * hm1 / h)
    return float(_char_speed(y, st["W"] * st["vt"], cs, side.s))


def _const_state(side: _Side) -> dict[str, float]:
    return {"rho": side.rho, "vx": side.vx, "vt": side.vt, "P": side.P, "W": side.W,
            "h": side.h, "eps": side.hm1 / side.g}


# ------------------------------------------------------------------------------------------------
# the star state
# ------------------------------------------------------------------------------------------------
def _solve(L: _Side, R: _Side) -> float:
    """``ln P_star``, the root of ``f(p) = v_x^L(p) - v_x^R(p)`` (assumes ``f(0) > 0``).

    The root is bracketed in ``ln p`` (decade steps up from ``max(P_L, P_R)``, or steps growing
    geometrically downwards, which reach near-vacuum roots far below the double range) and then
    found by Brent's method.
    """
    from scipy.optimize import brentq  # (imported when used: scipy is heavy)

    def f(lnp: float) -> float:
        return L.vx_behind(lnp) - R.vx_behind(lnp)

    p0 = max(L.P, R.P)
    if p0 == 0.0:  # two cold gases colliding
        p0 = max(L.rho, R.rho)
    lo = hi = math.log(p0)
    f0 = f(lo)
    if f0 == 0.0:
        return lo
    if f0 > 0.0:
        for _ in range(2000):
            hi = lo + math.log(10.0)
            if f(hi) <= 0.0:
                break
            lo = hi
        else:  # pragma: no cover - f -> -2 as p -> infinity
            raise ConvergenceError("SR Riemann solver: could not bracket the star pressure from above")
    else:
        step = math.log(10.0)
        for _ in range(200):
            lo = hi - step
            if f(lo) > 0.0:
                break
            hi, step = lo, 2.0 * step
        else:  # pragma: no cover - f(0) > 0 was checked by the caller
            raise ConvergenceError("SR Riemann solver: could not bracket the star pressure from below")
    root, info = brentq(f, lo, hi, xtol=_XTOL, rtol=4.0 * np.finfo(float).eps, maxiter=_MAX_ITER,
                        full_output=True, disp=False)
    if not info.converged:  # pragma: no cover - Brent always converges on a valid bracket
        raise ConvergenceError(f"SR Riemann solver: no convergence in {_MAX_ITER} iterations "
                               f"(last ln P_star {root!r})")
    return float(root)


def sr_riemann_star(rho_l: float, vx_l: float, vt_l: float, P_l: float, rho_r: float, vx_r: float,
                    vt_r: float, P_r: float, gamma: float) -> dict[str, Any]:
    """Star states and wave speeds of the exact special-relativistic Riemann problem (``c = 1``).

    Parameters
    ----------
    rho_l, vx_l, vt_l, P_l, rho_r, vx_r, vt_r, P_r:
        Rest-frame density (``>= 0``), normal velocity, tangential velocity (signed component or
        magnitude) and pressure (``>= 0``) left and right of the discontinuity; ``vx^2 + vt^2 < 1``.
        ``rho = P = 0`` is a vacuum state; ``P = 0 < rho`` is a cold gas. Any consistent units with
        ``c = 1`` (pressures in units of energy density, i.e. of ``rho c^2``).
    gamma:
        Adiabatic index, ``1 < gamma <= 2``.

    Returns
    -------
    dict
        ``P_star``, ``lnP_star`` (its logarithm, finite even where ``P_star`` underflows in a near
        vacuum), ``vx_star`` (= ``contact_speed``); per side (suffix ``_l``/``_r``)
        ``rho_star``, ``vt_star``, ``W_star`` (Lorentz factor), ``h_star``, ``eps_star`` and
        ``cs_star``; ``left_wave``/``right_wave`` (``"shock"``, ``"rarefaction"`` or ``"none"`` for a
        vacuum initial state), ``pattern`` (e.g. ``"rarefaction-contact-shock"``,
        ``"rarefaction-vacuum-rarefaction"``), ``vacuum``; speeds ``shock_speed_l``/``_r``,
        ``head_speed_l``/``_r``, ``tail_speed_l``/``_r`` (rarefaction head and tail, the
        characteristic speeds of the initial and the star state), ``contact_speed`` and
        ``vacuum_front_l``/``_r``; entries that do not apply are ``nan``. With a vacuum,
        ``P_star = 0``, the star densities are 0 and ``vx_star`` is the mean of the two fronts (or the
        only front). ``P_star == P_K`` counts as a rarefaction of zero width. Also ``gamma``,
        ``left``/``right`` (the input states), ``cs_l``/``cs_r`` and, for rarefactions,
        ``u_star_l``/``_r`` (``arccosh sqrt(h)`` at the tail); ``_sides`` is private.

    Raises
    ------
    ConfigError
        Naming the parameter: negative density or pressure, ``|v| >= 1``, ``gamma`` outside
        ``(1, 2]``, a non-finite value, or positive pressure with zero density.
    ConvergenceError
        If the root finder fails (not expected for valid input).

    Reference: Marti & Mueller (1994) problem 1 (``10, 0, 0, 13.33 | 1, 0, 0, 0``, gamma = 5/3)
    gives ``P_star = 1.44768``, ``vx_star = 0.713991``, ``rho_star = 2.63940 | 5.07064``.
    """
    rl, uxl, utl, pl, rr, uxr, utr, pr, g = _validate(rho_l, vx_l, vt_l, P_l, rho_r, vx_r, vt_r, P_r,
                                                      gamma)
    L = _Side(rl, uxl, utl, pl, g, -1.0)
    R = _Side(rr, uxr, utr, pr, g, 1.0)
    nan = math.nan
    out: dict[str, Any] = {"gamma": g, "left": (rl, uxl, utl, pl), "right": (rr, uxr, utr, pr),
                           "_sides": (L, R), "cs_l": L.cs, "cs_r": R.cs}
    for key in ("shock_speed", "head_speed", "tail_speed", "vacuum_front"):
        out[f"{key}_l"] = out[f"{key}_r"] = nan
    out["contact_speed"] = nan

    def star_from(side: _Side, st: dict[str, float], tag: str) -> None:
        out[f"rho_star_{tag}"] = st["rho"]
        out[f"vt_star_{tag}"] = st["vt"]
        out[f"W_star_{tag}"] = st["W"]
        out[f"h_star_{tag}"] = st["h"]
        out[f"eps_star_{tag}"] = st["eps"]
        hm1 = st["eps"] * g
        out[f"cs_star_{tag}"] = math.sqrt((g - 1.0) * hm1 / (1.0 + hm1))

    def vacuum_side(side: _Side, tag: str) -> float:
        """Fan of ``side`` down to zero pressure; returns the vacuum front speed."""
        front = math.tanh(float(side.y_of_u(0.0))) if side.P > 0.0 else side.vx
        out[f"head_speed_{tag}"] = _state_speed(_const_state(side), side) if side.P > 0.0 else side.vx
        out[f"tail_speed_{tag}"] = front
        out[f"vacuum_front_{tag}"] = front
        out[f"{'left' if tag == 'l' else 'right'}_wave"] = "rarefaction"
        return front

    def vacuum_star() -> None:
        out.update(P_star=0.0, lnP_star=-math.inf, vacuum=True)
        for tag in ("l", "r"):
            out.update({f"rho_star_{tag}": 0.0, f"vt_star_{tag}": 0.0, f"W_star_{tag}": nan,
                        f"h_star_{tag}": 1.0, f"eps_star_{tag}": 0.0, f"cs_star_{tag}": 0.0})

    # --- vacuum initial state on one or both sides ----------------------------------------------
    if L.vacuum or R.vacuum:
        vacuum_star()
        if L.vacuum and R.vacuum:
            out.update(vx_star=0.0, left_wave="none", right_wave="none", pattern="vacuum")
            out["vacuum_front_l"] = out["vacuum_front_r"] = 0.0
        elif R.vacuum:
            out["vx_star"] = vacuum_side(L, "l")
            out.update(right_wave="none", pattern="rarefaction-vacuum")
        else:
            out["vx_star"] = vacuum_side(R, "r")
            out.update(left_wave="none", pattern="vacuum-rarefaction")
        return out

    # --- vacuum generated between two rarefactions ----------------------------------------------
    if L.vx_behind(-math.inf) <= R.vx_behind(-math.inf):
        vacuum_star()
        fl, fr = vacuum_side(L, "l"), vacuum_side(R, "r")
        out.update(vx_star=0.5 * (fl + fr), pattern="rarefaction-vacuum-rarefaction")
        return out

    # --- general case ---------------------------------------------------------------------------
    lnps = _solve(L, R)
    ps = math.exp(lnps)
    out.update(P_star=ps, lnP_star=lnps, vacuum=False)
    stars = {}
    for side, tag in ((L, "l"), (R, "r")):
        wave = "left_wave" if tag == "l" else "right_wave"
        if side.is_shock(lnps):
            st = side.shock(ps)
            out[f"shock_speed_{tag}"] = st["speed"]
            out[wave] = "shock"
        else:
            u = side.u_of_lnp(lnps)
            fan = side.fan(np.array([u]))
            st = {key: float(val[0]) for key, val in fan.items()}
            st["h"] = math.cosh(u) ** 2
            st["P"] = ps
            out[f"head_speed_{tag}"] = _state_speed(_const_state(side), side)
            out[f"tail_speed_{tag}"] = st["lam"]
            out[f"u_star_{tag}"] = u
            out[wave] = "rarefaction"
        stars[tag] = st
        star_from(side, st, tag)
    out["vx_star"] = out["contact_speed"] = 0.5 * (stars["l"]["vx"] + stars["r"]["vx"])
    out["pattern"] = f"{out['left_wave']}-contact-{out['right_wave']}"
    return out


# ------------------------------------------------------------------------------------------------
# sampling
# ------------------------------------------------------------------------------------------------
def _fan_at(side: _Side, xi: NDArray[np.float64], u_tail: float) -> dict[str, NDArray[np.float64]]:
    """Fan state where ``lambda(u) = xi``, for ``xi`` between the head and the tail speeds.

    ``lambda`` is monotonic in ``u`` on ``[u_tail, u_K]``; after a table look-up for a bracket,
    the root is found per point by the Illinois variant of regula falsi, which keeps a bracket
    (so it cannot fail) and converges superlinearly; it stops when the bracket or the residual
    reaches rounding level.
    """
    # initial brackets from a table of lambda on 65 points of [u_tail, u_K]
    grid = np.linspace(u_tail, side.u, 65)
    lam_grid = side.fan(grid)["lam"]
    order = slice(None) if side.s > 0 else slice(None, None, -1)  # increasing lambda
    g_sorted, l_sorted = grid[order], lam_grid[order]
    i = np.clip(np.searchsorted(l_sorted, xi), 1, grid.size - 1)
    a, b = g_sorted[i - 1], g_sorted[i]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    f_lo = np.where(a < b, l_sorted[i - 1], l_sorted[i]) - xi
    f_hi = np.where(a < b, l_sorted[i], l_sorted[i - 1]) - xi
    side_kept = np.zeros(xi.shape, dtype=np.int8)  # -1: lo kept last time, +1: hi kept last time
    u = 0.5 * (lo + hi)
    for _ in range(_MAX_FAN_ITER):
        den = f_hi - f_lo
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(den != 0.0, hi - f_hi * (hi - lo) / den, 0.5 * (lo + hi))
        u = np.where((u > lo) & (u < hi), u, 0.5 * (lo + hi))
        f = side.fan(u)["lam"] - xi
        same_lo = np.sign(f) == np.sign(f_lo)  # the root is in [u, hi]: u replaces lo
        # Illinois: halve the function value of an end point that is kept twice in a row
        f_hi = np.where(same_lo & (side_kept == 1), 0.5 * f_hi, f_hi)
        f_lo = np.where(~same_lo & (side_kept == -1), 0.5 * f_lo, f_lo)
        side_kept = np.where(same_lo, 1, -1).astype(np.int8)
        lo, f_lo = np.where(same_lo, u, lo), np.where(same_lo, f, f_lo)
        hi, f_hi = np.where(same_lo, hi, u), np.where(same_lo, f_hi, f)
        if np.all((hi - lo <= 4e-16 * hi) | (np.abs(f) <= 5e-16 * (1.0 + np.abs(xi)))):
            break
    return side.fan(u)


def sr_riemann_solution(x: ArrayLike, t: float, rho_l: float, vx_l: float, vt_l: float, P_l: float,
                        rho_r: float, vx_r: float, vt_r: float, P_r: float, gamma: float,
                        x0: float = 0.5) -> dict[str, NDArray[np.float64]]:
    """The exact special-relativistic Riemann solution sampled at positions ``x`` at time ``t``.

    Parameters
    ----------
    x:
        Positions, shape ``(M,)`` (any shape works), in the length unit for which ``c = 1``.
    t:
        Time, ``>= 0``; at ``t == 0`` the initial step is returned (left state for ``x < x0``).
    rho_l, vx_l, vt_l, P_l, rho_r, vx_r, vt_r, P_r, gamma:
        The initial states and adiabatic index, as in :func:`sr_riemann_star`.
    x0:
        Position of the initial discontinuity.

    Returns
    -------
    dict of float arrays with the shape of ``x``
        ``density`` (rest frame), ``velocity`` (``v_x``), ``transverse_velocity``, ``pressure``,
        ``lorentz_factor`` and ``specific_internal_energy``. Points exactly on a discontinuity take
        the state on its left. In a vacuum ``density = pressure = 0``, the transverse velocity and
        the internal energy are 0 and ``velocity`` is ``(x - x0)/t`` clipped to the vacuum fronts.
    """
    sol = sr_riemann_star(rho_l, vx_l, vt_l, P_l, rho_r, vx_r, vt_r, P_r, gamma)
    xa, tt, xc = sampling_args(x, t, x0)
    L, R = sol["_sides"]
    fields = ("rho", "vx", "vt", "P", "W", "eps")
    out = {key: np.zeros_like(xa) for key in fields}

    def assign(mask: NDArray[np.bool_], st: dict[str, Any]) -> None:
        for key in fields:
            val = st[key]
            out[key][mask] = val if np.ndim(val) == 0 else val[mask]

    def result() -> dict[str, NDArray[np.float64]]:
        return {"density": out["rho"], "velocity": out["vx"], "transverse_velocity": out["vt"],
                "pressure": out["P"], "lorentz_factor": out["W"],
                "specific_internal_energy": out["eps"]}

    cl, cr = _const_state(L), _const_state(R)
    if tt == 0.0:
        left = xa < xc
        assign(left, cl)
        assign(~left, cr)
        return result()
    xi = (xa - xc) / tt

    def fan_region(side: _Side, mask: NDArray[np.bool_], u_tail: float) -> None:
        if np.any(mask):
            st = _fan_at(side, xi[mask], u_tail)
            for key in fields:
                out[key][mask] = st[key]

    if sol["vacuum"]:
        fl = sol["vacuum_front_l"] if not L.vacuum else -math.inf
        fr = sol["vacuum_front_r"] if not R.vacuum else math.inf
        if L.vacuum and R.vacuum:
            fl = fr = 0.0
        v_lo = fl if not L.vacuum else fr
        v_hi = fr if not R.vacuum else fl
        vac = (xi >= fl) & (xi <= fr)
        vx_vac = np.clip(xi, v_lo, v_hi)
        assign(vac, {"rho": 0.0, "vx": vx_vac, "vt": 0.0, "P": 0.0,
                     "W": 1.0 / np.sqrt((1.0 - vx_vac) * (1.0 + vx_vac)), "eps": 0.0})
        if not L.vacuum:
            hd = sol["head_speed_l"]
            assign(xi <= hd, cl)
            fan_region(L, (xi > hd) & (xi < fl), 0.0)
        if not R.vacuum:
            hd = sol["head_speed_r"]
            assign(xi > hd, cr)
            fan_region(R, (xi > fr) & (xi <= hd), 0.0)
        return result()

    vs = sol["vx_star"]
    left = xi <= vs
    right = ~left
    for side, tag, mask, const in ((L, "l", left, cl), (R, "r", right, cr)):
        star = {"rho": sol[f"rho_star_{tag}"], "vx": vs, "vt": sol[f"vt_star_{tag}"],
                "P": sol["P_star"], "W": sol[f"W_star_{tag}"], "eps": sol[f"eps_star_{tag}"]}
        wave = sol["left_wave" if tag == "l" else "right_wave"]
        if wave == "shock":
            s = sol[f"shock_speed_{tag}"]
            outer = xi <= s if tag == "l" else xi > s
            assign(mask & outer, const)
            assign(mask & ~outer, star)
        else:
            hd, tl = sol[f"head_speed_{tag}"], sol[f"tail_speed_{tag}"]
            u_tail = sol[f"u_star_{tag}"]
            if tag == "l":
                assign(mask & (xi <= hd), const)
                fan_region(side, mask & (xi > hd) & (xi < tl), u_tail)
                assign(mask & (xi >= tl), star)
            else:
                assign(mask & (xi <= tl), star)
                fan_region(side, mask & (xi > tl) & (xi < hd), u_tail)
                assign(mask & (xi >= hd), const)
    return result()
