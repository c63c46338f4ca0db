"""``RelativisticSimulation``: the run loop of :class:`~varsph.Simulation` for special-relativistic
SPH (SPEC §6, c = 1).

The state is :class:`~varsph.relativistic.SRState`: positions ``r``, canonical momenta per base
``S``, the base amounts ``nu``, the thermal variable (the entropy constant ``K`` for ideal flow, the
energy per base ``e - 1`` with dissipation, nothing for the ideal conformal gas), ``H`` and
``alpha``. Ideal flow is advanced by the generalised leapfrog (``SRLeapfrog``), dissipative flow by
Heun's method in the energy form (SPEC §8). Snapshots, restarts, the diagnostics log, the
conservation monitor and progress reporting are those of :class:`~varsph.Simulation`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .diagnostics import totals
from .dissipation import Dissipation
from .domain import Domain
from .eos import ConformalGas, SRIdealGas
from .errors import ConfigError, StateError
from .integrators import sr_integrator
from .relativistic import DUAL_ENERGY_ETA, RelativisticFormulation, SRRates, SRState
from .simulation import Simulation, _as_array, dissipation_settings, estimate_smoothing_length


class RelativisticSimulation(Simulation, regime="relativistic"):
    """A special-relativistic particle system with its formulation and integrator.

    Build one with :meth:`from_primitives` or a problem's ``build`` (``sr_shock_tube``, ...).
    ``rates()`` evaluates the current state, ``step()`` advances one step and ``run()`` (inherited)
    advances to a time, writing snapshots, ``diagnostics.csv`` and ``run.log``.
    """

    def __init__(self, domain: Domain, formulation: RelativisticFormulation, state: SRState,
                 ids: np.ndarray | None = None, *, courant: float = 0.3, dt: float | None = None,
                 parameters: dict[str, Any] | None = None) -> None:
        self._setup(domain, formulation, state, sr_integrator(formulation), courant, dt, parameters)
        self._ids = np.arange(state.nu.size, dtype=np.int64) if ids is None else np.asarray(ids, np.int64)
        self._rates: SRRates | None = None
        """Rates evaluated at the current state (cleared by every step)."""
        self._step_rates: SRRates | None = None
        """Rates the next CFL step is computed from (the last integrator stage, or ``_rates``)."""

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_primitives(
        cls,
        positions: Any,
        velocities: Any,
        nu: Any,
        *,
        dimension: int,
        K: Any = None,
        box: Sequence[float] | np.ndarray | None = None,
        periodic: bool | Sequence[bool] = False,
        kernel: str = "M4",
        base: str = "baryon",
        reference: str = "base",
        gamma: float = 5.0 / 3.0,
        f: float | None = None,
        eta: float | None = None,
        smoothing_length: Any = None,
        dissipation: Dissipation | dict[str, Any] | bool | None = None,
        dual_energy: float | None = None,
        courant: float = 0.3,
        dt: float | None = None,
        parameters: dict[str, Any] | None = None,
    ) -> RelativisticSimulation:
        """Build an SR simulation from positions, three-velocities and base amounts.

        Parameters
        ----------
        positions, velocities:
            ``(N, d)`` [length], [c]; ``|v| < 1``.
        nu:
            ``(N,)`` amount of the base quantity per particle (rest mass for ``base="baryon"``,
            entropy for ``base="entropy"``), ``> 0``.
        K:
            ``(N,)`` entropy constants ``P = K n**Gamma`` (``base="baryon"``); ``None`` for the
            conformal gas.
        base, reference, gamma, f:
            Base quantity, volume weight, adiabatic index (baryon) or the conformal ``f``.
        dissipation:
            ``None``/``False`` (ideal flow: generalised leapfrog), ``True`` or settings (SR
            viscosity and conductivity, energy form, Heun's method).
        dual_energy:
            Threshold of the dual-energy switch (:func:`~varsph.relativistic.recover_dual`); the
            state then also carries ``K``. ``None``: ``DUAL_ENERGY_ETA`` (1e-3) for the Gamma-law
            gas with dissipation, off otherwise; ``0`` turns it off (energy form everywhere).
        """
        domain = Domain(dimension, box=box, periodic=periodic)
        dissipation = dissipation_settings(dissipation)
        eos = SRIdealGas(gamma) if base == "baryon" else ConformalGas(*(() if f is None else (f,)))
        kwargs: dict[str, Any] = {}
        if dissipation is not None:
            kwargs["dissipation"] = dissipation
            if base == "baryon":
                kwargs["dual_energy"] = DUAL_ENERGY_ETA if dual_energy is None else dual_energy
        if dual_energy and "dual_energy" not in kwargs:
            raise ConfigError("dual_energy needs the Gamma-law gas (base='baryon') with dissipation")
        try:
            form = RelativisticFormulation(kernel=kernel, dimension=dimension, base=base,
                                           reference=reference, eos=eos, eta=eta, **kwargs)
        except TypeError:
            raise ConfigError("SR dissipation is not available in this version") from None
        d = domain.dimension
        pos = _as_array("positions", positions)
        if d == 1 and pos.ndim == 1:
            pos = pos[:, None]
        n = pos.shape[0] if pos.ndim == 2 else 0
        vel = _as_array("velocities", velocities, (n, d))
        if d == 1 and vel.ndim == 1:
            vel = vel[:, None]
        nu = _as_array("nu", nu, (n,))
        if pos.shape != (n, d) or vel.shape != (n, d) or nu.shape != (n,) or n < 1:
            raise StateError(f"positions and velocities must be ({n}, {d}) and nu ({n},)")
        domain.check_inside(pos)
        Karr = None if K is None else _as_array("K", K, (n,))
        H = (estimate_smoothing_length(domain, pos, form.eta) if smoothing_length is None
             else _as_array("smoothing_length", smoothing_length, (n,)))
        if hasattr(form, "initial_conditions"):
            S, thermal, H = form.initial_conditions(domain, pos, vel, nu, Karr, H)
        else:
            S, H = form.momentum_from_velocity(domain, pos, vel, nu, Karr, H)
            thermal = Karr
        alpha = None if dissipation is None else dissipation.initial_alpha(n)
        state = SRState(positions=np.ascontiguousarray(pos), S=np.ascontiguousarray(S), nu=nu,
                        thermal=None if thermal is None else np.ascontiguousarray(thermal), H=H)
        if alpha is not None:
            state.alpha = alpha
        if getattr(form, "dual_energy", 0.0) > 0.0:
            state.entropy = Karr.copy()
        return cls(domain, form, state, courant=courant, dt=dt, parameters=parameters)

    @classmethod
    def _from_restart(cls, data: dict[str, Any], domain: Domain) -> RelativisticSimulation:
        cfg = data["config"]
        f = cfg["formulation"]
        eos_cfg = f["eos"]
        eos = SRIdealGas(eos_cfg["gamma"]) if f["base"] == "baryon" else ConformalGas(eos_cfg["f"])
        kwargs: dict[str, Any] = {}
        if f.get("dissipation"):
            kwargs["dissipation"] = Dissipation(**f["dissipation"])
        form = RelativisticFormulation(kernel=f["kernel"], dimension=domain.dimension, base=f["base"],
                                       reference=f["reference"], eos=eos, eta=f["eta"],
                                       h_tolerance=f["h_tolerance"], fixed_h=f["fixed_h"],
                                       dual_energy=f.get("dual_energy", 0.0), **kwargs)
        g, rs = data["fields"], data["restart"]
        state = SRState(positions=g["Coordinates"], S=np.ascontiguousarray(rs["S"]), nu=g["Masses"],
                        thermal=rs.get("Thermal"), H=rs["SmoothingLength"], time=data["time"],
                        step=data["step"])
        if "Alpha" in rs:
            state.alpha = rs["Alpha"]
        if "Entropy" in rs:
            state.entropy = np.ascontiguousarray(rs["Entropy"])
        integ = cfg["integrator"]
        return cls(domain, form, state, ids=g["ParticleIDs"], courant=integ["courant"], dt=integ["dt"],
                   parameters=cfg.get("parameters"))

    # ------------------------------------------------------------------ evaluation
    @property
    def ids(self) -> np.ndarray:
        return self._ids

    @property
    def state_size(self) -> int:
        return int(self.state.nu.size)

    def _alpha_kw(self) -> dict[str, Any]:
        out = {}
        for name in ("alpha", "entropy"):
            arr = getattr(self.state, name, None)
            if arr is not None:
                out[name] = arr
        return out

    def _evaluate(self, **_: Any) -> SRRates:
        s = self.state
        return self.formulation.evaluate(self.domain, s.positions, s.S, s.nu, s.thermal, s.H,
                                         **self._alpha_kw())

    def rates(self) -> SRRates:
        """Rates and primitives of the current state (:class:`~varsph.relativistic.SRRates`)."""
        if self._rates is None:
            self._rates = self._evaluate()
        return self._rates

    def invalidate(self) -> None:
        """Forget cached rates (call after changing ``state`` arrays by hand)."""
        self._rates = None
        self._step_rates = None
        self.integrator.reset()

    def _sync(self) -> np.ndarray:
        """A restart point: forget everything carried between steps and evaluate the state.

        A run restarted from the stored state starts the same way, so it repeats this one.
        """
        self.invalidate()
        self._step_rates = self.rates()
        return self.state.H.copy()

    def timestep(self) -> float:
        """Fixed ``dt`` or the CFL step ``C min H / max(lambda_a + lambda_b)`` (SPEC §8)."""
        if self.dt is not None:
            return self.dt
        rates = self._step_rates if self._step_rates is not None else self.rates()
        form, pos = self.formulation, self.state.positions
        speeds = form.pair_speeds(self.domain, pos, rates)  # (one pass for both limits)
        dt = form.timestep(self.domain, pos, rates, self.courant, pair_speeds=speeds)
        dt = min(dt, self.rate_limit(rates))
        dt = min(dt, form.approach_timestep(self.domain, pos, rates, pair_speeds=speeds))
        if not (dt > 0.0 and np.isfinite(dt)):
            raise StateError(f"time step {dt!r} at t={self.state.time:.6g} is not positive")
        return dt

    def rate_limit(self, rates: SRRates, fraction: float = 0.25) -> float:
        """Largest step that changes no particle's ``S`` by more than ``fraction (|S| + w)``, its
        energy per base by more than ``fraction (|e - 1| + |S|)`` nor (energy form) its specific
        internal energy by more than ``fraction w`` (:meth:`_enthalpy_limit`) at the current rates.

        The CFL step alone lets the first kick of a cold, ultra-relativistic collision (a wall
        shock with ``W0 >= 100``) overshoot to an unphysical ``e < |S|``; this limit only binds
        while the rates are large compared with the state (at the collision) and is inactive in
        smooth flow.
        """
        S = np.sqrt(np.sum(self.state.S**2, axis=1))
        dS = np.sqrt(np.sum(rates.dS_dt**2, axis=1))
        dt = np.inf
        with np.errstate(divide="ignore"):
            dt = min(dt, float(np.min(fraction * (S + rates.w) / dS)))
            dthermal = getattr(rates, "dthermal_dt", None)
            if self.formulation.thermal == "energy" and dthermal is not None:
                dt = min(dt, float(np.min(fraction * (np.abs(rates.e_tilde) + S) / np.abs(dthermal))))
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
        form = getattr(rates.primitives, "form", None)
        if form is not None and rates.dentropy_dt is not None:
            G = self.formulation.eos.gamma
            du_K = rates.n ** (G - 1.0) * np.abs(rates.dentropy_dt) / (G - 1.0)
            du = np.where(form == 1, du_K, du)
        with np.errstate(divide="ignore"):
            return float(np.min(fraction * rates.w / du))

    keep_cell_order = False
    """The relativistic runs keep the particles in the order given."""

    def sort_particles(self) -> None:
        """Not available here: the relativistic runs keep the particles in the order given."""
        raise ConfigError("sort_particles is for Newtonian simulations; a relativistic run "
                          "keeps its particles in the order given")

    def step(self, dt: float | None = None) -> float:
        """Advance one step of ``dt`` (default :meth:`timestep`); the state is restored on failure."""
        if dt is None:
            dt = self.timestep()
        saved = self.state.copy()
        saved_alpha = getattr(self.state, "alpha", None)
        try:
            rates = self.integrator.step(self.formulation, self.domain, self.state, float(dt))
            s = self.state
            for name, arr in (("position", s.positions), ("S", s.S)):
                if not np.isfinite(arr).all():
                    i = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
                    raise StateError(f"particle {i}: {name} became {arr[i].tolist()} at t={s.time:.6g}")
        except Exception:
            self.state = saved
            if saved_alpha is not None and getattr(self.state, "alpha", None) is None:
                self.state.alpha = saved_alpha
            # (the integrator's carried rates belong to the state it started from or, if the step
            # got that far, to the rejected one: its reuse check finds they do not match)
            raise
        # the last stage's rates give the next CFL step; rates() evaluates the new state itself
        self._rates = None
        self._step_rates = rates
        return float(dt)

    def diagnostics(self) -> dict[str, Any]:
        """Totals in the layout of :func:`varsph.diagnostics.totals`: ``mass = sum nu``,
        ``momentum = sum nu S``, angular momentum ``sum nu r x S``, ``total = sum nu (e - 1)``
        (Gamma-law; ``sum nu e`` conformal), ``kinetic = sum nu (gamma - 1)``, ``internal`` the rest."""
        s = self.state
        r = self.rates()
        # momenta and angular momenta of p = nu S (totals() with "velocities" S, "masses" nu)
        out = totals(s.positions, s.S, s.nu, np.zeros_like(s.nu))
        out["total"] = float(np.sum(s.nu * r.e_tilde))  # SPEC §6.2 H, rest mass excluded
        out["kinetic"] = float(np.sum(s.nu * (r.lorentz - 1.0)))
        out["internal"] = out["total"] - out["kinetic"]
        return out

    def snapshot_fields(self) -> dict[str, np.ndarray]:
        r = self.rates()
        s = self.state
        prim = r.primitives
        u = prim.u if getattr(prim, "u", None) is not None else prim.w - 1.0
        fields = {
            "Coordinates": s.positions, "Velocities": r.v, "Masses": s.nu, "Density": r.n,
            "LabDensity": r.N, "InternalEnergy": u, "Pressure": r.P, "SmoothingLength": r.smoothing_length,
            "LorentzFactor": r.lorentz, "Momentum": s.S, "EnergyPerBase": r.e, "Enthalpy": r.w,
            "SoundSpeed": r.sound_speed, "VolumeWeight": r.x,
        }
        if getattr(prim, "T", None) is not None:
            fields["Temperature"] = prim.T
        return fields

    def restart_arrays(self, smoothing_guess: np.ndarray) -> dict[str, np.ndarray | None]:
        s = self.state
        return {"SmoothingLength": smoothing_guess, "S": s.S, "Thermal": s.thermal,
                "Alpha": getattr(s, "alpha", None), "Entropy": getattr(s, "entropy", None)}

    @property
    def internal_energy(self) -> np.ndarray:
        return self.snapshot_fields()["InternalEnergy"]
