"""Boost-invariant 2+1-D variational SPH in Milne coordinates (``SPEC_MILNE.md`` §2, §4, §6):
:class:`MilneFormulation`.

The time coordinate is the proper time ``tau`` [fm], the particles move in the transverse
plane ``q = (x, y)`` [fm] and each carries a fixed entropy per unit rapidity ``nu``. The
kernel sum is the coordinate entropy density ``sigma* = tau gamma s`` (for ``x = z = nu``:
``sigma*_a = sum_b nu_b W_ab``), and the scheme is SPEC §6 (the special-relativistic entropy
base) with the lab density ``N = sigma* / tau`` (§2.1), one overall factor ``tau`` in the pair
forces (§2.2) and the explicit ``tau`` of the Lagrangian (§2.3):

``nu_a dS_a/dtau = -tau sum_b [Q_a c_ab Y_ab(H_a) + Q_b c'_ab Y_ab(H_b)]``, ``Q = P x / y**2``,

``nu_a de_a/dtau = -tau sum_b [...] . v - nu_a P_a / sigma*_a``, ``dH/dtau = -sum nu P / sigma*``.

So it is the SR formulation (:class:`~varsph.formulations.relativistic.RelativisticFormulation`,
base ``"entropy"``) with three hooks changed: :meth:`MilneFormulation.lab_density`,
:meth:`MilneFormulation.end_force` and :meth:`MilneFormulation.hamiltonian_rate`; the geometry
is :func:`~varsph.engine.geometry.milne` (2-D: scale factors ``(1, 1)``, volume factor ``tau``).
The generalised leapfrog (:class:`~varsph.integrators.SRLeapfrog`) integrates it in the
extended phase space (§6) and keeps the work integral ``W`` (``State.work``), so that
``K = H + W`` is the conserved quantity; ``sum nu S`` and ``sum nu (x S_y - y S_x)`` are
conserved exactly (§2.4).

Units: ``hbar = c = 1`` with lengths and times in fm, so that ``T`` is in 1/fm and ``P``,
``eps`` in 1/fm**4 inside; the interface (problem parameters, snapshots) speaks GeV and fm
(:data:`HBARC`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..engine.geometry import Domain, MetricDomain
from ..engine.smoothing import Smoothing
from ..errors import ConfigError
from ..integrators import MATCHES_ALL
from ..physics.eos import HBARC, ConformalGas
from ..physics.qcd_eos import TabulatedEOS, qcd_eos
from ..physics.recovery import SRPrimitives
from ..state import State
from .relativistic import RelativisticFormulation, SRDensity, SRRates

MILNE_REFERENCES = ("base", "number")
"""Volume weights of the Milne formulation: ``x = z = nu`` (``base``) or ``x = z = 1``
(``number``; :class:`~varsph.physics.reference.SRReference`)."""


class MilneFormulation(RelativisticFormulation):
    """Ideal boost-invariant fluid in 2+1-D Milne coordinates (``SPEC_MILNE.md`` §2), ``mu_B = 0``.

    State: transverse positions ``q`` [fm], canonical momenta per unit entropy
    ``S = gamma T v`` [1/fm] (``p = nu S``), entropies per unit rapidity ``nu`` (fixed), no
    thermal variable. The time of every hook is ``tau`` [fm], ``> 0``.

    Parameters
    ----------
    kernel, eta, h_tolerance, fixed_h:
        As for :class:`~varsph.formulations.relativistic.RelativisticFormulation` (the 2-D
        kernel sees no ``tau``; the H constraint is SPEC §3.2 unchanged).
    eos:
        A ``mu_B = 0`` EOS in units of fm: :class:`~varsph.physics.eos.ConformalGas` (default:
        ``eps = 3 P = f T**4``, ``f = 13.8997``, SPEC_MILNE §0) or a
        :class:`~varsph.physics.qcd_eos.TabulatedEOS` (:func:`~varsph.physics.qcd_eos.qcd_eos`:
        HotQCD 2014 joined to the hadron gas, SPEC_MILNE §5).
    h_fraction:
        Time-step cap ``dtau <= h_fraction min H`` (SPEC_MILNE §6: ``1/4``; a Bjorken run
        without such a cap went unstable at late ``tau``).
    expansion_fraction:
        Time-step cap ``dtau <= expansion_fraction tau``: the longitudinal expansion changes
        every density at the rate ``1/tau`` (SPEC_MILNE §9: ``0.04``).
    reference:
        Volume weights, :data:`MILNE_REFERENCES`.
    approach_fraction:
        The fraction of their separation that a neighbour pair may close in one step
        (:meth:`~varsph.formulations.relativistic.RelativisticFormulation.approach_timestep`).
        SR runs take 0.1 against the overshoot of cold ultra-relativistic collisions; in a
        Pb-Pb event (b = 8 fm, dx = 0.2 fm, to T_max < 0.15 GeV) 0.1 took 1104 steps and 0.5
        took 417, with the same momentum anisotropy (0.0900) and energy balance (9e-5).
    """

    regime = "milne"

    def __init__(self, kernel: str = "M4", eos: ConformalGas | TabulatedEOS | None = None,
                 eta: float | None = None, h_tolerance: float = 1e-10, fixed_h: bool = False,
                 h_fraction: float = 0.25, expansion_fraction: float = 0.04,
                 reference: str = "number", approach_fraction: float = 0.5) -> None:
        if reference not in MILNE_REFERENCES:
            raise ConfigError(f"the milne formulation takes reference {' or '.join(MILNE_REFERENCES)}"
                              f", got {reference!r}")
        super().__init__(kernel, dimension=2, base="entropy", reference=reference,
                         eos=ConformalGas() if eos is None else eos, eta=eta,
                         h_tolerance=h_tolerance, fixed_h=fixed_h)
        for name, value in (("h_fraction", h_fraction),
                            ("expansion_fraction", expansion_fraction),
                            ("approach_fraction", approach_fraction)):
            if not (isinstance(value, int | float) and 0.0 < value <= 1.0):
                raise ConfigError(f"{name} must be in (0, 1], got {value!r}")
        self.h_fraction = float(h_fraction)
        self.expansion_fraction = float(expansion_fraction)
        self.approach_fraction = float(approach_fraction)

    # ---------------------------------------------------------------- the changed hooks
    @staticmethod
    def _tau(t: float) -> float:
        tau = float(t)
        if not (np.isfinite(tau) and tau > 0.0):
            raise ConfigError(f"Milne coordinates need the proper time tau > 0, got t={t!r}")
        return tau

    def lab_density(self, nu: np.ndarray, y: np.ndarray, x: np.ndarray, t: float) -> np.ndarray:
        """``N = sigma* / tau`` with ``sigma* = nu y / x`` (SPEC_MILNE §2.1), ``(N,)`` [1/fm**3]."""
        return nu * y / (x * self._tau(t))

    def hamiltonian_rate(self, nu: np.ndarray, prim: SRPrimitives, t: float) -> float:
        """``dH/dtau = -sum_a nu_a P_a / sigma*_a`` (SPEC_MILNE §2.3) with
        ``sigma* = tau gamma s``: the longitudinal ``p dV`` work, ``-int P d^2x``."""
        tau = self._tau(t)
        return -float(np.sum(nu * prim.P / (tau * prim.gamma * prim.n)))

    def end_force(self, state: State, x: np.ndarray, z: np.ndarray, sm: Smoothing,
                  density: SRDensity, sums: np.ndarray, t: float) -> SRRates:
        """The rates of SPEC_MILNE §2.2-2.3: the SR pass's sums (SPEC §6.3, written with the
        kernel sums ``y``) times ``tau``, the energy's explicit term ``-P / sigma*``, and
        ``dN/dtau = (dsigma*/dtau) / tau - N / tau``."""
        rates = super().end_force(state, x, z, sm, density, sums, t)
        tau = self._tau(t)
        N, P = rates.N, rates.P
        rates.dS_dt = tau * rates.dS_dt  # SPEC_MILNE §2.2
        rates.de_dt = tau * rates.de_dt - P / (tau * N)  # §2.3, sigma* = tau N
        rates.dN_dt = (rates.dN_dt - N) / tau
        return rates

    # ---------------------------------------------------------------- run hooks
    @property
    def thermal_name(self) -> str:
        return "thermal variable"

    def validate(self, domain: Domain, state: State) -> None:
        """The geometry must be 2-D Milne coordinates (:func:`~varsph.engine.geometry.milne`),
        the time ``tau > 0``, and the state that of the entropy base (no thermal variable)."""
        if not (isinstance(domain, MetricDomain) and domain.name == "milne"
                and domain.dimension == 2):
            raise ConfigError("the milne formulation runs in 2-D Milne coordinates "
                              f"(varsph.engine.geometry.milne(2, ...)); got {domain!r}")
        self._tau(state.time)
        state.validate(domain, "thermal variable", "absent", "S", "nu")

    def timestep(self, domain: Domain, state: State, rates: SRRates, courant: float) -> float:
        """The SR limits (:meth:`RelativisticFormulation.timestep`: CFL, rate and approach
        limits), capped at :attr:`h_fraction` ``min H`` and :attr:`expansion_fraction` ``tau``
        (SPEC_MILNE §6)."""
        dt = super().timestep(domain, state, rates, courant)
        dt = min(dt, self.h_fraction * float(np.min(rates.smoothing_length)))
        return min(dt, self.expansion_fraction * self._tau(state.time))

    def diagnostics(self, domain: Domain, state: State, rates: SRRates, matches: frozenset[str],
                    exact: Callable[[], SRRates]) -> dict[str, Any]:
        """Totals in the layout of :func:`varsph.diagnostics.totals`, per unit rapidity:
        ``mass = sum nu`` (entropy), ``momentum = sum nu S`` (transverse), angular momentum
        about the beam axis, and ``total = K = H + W`` (SPEC_MILNE §2.3: ``H = sum nu e``, the
        energy ``int tau T^tautau d^2x`` [1/fm], plus the work integral), the quantity the
        monitor checks; ``kinetic = sum nu (e - E(s))`` (``E = eps / s``) and ``internal`` the
        rest (``sum nu E + W``)."""
        out = super().diagnostics(domain, state, rates, matches, exact)
        r = rates if matches == MATCHES_ALL else exact()
        H = float(np.sum(state.amounts * r.e))
        E = r.w - r.P / r.n  # (E = eps / s = T - P / s at mu_B = 0)
        out["total"] = H + state.work
        out["kinetic"] = float(np.sum(state.amounts * (r.e - E)))
        out["internal"] = out["total"] - out["kinetic"]
        return out

    def snapshot_fields(self, state: State, rates: SRRates) -> dict[str, np.ndarray]:
        """The SR fields (lengths in fm) plus ``Temperature`` [GeV], ``EntropyDensity``
        ``s`` [1/fm**3], ``EnergyDensity`` ``eps`` [GeV/fm**3], with ``Pressure`` [GeV/fm**3],
        ``InternalEnergy`` ``E = eps / s`` [GeV] and ``Velocities`` ``(v^x, v^y)``; the SR
        fields ``Momentum`` ``S``, ``EnergyPerBase`` ``e`` and ``Enthalpy`` ``w = T`` stay
        in 1/fm (SPEC_MILNE §2)."""
        fields = super().snapshot_fields(state, rates)
        s, T, P = rates.n, rates.w, rates.P
        fields.update({"Temperature": HBARC * T, "EntropyDensity": s,
                       "EnergyDensity": HBARC * (T * s - P), "Pressure": HBARC * P,
                       "InternalEnergy": HBARC * (T - P / s)})  # (E = eps / s [GeV])
        return fields

    def internal_energy_of(self, domain: Domain, state: State, rates: SRRates,
                           matches: frozenset[str], exact: Callable[[], SRRates]) -> np.ndarray:
        """``E = eps / s`` [1/fm], the energy per unit entropy at rest."""
        r = rates if matches == MATCHES_ALL else exact()
        return r.w - r.P / r.n

    @classmethod
    def from_dict(cls, f: dict[str, Any], dimension: int) -> MilneFormulation:
        """The formulation :meth:`to_dict` describes (``dimension`` must be 2)."""
        if dimension != 2:
            raise ConfigError(f"the milne formulation is 2+1-D, got dimension {dimension!r}")
        return cls(kernel=f["kernel"], eos=milne_eos_from_dict(f["eos"]), eta=f["eta"],
                   h_tolerance=f["h_tolerance"], fixed_h=f["fixed_h"],
                   h_fraction=f.get("h_fraction", 0.25),
                   expansion_fraction=f.get("expansion_fraction", 0.04),
                   reference=f.get("reference", "number"),
                   approach_fraction=f.get("approach_fraction", 0.5))

    def to_dict(self) -> dict:
        return {
            "regime": "milne",
            "kernel": self.kernel.name,
            "eos": self.eos.to_dict(),
            "eta": self.eta,
            "h_tolerance": self.h_tolerance,
            "fixed_h": self.fixed_h,
            "h_fraction": self.h_fraction,
            "expansion_fraction": self.expansion_fraction,
            "reference": self.reference.name,
            "approach_fraction": self.approach_fraction,
        }


def milne_eos_from_dict(d: dict[str, Any]) -> ConformalGas | TabulatedEOS:
    """The EOS a formulation's ``to_dict()["eos"]`` describes (the conformal gas, or a QCD
    table rebuilt from its parameters: read from the on-disk cache when it is there)."""
    if d["eos"] == "conformal":
        return ConformalGas(d["f"])
    return qcd_eos(d["eos"], window=tuple(d["window"]), mass_cut=d["mass_cut"],
                   nodes=int(d["nodes"]))
