"""The fixed-temperature switching surface from SPH particles (``SPEC_MILNE.md`` §8.3), 2+1-D
Milne coordinates: the formulas of one surface element, and the SPH temperature gradient.

A particle ``a`` crosses ``T_sw`` between steps ``n`` and ``n+1`` when
``T_a^n > T_sw >= T_a^{n+1}``. Its element is interpolated, not taken at ``tau_{n+1}``:

* :func:`crossing_fraction`: ``f = ln(T^n / T_sw) / ln(T^n / T^{n+1})``, ``tau* = tau_n + f h``;
* :func:`hermite_position`: ``q*`` by cubic Hermite from ``(q^n, qdot^n, q^{n+1}, qdot^{n+1})``;
  ``v*`` and ``grad T*`` linear in ``f`` (:func:`linear`);
* :func:`surface_normal`: Lagrangian ``dT/dtau ~ T_sw ln(T^{n+1}/T^n) / h``, Eulerian
  ``d_tau T = dT/dtau - v* . grad T*``, covariant normal ``n_mu = -(d_tau T, d_x T, d_y T)``;
* :func:`surface_element`: ``dSigma_mu = nu_a n_mu / (s_sw u^nu n_nu)`` per unit
  space-time rapidity [fm**3, the factor ``tau`` included], so that
  ``s_sw u^mu dSigma_mu = nu_a`` exactly; a ``tau = const`` face reduces to
  ``dSigma_tau = tau nu_a / sigma*_a = nu_a / N_a`` (:func:`tau_face_element`).

:func:`temperature_gradient` is the SPH gradient of §8.3,
``grad T_a = 1 / (Omega_a sigma*_a) sum_b nu_b (T_b - T_a) Y_ab(H_a)`` (``Y_ab(H_a) =
grad_a W(r_ab, H_a)``), a gather pass of the engine (:func:`varsph.engine.loops.gather_with`)
over the neighbour lists of the rates' smoothing. For general volume weights ``x`` it is
``1 / (Omega_a y_a) sum_b x_b (T_b - T_a) Y_ab(H_a)`` with ``y_a = sum_b x_b W_ab``, which for
``x = z = nu`` is the formula above (``y = sigma*``).

Units: ``hbar = c = 1``, lengths and times in fm, ``T`` in 1/fm, ``s`` in 1/fm**3.
"""

from __future__ import annotations

from functools import cache

import numba as nb
import numpy as np

from ..engine.geometry import Domain
from ..engine.kernels import gradient_factors, w_dwq_iq
from ..engine.loops import FAST, gather_with, put_table, scatter_rows
from ..engine.smoothing import Smoothing
from ..engine.threads import n_threads

# Columns of the table of the gradient pass (:func:`gradient_gather_term`): the volume weight
# x, the field f (here T), H, 1/H and C_d / H**(d + 2).
_GX, _GF, _GH, _GIH, _GCF = range(5)
_GCOLUMNS = 5


@nb.njit(inline="always")
def gradient_gather_term(s, t, dx, dy, dz, r2, props, par, kid, d, opt, acc):
    """The pair term of the SPH difference gradient (contract of
    :func:`varsph.engine.loops.gather_with`): ``acc += x_b (f_b - f_a) F(r_ab, H_a) r_ab``
    for ``a = s``, ``b = t`` (``Y_ab(H_a) = F(r_ab, H_a) r_ab``, SPEC §2), zero beyond ``H_a``
    and for ``b = a``."""
    r = np.sqrt(r2)
    inv_r = 1.0 / max(r, 1e-300)
    F = props[s, _GCF] * w_dwq_iq(r * props[s, _GIH], props[s, _GH] * inv_r, kid, d)[1]
    c = props[t, _GX] * (props[t, _GF] - props[s, _GF]) * F
    return acc[0] + c * dx, acc[1] + c * dy, acc[2] + c * dz


@cache
def _gradient_pass(kid: int, d: int):
    """The compiled :func:`gradient_gather_term` pass for kernel ``kid`` in ``d`` dimensions
    (compile-time constants, as the force passes)."""
    @nb.njit(cache=True, parallel=True, fastmath=FAST)
    def run(off, nbr, pos, length, inv_length, wrap, props, par, out, nt):
        gather_with(gradient_gather_term, (0.0, 0.0, 0.0), off, nbr, pos, length, inv_length,
                    wrap, props, par, kid, d, 0, out, np.empty(0, dtype=np.bool_), nt)
    return run


def temperature_gradient(frame: Domain, positions: np.ndarray, smoothing: Smoothing,
                         x: np.ndarray, T: np.ndarray, kernel_id: int) -> np.ndarray:
    """``grad T_a = 1 / (Omega_a y_a) sum_b x_b (T_b - T_a) Y_ab(H_a)`` (SPEC_MILNE §8.3;
    ``x = z = nu``: ``y = sigma*``), ``(N, d)`` [units of ``T`` per fm].

    Parameters
    ----------
    frame:
        The geometry's Cartesian frame at the time of ``smoothing`` (``domain.frame(tau)``).
    positions:
        ``(N, d)`` positions in that frame [fm], particle order (used only where the smoothing
        holds no neighbour lists).
    smoothing:
        The smoothing of the rates of the same state (``rates.smoothing``: ``H``, ``y``,
        ``Omega``, the neighbour lists of its sorted frame).
    x:
        ``(N,)`` volume weights of those sums (``rates.x``).
    T:
        ``(N,)`` the field, particle order (the temperature [1/fm]).
    kernel_id:
        The formulation's kernel (``formulation.kernel.id``).
    """
    sm = smoothing
    n, d = positions.shape
    lists = sm.frame_lists(frame, positions)
    ih, cf = gradient_factors(sm.H, kernel_id, d)
    props = np.empty((n, _GCOLUMNS))
    put_table(props, [(_GX, x), (_GF, T), (_GH, sm.H), (_GIH, ih), (_GCF, cf)], sm.order)
    out = np.empty((n, 3))
    _gradient_pass(kernel_id, d)(*lists.arrays(), props, np.zeros(1), out, n_threads())
    sums = scatter_rows(out, sm.order)
    return sums[:, :d] / (sm.omega * sm.y)[:, None]


def crossing_fraction(T_n: np.ndarray, T_np1: np.ndarray, T_sw: float) -> np.ndarray:
    """``f = ln(T^n / T_sw) / ln(T^n / T^{n+1})`` in ``[0, 1]`` for ``T^n > T_sw >= T^{n+1}``
    (SPEC_MILNE §8.3: interpolation in ``ln T``); ``tau* = tau_n + f h``."""
    return np.log(T_n / T_sw) / np.log(T_n / T_np1)


def hermite_position(q_n: np.ndarray, qdot_n: np.ndarray, q_np1: np.ndarray,
                     qdot_np1: np.ndarray, f: np.ndarray, h: float) -> np.ndarray:
    """``q*`` [fm] by cubic Hermite interpolation at the fraction ``f`` (``(M,)``) of the step
    ``h`` [fm] from the ``(M, d)`` positions and velocities ``dq/dtau`` at both ends
    (SPEC_MILNE §8.3)."""
    f = np.asarray(f)[:, None]
    f2, f3 = f * f, f * f * f
    return ((2.0 * f3 - 3.0 * f2 + 1.0) * q_n + (f3 - 2.0 * f2 + f) * h * qdot_n
            + (3.0 * f2 - 2.0 * f3) * q_np1 + (f3 - f2) * h * qdot_np1)


def linear(a_n: np.ndarray, a_np1: np.ndarray, f: np.ndarray) -> np.ndarray:
    """``a_n + f (a_{n+1} - a_n)`` for ``(M,)`` or ``(M, k)`` arrays and the ``(M,)`` fraction
    ``f`` (``v*``, ``grad T*`` and ``pi*``, SPEC_MILNE §8.3)."""
    f = np.asarray(f)
    if a_n.ndim == 2:
        f = f[:, None]
    return a_n + f * (a_np1 - a_n)


def surface_normal(dT_dtau: np.ndarray, v: np.ndarray, grad_T: np.ndarray) -> np.ndarray:
    """The covariant normal ``n_mu = -(d_tau T, d_x T, d_y T)`` ``(M, 3)`` [1/fm**2] from the
    Lagrangian rate ``dT/dtau`` ``(M,)`` [1/fm**2] (along the particle), its velocity ``v``
    and the gradient ``grad T`` ``(M, 2)``, with the Eulerian ``d_tau T = dT/dtau - v .
    grad T`` (SPEC_MILNE §8.3). ``n_tau > 0`` where the fluid cools."""
    d_tau = dT_dtau - np.sum(v * grad_T, axis=1)
    return -np.column_stack([d_tau, grad_T])


def lorentz_factor(v: np.ndarray) -> np.ndarray:
    """``gamma = u^tau = (1 - v**2)**(-1/2)`` for ``(M, 2)`` transverse velocities (2+1-D,
    ``u^eta = 0``)."""
    return 1.0 / np.sqrt(1.0 - np.sum(v * v, axis=1))


def u_dot(v: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """``u^mu a_mu = gamma (a_tau + v_x a_x + v_y a_y)`` for covariant ``(M, 3)`` vectors
    ``a`` and ``(M, 2)`` velocities (``u = gamma (1, v_x, v_y)``)."""
    return lorentz_factor(v) * (sigma[:, 0] + np.sum(v * sigma[:, 1:], axis=1))


def surface_element(nu: np.ndarray, n: np.ndarray, v: np.ndarray, s_sw: float) -> np.ndarray:
    """``dSigma_mu = nu_a n_mu / (s_sw u^nu n_nu)`` ``(M, 3)``, covariant, per unit
    space-time rapidity [fm**3, the factor ``tau`` included] (SPEC_MILNE §8.3), so that
    ``s_sw u^mu dSigma_mu = nu_a``; ``nu`` ``(M,)`` the entropies per unit rapidity, ``n``
    the normals (:func:`surface_normal`), ``s_sw`` [1/fm**3] the entropy density at ``T_sw``."""
    return nu[:, None] * n / (s_sw * u_dot(v, n))[:, None]


def tau_face_element(nu: np.ndarray, N: np.ndarray) -> np.ndarray:
    """The element of a particle on a ``tau = const`` face: ``dSigma_tau = tau nu_a /
    sigma*_a = nu_a / N_a`` (``N = sigma*/tau`` [1/fm**3]), ``dSigma_x = dSigma_y = 0``
    (SPEC_MILNE §8.3), ``(M, 3)`` [fm**3]."""
    out = np.zeros((nu.size, 3))
    out[:, 0] = nu / N
    return out
