"""Newtonian variational SPH with a generic volume weight (SPEC §4-5).

With weights ``x`` (volume) and ``z`` (smoothing-length constraint), ``y_a = sum_b x_b W(r_ab, H_a)``,
``rho_a = m_a y_a / x_a`` and ``Q_a = P_a x_a / y_a**2``, the Euler-Lagrange equations of
``L = sum_a m_a (v_a**2 / 2 - u_a(rho_a, s_a))`` are (SPEC §5)

``m_a dv_a/dt = -sum_b [Q_a (x_b - z_b psi_a) Y_ab(H_a) + Q_b (x_a - z_a psi_b) Y_ab(H_b)]``,

``m_a du_a/dt = Q_a sum_b (x_b - z_b psi_a) v_ab . Y_ab(H_a) = Q_a dy_a/dt``,

with ``Y_ab(H) = F(r_ab, H) r_ab``. The force pass is a gather (:func:`force_gather_term`): each
particle sums its own side of every pair, so a pair is evaluated from both sides, with
expressions symmetric under ``a <-> b`` up to the sign of ``r_ab``; the two forces are then
opposite to rounding, and momentum and angular momentum are conserved to rounding; the energy
rate sums to zero to rounding (SPEC §9 T5).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields
from functools import cache
from typing import Any

import numba as nb
import numpy as np

from ..diagnostics import totals
from ..engine.evaluation import ForceTable, Formulation, evaluate, require_cartesian
from ..engine.geometry import Domain
from ..engine.kernels import gradient_factors, w_dwq_iq
from ..engine.loops import FAST, float_bits, gather_with, put_table, scatter_rows, uniform
from ..engine.neighbours import NeighbourLists
from ..engine.phases import phase
from ..engine.simd import wide_vectors
from ..engine.smoothing import EQUAL_H, NO_PSI, Smoothing, resum
from ..engine.threads import n_threads
from ..errors import ConfigError, StateError
from ..integrators import Leapfrog
from ..physics.dissipation import (
    DISSIPATIVE,
    IDEAL,
    TERMS,
    Dissipation,
    cullen_dehnen_local,
    dissipation_pair,
    pressure_gradient,
    terms_option,
)
from ..physics.eos import IdealGas
from ..physics.reference import Reference, get_reference
from ..physics.variational import ideal_pair
from ..state import State

# Columns of the table of the force pass (:func:`force_gather_term`), one row per slot of the
# sorted frame. Plain module-level ints: numba reads them as compile-time constants, so a
# named column costs what a literal index does (docs/engine.md#named-table-columns). Where an
# ``opt`` flag lets the pass read fewer columns, those are left unwritten
# (:meth:`NewtonianFormulation.evaluate`).
_COL_MASS = 0
"""``m_a`` (SPEC §4); also ``x`` and ``z`` with ``_MASS_WEIGHTS`` (the mass reference)."""
_COL_VOLUME_WEIGHT = 1
"""``x_a``, the volume weight of ``y_a = sum_b x_b W(r_ab, H_a)`` (SPEC §5)."""
_COL_CONSTRAINT_WEIGHT = 2
"""``z_a``, the weight of the smoothing-length constraint (SPEC §3.2)."""
_COL_PSI = 3
"""``psi_a``, the grad-h term of ``G_ab = (x_b - z_b psi_a) Y_ab(H_a)`` (SPEC §3.2)."""
_COL_PRESSURE_FACTOR = 4
"""``Q_a = P_a x_a / y_a**2``, the pressure factor of the equation of motion (SPEC §5)."""
_COL_H = 5
"""``H_a``, the support radius (SPEC §2)."""
_COL_INV_H = 6
"""``1 / H_a``: ``q = r / H`` without a division (:func:`varsph.engine.kernels.gradient_factors`)."""
_COL_GRADIENT_NORM = 7
"""``C_d / H_a**(d+2)``, the factor of ``F(r, H_a)`` (SPEC §2;
:func:`varsph.engine.kernels.gradient_factors`)."""
_COL_DENSITY = 8
"""``rho_a = m_a y_a / x_a`` (SPEC §5), for the pair mean ``rho_ab`` of the dissipation (§7)."""
_COL_SOUND_SPEED = 9
"""``c_a``, for the viscosity's signal speed ``c_a + c_b - 3 v_r`` (SPEC §7)."""
_COL_PRESSURE = 10
"""``P_a``, for the conduction's signal speed ``sqrt(|P_a - P_b| / rho_ab)`` (SPEC §7)."""
_COL_INTERNAL_ENERGY = 11
"""``u_a``, the conducted quantity (SPEC §7)."""
_COL_ALPHA = 12
"""``alpha_a``, the viscosity parameter (SPEC §7)."""
_COL_VELOCITY = 13
"""``v_a``, 3 columns (zero beyond the dimension), for ``v_ab . r_ab`` (SPEC §5, §7)."""
_FORCE_COLUMNS = _COL_VELOCITY + 3
_COL_PRESSURE_GRADIENT = _FORCE_COLUMNS
"""``grad P_a``, 3 columns, only with ``_PRESSURE_JUMP`` (the table is then 3 columns wider):
the conduction's trigger of the Cullen-Dehnen option (:func:`force_gather_term`)."""

# Accumulators of the force pass (its output columns, in the order of the term's tuple).
_OUT_FORCE = 0
"""``m_a dv_a/dt``, 3 columns: the ideal part (SPEC §5) plus the viscous one (SPEC §7)."""
_OUT_DY_DT = 3
"""``dy_a/dt = sum_b G_ab . v_ab`` (SPEC §3.2): ``m du/dt = Q dy/dt`` and ``div v``."""
_OUT_VISCOUS_HEATING = 4
"""``m_a du_a/dt`` from the viscosity (SPEC §7)."""
_OUT_CONDUCTION = 5
"""``m_a du_a/dt`` from the conduction (SPEC §7)."""
_FORCE_OUTPUTS = 6

# Outputs that the Cullen-Dehnen switch adds after those of the force pass (written by
# :meth:`NewtonianFormulation.run_force` from :func:`gradient_gather_term`'s sums).
_OUT_ALPHA_LOC = _FORCE_OUTPUTS
"""``alpha_loc`` of the Cullen-Dehnen indicator (:func:`~varsph.physics.dissipation.cullen_dehnen_local`)."""
_OUT_GRAD_DIV_V = _FORCE_OUTPUTS + 1
"""``div v = tr(grad v)`` of the linear-exact gradient [1/time]."""
_OUT_DDIV_V_DT = _FORCE_OUTPUTS + 2
"""``D_t div v = tr(grad a) - tr(grad v grad v)`` [1/time^2] (Cullen & Dehnen 2010 eq. 8)."""
_OUT_SHEAR_LIMITER = _FORCE_OUTPUTS + 3
"""The limiter ``xi`` in [0, 1] (Cullen & Dehnen 2010 eq. 18)."""
_OUT_CD_SIGNAL = _FORCE_OUTPUTS + 4
"""``v_sig = max_b [(c_a + c_b) / 2 - min(0, v_ab . e_ab)]`` over ``r_ab < H_a`` [length/time]."""
_CD_OUTPUTS = 5

# Columns of the table of the gradient pass (:func:`gradient_gather_term`), sorted frame.
_GR_H = 0
"""``H_a``."""
_GR_INV_H = 1
"""``1 / H_a``."""
_GR_GRADIENT_NORM = 2
"""``C_d / H_a**(d+2)``."""
_GR_VOLUME = 3
"""``V_a = m_a / rho_a`` [length^d], the volume element of the gradient estimates."""
_GR_WEIGHT = 4
"""``x_a``, the volume weight of ``y_a``: the weights of ``R_a`` (Cullen & Dehnen eq. 17)."""
_GR_SIGN = 5
"""``sign(div v_a)`` of the force pass's ``div v = -(1/y) dy/dt``."""
_GR_SOUND_SPEED = 6
"""``c_a``."""
_GR_VELOCITY = 7
"""``v_a``, 3 columns."""
_GR_ACCELERATION = 10
"""``a_a = dv_a/dt`` of the force pass, 3 columns."""
_GRADIENT_COLUMNS = _GR_ACCELERATION + 3
_GRADIENT_SUMS = 30
_GRADIENT_ZERO = (0.0,) * _GRADIENT_SUMS
"""``D`` (9), ``G^v`` (9), ``G^a`` (9), ``sum x sign w``, ``sum x w``, ``max v_sig``."""

# Columns of the table of the signal-speed pass (:func:`signal_gather_term`).
_SIG_SOUND_SPEED = 0
"""``c_a`` (SPEC §8: ``v_dt = c_a + c_b - 3 min(0, v_ab . e_ab)``)."""
_SIG_H = 1
"""``H_a``: the pairs within ``max(H_a, H_b)`` count."""
_SIG_VELOCITY = 2
"""``v_a``, 3 columns (zero beyond the dimension)."""
_SIGNAL_COLUMNS = _SIG_VELOCITY + 3


_MASS_WEIGHTS = 4
"""Flag of ``opt`` (beside ``TERMS`` of :mod:`varsph.physics.dissipation` and ``NO_PSI``, ``EQUAL_H``
of :mod:`varsph.engine.smoothing`): the weights are the masses (``x = z = m``, the mass
reference), so the table's ``x`` and ``z`` columns are not read."""
_EQUAL_ALPHA = 32
"""Flag of ``opt``: every particle has the same viscosity parameter (no switch), so
``alpha_ab = alpha_a`` and the neighbour's column is not read."""
_PRESSURE_JUMP = 64
"""Flag of ``opt`` (the ``"cullen_dehnen"`` switch with conduction): the conduction's signal
speed takes the pressure jump less its linear part, ``dP = P_a - P_b - (grad P_a + grad P_b) /
2 . r_ab`` (exact zero for a quadratic ``P``), so that it stays off in smooth flows (a steady
vortex, a shear layer in pressure balance) and on at jumps (shocks, contact blips)."""

# Columns of the table of the pressure-gradient pass (:func:`pressure_gather_term`).
_PG_H = 0
_PG_INV_H = 1
_PG_GRADIENT_NORM = 2
_PG_VOLUME = 3
"""``V_a = m_a / rho_a``."""
_PG_PRESSURE = 4
_PRESSURE_COLUMNS = 5
_PRESSURE_SUMS = 12
_PRESSURE_ZERO = (0.0,) * _PRESSURE_SUMS


@wide_vectors  # (8 lanes with AVX-512; measurements: docs/engine.md#wide-vectors-for-the-force-pass)
@nb.njit(inline="always")
def force_gather_term(s, t, dx, dy, dz, r2, props, par, kid, d, opt, acc):
    """The step's pair term, gather form (contract of :func:`varsph.engine.loops.gather_with`).

    The physics is :func:`ideal_pair` and :func:`varsph.physics.dissipation.dissipation_pair` for the
    pair ``a = s``, ``b = t`` (together, so that the kernel factors and ``v_ab . r_ab`` are
    computed once), added to ``a`` only: ``m dv/dt`` (acc 0-2, ideal SPEC §5 plus viscous),
    ``dy/dt`` (3), ``m du/dt`` from viscosity (4) and conduction (5) (SPEC §7, ``par[0]`` the
    conductivity parameter). ``opt & TERMS`` says which dissipation terms are on: ``IDEAL``
    (none: the ideal part alone), ``VISCOUS`` (viscosity) or ``DISSIPATIVE`` (viscosity and
    conduction); the terms left out are exact zeros. The flags ``_MASS_WEIGHTS``, ``NO_PSI``,
    ``EQUAL_H`` and ``_EQUAL_ALPHA`` read ``m`` for ``x`` and ``z``, 0 for ``psi``, and
    ``a``'s own ``H`` and ``alpha`` for ``b``'s: the same values, fewer columns gathered (and,
    with ``EQUAL_H``, one kernel factor computed instead of two). Every expression is
    symmetric under ``a <-> b`` up to the sign of ``r_ab``, so the pair's force on ``b``
    (computed from ``b``) is the opposite one. Zero beyond ``max(H_a, H_b)``.
    """
    r = np.sqrt(r2)
    inv_r = 1.0 / max(r, 1e-300)  # (one division for both kernel factors and the viscosity)
    F_a = props[s, _COL_GRADIENT_NORM] * w_dwq_iq(r * props[s, _COL_INV_H],
                                                  props[s, _COL_H] * inv_r, kid, d)[1]
    if opt & EQUAL_H:
        F_b = F_a
    else:
        F_b = props[t, _COL_GRADIENT_NORM] * w_dwq_iq(r * props[t, _COL_INV_H],
                                                      props[t, _COL_H] * inv_r, kid, d)[1]
    cx = _COL_MASS if opt & _MASS_WEIGHTS else _COL_VOLUME_WEIGHT
    cz = _COL_MASS if opt & _MASS_WEIGHTS else _COL_CONSTRAINT_WEIGHT
    psi_s = 0.0 if opt & NO_PSI else props[s, _COL_PSI]
    psi_t = 0.0 if opt & NO_PSI else props[t, _COL_PSI]
    g_a, g_b, sp = ideal_pair(F_a, F_b, props[s, cx], props[t, cx], props[s, cz], props[t, cz],
                              psi_s, psi_t, props[s, _COL_PRESSURE_FACTOR],
                              props[t, _COL_PRESSURE_FACTOR])
    cv = _COL_VELOCITY
    vr = ((props[s, cv] - props[t, cv]) * dx + (props[s, cv + 1] - props[t, cv + 1]) * dy
          + (props[s, cv + 2] - props[t, cv + 2]) * dz)
    heat = 0.0
    q = 0.0
    if opt & TERMS != IDEAL:
        # (without a branch on the pair: alpha = 0 makes the viscous terms exact zeros)
        alpha_ab = (props[s, _COL_ALPHA] if opt & _EQUAL_ALPHA
                    else 0.5 * (props[s, _COL_ALPHA] + props[t, _COL_ALPHA]))
        dP = props[s, _COL_PRESSURE] - props[t, _COL_PRESSURE]
        if opt & _PRESSURE_JUMP:  # (the jump less its linear part: symmetric, as dP is)
            cg = _COL_PRESSURE_GRADIENT
            dP -= 0.5 * ((props[s, cg] + props[t, cg]) * dx + (props[s, cg + 1] + props[t, cg + 1]) * dy
                         + (props[s, cg + 2] + props[t, cg + 2]) * dz)
        fv, heat, q = dissipation_pair(
            r, inv_r, vr, 0.5 * (F_a + F_b), props[s, _COL_MASS] * props[t, _COL_MASS],
            0.5 * (props[s, _COL_DENSITY] + props[t, _COL_DENSITY]), alpha_ab,
            props[s, _COL_SOUND_SPEED] + props[t, _COL_SOUND_SPEED], dP,
            props[s, _COL_INTERNAL_ENERGY] - props[t, _COL_INTERNAL_ENERGY], par[0],
            opt & TERMS == DISSIPATIVE)
        sp += fv
    # (the order of _OUT_FORCE (3), _OUT_DY_DT, _OUT_VISCOUS_HEATING, _OUT_CONDUCTION)
    return (acc[0] - sp * dx, acc[1] - sp * dy, acc[2] - sp * dz, acc[3] + g_a * vr,
            acc[4] + heat, acc[5] + q)


@nb.njit(inline="always")
def pressure_gather_term(s, t, dx, dy, dz, r2, props, par, kid, d, opt, acc):
    """The sums of the linear-exact ``grad P`` (gather form): for ``a = s``, ``b = t``,
    ``D_ij += V_b (r_b - r_a)_i (grad_a W_ab)_j`` (acc 0-8) and ``G^P_j += V_b (P_b - P_a)
    (grad_a W_ab)_j`` (9-11); :func:`varsph.physics.dissipation.pressure_gradient` solves them."""
    r = np.sqrt(r2)
    inv_r = 1.0 / max(r, 1e-300)
    fq = w_dwq_iq(r * props[s, _PG_INV_H], props[s, _PG_H] * inv_r, kid, d)[1]
    f = props[s, _PG_GRADIENT_NORM] * fq * props[t, _PG_VOLUME]
    gx = f * dx
    gy = f * dy
    gz = f * dz
    dp = props[t, _PG_PRESSURE] - props[s, _PG_PRESSURE]
    return (acc[0] - dx * gx, acc[1] - dx * gy, acc[2] - dx * gz,
            acc[3] - dy * gx, acc[4] - dy * gy, acc[5] - dy * gz,
            acc[6] - dz * gx, acc[7] - dz * gy, acc[8] - dz * gz,
            acc[9] + dp * gx, acc[10] + dp * gy, acc[11] + dp * gz)


@cache
def _pressure_pass(kid: int, d: int):
    """The compiled :func:`pressure_gather_term` pass."""
    @nb.njit(cache=True, parallel=True, fastmath=FAST)
    def run(off, nbr, pos, length, inv_length, wrap, props, par, out, nt):
        gather_with(pressure_gather_term, _PRESSURE_ZERO, off, nbr, pos, length,
                    inv_length, wrap, props, par, kid, d, 0, out, np.empty(0, dtype=np.bool_), nt)
    return run


@nb.njit(inline="always")
def gradient_gather_term(s, t, dx, dy, dz, r2, props, par, kid, d, opt, acc):
    """The sums of the Cullen-Dehnen indicator, gather form (:func:`varsph.engine.loops.gather_with`).

    For ``a = s``, ``b = t``, ``grad_a W_ab = F(r, H_a) r_ab`` and ``V_b = m_b / rho_b``:
    ``D_ij += V_b (r_b - r_a)_i (grad_a W)_j`` (acc 0-8), ``G^v_ij += V_b (v_b - v_a)_i
    (grad_a W)_j`` (9-17), ``G^a_ij`` likewise for the accelerations (18-26), ``x_b sign(div
    v_b) w`` (27) and ``x_b w`` (28) with ``w = w(r / H_a)`` the kernel's shape (the pair terms
    of ``R_a``), and the maximum (29) of ``(c_a + c_b) / 2 - min(0, v_ab . e_ab)`` over
    ``r < H_a``. Row-major 3 x 3 blocks (zero beyond ``d``). A read-only diagnostic pass: it
    adds no force, so conservation is that of the force pass.
    """
    r = np.sqrt(r2)
    inv_r = 1.0 / max(r, 1e-300)
    w, fq = w_dwq_iq(r * props[s, _GR_INV_H], props[s, _GR_H] * inv_r, kid, d)
    f = props[s, _GR_GRADIENT_NORM] * fq * props[t, _GR_VOLUME]  # V_b F(r, H_a)
    gx = f * dx
    gy = f * dy
    gz = f * dz
    cv = _GR_VELOCITY
    ca = _GR_ACCELERATION
    ux = props[t, cv] - props[s, cv]
    uy = props[t, cv + 1] - props[s, cv + 1]
    uz = props[t, cv + 2] - props[s, cv + 2]
    ax = props[t, ca] - props[s, ca]
    ay = props[t, ca + 1] - props[s, ca + 1]
    az = props[t, ca + 2] - props[s, ca + 2]
    wx = props[t, _GR_WEIGHT] * w
    vr = -(ux * dx + uy * dy + uz * dz) * inv_r  # v_ab . e_ab
    vs = 0.5 * (props[s, _GR_SOUND_SPEED] + props[t, _GR_SOUND_SPEED]) - min(0.0, vr)
    inside = r2 < props[s, _GR_H] * props[s, _GR_H]
    return (acc[0] - dx * gx, acc[1] - dx * gy, acc[2] - dx * gz,
            acc[3] - dy * gx, acc[4] - dy * gy, acc[5] - dy * gz,
            acc[6] - dz * gx, acc[7] - dz * gy, acc[8] - dz * gz,
            acc[9] + ux * gx, acc[10] + ux * gy, acc[11] + ux * gz,
            acc[12] + uy * gx, acc[13] + uy * gy, acc[14] + uy * gz,
            acc[15] + uz * gx, acc[16] + uz * gy, acc[17] + uz * gz,
            acc[18] + ax * gx, acc[19] + ax * gy, acc[20] + ax * gz,
            acc[21] + ay * gx, acc[22] + ay * gy, acc[23] + ay * gz,
            acc[24] + az * gx, acc[25] + az * gy, acc[26] + az * gz,
            acc[27] + wx * props[t, _GR_SIGN], acc[28] + wx,
            max(acc[29], vs if inside else 0.0))


@cache
def _gradient_pass(kid: int, d: int):
    """The compiled :func:`gradient_gather_term` pass."""
    @nb.njit(cache=True, parallel=True, fastmath=FAST)
    def run(off, nbr, pos, length, inv_length, wrap, props, par, out, nt):
        gather_with(gradient_gather_term, _GRADIENT_ZERO, off, nbr, pos, length,
                    inv_length, wrap, props, par, kid, d, 0, out, np.empty(0, dtype=np.bool_), nt)
    return run


def _force_options(diss: Dissipation | None, x: np.ndarray, z: np.ndarray, masses: np.ndarray,
                   sm: Smoothing, alpha: np.ndarray | None) -> int:
    """``opt`` of :func:`force_gather_term` for a state: the dissipation terms that are on and
    the flags that hold (the table then needs only the columns that this ``opt`` reads)."""
    opt = terms_option(diss) | sm.pass_flags()
    if x is masses and z is masses:
        opt |= _MASS_WEIGHTS
    if diss is not None and uniform(alpha):  # (no switch)
        opt |= _EQUAL_ALPHA
    return opt


@cache
def _force_pass(kid: int, d: int, opt: int = DISSIPATIVE):
    """The compiled :func:`force_gather_term` pass for kernel ``kid`` in ``d`` dimensions with
    the dissipation terms and flags ``opt`` (each combination compiles once: they are
    constants)."""
    @nb.njit(cache=True, parallel=True, fastmath=FAST)
    def run(off, nbr, pos, length, inv_length, wrap, props, par, out, nt):
        gather_with(force_gather_term, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), off, nbr, pos, length,
                    inv_length, wrap, props, par, kid, d, opt, out, np.empty(0, dtype=np.bool_),
                    nt)
    return run


@nb.njit(inline="always")
def signal_gather_term(s, t, dx, dy, dz, r2, props, par, kid, d, opt, acc):
    """``v_dt = c_a + c_b - 3 min(0, v_ab . e_ab)`` over pairs within ``max(H_a, H_b)`` (SPEC
    §8), the maximum kept (gather form; columns: sound speed, H, velocity), as the bits of
    the float (:func:`varsph.engine.loops.float_bits`; the pass's output is read as float64)."""
    cv = _SIG_VELOCITY
    vr = ((props[s, cv] - props[t, cv]) * dx + (props[s, cv + 1] - props[t, cv + 1]) * dy
          + (props[s, cv + 2] - props[t, cv + 2]) * dz)
    v = (props[s, _SIG_SOUND_SPEED] + props[t, _SIG_SOUND_SPEED]
         - 3.0 * min(0.0, vr) / max(np.sqrt(r2), 1e-300))
    h = max(props[s, _SIG_H], props[t, _SIG_H])
    # (v >= 0: the maximum is taken on the bits of |v|, an integer reduction that vectorises;
    # abs clears the sign of a zero and of a NaN, which then still comes out)
    return (max(acc[0], float_bits(abs(v if r2 < h * h else 0.0))),)


@cache
def _signal_pass(kid: int, d: int):
    """The compiled :func:`signal_gather_term` pass."""
    @nb.njit(cache=True, parallel=True, fastmath=FAST)
    def run(off, nbr, pos, length, inv_length, wrap, props, par, out, nt):
        gather_with(signal_gather_term, (np.int64(0),), off, nbr, pos, length, inv_length, wrap,
                    props, par, kid, d, 0, out, np.empty(0, dtype=np.bool_), nt)
    return run


@dataclass
class Rates:
    """Everything a formulation evaluates for one state. Arrays are ``(N,)`` or ``(N, d)``."""

    acceleration: np.ndarray
    """``dv/dt`` [length/time^2], ``(N, d)``."""
    du_dt: np.ndarray
    """``du/dt`` [length^2/time^3], ``(N,)``, ideal plus dissipative part."""
    dthermal_dt: np.ndarray
    """Rate of the evolved thermal variable (``dA/dt`` or ``du/dt``)."""
    density: np.ndarray
    """``rho_a = m_a y_a / x_a`` [mass/length^d]."""
    pressure: np.ndarray
    internal_energy: np.ndarray
    entropy: np.ndarray
    """Entropy function ``A = P / rho**gamma``."""
    sound_speed: np.ndarray
    smoothing_length: np.ndarray
    """Support radius ``H`` [length]."""
    x: np.ndarray
    z: np.ndarray
    div_v: np.ndarray
    """Velocity divergence ``-(1/y) dy/dt`` (SPEC §7)."""
    smoothing: Smoothing = field(repr=False)
    alpha: np.ndarray | None = None
    """Viscosity parameter used (``None`` without dissipation)."""
    dalpha_dt: np.ndarray | None = None
    viscous_heating: np.ndarray | None = None
    """Per-particle viscous ``du/dt`` (never negative)."""
    conduction: np.ndarray | None = None
    """Per-particle ``du/dt`` from artificial conduction."""
    alpha_loc: np.ndarray | None = None
    """The Cullen-Dehnen ``alpha_loc`` (``None`` with the other switches)."""
    ddiv_v_dt: np.ndarray | None = None
    """``D_t div v`` [1/time^2] of the Cullen-Dehnen indicator (``None`` otherwise)."""
    shear_limiter: np.ndarray | None = None
    """The Cullen-Dehnen limiter ``xi`` in [0, 1] (``None`` otherwise)."""

    def particle_arrays(self) -> list[np.ndarray | None]:
        """The per-particle arrays, those of :attr:`smoothing` included (some may be the
        same array, or ``None``)."""
        return ([getattr(self, f.name) for f in fields(self) if f.name != "smoothing"]
                + self.smoothing.particle_arrays())


@dataclass
class Thermodynamics:
    """What :meth:`NewtonianFormulation.end_density` finds from the kernel sums, ``(N,)`` each."""

    density: np.ndarray
    """``rho = m y / x`` (SPEC §5)."""
    pressure: np.ndarray
    internal_energy: np.ndarray
    entropy: np.ndarray
    """Entropy function ``A = P / rho**gamma``."""
    pressure_factor: np.ndarray
    """``Q = P x / y**2`` (SPEC §5)."""
    sound_speed: np.ndarray


class NewtonianFormulation(Formulation):
    """Newtonian ideal-fluid formulation with a pluggable reference density (SPEC §4-5).

    The state's ``momenta`` are the velocities, its ``amounts`` the masses and its
    ``thermal`` the entropy function ``A`` or the specific internal energy ``u``
    (:attr:`thermal`). :func:`varsph.engine.evaluation.evaluate` evaluates it through its hooks.

    Parameters
    ----------
    kernel:
        Kernel name (``"M4"``, ``"M6"``, ``"WC2"``, ``"WC4"``, ``"WC6"``).
    dimension:
        1, 2 or 3.
    reference:
        Volume weight: ``"mass"``, ``"number"``, ``"entropy"`` or ``"energy"`` (SPEC §5).
    gamma:
        Adiabatic index of the ideal gas.
    eta:
        Smoothing-length parameter ``eta_H`` (SPEC §3.2); ``None`` picks 2.4 scaled to equal
        resolution for the kernel.
    h_tolerance:
        Relative tolerance of the H solve.
    fixed_h:
        Keep ``H`` fixed (no solve; ``Omega = 1``, ``psi = 0``).
    dissipation:
        :class:`~varsph.physics.dissipation.Dissipation` settings, or ``None`` for ideal flow.
    """

    regime = "newtonian"

    def __init__(self, kernel: str = "M4", dimension: int = 1, reference: str = "mass",
                 gamma: float = 5.0 / 3.0, eta: float | None = None, h_tolerance: float = 1e-10,
                 fixed_h: bool = False, dissipation: Dissipation | None = None) -> None:
        super().__init__(kernel, dimension, eta, h_tolerance, fixed_h)
        self.reference: Reference = get_reference(reference)
        self.eos = IdealGas(gamma)
        self.dissipation = dissipation
        self.full_force_table = False
        """Write every column of the force table and run the pass variant that reads them all
        (no flag of ``opt`` that lets it skip columns): the same rates to rounding, slower;
        for tests that compare the variants."""

    @property
    def gamma(self) -> float:
        return self.eos.gamma

    @property
    def thermal(self) -> str:
        """The evolved thermal variable: ``"entropy"`` or ``"internal_energy"``."""
        return self.reference.thermal

    def weights(self, domain: Domain, state: State, t: float, x: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, Smoothing | None]:
        """Volume and constraint weights ``(x, z, None)`` of the state's thermal variable
        (SPEC §5); with ``x`` given, that and the reference's ``z``."""
        m = state.amounts
        if x is not None:
            n = m.size
            return x, self.reference.weights(m, np.ones(n), np.ones(n), self.gamma)[1], None
        if self.thermal == "entropy":
            x, z = self.reference.weights(m, state.thermal, None, self.gamma)
        else:
            x, z = self.reference.weights(m, None, state.thermal, self.gamma)
        return x, z, None

    def thermodynamics(self, masses, x, y, thermal):
        """Density, pressure, internal energy and entropy from the smoothed weights.

        ``rho = m y / x`` (SPEC §5); ``thermal`` is ``A`` or ``u`` as :attr:`thermal` says.
        """
        rho = masses * y / x
        if self.thermal == "entropy":
            A = thermal
            u = self.eos.internal_energy_from_entropy(rho, A)
            P = self.eos.pressure(rho, u)  # (= A rho**gamma, without a second power)
        else:
            u = thermal
            P = self.eos.pressure(rho, u)
            A = self.eos.entropy_from_internal_energy(rho, u)
        return rho, P, u, A

    def check(self, state: State) -> State:
        """Dissipation needs the viscosity parameters ``alpha``."""
        if self.dissipation is not None and state.alpha is None:
            raise ConfigError("dissipation is on but no alpha (viscosity parameter) was given")
        return state

    def end_density(self, domain: Domain, state: State, x: np.ndarray, z: np.ndarray,
                    sm: Smoothing, t: float, guess: np.ndarray | None = None
                    ) -> tuple[Thermodynamics, ForceTable]:
        """The thermodynamics (SPEC §5) and the force table, of the columns that the pass
        variant for this state reads (:func:`_force_options`)."""
        d = self.dimension
        n = state.n
        masses, alpha = state.amounts, state.alpha
        rho, P, u, A = self.thermodynamics(masses, x, sm.y, state.thermal)
        check_thermo(rho, P)
        Q = P * x / sm.y**2
        c = self.eos.sound_speed(rho, P)
        diss = self.dissipation
        opt = DISSIPATIVE if self.full_force_table else _force_options(diss, x, z, masses, sm,
                                                                       alpha)
        ih, cf = gradient_factors(sm.H, self.kernel.id, d)  # 1/H, C_d / H**(d + 2)
        # (the columns the pass reads: the others are left unwritten)
        columns = [(_COL_MASS, masses), (_COL_PRESSURE_FACTOR, Q), (_COL_H, sm.H),
                   (_COL_INV_H, ih), (_COL_GRADIENT_NORM, cf), (_COL_VELOCITY, state.momenta)]
        if not opt & _MASS_WEIGHTS:
            columns += [(_COL_VOLUME_WEIGHT, x), (_COL_CONSTRAINT_WEIGHT, z)]
        if not opt & NO_PSI:
            columns.append((_COL_PSI, sm.psi))
        if opt & TERMS != IDEAL:
            # (alpha = 0 makes the viscous terms exact zeros where dissipation is off)
            columns += [(_COL_DENSITY, rho), (_COL_SOUND_SPEED, c),
                        (_COL_ALPHA, alpha if diss is not None else np.zeros(n))]
        if opt & TERMS == DISSIPATIVE:
            columns += [(_COL_PRESSURE, P), (_COL_INTERNAL_ENERGY, u)]
        width = _FORCE_COLUMNS
        if diss is not None and diss.cullen_dehnen and opt & TERMS == DISSIPATIVE:
            opt |= _PRESSURE_JUMP
            width += 3
            columns.append((_COL_PRESSURE_GRADIENT,
                            self._pressure_gradient(domain, state, sm, masses / rho, P)))
        par = np.array([0.0 if diss is None else diss.alpha_u])
        thermo = Thermodynamics(density=rho, pressure=P, internal_energy=u, entropy=A,
                                pressure_factor=Q, sound_speed=c)
        outputs = _FORCE_OUTPUTS + (_CD_OUTPUTS if diss is not None and diss.cullen_dehnen else 0)
        return thermo, ForceTable(opt=opt, width=width, columns=columns,
                                  outputs=outputs, par=par)

    def _pressure_gradient(self, domain: Domain, state: State, sm: Smoothing,
                           volume: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Linear-exact ``grad P`` ``(N, d)`` [pressure/length] in particle order: a gather
        pass (:func:`pressure_gather_term`) on the smoothing's lists, with the volumes
        ``V = m / rho`` ``(N,)``."""
        d = self.dimension
        n = state.n
        ih, cf = gradient_factors(sm.H, self.kernel.id, d)
        props = np.empty((n, _PRESSURE_COLUMNS))
        put_table(props, [(_PG_H, sm.H), (_PG_INV_H, ih), (_PG_GRADIENT_NORM, cf),
                          (_PG_VOLUME, volume), (_PG_PRESSURE, P)], sm.order)
        lists = sm.frame_lists(domain, state.positions)
        sums = np.empty((n, _PRESSURE_SUMS))
        _pressure_pass(self.kernel.id, d)(*lists.arrays(), props, np.zeros(1), sums, n_threads())
        return scatter_rows(np.ascontiguousarray(pressure_gradient(sums, d)[:, :d]), sm.order)

    def run_force(self, lists: NeighbourLists, props: np.ndarray, par: np.ndarray,
                  out: np.ndarray, opt: int) -> None:
        """The compiled :func:`force_gather_term` pass (:func:`_force_pass`); with the
        Cullen-Dehnen switch then the gradient pass on its accelerations
        (:meth:`_cullen_dehnen`), whose results fill the outputs after the force pass's."""
        _force_pass(self.kernel.id, self.dimension, opt)(*lists.arrays(), props, par, out,
                                                           n_threads())
        diss = self.dissipation
        if diss is not None and diss.cullen_dehnen:
            self._cullen_dehnen(lists, props, out, opt)

    def _cullen_dehnen(self, lists: NeighbourLists, props: np.ndarray, out: np.ndarray,
                       opt: int) -> None:
        """The Cullen & Dehnen (2010) indicator in the sorted frame, from the force table
        ``props`` and the force pass's sums in ``out`` (its first ``_FORCE_OUTPUTS`` columns):
        a gather pass (:func:`gradient_gather_term`) over the velocities and the accelerations
        ``a = (m dv/dt) / m``, then :func:`~varsph.physics.dissipation.cullen_dehnen_local`;
        written to ``out[:, _OUT_ALPHA_LOC:_OUT_CD_SIGNAL + 1]``."""
        d = self.dimension
        kid = self.kernel.id
        n = props.shape[0]
        m = props[:, _COL_MASS]
        g = np.zeros((n, _GRADIENT_COLUMNS))
        g[:, _GR_H] = props[:, _COL_H]
        g[:, _GR_INV_H] = props[:, _COL_INV_H]
        g[:, _GR_GRADIENT_NORM] = props[:, _COL_GRADIENT_NORM]
        g[:, _GR_VOLUME] = m / props[:, _COL_DENSITY]
        xw = props[:, _COL_MASS if opt & _MASS_WEIGHTS else _COL_VOLUME_WEIGHT]
        g[:, _GR_WEIGHT] = xw
        g[:, _GR_SIGN] = np.sign(-out[:, _OUT_DY_DT])  # sign(div v), div v = -(1/y) dy/dt
        g[:, _GR_SOUND_SPEED] = props[:, _COL_SOUND_SPEED]
        g[:, _GR_VELOCITY:_GR_VELOCITY + 3] = props[:, _COL_VELOCITY:_COL_VELOCITY + 3]
        g[:, _GR_ACCELERATION:_GR_ACCELERATION + d] = (out[:, _OUT_FORCE:_OUT_FORCE + d]
                                                       / m[:, None])
        sums = np.empty((n, _GRADIENT_SUMS))
        _gradient_pass(kid, d)(*lists.arrays(), g, np.zeros(1), sums, n_threads())
        w0 = float(w_dwq_iq(0.0, np.inf, kid, d)[0])  # the self term of R (r = 0)
        R = ((sums[:, 27] + xw * g[:, _GR_SIGN] * w0) / (sums[:, 28] + xw * w0))
        v_sig = np.maximum(sums[:, 29], g[:, _GR_SOUND_SPEED])  # (at least c_a: the self pair)
        alpha_loc, div_v, ddiv, xi = cullen_dehnen_local(sums, R, v_sig, g[:, _GR_H],
                                                         self.dissipation.alpha_max, d)
        out[:, _OUT_ALPHA_LOC] = alpha_loc
        out[:, _OUT_GRAD_DIV_V] = div_v
        out[:, _OUT_DDIV_V_DT] = ddiv
        out[:, _OUT_SHEAR_LIMITER] = xi
        out[:, _OUT_CD_SIGNAL] = v_sig

    def end_force(self, state: State, x: np.ndarray, z: np.ndarray, sm: Smoothing,
                  density: Thermodynamics, sums: np.ndarray, t: float) -> Rates:
        """The rates of SPEC §5 (with dissipation §7) from the force pass's sums."""
        d = self.dimension
        n = state.n
        masses, alpha = state.amounts, state.alpha
        th = density
        A, u, c = th.entropy, th.internal_energy, th.sound_speed
        acceleration = sums[:, _OUT_FORCE:_OUT_FORCE + d] / masses[:, None]
        dy_dt = sums[:, _OUT_DY_DT]
        du_ideal = th.pressure_factor * dy_dt / masses  # SPEC §5: m du/dt = Q dy/dt
        div_v = -dy_dt / sm.y
        rates = Rates(acceleration=acceleration, du_dt=du_ideal, dthermal_dt=np.zeros(n),
                      density=th.density, pressure=th.pressure, internal_energy=u, entropy=A,
                      sound_speed=c, smoothing_length=sm.H, x=x, z=z, div_v=div_v, smoothing=sm)
        diss = self.dissipation
        if diss is not None:
            # the acceleration above includes the viscous part
            rates.viscous_heating = sums[:, _OUT_VISCOUS_HEATING] / masses
            rates.conduction = sums[:, _OUT_CONDUCTION] / masses
            du_diss = rates.viscous_heating + rates.conduction
            rates.du_dt = du_ideal + du_diss
            rates.alpha = alpha
            if diss.cullen_dehnen:
                # (copies: the carried arrays are permuted in place and must not overlap)
                rates.alpha_loc = sums[:, _OUT_ALPHA_LOC].copy()
                rates.ddiv_v_dt = sums[:, _OUT_DDIV_V_DT].copy()
                rates.shear_limiter = sums[:, _OUT_SHEAR_LIMITER].copy()
                rates.dalpha_dt = diss.cullen_dehnen_rate(alpha, rates.alpha_loc, sm.H, c,
                                                          sums[:, _OUT_CD_SIGNAL])
            else:
                rates.dalpha_dt = diss.alpha_rate(alpha, div_v, sm.H, c)
            if self.thermal == "entropy":
                # SPEC §7: dA/dt = (gamma - 1) / rho^(gamma - 1) du/dt|diss, where
                # (gamma - 1) / rho^(gamma - 1) = A / u (ideal gas; no power computed)
                rates.dthermal_dt = A / u * du_diss
        if self.thermal == "internal_energy":
            rates.dthermal_dt = rates.du_dt
        return rates

    def evaluate(self, domain: Domain, positions: np.ndarray, velocities: np.ndarray,
                 masses: np.ndarray, thermal: np.ndarray, H: np.ndarray,
                 x: np.ndarray | None = None, smoothing: Smoothing | None = None,
                 alpha: np.ndarray | None = None, t: float = 0.0) -> Rates:
        """Rates of change for a state given as arrays (:func:`varsph.engine.evaluation.evaluate`).

        ``x`` overrides the volume weights (frozen weights). ``smoothing`` reuses the result of an
        earlier smoothing pass for the same positions and weights (only velocities changed).
        ``alpha`` is the per-particle viscosity parameter (needed with dissipation).
        """
        state = State(positions, velocities, masses, thermal, H, alpha=alpha)
        return evaluate(self, domain, state, t, x=x, smoothing=smoothing)

    # ------------------------------------------------------------------ run hooks
    momentum_name = "velocity"
    """What the state's ``momenta`` are, in messages."""

    @property
    def thermal_name(self) -> str:
        """The thermal variable, in messages: ``"entropy"`` or ``"internal energy"``."""
        return "entropy" if self.thermal == "entropy" else "internal energy"

    def validate(self, domain: Domain, state: State) -> None:
        """Raise :class:`StateError` naming the first bad particle (:meth:`State.validate`)."""
        require_cartesian(self, domain)
        state.validate(domain, self.thermal_name, "positive", "velocities", "mass")

    def integrator(self) -> Leapfrog:
        """The integrator of a run: the kick-drift-kick :class:`~varsph.integrators.Leapfrog`."""
        return Leapfrog()

    def timestep(self, domain: Domain, state: State, rates: Rates, courant: float) -> float:
        """``dt = C min_a H_a / v_dt_a`` (:meth:`signal_speed`), also
        ``dt <= 0.25 min_a sqrt(H_a / |a_a|)`` (SPEC §8), for the rates a step starts from."""
        vdt = self.signal_speed(domain, state.positions, state.momenta, rates)
        H = rates.smoothing_length
        dt = courant * float(np.min(H / vdt))
        a = rates.acceleration
        amag = np.sqrt(np.einsum("ij,ij->i", a, a))
        with np.errstate(divide="ignore"):
            dt_acc = 0.25 * float(np.min(np.sqrt(H / amag)))
        return min(dt, dt_acc)

    def internal_energy_of(self, domain: Domain, state: State, rates: Rates,
                           matches: frozenset[str], exact: Callable[[], Rates]) -> np.ndarray:
        """``u`` of each particle: the carried rates' where they were evaluated at the state's
        thermal variable, else from it at their smoothing (the positions match)."""
        if "thermal" in matches:
            return rates.internal_energy
        return self.internal_energy(domain, state.positions, state.amounts, state.thermal,
                                    rates.smoothing)

    def diagnostics(self, domain: Domain, state: State, rates: Rates, matches: frozenset[str],
                    exact: Callable[[], Rates]) -> dict[str, Any]:
        """The totals of :func:`varsph.diagnostics.totals` (mass, momentum, angular momentum,
        kinetic, internal and total energy); their budget: all conserved (SPEC §9)."""
        u = self.internal_energy_of(domain, state, rates, matches, exact)
        return totals(state.positions, state.momenta, state.amounts, u)

    def energy_gradient(self, state: State, rates: Rates) -> tuple[np.ndarray, np.ndarray]:
        """``(v, de/dthermal)`` of ``e = v^2 / 2 + u`` at fixed density: ``1`` for the thermal
        variable ``u``, ``u / A`` for ``A`` (``u = A rho^(gamma - 1) / (gamma - 1)``)."""
        if self.thermal == "internal_energy":
            return state.momenta, np.ones(state.n)
        return state.momenta, rates.internal_energy / rates.entropy

    def snapshot_fields(self, state: State, rates: Rates) -> dict[str, np.ndarray]:
        """Per-particle arrays a snapshot stores, by GADGET/SWIFT name."""
        return {
            "Coordinates": state.positions, "Velocities": state.momenta, "Masses": state.amounts,
            "Density": rates.density, "InternalEnergy": rates.internal_energy,
            "Pressure": rates.pressure, "SmoothingLength": rates.smoothing_length,
            "Entropy": rates.entropy, "VolumeWeight": rates.x, "SoundSpeed": rates.sound_speed,
            "ThermalVariable": state.thermal,
        }

    @classmethod
    def from_dict(cls, f: dict[str, Any], dimension: int) -> NewtonianFormulation:
        """The formulation :meth:`to_dict` describes, in ``dimension`` dimensions."""
        diss = None if f["dissipation"] is None else Dissipation(**f["dissipation"])
        return cls(kernel=f["kernel"], dimension=dimension, reference=f["reference"],
                   gamma=f["gamma"], eta=f["eta"], h_tolerance=f["h_tolerance"],
                   fixed_h=f["fixed_h"], dissipation=diss)

    def signal_speed(self, domain: Domain, positions: np.ndarray, velocities: np.ndarray,
                     rates: Rates) -> np.ndarray:
        """Per-particle ``v_dt_a = max_b (c_a + c_b - 3 min(0, v_r))`` (SPEC §8), at least ``2 c_a``."""
        d = self.dimension
        lists = rates.smoothing.frame_lists(domain, positions)
        o = rates.smoothing.order
        n = velocities.shape[0]
        props = np.zeros((n, _SIGNAL_COLUMNS))
        put_table(props, [(_SIG_SOUND_SPEED, rates.sound_speed),
                          (_SIG_H, rates.smoothing_length), (_SIG_VELOCITY, velocities)], o)
        out_s = np.zeros((n, 1))
        with phase("timestep"):
            _signal_pass(self.kernel.id, d)(*lists.arrays(), props, np.zeros(1),
                                            out_s.view(np.int64), n_threads())  # (as bits)
        out = scatter_rows(out_s, o)
        return np.maximum(out[:, 0], 2.0 * rates.sound_speed)

    def internal_energy(self, domain: Domain, positions: np.ndarray, masses: np.ndarray,
                        thermal: np.ndarray, smoothing: Smoothing) -> np.ndarray:
        """Specific internal energy for the thermal state ``thermal`` at the positions and ``H``
        of ``smoothing`` (which may have been computed for another thermal state)."""
        if self.thermal == "internal_energy":
            return thermal.copy()
        x, z = self.reference.weights(masses, thermal, None, self.gamma)
        y = smoothing.y
        if self.reference.name == "entropy":  # x depends on A: recompute y at the same H
            y = resum(smoothing, x, z, self.kernel.id, self.dimension, fixed=True).y
        return self.thermodynamics(masses, x, y, thermal)[2]

    def internal_energy_total(self, domain: Domain, positions: np.ndarray, masses: np.ndarray,
                              x: np.ndarray, z: np.ndarray, entropy: np.ndarray,
                              H: np.ndarray) -> float:
        """Potential part of the Hamiltonian, ``U = sum_a m_a u_a(rho_a, A_a)``, at fixed weights.

        ``x``, ``z`` and the entropy function ``A`` are held fixed; ``H`` is solved (or kept with
        ``fixed_h``). ``-dU/dr_a`` is the force of :meth:`evaluate` (SPEC §5, §9 T4).
        """
        sm = self.smooth(domain, positions, x, z, H)
        rho = masses * sm.y / x
        return float(np.sum(masses * self.eos.internal_energy_from_entropy(rho, entropy)))

    def to_dict(self) -> dict:
        return {
            "regime": "newtonian",
            "kernel": self.kernel.name,
            "reference": self.reference.name,
            "gamma": self.gamma,
            "eta": self.eta,
            "h_tolerance": self.h_tolerance,
            "fixed_h": self.fixed_h,
            "dissipation": None if self.dissipation is None else self.dissipation.to_dict(),
        }


def check_thermo(rho: np.ndarray, P: np.ndarray) -> None:
    """Raise :class:`StateError` naming the first particle with a bad density or pressure."""
    for name, arr in (("density", rho), ("pressure", P)):
        bad = ~np.isfinite(arr) | (arr <= 0.0) if name == "density" else ~np.isfinite(arr) | (arr < 0.0)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise StateError(f"particle {i}: {name} is {arr[i]!r} (must be finite and positive)")
