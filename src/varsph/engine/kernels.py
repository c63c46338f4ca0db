"""SPH kernels (SPEC §2): M4, M6 and Wendland C2/C4/C6 in 1, 2 and 3 dimensions.

``H`` is the support radius: ``W(r, H) = C_d / H**d * w(q)`` with ``q = r / H`` and ``w = 0`` for
``q >= 1``. Compiled code selects the kernel by an integer id (``KERNEL_IDS``) and the
dimension, on which the kernel functions branch: a loop that takes them as arguments serves
every kernel and dimension (:class:`Kernel`'s vectorised evaluation), and a pass compiled with
them as constants (the gather passes: the kernel always, the dimension in most) keeps only
its own kernel's code.

Provided, for compiled and for vectorised use (:func:`kernel_all`, :class:`Kernel`):

* ``W(r, H)``;
* ``F(r, H) = C_d / H**(d+2) * w'(q) / q`` so that ``grad_a W(r_ab, H) = F * r_ab`` (finite at 0);
* ``dW/dH = -C_d / H**(d+1) * (d * w(q) + q * w'(q))``;

and the pieces the gather passes evaluate per pair, without branches on ``q``: ``(w, w'/q)``
(:func:`w_dwq`, or :func:`w_dwq_iq` with ``1/q`` given), ``(w, q w')`` (:func:`w_qdw`), with
the per-particle factors ``1/H`` and ``C_d / H**(d+2)`` from :func:`gradient_factors`.

Polynomials are written in factored form (or expanded only where it removes a cancellation
near ``q = 0``), as SPEC §2 asks.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..errors import ConfigError, unknown_name

KERNEL_IDS: dict[str, int] = {"M4": 0, "M6": 1, "WC2": 2, "WC4": 3, "WC6": 4}
"""Kernel name -> integer id used inside compiled code."""

_ALIASES = {
    "CUBIC": "M4",
    "QUINTIC": "M6",
    "WENDLAND_C2": "WC2",
    "WENDLAND_C4": "WC4",
    "WENDLAND_C6": "WC6",
    "WENDLANDC2": "WC2",
    "WENDLANDC4": "WC4",
    "WENDLANDC6": "WC6",
}

# Normalisation C_d (SPEC §2), rows: kernel id, columns: d = 1, 2, 3.
_PI = math.pi
NORM = np.array(
    [
        [8.0 / 3.0, 80.0 / (7.0 * _PI), 16.0 / _PI],
        [243.0 / 40.0, 15309.0 / (478.0 * _PI), 2187.0 / (40.0 * _PI)],
        [5.0 / 4.0, 7.0 / _PI, 21.0 / (2.0 * _PI)],
        [3.0 / 2.0, 9.0 / _PI, 495.0 / (32.0 * _PI)],
        [55.0 / 32.0, 78.0 / (7.0 * _PI), 1365.0 / (64.0 * _PI)],
    ]
)

# Resolution ratio H / h_DA (Dehnen & Aly 2012; SPEC §2), same layout as NORM.
H_OVER_HDA = np.array(
    [
        [1.7321, 1.7780, 1.8257],
        [2.1213, 2.1581, 2.1958],
        [1.6202, 1.8974, 1.9365],
        [1.9365, 2.1712, 2.2079],
        [2.2079, 2.4152, 2.4495],
    ]
)


def kernel_id(name: str) -> int:
    """Return the integer id of the kernel ``name`` (case-insensitive, e.g. ``"M4"``, ``"WC4"``)."""
    if not isinstance(name, str):
        raise ConfigError(f"kernel must be a name (string), got {name!r}")
    key = name.strip().upper()
    key = _ALIASES.get(key, key)
    if key not in KERNEL_IDS:
        raise unknown_name("kernel", name, KERNEL_IDS)
    return KERNEL_IDS[key]


@nb.njit(cache=True, inline="always")
def w_dwq(q: float, kid: int, d: int) -> tuple[float, float]:
    """Return ``(w(q), w'(q)/q)`` for kernel ``kid`` in ``d`` dimensions (0 for ``q >= 1``).

    Written without branches on ``q``: every piece is evaluated (on arguments clamped to its own
    range, ``t = max(1 - q, 0)``) and the right one selected, so that a loop over ``q`` compiles
    to vector instructions. The branches on ``kid`` and ``d`` fold away when a compiled loop is
    specialised on them (:func:`varsph.engine.loops.gather_with`).
    """
    return w_dwq_iq(q, 1.0 / max(q, 1.0 / 3.0), kid, d)


@nb.njit(cache=True, inline="always")
def w_dwq_iq(q: float, iq: float, kid: int, d: int) -> tuple[float, float]:
    """:func:`w_dwq` with ``iq = 1 / q`` given (``inf`` allowed at ``q = 0``): the M4 and M6
    pieces beyond ``q = 1/2`` and ``1/3`` divide by ``q``, and a pair pass that needs the kernel
    at two smoothing lengths then shares one division, ``1 / r``, between them
    (``iq = H / r``)."""
    t = max(1.0 - q, 0.0)
    if kid == 0:  # M4
        w_in = 0.5 * (1.0 + 6.0 * q * q * (q - 1.0))
        f_in = 9.0 * q - 6.0
        w_out = t * t * t
        f_out = -3.0 * t * t * min(iq, 2.0)
        inner = q < 0.5
        return (w_in if inner else w_out), (f_in if inner else f_out)
    if kid == 1:  # M6
        t2 = t * t
        t4 = t2 * t2
        q2 = q * q
        w1 = -2.0 * (405.0 * q2 * q2 * q - 405.0 * q2 * q2 + 90.0 * q2 - 11.0) / 81.0
        f1 = (-50.0 * q + 40.0) * q2 - 40.0 / 9.0
        s = max(2.0 / 3.0 - q, 0.0)
        s2 = s * s
        s4 = s2 * s2
        w2 = t4 * t - 6.0 * s4 * s  # (s = 0 beyond 2/3: the outer piece)
        f2 = (-5.0 * t4 + 30.0 * s4) * min(iq, 3.0)
        first = q < 1.0 / 3.0
        return (w1 if first else w2), (f1 if first else f2)
    if d == 1:
        if kid == 2:  # Wendland C2, 1-D
            return t * t * t * (1.0 + 3.0 * q), -12.0 * t * t
        if kid == 3:  # Wendland C4, 1-D
            t4 = t * t * t * t
            return t4 * t * (1.0 + q * (5.0 + 8.0 * q)), -14.0 * t4 * (4.0 * q + 1.0)
        t6 = t * t * t * t * t * t  # Wendland C6, 1-D
        return t6 * t * (1.0 + q * (7.0 + q * (19.0 + 21.0 * q))), -6.0 * t6 * (
            3.0 + q * (18.0 + 35.0 * q)
        )
    if kid == 2:  # Wendland C2, 2-D/3-D
        t3 = t * t * t
        return t3 * t * (1.0 + 4.0 * q), -20.0 * t3
    if kid == 3:  # Wendland C4, 2-D/3-D
        t5 = t * t * t * t * t
        return t5 * t * (3.0 + q * (18.0 + 35.0 * q)) / 3.0, -56.0 / 3.0 * t5 * (5.0 * q + 1.0)
    t7 = t * t * t * t * t * t * t  # Wendland C6, 2-D/3-D
    return t7 * t * (1.0 + q * (8.0 + q * (25.0 + 32.0 * q))), -22.0 * t7 * (
        1.0 + q * (7.0 + 16.0 * q)
    )


@nb.njit(cache=True, inline="always")
def w_qdw(q: float, kid: int, d: int) -> tuple[float, float]:
    """Return ``(w(q), q w'(q))`` (0 for ``q >= 1``): the sums of the smoothing-length constraint
    need ``d w + q w'`` (SPEC §3.2), which this gives without the division of ``w'/q``.
    Branch-free like :func:`w_dwq`."""
    t = max(1.0 - q, 0.0)
    if kid == 0:  # M4
        inner = q < 0.5
        w_in = 0.5 * (1.0 + 6.0 * q * q * (q - 1.0))
        g_in = q * q * (9.0 * q - 6.0)
        return (w_in if inner else t * t * t), (g_in if inner else -3.0 * t * t * q)
    if kid == 1:  # M6
        w, f = w_dwq(q, kid, d)  # its divisions by q are of the pieces beyond 1/3 only
        t2 = t * t
        t4 = t2 * t2
        s = max(2.0 / 3.0 - q, 0.0)
        s2 = s * s
        g_out = (-5.0 * t4 + 30.0 * s2 * s2) * q
        return w, (q * q * f if q < 1.0 / 3.0 else g_out)
    w, f = w_dwq(q, kid, d)  # Wendland: no division
    return w, q * q * f


@nb.njit(cache=True, inline="always")
def kernel_all(r: float, H: float, kid: int, d: int) -> tuple[float, float, float]:
    """Return ``(W, F, dW/dH)`` at distance ``r`` for support radius ``H`` (SPEC §2)."""
    q = r / H
    w, dwq = w_dwq(q, kid, d)
    c = NORM[kid, d - 1]
    hd = H**d
    W = c / hd * w
    F = c / (hd * H * H) * dwq
    dWdH = -c / (hd * H) * (d * w + q * q * dwq)
    return W, F, dWdH


@nb.njit(cache=True, inline="always")
def kernel_F(r: float, H: float, kid: int, d: int) -> float:
    """Return ``F(r, H)``: ``grad_a W(r_ab, H) = F * r_ab`` (SPEC §2)."""
    q = r / H
    _, dwq = w_dwq(q, kid, d)
    return NORM[kid, d - 1] / (H ** (d + 2)) * dwq


def gradient_factors(H: np.ndarray, kid: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-particle ``1 / H`` and ``C_d / H**(d + 2)`` for the ``(N,)`` support radii ``H``: with
    them a gather pass takes ``F(r, H) = C_d / H**(d + 2) w'(q) / q`` (SPEC §2) as
    ``cf * w_dwq_iq(r / H, H / r)[1]``, without a division or a power per pair."""
    ih = 1.0 / H
    cf = NORM[kid, d - 1] * ih
    for _ in range(d + 1):
        cf *= ih
    return ih, cf


@nb.njit(cache=True)
def _vectorised(r, H, kid, d):
    n = r.size
    W = np.empty(n)
    F = np.empty(n)
    dH = np.empty(n)
    for k in range(n):
        W[k], F[k], dH[k] = kernel_all(r[k], H[k], kid, d)
    return W, F, dH


class Kernel:
    """A kernel selected by name, with vectorised evaluation for analysis and tests.

    Parameters
    ----------
    name:
        ``"M4"``, ``"M6"``, ``"WC2"``, ``"WC4"`` or ``"WC6"`` (case-insensitive).
    dimension:
        1, 2 or 3.
    """

    def __init__(self, name: str, dimension: int) -> None:
        self.id = kernel_id(name)
        self.name = [k for k, v in KERNEL_IDS.items() if v == self.id][0]
        if dimension not in (1, 2, 3):
            raise ConfigError(f"dimension must be 1, 2 or 3, got {dimension!r}")
        self.dimension = int(dimension)

    @property
    def norm(self) -> float:
        """The normalisation constant ``C_d``."""
        return float(NORM[self.id, self.dimension - 1])

    def _eval(self, r, H):
        r = np.asarray(r, dtype=np.float64)
        Hb = np.broadcast_to(np.asarray(H, dtype=np.float64), r.shape)
        out = _vectorised(np.ascontiguousarray(r.ravel()), np.ascontiguousarray(Hb.ravel()),
                          self.id, self.dimension)
        return tuple(o.reshape(r.shape) for o in out)

    def W(self, r: np.ndarray, H: np.ndarray | float) -> np.ndarray:
        """Kernel value ``W(r, H)`` [1/length**d]; ``r`` and ``H`` broadcast."""
        return self._eval(r, H)[0]

    def F(self, r: np.ndarray, H: np.ndarray | float) -> np.ndarray:
        """``F(r, H)`` [1/length**(d+2)], with ``grad W = F * r_vec``."""
        return self._eval(r, H)[1]

    def dW_dH(self, r: np.ndarray, H: np.ndarray | float) -> np.ndarray:
        """``dW/dH`` at fixed ``r`` [1/length**(d+1)]."""
        return self._eval(r, H)[2]

    def __repr__(self) -> str:
        return f"Kernel({self.name!r}, dimension={self.dimension})"
