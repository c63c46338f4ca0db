"""The special-relativistic formulation (SPEC §6), c = 1: :class:`RelativisticFormulation`.

The densities ``N_a = (nu_a / x_a) y_a`` (§6.1), the equations of motion and the energy
equation of §6.3 for general weights ``x, z`` (the pair term :func:`sr_force_gather_term`, built
from the variational pair function of :mod:`varsph.physics.variational`), and the Hamiltonian
``H = sum_a nu_a e_a`` (§6.2), as hooks of the one engine (:mod:`varsph.engine.evaluation`);
the primitive recovery is :mod:`varsph.physics.recovery`. The generalised leapfrog that
integrates it is :class:`varsph.integrators.SRLeapfrog` (§8).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields
from functools import cache
from typing import Any

import numba as nb
import numpy as np

from ..diagnostics import totals
from ..engine.evaluation import ForceTable, Formulation, density_pass, evaluate, require_cartesian
from ..engine.geometry import Domain
from ..engine.kernels import gradient_factors, w_dwq_iq
from ..engine.loops import FAST, float_bits, gather_with, put_table, scatter_rows
from ..engine.neighbours import NeighbourLists
from ..engine.smoothing import Smoothing
from ..engine.threads import n_threads, threads_for
from ..errors import ConfigError, StateError, unknown_name
from ..integrators import MATCHES_ALL, SRHeun, SRLeapfrog, sr_integrator
from ..physics.dissipation import (
    DISSIPATIVE,
    IDEAL,
    TERMS,
    Dissipation,
    sr_dissipation_pair,
    sr_lambda,
    terms_option,
)
from ..physics.eos import ConformalGas, SRIdealGas
from ..physics.qcd_eos import TabulatedEOS
from ..physics.recovery import (
    SREos,
    SRPrimitives,
    _per_particle,
    conserved_from_primitive,
    lorentz_factor,
    recover_dual,
    recover_energy,
    recover_entropy,
)
from ..physics.reference import SRReference, get_sr_reference
from ..physics.variational import ideal_pair
from ..state import State

# the SR formulation (SPEC §6.1-6.3)

# Columns of the table of the SR force pass (:func:`sr_force_gather_term`), one row per slot:
# the ideal part's inputs (SPEC §6.3: x, z, psi, Q = P x / y**2), H, 1/H and C_d / H**(d+2),
# the dissipation's (SPEC §7: nu, N, w, P, eps + P, c_s, the conducted u, alpha), then the
# three-velocity (3 columns, zero beyond the dimension).
(_TX, _TZ, _TPSI, _TQ, _TH, _TIH, _TCF, _TNU, _TN, _TW, _TP, _TEPS_P, _TC, _TU, _TALPHA,
 _TV) = range(16)
_TCOLUMNS = _TV + 3
_NOUT = 7
"""Accumulators of the SR force pass: ``nu dS/dt`` (3, ideal plus viscous), ``nu de/dt``
(ideal plus viscous), ``dy/dt``, the viscous heating and the conduction (``nu`` times each)."""


@nb.njit(inline="always")
def sr_force_gather_term(s, t, dx, dy, dz, r2, props, par, kid, d, opt, acc):
    """The SR pair term, gather form (contract of :func:`varsph.engine.loops.gather_with`), for the
    pair ``a = s``, ``b = t``, added to ``a`` only.

    SPEC §6.3 with the generic weights through :func:`~varsph.physics.variational.ideal_pair` (``g_a =
    (x_b - z_b psi_a) F(r, H_a)``, ``s = Q_a g_a + Q_b g_b``): ``nu_a dS_a/dt += -s r_ab``,
    ``nu_a de_a/dt += -(Q_a g_a v_b + Q_b g_b v_a) . r_ab``, ``dy_a/dt += g_a v_ab . r_ab``;
    with ``opt & TERMS`` not ``IDEAL`` the SR viscosity (and with ``DISSIPATIVE`` the
    conduction) of :func:`~varsph.physics.dissipation.sr_dissipation_pair` (SPEC §7), ``par[0]`` the
    conductivity parameter (no column-saving flags as in the Newtonian pass: each variant is
    a compile, and fixed-H SR runs are rare). Every expression is symmetric under ``a <-> b``
    up to the sign of ``r_ab``, so ``b``'s pass gives the opposite force and energy flux:
    ``sum nu S`` and ``sum nu e`` are conserved to rounding. Zero beyond ``max(H_a, H_b)``.
    """
    r = np.sqrt(r2)
    inv_r = 1.0 / max(r, 1e-300)
    F_a = props[s, _TCF] * w_dwq_iq(r * props[s, _TIH], props[s, _TH] * inv_r, kid, d)[1]
    F_b = props[t, _TCF] * w_dwq_iq(r * props[t, _TIH], props[t, _TH] * inv_r, kid, d)[1]
    Q_s = props[s, _TQ]
    Q_t = props[t, _TQ]
    g_a, g_b, sp = ideal_pair(F_a, F_b, props[s, _TX], props[t, _TX], props[s, _TZ],
                              props[t, _TZ], props[s, _TPSI], props[t, _TPSI], Q_s, Q_t)
    va_r = props[s, _TV] * dx + props[s, _TV + 1] * dy + props[s, _TV + 2] * dz  # v_a . r_ab
    vb_r = props[t, _TV] * dx + props[t, _TV + 1] * dy + props[t, _TV + 2] * dz  # v_b . r_ab
    de = -(Q_s * g_a * vb_r + Q_t * g_b * va_r)
    heat = 0.0
    q = 0.0
    if opt & TERMS != IDEAL:
        fc, de_v, heat, q = sr_dissipation_pair(
            r, inv_r, va_r, vb_r, 0.5 * (F_a + F_b), props[s, _TNU] * props[t, _TNU],
            0.5 * (props[s, _TN] + props[t, _TN]), 0.5 * (props[s, _TW] + props[t, _TW]),
            0.5 * (props[s, _TALPHA] + props[t, _TALPHA]), props[s, _TC], props[t, _TC],
            props[s, _TP] - props[t, _TP], 0.5 * (props[s, _TEPS_P] + props[t, _TEPS_P]),
            props[s, _TU] - props[t, _TU], par[0], opt & TERMS == DISSIPATIVE)
        sp += fc
        de += de_v
    return (acc[0] - sp * dx, acc[1] - sp * dy, acc[2] - sp * dz, acc[3] + de,
            acc[4] + g_a * (va_r - vb_r), acc[5] + heat, acc[6] + q)


@cache
def _sr_force_pass(kid: int, opt: int):
    """The compiled :func:`sr_force_gather_term` pass for kernel ``kid`` with the terms ``opt``
    (compile-time constants: each combination compiles once). The dimension ``d`` is an
    argument: the term reads it only in the kernel (the M4 kernel not at all), and each
    variant compiled costs a cold start time (docs/engine.md#compiled-variants-of-the-sr-passes)."""
    @nb.njit(cache=True, parallel=True, fastmath=FAST)
    def run(off, nbr, pos, length, inv_length, wrap, props, par, out, d, nt):
        gather_with(sr_force_gather_term, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), off, nbr, pos,
                    length, inv_length, wrap, props, par, kid, d, opt, out,
                    np.empty(0, dtype=np.bool_), nt)
    return run


# Columns of the table of the SR speeds pass (:func:`sr_speeds_gather_term`).
_SP_SOUND_SPEED = 0
"""``c_s``, the rest-frame sound speed of the characteristic speeds (SPEC §7-8)."""
_SP_H = 1
"""``H``: the pairs within ``max(H_a, H_b)`` count."""
_SP_VELOCITY = 2
"""``v``, 3 columns (zero beyond the dimension)."""
_SP_COLUMNS = _SP_VELOCITY + 3


@nb.njit(inline="always")
def sr_speeds_gather_term(s, t, dx, dy, dz, r2, props, par, kid, d, opt, acc):
    """The SR time step's two maxima over the pairs within ``max(H_a, H_b)`` (gather form;
    columns: sound speed, H, three-velocity), as the bits of the floats
    (:func:`varsph.engine.loops.float_bits`; the pass's output is read as float64):
    ``lambda_a + lambda_b`` with the characteristic speeds along ``e_ab`` (SPEC §7-8,
    :func:`~varsph.physics.dissipation.sr_lambda`), and the closing rate ``max(0, -v_ab . r_ab) / r_ab**2``
    of the approach limit (:meth:`RelativisticFormulation.approach_timestep`)."""
    inv_r = 1.0 / max(np.sqrt(r2), 1e-300)
    cv = _SP_VELOCITY
    va_r = props[s, cv] * dx + props[s, cv + 1] * dy + props[s, cv + 2] * dz
    vb_r = props[t, cv] * dx + props[t, cv + 1] * dy + props[t, cv + 2] * dz
    lam = (sr_lambda(va_r * inv_r, props[s, _SP_SOUND_SPEED])
           + sr_lambda(vb_r * inv_r, props[t, _SP_SOUND_SPEED]))
    closing = max(0.0, vb_r - va_r) * inv_r * inv_r
    h = max(props[s, _SP_H], props[t, _SP_H])
    inside = r2 < h * h
    # (both >= 0: maxima on the bits, integer reductions that vectorise; a NaN still comes out)
    return (max(acc[0], float_bits(abs(lam if inside else 0.0))),
            max(acc[1], float_bits(abs(closing if inside else 0.0))))


@nb.njit(cache=True, parallel=True, fastmath=FAST)
def _sr_speeds_pass(off, nbr, pos, length, inv_length, wrap, props, par, out, nt):
    """The compiled :func:`sr_speeds_gather_term` pass (it reads neither the kernel nor the
    dimension: one compiled pass for all)."""
    gather_with(sr_speeds_gather_term, (np.int64(0), np.int64(0)), off, nbr, pos, length,
                inv_length, wrap, props, par, 0, 3, 0, out, np.empty(0, dtype=np.bool_), nt)


BASES: dict[str, type] = {"baryon": SRIdealGas, "entropy": ConformalGas}
"""The base quantities and their default EOS."""
EOS_KINDS: dict[str, tuple[type, ...]] = {"baryon": (SRIdealGas,),
                                          "entropy": (ConformalGas, TabulatedEOS)}
"""The EOS types each base takes (a tabulated ``mu = 0`` EOS: ideal flow only)."""
"""Base quantity carried by the particles and the EOS family it goes with (SPEC §6.1)."""


@dataclass
class SRDensity:
    """What :meth:`RelativisticFormulation.end_density` finds from the kernel sums."""

    N: np.ndarray
    """Lab-frame density ``N = nu y / x`` (SPEC §6.1), ``(N,)``."""
    primitives: SRPrimitives
    e: np.ndarray
    """Energy per base (SPEC §6.2)."""
    e_tilde: np.ndarray
    """``e - 1`` (Gamma-law gas) or ``e`` (conformal)."""
    sound_speed: np.ndarray


@dataclass
class SRRates:
    """Everything the SR formulation evaluates for one state (c = 1).

    Arrays are ``(N,)`` or ``(N, d)``; "per base" means per unit of the base quantity ``nu``.
    """

    dS_dt: np.ndarray
    """``dS/dt`` [energy per base / time], ``(N, d)``."""
    de_dt: np.ndarray
    """``de/dt`` [energy per base / time], ``(N,)``."""
    N: np.ndarray
    """Lab-frame density of the base quantity ``N = nu y / x`` [base / length^d]."""
    dN_dt: np.ndarray
    """``dN/dt = (nu / x) dy/dt`` at frozen ``x`` (SPEC §6.3)."""
    n: np.ndarray
    """Rest-frame density ``N / gamma``."""
    v: np.ndarray
    """Three-velocity ``(N, d)`` [c]."""
    lorentz: np.ndarray
    """Lorentz factor ``gamma``."""
    P: np.ndarray
    """Rest-frame pressure [energy / length^d]."""
    w: np.ndarray
    """Enthalpy per base ``(eps + P) / n``."""
    e: np.ndarray
    """Energy per base ``gamma w - P / N = T^00 / N`` (SPEC §6.2)."""
    e_tilde: np.ndarray
    """``e - 1`` for the Gamma-law gas (no rest mass, computed without cancellation); ``e``
    for the conformal gas."""
    sound_speed: np.ndarray
    """Rest-frame sound speed ``c_s`` [c]."""
    smoothing_length: np.ndarray
    """Support radius ``H`` [length]."""
    x: np.ndarray
    """Volume weights used (frozen during the evaluation)."""
    z: np.ndarray
    """Constraint weights used."""
    div_v: np.ndarray
    """Lab-frame velocity divergence ``-(1/y) dy/dt`` (SPEC §7)."""
    smoothing: Smoothing = field(repr=False)
    primitives: SRPrimitives = field(repr=False)
    dthermal_dt: np.ndarray | None = None
    """Rate of the evolved thermal variable: zeros in the entropy form (``K`` is constant), the
    full ``de/dt`` (ideal plus dissipative) in the energy form (``d e_tilde/dt = de/dt``)."""
    alpha: np.ndarray | None = None
    """Viscosity parameters used (``None`` without dissipation)."""
    dalpha_dt: np.ndarray | None = None
    """``dalpha/dt`` of the switch (SPEC §7) [1 / time]."""
    viscous_heating: np.ndarray | None = None
    """Viscous heating per unit base, ``(de/dt - v . dS/dt)`` of the viscosity alone (SPEC §7),
    ``>= 0`` for every particle [energy per base / time]. ``nu`` times it is the particle's."""
    conduction: np.ndarray | None = None
    """``de/dt`` from the artificial conductivity (SPEC §7) [energy per base / time];
    ``sum nu conduction = 0``."""
    dentropy_dt: np.ndarray | None = None
    """Dual energy: ``dK/dt = (Gamma - 1) gamma n**(1 - Gamma) viscous_heating`` (SPEC §7), ``>= 0``
    [entropy constant / time]; ``None`` when the state carries no ``K``."""
    power: float = 0.0
    """``dH/dt`` at fixed ``(r, p)`` (:meth:`RelativisticFormulation.hamiltonian_rate`): 0 in
    SR, the longitudinal work rate ``-sum nu P / sigma*`` in Milne coordinates."""

    def particle_arrays(self) -> list[np.ndarray | None]:
        """The per-particle arrays, those of :attr:`smoothing` and :attr:`primitives` included
        (some may be the same array, or ``None``)."""
        return ([getattr(self, f.name) for f in fields(self)
                 if f.name not in ("smoothing", "primitives", "power")]
                + self.primitives.particle_arrays() + self.smoothing.particle_arrays())


class RelativisticFormulation(Formulation):
    """Special-relativistic fluid formulation (SPEC §6; with dissipation §7), c = 1.

    The state of a particle is its position ``r``, canonical momentum per base ``S`` (``p = nu S``),
    its fixed amount ``nu`` of the base quantity and, for the Gamma-law gas, its entropy constant
    ``K`` (``P = K n**Gamma``, constant in ideal flow). Each evaluation smooths the weights (the
    engine's H solve, as for the Newtonian formulation), recovers the primitives from
    ``(N, S, K)`` (:func:`recover_entropy`) and runs the gather force pass
    :func:`sr_force_gather_term` over the smoothing's neighbour lists. With ``dissipation`` the
    state carries the energy per base instead of ``K`` (energy form, :func:`recover_energy`) and
    the same pass adds the SR viscosity and conductivity
    (:func:`~varsph.physics.dissipation.sr_dissipation_pair`).

    Parameters
    ----------
    kernel:
        Kernel name (``"M4"``, ``"M6"``, ``"WC2"``, ``"WC4"``, ``"WC6"``).
    dimension:
        1, 2 or 3.
    base:
        ``"baryon"`` (rest mass, :class:`SRIdealGas`) or ``"entropy"`` (``mu = 0`` fluid,
        :class:`ConformalGas`; ``nu`` is the particle's entropy).
    reference:
        Volume weight ``"base"``, ``"entropy_weighted"`` (baryon base only) or ``"energy"``
        (experimental), see :class:`~varsph.physics.reference.SRReference`.
    eos:
        An EOS of the base's family; default ``SRIdealGas(5/3)`` or ``ConformalGas()``.
    eta:
        Smoothing-length parameter ``eta_H`` (SPEC §3.2); ``None`` picks 2.4 scaled to the kernel.
    h_tolerance:
        Relative tolerance of the H solve.
    fixed_h:
        Keep ``H`` fixed (no solve; ``Omega = 1``, ``psi = 0``).
    dissipation:
        :class:`~varsph.physics.dissipation.Dissipation` settings for the SR viscosity, conductivity and
        switch (SPEC §7), or ``None`` for ideal flow. With dissipation the state's thermal
        variable is the energy per base (``e_tilde = e - 1`` for the Gamma-law gas, ``e`` for the
        conformal gas; :attr:`thermal` is ``"energy"``) and is recovered by :func:`recover_energy`;
        without it, the entropy constants ``K`` (``"entropy"``, :func:`recover_entropy`).
    dual_energy:
        Threshold ``eta`` of the dual-energy switch (Gamma-law gas with dissipation only; ``0``
        turns it off). When positive, the state also carries ``K`` (:meth:`evaluate`'s
        ``entropy``), evolved by the viscous heating (:attr:`SRRates.dentropy_dt`), and the
        primitives come from :func:`recover_dual`: the energy form where the thermal excess
        ``e - sqrt(1 + S**2)`` is at least ``eta e_tilde``, the entropy form elsewhere (cold,
        fast gas). ``S`` and ``e`` are evolved as without it, so their sums stay conserved.
    """

    regime = "relativistic"

    def __init__(self, kernel: str = "M4", dimension: int = 1, base: str = "baryon",
                 reference: str = "base", eos: SREos | None = None, eta: float | None = None,
                 h_tolerance: float = 1e-10, fixed_h: bool = False,
                 dissipation: Dissipation | None = None, dual_energy: float = 0.0) -> None:
        super().__init__(kernel, dimension, eta, h_tolerance, fixed_h)
        key = str(base).strip().lower()
        if key not in BASES:
            raise unknown_name("base", base, BASES)
        self.base = key
        self.reference: SRReference = get_sr_reference(reference)
        if eos is None:
            eos = BASES[key]()
        kinds = EOS_KINDS[key]
        if not isinstance(eos, kinds):
            raise ConfigError(f"base {key!r} needs an EOS of type "
                              f"{' or '.join(k.__name__ for k in kinds)}, got {eos!r}")
        if isinstance(eos, TabulatedEOS) and dissipation is not None:
            raise ConfigError("a tabulated EOS runs ideal flow (the entropy form); the energy "
                              "form with dissipation is written for the conformal gas")
        self.eos = eos
        if self.reference.name == "entropy_weighted" and key != "baryon":
            raise ConfigError("reference 'entropy_weighted' (x = nu K^(1/Gamma)) needs the Gamma-law "
                              "gas (base='baryon'); with base='entropy' use 'base'")
        if dissipation is not None and not isinstance(dissipation, Dissipation):
            raise ConfigError(f"dissipation must be a Dissipation instance or None, got {dissipation!r}")
        if dissipation is not None and self.reference.name == "entropy_weighted":
            # x = nu K^(1/Gamma) needs K, which the energy form does not carry; K recovered at
            # N(x) makes x a fixed point that converges only linearly (~30 smoothing passes).
            raise ConfigError("reference 'entropy_weighted' needs the entropy form (ideal flow); "
                              "with dissipation use 'base' or 'energy'")
        if dissipation is not None and dissipation.cullen_dehnen:
            raise ConfigError("switch = 'cullen_dehnen' is written for the Newtonian formulation; "
                              "in special relativity use switch = true (Morris-Monaghan) or false")
        self.dissipation = dissipation
        if not (isinstance(dual_energy, int | float) and 0.0 <= dual_energy < 1.0):
            raise ConfigError(f"dual_energy must be a threshold in [0, 1), got {dual_energy!r}")
        if dual_energy > 0.0 and (dissipation is None or not isinstance(eos, SRIdealGas)):
            raise ConfigError("dual_energy needs the energy form of the Gamma-law gas "
                              "(base='baryon' with dissipation)")
        self.dual_energy = float(dual_energy)
        self.density_evaluations = 0
        """Density and primitive-recovery evaluations so far (each H solve or reused smoothing
        with its recovery: :meth:`evaluate`, :meth:`velocity`); for benchmarks and reports."""
        self.force_passes = 0
        """Force passes so far (:meth:`evaluate`)."""

    @property
    def gamma(self) -> float | None:
        """Adiabatic index of the Gamma-law gas (``None`` for the conformal gas)."""
        return self.eos.gamma if isinstance(self.eos, SRIdealGas) else None

    @property
    def thermal(self) -> str:
        """The state's thermal variable: ``"entropy"`` (ideal flow: ``K`` for the Gamma-law gas,
        ``None`` for the conformal gas) or ``"energy"`` (with dissipation: ``e_tilde = e - 1``
        for the Gamma-law gas, ``e`` for the conformal gas; SPEC §6.4)."""
        return "entropy" if self.dissipation is None else "energy"

    # ---------------------------------------------------------------- inputs
    def _check_inputs(self, positions: np.ndarray, S: np.ndarray, nu: np.ndarray,
                      thermal: np.ndarray | None, form: str | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """Checked ``(positions, S, nu, thermal)``; ``thermal`` as ``form`` (default
        :attr:`thermal`) says: ``K`` or ``None`` (entropy form), ``e_tilde`` or ``e`` (energy)."""
        d = self.dimension
        pos = np.ascontiguousarray(positions, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != d:
            raise ConfigError(f"positions must have shape (N, {d}), got {pos.shape}")
        n = pos.shape[0]
        S = np.ascontiguousarray(S, dtype=np.float64)
        if S.shape != (n, d):
            raise ConfigError(f"S must have shape ({n}, {d}), got {S.shape}")
        nu = _per_particle("nu", nu, n)
        # (one flat test per array; the rows only to name the first bad particle)
        for name, arr, fine in (("position", pos, np.isfinite(pos).all()),
                                ("S", S, np.isfinite(S).all()),
                                ("nu", nu, np.isfinite(nu).all() and (nu > 0.0).all())):
            if not fine:
                ok = (np.isfinite(arr) & (arr > 0.0) if arr.ndim == 1
                      else np.isfinite(arr).all(axis=1))
                i = int(np.flatnonzero(~ok)[0])
                raise StateError(f"particle {i}: {name} must be finite{' and > 0' if name == 'nu' else ''}"
                                 f", got {arr[i]!r}")
        if (self.thermal if form is None else form) == "energy":
            name = "e_tilde" if isinstance(self.eos, SRIdealGas) else "e"
            if thermal is None:
                raise ConfigError(f"the energy form (dissipation on) needs the energies per base "
                                  f"{name} (thermal)")
            et = _per_particle(name, thermal, n)
            bad = np.flatnonzero(~np.isfinite(et))
            if bad.size:
                i = int(bad[0])
                raise StateError(f"particle {i}: {name} must be finite, got {et[i]!r}")
            return pos, S, nu, et
        if isinstance(self.eos, SRIdealGas):
            if thermal is None:
                raise ConfigError("the Gamma-law gas needs the entropy constants K (thermal)")
            K = _per_particle("K", thermal, n)
            strict = self.reference.name == "entropy_weighted"
            ok = np.isfinite(K) & ((K > 0.0) if strict else (K >= 0.0))
            if not ok.all():
                i = int(np.flatnonzero(~ok)[0])
                raise StateError(f"particle {i}: entropy constant K must be finite and "
                                 f"{'> 0' if strict else '>= 0'}, got {K[i]!r}")
        else:
            if thermal is not None:
                raise ConfigError("the conformal gas (entropy base) takes no thermal variable "
                                  "(nu is the entropy); pass thermal=None")
            K = None
        return pos, S, nu, K

    # ---------------------------------------------------------------- building blocks
    def primitives(self, N: np.ndarray, S: np.ndarray, thermal: np.ndarray | None,
                   entropy: np.ndarray | None = None,
                   guess: np.ndarray | None = None) -> SRPrimitives:
        """Recovery (SPEC §6.4) of ``v, gamma, n, P, w`` from ``(N, S, thermal)``.

        Entropy form: :func:`recover_entropy` with ``thermal = K``. Energy form (dissipation
        on): :func:`recover_energy` with ``thermal`` = ``e_tilde`` (Gamma-law) or ``e`` (conformal);
        for the conformal gas ``w`` is then the enthalpy per base ``(eps + P) / n = 4 P / n``
        (``= T`` only while ``nu`` is still the entropy, ``s = n``). With :attr:`dual_energy`:
        :func:`recover_dual` with ``e_tilde`` and the entropy constants ``entropy``.
        ``guess`` (``(N,)``; entropy form only, ignored otherwise) starts the entropy-form
        recovery from a nearby state's ``U``.
        """
        if self.thermal == "entropy":
            return recover_entropy(N, S, self.eos, thermal, guess=guess)
        if self.dual_energy > 0.0:  # SPEC §6.4 dual-energy switch, K carried as ``entropy``
            return recover_dual(N, S, self.eos, e_tilde=thermal, K=entropy, eta=self.dual_energy)
        if isinstance(self.eos, SRIdealGas):
            return recover_energy(N, S, self.eos, e_tilde=thermal)
        prim = recover_energy(N, S, self.eos, e=thermal)
        prim.w = 4.0 * prim.P / prim.n  # SPEC §6.2: w = (eps + P) / n, eps = 3 P
        return prim

    def _energy_from_thermal(self, thermal: np.ndarray) -> np.ndarray:
        """``e`` from the energy form's thermal variable (``1 + e_tilde``, or ``e`` itself)."""
        return 1.0 + thermal if isinstance(self.eos, SRIdealGas) else thermal

    def energy_per_base(self, prim: SRPrimitives, N: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``e = gamma w - P / N`` (SPEC §6.2) and ``e_tilde``: ``e - 1`` for the Gamma-law gas,
        written as ``U**2 / (gamma + 1) + gamma Gamma u - P / N`` so that the rest mass does not
        cancel; ``e`` itself for the conformal gas."""
        e = prim.gamma * prim.w - prim.P / N
        if isinstance(self.eos, SRIdealGas):
            et = prim.U**2 / (prim.gamma + 1.0) + prim.gamma * self.eos.gamma * prim.u - prim.P / N
            return e, et
        return e, e

    def sound_speed(self, prim: SRPrimitives) -> np.ndarray:
        """Rest-frame sound speed: ``sqrt(Gamma P / (n w))`` (Gamma-law) or ``1/sqrt(3)``."""
        if isinstance(self.eos, SRIdealGas):
            return self.eos.sound_speed(prim.u)
        return self.eos.sound_speed(prim.n)

    def _state_weights(self, domain: Domain, state: State) -> tuple[np.ndarray, np.ndarray,
                                                                     Smoothing | None]:
        """Volume and constraint weights ``(x, z)`` for the state, and a reusable smoothing pass.

        For ``energy`` the weights are ``x = nu e`` with ``e`` from the standard density
        ``N = sum nu W`` (a pre-pass with ``x = nu``); the pre-pass's smoothing is returned, as the
        ``H`` solve depends on ``z = nu`` only. Otherwise the third item is ``None``. In the energy
        form (dissipation on) ``thermal`` holds the state's ``e_tilde`` or ``e``, and ``energy``
        uses ``x = nu e`` with that ``e`` directly (no pre-pass).
        """
        ref = self.reference
        nu, K = state.amounts, state.thermal
        if self.thermal == "energy":  # K holds e_tilde (Gamma-law) or e (conformal)
            if ref.name == "base":
                return nu, nu, None
            # x = nu e with e the state's own (SPEC §6.6); entropy_weighted is refused in __init__
            x, z = ref.weights(nu, None, self._energy_from_thermal(K), 1.0)
            return x, z, None
        if ref.name != "energy":
            x, z = ref.weights(nu, K, None, self.gamma or 1.0)
            return x, z, None
        sm0 = self.smooth(domain, state.positions, nu, nu, state.smoothing_length)
        prim = self.primitives(sm0.y, state.momenta, K)
        e, _ = self.energy_per_base(prim, sm0.y)
        x, z = ref.weights(nu, K, e, 1.0)
        return x, z, sm0

    def prepare(self, domain: Domain, positions: np.ndarray, S: np.ndarray, nu: np.ndarray,
                thermal: np.ndarray | None, H: np.ndarray, x: np.ndarray | None = None,
                smoothing: Smoothing | None = None, t: float = 0.0
                ) -> tuple[np.ndarray, np.ndarray, Smoothing]:
        """Weights ``(x, z)`` and the smoothing pass an evaluation of this state would use.

        An integrator calls this once per step to freeze ``x`` (it matters for ``energy``) and to
        reuse the smoothing while only ``S`` changes. Arguments as for :meth:`evaluate`.
        """
        state = State(positions, S, nu, thermal, H)
        with threads_for(state.n):
            _, x, z, sm = density_pass(self, domain, state, t, x=x, smoothing=smoothing)
        return x, z, sm

    # ---------------------------------------------------------------- the engine's hooks
    def check(self, state: State) -> State:
        """The state with its arrays checked and made contiguous float64 (named errors):
        shapes, finite positions and ``S``, ``nu > 0``, the thermal variable of :attr:`thermal`,
        ``alpha`` with dissipation, the dual-energy ``entropy``."""
        return self._check_state(state, True)

    def _check_state(self, state: State, rates: bool) -> State:
        """:meth:`check`; with ``rates=False`` (a density pass and recovery only) without the
        checks of ``alpha`` and ``entropy``, which only the rates read."""
        n_p = np.shape(state.amounts)[0]
        alpha = state.alpha
        if not rates:
            pos, S, nu, K = self._check_inputs(state.positions, state.momenta, state.amounts,
                                               state.thermal)
            return State(pos, S, nu, K, state.smoothing_length, state.ids, state.time,
                         state.step, alpha, state.entropy)
        if self.dissipation is not None:
            if alpha is None:
                raise ConfigError("dissipation is on but no alpha (viscosity parameter) was given")
            alpha = _per_particle("alpha", alpha, n_p)
        entropy = self._check_entropy(state.entropy, n_p)
        pos, S, nu, K = self._check_inputs(state.positions, state.momenta, state.amounts,
                                           state.thermal)
        return State(pos, S, nu, K, state.smoothing_length, state.ids, state.time, state.step,
                     alpha, entropy)

    def weights(self, domain: Domain, state: State, t: float, x: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, Smoothing | None]:
        """``(x, z, pre)`` (:meth:`_state_weights`); with frozen ``x`` given, the reference's
        constraint weight ``z`` (:meth:`~varsph.physics.reference.SRReference.constraint_weight`)."""
        if x is not None:
            return (_per_particle("x", x, state.n),
                    self.reference.constraint_weight(state.amounts), None)
        return self._state_weights(domain, state)

    def lab_density(self, nu: np.ndarray, y: np.ndarray, x: np.ndarray, t: float) -> np.ndarray:
        """The lab-frame density ``N = nu y / x`` of the base quantity (SPEC §6.1) from the
        kernel sums ``y`` of the weights ``x``, ``(N,)``; the SR Lagrangian does not depend on
        ``t`` (a formulation in a time-dependent metric divides by its volume factor)."""
        return nu * y / x

    def hamiltonian_rate(self, nu: np.ndarray, prim: SRPrimitives, t: float) -> float:
        """``dH/dt`` at fixed ``(r, p)``, the explicit time dependence of ``H = sum nu e``
        (``-dL/dt``): 0 in SR, whose Lagrangian does not depend on ``t``."""
        return 0.0

    def _recover(self, state: State, x: np.ndarray, sm: Smoothing,
                 guess: np.ndarray | None, t: float = 0.0) -> tuple[np.ndarray, SRPrimitives]:
        """``N`` (:meth:`lab_density`, SPEC §6.1) and the primitives recovered from it
        (SPEC §6.4)."""
        self.density_evaluations += 1
        N = self.lab_density(state.amounts, sm.y, x, t)
        _check_density(N)
        return N, self.primitives(N, state.momenta, state.thermal, state.entropy, guess)

    def end_density(self, domain: Domain, state: State, x: np.ndarray, z: np.ndarray,
                    sm: Smoothing, t: float, guess: np.ndarray | None = None
                    ) -> tuple[SRDensity, ForceTable]:
        """The recovered primitives (SPEC §6.4), the energies per base and the force table
        (SPEC §6.3; with dissipation the columns of §7)."""
        d = self.dimension
        diss = self.dissipation
        nu = state.amounts
        N, prim = self._recover(state, x, sm, guess, t)
        if diss is None:
            e, et = self.energy_per_base(prim, N)
        else:  # the state's own energy (SPEC §6.4: evolve e_tilde so the rest mass stays out)
            et = np.array(state.thermal, dtype=np.float64)
            e = self._energy_from_thermal(et)
        Q = prim.P * x / sm.y**2  # SPEC §6.3
        c = self.sound_speed(prim)
        ih, cf = gradient_factors(sm.H, self.kernel.id, d)  # 1/H, C_d / H**(d + 2)
        # (the columns the pass reads: the others are left unwritten)
        columns = [(_TX, x), (_TZ, z), (_TPSI, sm.psi), (_TQ, Q), (_TH, sm.H), (_TIH, ih),
                   (_TCF, cf), (_TV, prim.v)]
        if diss is not None:
            if isinstance(self.eos, SRIdealGas):  # SPEC §7: u = E - 1
                u_cond, eps_P = prim.u, prim.n * prim.w
            else:  # conformal: u = E = eps / n, eps = 3 P
                u_cond, eps_P = 3.0 * prim.P / prim.n, 4.0 * prim.P
            columns += [(_TNU, nu), (_TN, N), (_TW, prim.w), (_TP, prim.P),
                        (_TEPS_P, eps_P), (_TC, c), (_TU, u_cond), (_TALPHA, state.alpha)]
        par = np.array([0.0 if diss is None else diss.alpha_u])
        density = SRDensity(N=N, primitives=prim, e=e, e_tilde=et, sound_speed=c)
        return density, ForceTable(opt=terms_option(diss), width=_TCOLUMNS, columns=columns,
                                   outputs=_NOUT, par=par)

    def run_force(self, lists: NeighbourLists, props: np.ndarray, par: np.ndarray,
                  out: np.ndarray, opt: int) -> None:
        """The compiled :func:`sr_force_gather_term` pass (:func:`_sr_force_pass`)."""
        self.force_passes += 1
        _sr_force_pass(self.kernel.id, opt)(*lists.arrays(), props, par, out, self.dimension,
                                             n_threads())

    def end_force(self, state: State, x: np.ndarray, z: np.ndarray, sm: Smoothing,
                  density: SRDensity, sums: np.ndarray, t: float) -> SRRates:
        """The rates of SPEC §6.3 (with dissipation §7) from the force pass's sums."""
        d = self.dimension
        diss = self.dissipation
        nu = state.amounts
        n_p = state.n
        prim, N, c = density.primitives, density.N, density.sound_speed
        out = sums
        dy = out[:, 4]
        div_v = -dy / sm.y  # lab-frame divergence -(1/N) dN/dt (SPEC §7)
        # (with dissipation the momentum and energy columns include the viscous parts)
        rates = SRRates(dS_dt=out[:, :d] / nu[:, None], de_dt=out[:, 3] / nu, N=N,
                        dN_dt=nu / x * dy, n=prim.n, v=prim.v, lorentz=prim.gamma, P=prim.P,
                        w=prim.w, e=density.e, e_tilde=density.e_tilde, sound_speed=c,
                        smoothing_length=sm.H, x=x, z=z, div_v=div_v, smoothing=sm,
                        primitives=prim)
        rates.power = self.hamiltonian_rate(nu, prim, t)
        if diss is None:
            rates.dthermal_dt = np.zeros(n_p)
            return rates
        alpha = state.alpha
        rates.viscous_heating = out[:, 5] / nu
        rates.conduction = out[:, 6] / nu
        rates.de_dt = rates.de_dt + rates.conduction
        rates.dthermal_dt = rates.de_dt
        rates.alpha = alpha
        with np.errstate(divide="ignore"):  # c = 0 (cold gas): no decay, tau = inf
            rates.dalpha_dt = diss.alpha_rate(alpha, div_v, sm.H, c)
        if state.entropy is not None:
            # SPEC §7: dK/dt = (Gamma - 1) gamma n^(1 - Gamma) (de/dt - v . dS/dt)_diss, from the
            # first law T ds = du|_n = n^(Gamma-1) dK / (Gamma - 1) and (de - v . dS)_diss = T ds
            # / gamma per base. Only the viscous heating (>= 0 for every particle, SPEC §7) is a
            # source, so K never decreases; the conduction, a flux with sum nu q = 0 that acts
            # where the flow is hot (energy form), enters e alone.
            G = self.eos.gamma
            rates.dentropy_dt = ((G - 1.0) * prim.gamma * prim.n ** (1.0 - G)
                                 * rates.viscous_heating)
        return rates

    # ---------------------------------------------------------------- evaluation
    def evaluate(self, domain: Domain, positions: np.ndarray, S: np.ndarray, nu: np.ndarray,
                 thermal: np.ndarray | None, H: np.ndarray, x: np.ndarray | None = None,
                 smoothing: Smoothing | None = None, alpha: np.ndarray | None = None,
                 entropy: np.ndarray | None = None, guess: np.ndarray | None = None,
                 near: Smoothing | None = None, t: float = 0.0) -> SRRates:
        """Rates of change and primitives for an SR state (SPEC §6.3, with dissipation §7),
        given as arrays (:func:`varsph.engine.evaluation.evaluate`).

        Parameters
        ----------
        domain:
            The :class:`~varsph.engine.geometry.Domain`.
        positions, S:
            ``(N, d)`` positions [length] and canonical momenta per base [energy per base].
        nu:
            ``(N,)`` amounts of the base quantity, ``> 0``.
        thermal:
            Entropy form: ``(N,)`` entropy constants ``K`` (Gamma-law gas), ``None`` for the
            conformal gas. Energy form (dissipation on): ``(N,)`` ``e_tilde = e - 1``
            (Gamma-law) or ``e`` (conformal) [energy per base].
        H:
            ``(N,)`` support radii: the starting guess of the H solve, or the fixed values.
        x:
            Frozen volume weights (overrides the reference's weights; ``z = nu`` is kept).
        smoothing:
            Reuse a smoothing pass made for the same positions and weights ``x``.
        alpha:
            ``(N,)`` viscosity parameters; required with dissipation, ignored without.
        entropy:
            ``(N,)`` entropy constants ``K >= 0`` carried beside ``e_tilde``; required with
            :attr:`dual_energy`, not allowed otherwise.
        guess:
            ``(N,)`` ``U = gamma |v|`` of a nearby state (an integrator's previous iterate),
            where the entropy-form recovery starts (:func:`recover_entropy`); the rates are the
            same to rounding.
        near:
            The smoothing of nearby positions (an integrator's previous iterate): the H solve
            reuses its neighbour lists where they hold every root
            (:func:`~varsph.engine.smoothing.solve_smoothing_length`); the same rates to rounding.
        t:
            The time (the SR Lagrangian does not depend on it).

        With dissipation, ``dS_dt`` and ``de_dt`` include the viscous and conductive parts, and
        ``dthermal_dt`` (``= de_dt``), ``alpha``, ``dalpha_dt``, ``viscous_heating`` and
        ``conduction`` are set; in the entropy form ``dthermal_dt`` is zero. With
        :attr:`dual_energy`, ``dentropy_dt`` is set and ``primitives.form`` says which form
        recovered each particle.
        """
        state = State(positions, S, nu, thermal, H,
                      alpha=alpha if self.dissipation is not None else None, entropy=entropy)
        return evaluate(self, domain, state, t, x=x, smoothing=smoothing, guess=guess,
                        near=near)

    def _check_entropy(self, entropy: np.ndarray | None, n_p: int) -> np.ndarray | None:
        """The dual-energy ``K`` checked against :attr:`dual_energy` (finite, ``>= 0``)."""
        if self.dual_energy == 0.0:
            if entropy is not None:
                raise ConfigError("entropy (K) is carried only with dual_energy > 0")
            return None
        if entropy is None:
            raise ConfigError("dual_energy is on but no entropy constants K (entropy) were given")
        K = _per_particle("entropy", entropy, n_p)
        ok = np.isfinite(K) & (K >= 0.0)
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            raise StateError(f"particle {i}: entropy constant K must be finite and >= 0, got {K[i]!r}")
        return K

    def _densities(self, domain: Domain, positions: np.ndarray, S: np.ndarray, nu: np.ndarray,
                   thermal: np.ndarray | None, H: np.ndarray, x: np.ndarray | None,
                   smoothing: Smoothing | None, entropy: np.ndarray | None = None,
                   guess: np.ndarray | None = None, near: Smoothing | None = None,
                   t: float = 0.0):
        """The engine's density pass and the recovery: ``(state, x, sm, N, prim)``."""
        state = self._check_state(State(positions, S, nu, thermal, H, entropy=entropy), False)
        _, x, _, sm = density_pass(self, domain, state, t, x=x, smoothing=smoothing, near=near)
        N, prim = self._recover(state, x, sm, guess, t)
        return state, x, sm, N, prim

    def velocity(self, domain: Domain, positions: np.ndarray, S: np.ndarray, nu: np.ndarray,
                 thermal: np.ndarray | None, H: np.ndarray, x: np.ndarray | None = None,
                 smoothing: Smoothing | None = None, guess: np.ndarray | None = None,
                 near: Smoothing | None = None, t: float = 0.0
                 ) -> tuple[np.ndarray, Smoothing, SRPrimitives]:
        """``v = dH/dp`` (SPEC §6.2): the smoothing pass and the recovery, without the pair loop.

        Arguments as for :meth:`evaluate`. Returns ``(v, smoothing, primitives)``.
        """
        with threads_for(np.shape(nu)[0]):
            _, _, sm, _, prim = self._densities(domain, positions, S, nu, thermal, H, x,
                                                smoothing, None, guess, near, t)
        return prim.v, sm, prim

    def hamiltonian(self, domain: Domain, positions: np.ndarray, S: np.ndarray, nu: np.ndarray,
                    thermal: np.ndarray | None, H: np.ndarray, x: np.ndarray | None = None,
                    rest_mass: bool = False, t: float = 0.0) -> float:
        """``H = sum_a nu_a e_a`` (SPEC §6.2) at frozen weights ``x`` (if given).

        ``H`` is re-solved at the positions unless ``fixed_h``. With ``rest_mass=False`` the
        Gamma-law gas returns ``sum nu (e - 1)``, which differs by the constant ``sum nu`` and keeps
        more digits; the conformal gas always returns ``sum nu e``.
        """
        if self.thermal == "energy":  # the state holds e_tilde (Gamma-law) or e (conformal)
            nu = _per_particle("nu", nu, np.shape(nu)[0])
            et = _per_particle("thermal", thermal, nu.shape[0])
            return float(np.sum(nu * (self._energy_from_thermal(et) if rest_mass else et)))
        with threads_for(np.shape(nu)[0]):
            state, _, _, N, prim = self._densities(domain, positions, S, nu, thermal, H, x, None,
                                                   t=t)
            nu = state.amounts
        e, et = self.energy_per_base(prim, N)
        return float(np.sum(nu * (e if rest_mass else et)))

    def momentum_from_velocity(self, domain: Domain, positions: np.ndarray, v: np.ndarray,
                               nu: np.ndarray, thermal: np.ndarray | None,
                               H: np.ndarray, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Initial canonical momenta ``S = gamma w(N / gamma) v`` for velocities ``v`` (SPEC §6.2).

        ``N`` is the density of :meth:`evaluate` (for the ``energy`` weight, that of its pre-pass
        ``x = nu``). Returns ``(S, H)`` with the solved support radii. ``|v| >= 1`` raises
        :class:`StateError`.
        """
        S, H, _, _, _ = self._from_velocity(domain, positions, v, nu, thermal, H, t)
        return S, H

    def _from_velocity(self, domain, positions, v, nu, K, H, t=0.0):
        """:meth:`momentum_from_velocity`, also returning ``(N, v, K)`` (``K`` checked)."""
        pos = np.ascontiguousarray(positions, dtype=np.float64)
        v = np.ascontiguousarray(v, dtype=np.float64)
        _, _, nu, K = self._check_inputs(pos, np.zeros_like(pos), nu, K, form="entropy")
        if v.shape != pos.shape:
            raise ConfigError(f"v must have shape {pos.shape}, got {v.shape}")
        with threads_for(nu.shape[0]):
            if self.reference.name == "energy":
                x = z = nu
            else:
                x, z = self.reference.weights(nu, K, None, self.gamma or 1.0)
            sm = self.smooth(domain, pos, x, z, H)
            N = self.lab_density(nu, sm.y, x, t)
        _check_density(N)
        speed = np.sqrt(np.sum(v * v, axis=1))
        bad = np.flatnonzero(~(speed < 1.0))
        if bad.size:
            i = int(bad[0])
            raise StateError(f"particle {i}: speed must be < 1 (c = 1), got |v|={speed[i]!r}")
        lor = 1.0 / np.sqrt((1.0 - speed) * (1.0 + speed))
        n = N / lor
        if isinstance(self.eos, SRIdealGas):
            w = self.eos.enthalpy(self.eos.internal_energy_from_entropy(n, K))
        else:
            w = self.eos.temperature(n)
        return (lor * w)[:, None] * v, sm.H, N, v, K

    def initial_conditions(self, domain: Domain, positions: np.ndarray, v: np.ndarray,
                           nu: np.ndarray, K: np.ndarray | None, H: np.ndarray,
                           t: float = 0.0) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """Initial state ``(S, thermal, H)`` from velocities and entropy constants (SPEC §6.2).

        Parameters
        ----------
        positions, v:
            ``(N, d)`` positions [length] and three-velocities, ``|v| < 1`` [c].
        nu:
            ``(N,)`` amounts of the base quantity.
        K:
            ``(N,)`` Gamma-law entropy constants ``P = K n**Gamma``; ``None`` for the conformal
            gas (``nu`` is the entropy, ``n`` the entropy density).
        H:
            ``(N,)`` starting guess of the support radii.

        Returns
        -------
        ``S`` ``(N, d)`` (:meth:`momentum_from_velocity`); the thermal variable of
        :attr:`thermal`: ``K`` itself (entropy form), or ``e_tilde = e - 1`` (Gamma-law) / ``e``
        (conformal) at the density ``N`` of the momenta (energy form; :func:`conserved_from_primitive`);
        and the solved ``H`` ``(N,)``.
        """
        S, H, N, v, K = self._from_velocity(domain, positions, v, nu, K, H, t)
        if self.thermal == "entropy":
            return S, K, H
        n = N / lorentz_factor(v)
        if isinstance(self.eos, SRIdealGas):
            cons = conserved_from_primitive(self.eos, v, n=n,
                                            u=self.eos.internal_energy_from_entropy(n, K))
            return S, cons.e_tilde, H
        cons = conserved_from_primitive(self.eos, v, n=n, T=self.eos.temperature(n))
        return S, cons.e, H

    def signal_speed(self, domain: Domain, positions: np.ndarray, rates: SRRates,
                     pair_speeds: np.ndarray | None = None) -> np.ndarray:
        """Per-particle ``v_dt_a = max_b (lambda_a + lambda_b) <= 2`` (SPEC §8), at least
        ``2 (|v_a| + c_a) / (1 + |v_a| c_a)`` (the largest ``lambda_a`` over directions).
        ``pair_speeds``: the result of :meth:`pair_speeds` for these rates, if at hand."""
        if pair_speeds is None:
            pair_speeds = self.pair_speeds(domain, positions, rates)
        speed = np.sqrt(np.sum(rates.v**2, axis=1))
        c = rates.sound_speed
        return np.maximum(pair_speeds[:, 0], 2.0 * (speed + c) / (1.0 + speed * c))

    def approach_timestep(self, domain: Domain, positions: np.ndarray, rates: SRRates,
                          fraction: float = 0.1,
                          pair_speeds: np.ndarray | None = None) -> float:
        """Largest step in which no neighbour pair closes more than ``fraction`` of its
        separation: ``fraction / max max(0, -v_ab . r_ab) / r_ab**2`` over the pairs within
        ``max(H_a, H_b)``, with the velocities of ``rates``.

        The CFL step allows a pair approaching at nearly twice the speed of light to close
        most of its separation in one step; in a cold ultra-relativistic collision (the wall
        shock with ``W0 >= 100``) that makes the first explicit steps overshoot. The limit
        binds only there. ``pair_speeds``: as for :meth:`signal_speed`.
        """
        if pair_speeds is None:
            pair_speeds = self.pair_speeds(domain, positions, rates)
        rate = pair_speeds[:, 1]
        top = float(rate.max()) if rate.size else 0.0
        return fraction / top if top > 0.0 else np.inf

    def pair_speeds(self, domain: Domain, positions: np.ndarray, rates: SRRates) -> np.ndarray:
        """``(N, 2)``: per particle the largest ``lambda_a + lambda_b`` and the largest
        closing rate over its pairs within ``max(H_a, H_b)`` (:func:`sr_speeds_gather_term`)."""
        sm = rates.smoothing
        n = rates.v.shape[0]
        props = np.zeros((n, _SP_COLUMNS))
        put_table(props, [(_SP_SOUND_SPEED, rates.sound_speed), (_SP_H, sm.H),
                          (_SP_VELOCITY, rates.v)], sm.order)
        out_s = np.zeros((n, 2))
        with threads_for(n):
            lists = sm.frame_lists(domain, positions)
            _sr_speeds_pass(*lists.arrays(), props, np.zeros(1), out_s.view(np.int64),
                            n_threads())
        return scatter_rows(out_s, sm.order)  # (written as bits)

    def cfl_timestep(self, domain: Domain, positions: np.ndarray, rates: SRRates,
                     courant: float = 0.3, pair_speeds: np.ndarray | None = None) -> float:
        """``dt = C min_a H_a / v_dt_a`` (SPEC §8); ``C = 0.3`` by default. ``pair_speeds``:
        as for :meth:`signal_speed`."""
        if not (0.0 < courant <= 1.0):
            raise ConfigError(f"courant must be in (0, 1], got {courant!r}")
        vdt = self.signal_speed(domain, positions, rates, pair_speeds)
        return float(courant * np.min(rates.smoothing_length / vdt))

    # ---------------------------------------------------------------- run hooks
    momentum_name = "S"

    @property
    def thermal_name(self) -> str:
        """The state's thermal variable, in messages."""
        if self.thermal == "energy":
            return "e_tilde" if isinstance(self.eos, SRIdealGas) else "e"
        return "entropy constant K" if isinstance(self.eos, SRIdealGas) else "thermal variable"

    def validate(self, domain: Domain, state: State) -> None:
        """Raise :class:`StateError` naming the first bad particle (:meth:`State.validate`):
        ``K >= 0`` (Gamma-law, ideal flow), no thermal variable (conformal, ideal flow), finite
        energies (dissipation on)."""
        if self.thermal == "energy":
            rule = "finite"
        else:
            rule = "non-negative" if isinstance(self.eos, SRIdealGas) else "absent"
        require_cartesian(self, domain)
        state.validate(domain, self.thermal_name, rule, "S", "nu")

    def integrator(self) -> SRLeapfrog | SRHeun:
        """The integrator of a run (SPEC §8): the generalised leapfrog for ideal flow, Heun's
        method in the energy form (:func:`~varsph.integrators.sr_integrator`)."""
        return sr_integrator(self)

    def timestep(self, domain: Domain, state: State, rates: SRRates, courant: float) -> float:
        """The CFL step ``C min H / max(lambda_a + lambda_b)`` (SPEC §8, :meth:`cfl_timestep`),
        the rate limit (:meth:`rate_limit`) and the approach limit
        (:meth:`approach_timestep`), for the rates a step starts from."""
        pos = state.positions
        with threads_for(state.n):
            speeds = self.pair_speeds(domain, pos, rates)  # (one pass for both limits)
        dt = self.cfl_timestep(domain, pos, rates, courant, pair_speeds=speeds)
        dt = min(dt, self.rate_limit(state, rates))
        return min(dt, self.approach_timestep(domain, pos, rates, self.approach_fraction,
                                              pair_speeds=speeds))

    approach_fraction: float = 0.1
    """The ``fraction`` of :meth:`approach_timestep` in a run's time step."""

    def rate_limit(self, state: State, rates: SRRates, fraction: float = 0.25) -> float:
        """Largest step that changes no particle's ``S`` by more than ``fraction (|S| + w)``, its
        energy per base by more than ``fraction (|e - 1| + |S|)`` nor (energy form) its specific
        internal energy by more than ``fraction w`` (:meth:`_enthalpy_limit`) at the current rates.

        The CFL step alone lets the first kick of a cold, ultra-relativistic collision (a wall
        shock with ``W0 >= 100``) overshoot to an unphysical ``e < |S|``; this limit only binds
        while the rates are large compared with the state (at the collision) and is inactive in
        smooth flow.
        """
        S = np.sqrt(np.sum(state.momenta**2, axis=1))
        dS = np.sqrt(np.sum(rates.dS_dt**2, axis=1))
        dt = np.inf
        with np.errstate(divide="ignore"):
            dt = min(dt, float(np.min(fraction * (S + rates.w) / dS)))
            if self.thermal == "energy" and rates.dthermal_dt is not None:
                dt = min(dt, float(np.min(fraction * (np.abs(rates.e_tilde) + S)
                                          / np.abs(rates.dthermal_dt))))
                dt = min(dt, self._enthalpy_limit(rates, fraction))
        return dt

    def _enthalpy_limit(self, rates: SRRates, fraction: float) -> float:
        """Largest step that changes no particle's specific internal energy ``u`` by more than
        ``fraction w`` at the current rates: ``du = gamma (de - v . dS)`` per base where ``u`` is
        recovered from ``e`` (the first law, SPEC §7), ``du = n**(Gamma - 1) dK / (Gamma - 1)``
        where the dual-energy scheme recovers it from ``K`` (there ``e`` does not set ``u``, and
        the conduction heats ``e`` alone).

        At given ``e`` this bounds the relative change of ``w``, hence of ``gamma``. The ``S`` and
        ``e`` limits allow ``|dS| ~ |S| / 4`` per step, which at ``gamma >> 1`` takes ``gamma`` to
        ``O(1)``: a cold inflow with ``gamma = W0 >~ 150`` meeting the wall shock would be slowed
        within a step or two, and the explicit updates of ``e`` and ``K`` overshoot to ``e < 1``.
        With this limit it is heated and slowed over several steps (a few very short ones at the
        first contact, where ``w = 1``). For gas at rest it is looser than the ``e`` limit.
        """
        q = rates.de_dt - np.sum(rates.v * rates.dS_dt, axis=1)
        du = rates.lorentz * np.abs(q)
        form = rates.primitives.form
        if form is not None and rates.dentropy_dt is not None:
            G = self.eos.gamma
            du_K = rates.n ** (G - 1.0) * np.abs(rates.dentropy_dt) / (G - 1.0)
            du = np.where(form == 1, du_K, du)
        with np.errstate(divide="ignore"):
            return float(np.min(fraction * rates.w / du))

    def diagnostics(self, domain: Domain, state: State, rates: SRRates, matches: frozenset[str],
                    exact: Callable[[], SRRates]) -> dict[str, Any]:
        """Totals in the layout of :func:`varsph.diagnostics.totals`: ``mass = sum nu``,
        ``momentum = sum nu S``, angular momentum ``sum nu r x S``, ``total = sum nu (e - 1)``
        (Gamma-law; ``sum nu e`` conformal), ``kinetic = sum nu (gamma - 1)``, ``internal`` the
        rest; their budget: all conserved (SPEC §6.2, §8)."""
        s = state
        r = rates if matches == MATCHES_ALL else exact()
        # momenta and angular momenta of p = nu S (totals() with "velocities" S, "masses" nu)
        out = totals(s.positions, s.momenta, s.amounts, np.zeros_like(s.amounts))
        out["total"] = float(np.sum(s.amounts * r.e_tilde))  # SPEC §6.2 H, rest mass excluded
        out["kinetic"] = float(np.sum(s.amounts * (r.lorentz - 1.0)))
        out["internal"] = out["total"] - out["kinetic"]
        return out

    def internal_energy_of(self, domain: Domain, state: State, rates: SRRates,
                           matches: frozenset[str], exact: Callable[[], SRRates]) -> np.ndarray:
        """The rest-frame specific internal energy ``u`` (``w - 1`` where the EOS has none)."""
        prim = (rates if matches == MATCHES_ALL else exact()).primitives
        return prim.u if prim.u is not None else prim.w - 1.0

    def energy_gradient(self, state: State, rates: SRRates) -> tuple[np.ndarray | None,
                                                                      np.ndarray | None]:
        """``de/dS = v`` in the entropy form (``K`` constant: no thermal rate); in the energy
        form the energy per base is the state's own ``e_tilde`` (``de/de_tilde = 1``) and does
        not depend on ``S``."""
        if self.thermal == "energy":
            return None, np.ones(state.n)
        return rates.v, None

    def snapshot_fields(self, state: State, rates: SRRates) -> dict[str, np.ndarray]:
        """Per-particle arrays a snapshot stores, by GADGET/SWIFT name (``Masses`` are the
        amounts ``nu``, ``Velocities`` the recovered three-velocities)."""
        r, s = rates, state
        prim = r.primitives
        fields = {
            "Coordinates": s.positions, "Velocities": r.v, "Masses": s.amounts, "Density": r.n,
            "LabDensity": r.N, "InternalEnergy": prim.u if prim.u is not None else prim.w - 1.0,
            "Pressure": r.P, "SmoothingLength": r.smoothing_length, "LorentzFactor": r.lorentz,
            "Momentum": s.momenta, "EnergyPerBase": r.e, "Enthalpy": r.w,
            "SoundSpeed": r.sound_speed, "VolumeWeight": r.x,
        }
        if prim.T is not None:
            fields["Temperature"] = prim.T
        return fields

    @classmethod
    def from_dict(cls, f: dict[str, Any], dimension: int) -> RelativisticFormulation:
        """The formulation :meth:`to_dict` describes, in ``dimension`` dimensions."""
        eos_cfg = f["eos"]
        eos = SRIdealGas(eos_cfg["gamma"]) if f["base"] == "baryon" else ConformalGas(eos_cfg["f"])
        diss = Dissipation(**f["dissipation"]) if f.get("dissipation") else None
        return cls(kernel=f["kernel"], dimension=dimension, base=f["base"],
                   reference=f["reference"], eos=eos, eta=f["eta"], h_tolerance=f["h_tolerance"],
                   fixed_h=f["fixed_h"], dissipation=diss, dual_energy=f.get("dual_energy", 0.0))

    def totals(self, domain: Domain, positions: np.ndarray, S: np.ndarray, nu: np.ndarray,
               thermal: np.ndarray | None, H: np.ndarray, x: np.ndarray | None = None,
               t: float = 0.0) -> dict:
        """Conserved totals: ``momentum = sum nu S`` ``(d,)``, ``angular_momentum = sum nu r x S``
        (scalar in 2-D, ``(3,)`` in 3-D, absent in 1-D), ``energy = sum nu e`` (rest mass
        excluded for the Gamma-law gas), and ``momentum_scale = sum |nu S|``,
        ``angular_momentum_scale = sum |nu r x S|`` for relative drifts."""
        p = np.asarray(nu)[:, None] * np.asarray(S)
        out = {"momentum": p.sum(axis=0), "momentum_scale": float(np.linalg.norm(p, axis=1).sum()),
               "energy": self.hamiltonian(domain, positions, S, nu, thermal, H, x, t=t)}
        r = np.asarray(positions)
        if self.dimension == 2:
            L = r[:, 0] * p[:, 1] - r[:, 1] * p[:, 0]
            out["angular_momentum"] = float(L.sum())
            out["angular_momentum_scale"] = float(np.abs(L).sum())
        elif self.dimension == 3:
            L = np.cross(r, p)
            out["angular_momentum"] = L.sum(axis=0)
            out["angular_momentum_scale"] = float(np.linalg.norm(L, axis=1).sum())
        return out

    def to_dict(self) -> dict:
        return {
            "regime": "relativistic",
            "kernel": self.kernel.name,
            "base": self.base,
            "reference": self.reference.name,
            "eos": self.eos.to_dict(),
            "eta": self.eta,
            "h_tolerance": self.h_tolerance,
            "fixed_h": self.fixed_h,
            "dissipation": None if self.dissipation is None else self.dissipation.to_dict(),
            "dual_energy": self.dual_energy,
        }


def _check_density(N: np.ndarray) -> None:
    """Raise :class:`StateError` naming the first particle whose lab density is not finite > 0."""
    bad = ~(np.isfinite(N) & (N > 0.0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise StateError(f"particle {i}: lab-frame density N is {N[i]!r} (must be finite and > 0)")
