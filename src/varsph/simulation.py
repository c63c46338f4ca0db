"""``Simulation``: state + formulation + integrator + outputs, and the run loop, for every
regime (the formulation says which: :class:`~varsph.formulations.newtonian.NewtonianFormulation`,
:class:`~varsph.formulations.relativistic.RelativisticFormulation`,
:class:`~varsph.formulations.milne.MilneFormulation`)."""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ._version import __version__
from .boundaries import OpenBoundary
from .diagnostics import DiagnosticsLog, Monitor
from .engine.evaluation import Formulation, formulation_from_dict
from .engine.geometry import Domain, geometry_from_dict
from .engine.loops import displaced, permute_rows_in_place
from .engine.smoothing import resum
from .engine.threads import threads_for
from .errors import (
    ConfigError,
    ConservationError,
    ConvergenceError,
    RunInterrupted,
    StateError,
    VarsphError,
)
from .formulations.milne import MilneFormulation
from .formulations.newtonian import NewtonianFormulation
from .formulations.relativistic import RelativisticFormulation
from .integrators import INTEGRATORS, Integrator
from .io import read_restart, write_snapshot
from .physics.dissipation import Dissipation
from .physics.eos import ConformalGas, SRIdealGas
from .physics.recovery import DUAL_ENERGY_ETA
from .progress import Progress
from .state import State, validate_arrays


def _as_array(name: str, value: Any, shape: tuple[int, ...] | None = None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise StateError(f"{name} must be numeric, got {type(value).__name__}") from None
    if shape is not None and arr.ndim == 0:
        arr = np.full(shape, float(arr))
    return arr


_REORDER_WINDOW = 64
"""Places (array rows) a particle may lie from its place in the cell order before it counts as
out of order (:attr:`Simulation.keep_cell_order`)."""

RunConfigResolver = Callable[[str, dict[str, Any]], dict[str, Any]]
"""``resolver(problem, parameters) -> sections``: the configuration-file sections of the problem
called ``problem`` built with ``parameters`` (raises a :class:`VarsphError` when it cannot)."""

REGIMES: tuple[type[Formulation], ...] = (NewtonianFormulation, RelativisticFormulation,
                                          MilneFormulation)
"""The formulations a snapshot can name (:meth:`Simulation.from_snapshot` finds them by
their ``regime``)."""

_run_config_resolver: RunConfigResolver | None = None

CHECKPOINT_NAME = "checkpoint.h5"
"""The restart point :meth:`Simulation.run` writes in its output folder every
``checkpoint_every`` seconds of wall-clock time and when a signal stops it: one file,
overwritten each time, removed when the run reaches its end time (its last snapshot is the
restart point then)."""

STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGTERM, signal.SIGINT)
"""The signals that stop a run after its current step (``run(..., handle_signals=True)``)."""

_wall_clock: Callable[[], float] = time.monotonic
"""The clock [s] of ``checkpoint_every`` (a module attribute, so that a test can drive it)."""


class _StopRequest:
    """SIGTERM and SIGINT handlers for the duration of a run (a context manager).

    A handler only records the signal (``signum``: the first one) and puts back the handler
    that signal had before, so that a second one acts as it would without varsph (SIGTERM's
    default ends the process at once, Python's SIGINT handler raises ``KeyboardInterrupt``).
    The run checks ``signum`` after every step. Nothing is installed outside the main thread
    (``signal.signal`` works only there: a Dask worker's thread, say), nor for a signal that
    is ignored (``SIG_IGN``, as a shell leaves SIGINT for a command started with ``&``); the
    previous handlers are back when the context ends.
    """

    def __init__(self, enabled: bool) -> None:
        self.signum: int | None = None
        self._enabled = enabled and threading.current_thread() is threading.main_thread()
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> _StopRequest:
        if self._enabled:
            for sig in STOP_SIGNALS:
                if signal.getsignal(sig) == signal.SIG_IGN:
                    continue
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.signum is None:
            self.signum = signum
        self._restore(signum)

    def _restore(self, sig: int) -> None:
        if sig in self._previous:
            previous = self._previous.pop(sig)
            signal.signal(sig, signal.SIG_DFL if previous is None else previous)

    def __exit__(self, *exc: object) -> None:
        for sig in list(self._previous):
            self._restore(sig)


def set_run_config_resolver(resolver: RunConfigResolver | None) -> None:
    """Give :meth:`Simulation.config` the resolver of a problem's configuration-file sections.

    :mod:`varsph.config` registers :func:`varsph.config.problem_sections` when it is imported,
    and the package imports it, so the resolver is always set. It is handed in rather than
    imported here because :mod:`varsph.config` sits above this module (it reads the problems,
    which build simulations): see ``docs/architecture.md``, "Module dependencies".
    """
    global _run_config_resolver
    _run_config_resolver = resolver


class Simulation:
    """A particle system with its formulation and time integrator, in any regime.

    Use :meth:`from_arrays` (Newtonian), :meth:`from_primitives` (special-relativistic) or a
    problem's ``build`` to make one, or hand in a formulation and a :class:`~varsph.state.State`.
    ``rates()`` evaluates the current state without advancing it, ``step()`` advances one step
    and ``run()`` advances to a time, writing snapshots and ``diagnostics.csv``.

    The formulation supplies the physics (its hooks, :mod:`varsph.engine.evaluation`), the time step,
    the totals and the snapshot fields; the integrator (default: the formulation's own,
    ``formulation.integrator()``) advances the state and carries what the next step reuses.

    The particles are kept in the cell order of the neighbour search (``keep_cell_order``,
    default ``True``): a step after which many of them have moved out of that order puts the
    state (``ids`` included) and the rates back in it, so index ``k`` is the particle
    ``ids[k]``; results per particle do not depend on it beyond rounding. Queries (``rates()``,
    snapshots, diagnostics) never change it. Set ``keep_cell_order = False`` to keep the order
    given; :meth:`sort_particles` sorts now. A ``State`` handed to the constructor belongs to
    the simulation from then on: keeping the order permutes its arrays in place.
    """

    def __init__(self, domain: Domain, formulation: Formulation, state: State, *,
                 integrator: Integrator | None = None, courant: float = 0.3,
                 dt: float | None = None, parameters: dict[str, Any] | None = None,
                 boundary: OpenBoundary | None = None) -> None:
        self.domain = domain
        self.formulation = formulation
        if state.ids is None:
            state.ids = np.arange(state.n, dtype=np.int64)
        else:
            state.ids = np.asarray(state.ids, dtype=np.int64)
        self.state = state
        if not (0.0 < float(courant) <= 1.0):
            raise ConfigError(f"courant must be in (0, 1], got {courant!r}")
        self.courant = float(courant)
        if dt is not None and not (float(dt) > 0.0 and np.isfinite(dt)):
            raise ConfigError(f"dt must be positive and finite, got {dt!r}")
        self.dt = None if dt is None else float(dt)
        self.integrator: Integrator = formulation.integrator() if integrator is None else integrator
        self.parameters: dict[str, Any] = dict(parameters or {})
        self.boundary = boundary
        """Where the fluid is when some particles are held (:mod:`varsph.boundaries`): held
        particles that enter it are released after each step; ``None``: none are."""
        self.log = DiagnosticsLog(domain.dimension)
        self.run_config: dict[str, Any] | None = None
        """The resolved configuration file contents, when built from one (stored in snapshots)."""
        self.notes: dict[str, Any] = {}
        """What the problem reports about its initial conditions (a heavy-ion event's
        participants and eccentricities): printed by ``varsph run``, stored in snapshots."""
        self._resume: dict[str, Any] | None = None
        self._run_info: dict[str, Any] | None = None
        self._synced: tuple[np.ndarray, int, np.ndarray] | None = None
        """(positions, step, guess) of the last :meth:`_sync` while nothing changed since."""
        formulation.validate(domain, state)
        self.integrator.init(formulation, domain, state, state.time)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(
        cls,
        positions: Any,
        velocities: Any,
        masses: Any,
        internal_energy: Any,
        *,
        dimension: int,
        box: Sequence[float] | np.ndarray | None = None,
        periodic: bool | Sequence[bool] = False,
        kernel: str = "M4",
        reference: str = "mass",
        gamma: float = 5.0 / 3.0,
        eta: float | None = None,
        smoothing_length: Any = None,
        fixed_h: bool = False,
        h_tolerance: float = 1e-10,
        dissipation: Dissipation | dict[str, Any] | bool | None = None,
        courant: float = 0.3,
        dt: float | None = None,
        parameters: dict[str, Any] | None = None,
    ) -> Simulation:
        """Build a Newtonian simulation from particle arrays.

        Parameters
        ----------
        positions, velocities:
            ``(N, d)`` arrays [length], [length/time] (a 1-D problem also accepts ``(N,)``).
        masses, internal_energy:
            ``(N,)`` arrays or scalars [mass], [length^2/time^2]; must be positive.
        dimension:
            1, 2 or 3.
        box, periodic:
            Domain (see :class:`~varsph.engine.geometry.Domain`).
        kernel, reference, gamma, eta, fixed_h, h_tolerance:
            Formulation (see :class:`~varsph.formulations.newtonian.NewtonianFormulation`).
        dissipation:
            Artificial viscosity and conductivity: ``None``/``False`` (off), ``True`` (defaults),
            a dict of :class:`~varsph.physics.dissipation.Dissipation` fields, or an instance.
        smoothing_length:
            ``(N,)`` support radii: the starting guess of the H solve, or the fixed values with
            ``fixed_h=True``. ``None`` estimates them from the mean particle volume.
        courant, dt:
            CFL number of the adaptive step, or a fixed step ``dt``.
        """
        domain = Domain(dimension, box=box, periodic=periodic)
        dissipation = dissipation_settings(dissipation)
        form = NewtonianFormulation(kernel=kernel, dimension=dimension, reference=reference,
                                    gamma=gamma, eta=eta, h_tolerance=h_tolerance, fixed_h=fixed_h,
                                    dissipation=dissipation)
        d = domain.dimension
        pos = _as_array("positions", positions)
        if d == 1 and pos.ndim == 1:
            pos = pos[:, None]
        n = pos.shape[0] if pos.ndim == 2 else 0
        vel = _as_array("velocities", velocities, (n, d))
        if d == 1 and vel.ndim == 1:
            vel = vel[:, None]
        m = _as_array("masses", masses, (n,))
        u = _as_array("internal_energy", internal_energy, (n,))
        validate_arrays(domain, pos, vel, m, u, "internal energy")
        if smoothing_length is None:
            H = estimate_smoothing_length(domain, pos, form.eta)
        else:
            H = _as_array("smoothing_length", smoothing_length, (n,))
            if H.shape != (n,) or not np.all(np.isfinite(H) & (H > 0)):
                raise StateError("smoothing_length must be positive and finite, one per particle")
        state = State(positions=np.ascontiguousarray(pos), momenta=np.ascontiguousarray(vel),
                      amounts=m, thermal=u.copy(), smoothing_length=H,
                      ids=np.arange(n, dtype=np.int64),
                      alpha=None if dissipation is None else dissipation.initial_alpha(n))
        if form.thermal == "entropy":
            with threads_for(n):
                state.thermal = initial_entropy(domain, form, pos, m, u, H)
        sim = cls(domain, form, state, courant=courant, dt=dt, parameters=parameters)
        return sim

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
        integrator: Integrator | None = None,
        courant: float = 0.3,
        dt: float | None = None,
        parameters: dict[str, Any] | None = None,
    ) -> Simulation:
        """Build a special-relativistic simulation (SPEC §6, c = 1) from positions,
        three-velocities and base amounts.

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
            Threshold of the dual-energy switch (:func:`~varsph.physics.recovery.recover_dual`); the
            state then also carries ``K``. ``None``: ``DUAL_ENERGY_ETA`` (1e-3) for the Gamma-law
            gas with dissipation, off otherwise; ``0`` turns it off (energy form everywhere).
        integrator:
            ``None``: the formulation's (the generalised leapfrog for ideal flow, Heun's method
            with dissipation); :class:`~varsph.integrators.SRHeun` integrates ideal flow
            explicitly (two evaluations per step, not symplectic).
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
        form = RelativisticFormulation(kernel=kernel, dimension=dimension, base=base,
                                       reference=reference, eos=eos, eta=eta, **kwargs)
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
        S, thermal, H = form.initial_conditions(domain, pos, vel, nu, Karr, H)
        state = State(positions=np.ascontiguousarray(pos), momenta=np.ascontiguousarray(S),
                      amounts=nu, thermal=None if thermal is None else np.ascontiguousarray(thermal),
                      smoothing_length=H,
                      alpha=None if dissipation is None else dissipation.initial_alpha(n),
                      entropy=Karr.copy() if form.dual_energy > 0.0 else None)
        return cls(domain, form, state, integrator=integrator, courant=courant, dt=dt,
                   parameters=parameters)

    # ------------------------------------------------------------------ evaluation
    keep_cell_order: bool = True
    """Keep the particles in the cell order of the neighbour search (default): after a step
    in which more than 1/8 of the particles came to lie more than 64 places from their place
    in that order, the state and the rates are put in it (``ids`` included: a particle keeps
    its identifier, its index changes), so that the passes read memory in order. Results per
    particle are the same bit for bit in any order unless two particles of a neighbour-search
    cell share their first coordinate (a lattice at rest: then the same to rounding); sums
    over all particles (the diagnostics' totals) differ at rounding level. Only :meth:`step`
    and :meth:`sort_particles` change the order. ``False`` keeps the order given."""

    def sort_particles(self) -> None:
        """Put the particles in the cell order of the neighbour search now (``ids`` with
        them), as :meth:`step` does when they have moved out of it (:attr:`keep_cell_order`).
        Evaluates the rates if they are not at hand; nothing else changes."""
        self._step_rates()
        self._reorder(force=True)

    def _step_rates(self) -> Any:
        """The rates the next step and its time step start from (the integrator's)."""
        return self.integrator.step_rates(self.formulation, self.domain, self.state)

    def _reorder(self, force: bool = False) -> None:
        """Put state and carried rates in the frame of the step rates when it is far from the
        state's order (:attr:`keep_cell_order`), or with ``force`` when it is not the same.
        The arrays are permuted in place (:func:`varsph.engine.loops.permute_rows_in_place`: one
        scratch array, peak memory), so arrays shared stay shared. An integrator that cannot
        permute what it carries forgets it (:meth:`~varsph.integrators.Integrator.carried_arrays`)."""
        sm = self._step_rates().smoothing
        o = sm.order
        if force:
            if not displaced(o, 0):  # (already in the frame's order)
                return
        elif displaced(o, _REORDER_WINDOW) * 8 <= o.size:  # (at most 1/8 of them out of it)
            return
        carried = self.integrator.carried_arrays()
        self._synced = None
        permute_rows_in_place(self.state.particle_arrays() + (carried or []), o)
        if carried is None:
            self.integrator.init(self.formulation, self.domain, self.state, self.state.time)
        else:
            sm.numbered_as_frame()

    def _check_finite(self) -> None:
        """Raise :class:`StateError` naming the first particle with a non-finite position or
        momentum."""
        s = self.state
        for name, arr in (("position", s.positions),
                          (self.formulation.momentum_name, s.momenta)):
            if not np.isfinite(arr).all():
                i = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
                raise StateError(f"particle {i}: {name} became {arr[i].tolist()} at t={s.time:.6g}")

    def rates(self) -> Any:
        """Rates for the current state, without advancing time or changing the state: the
        formulation's rates object (:class:`~varsph.formulations.newtonian.Rates`: ``acceleration (N, d)``,
        ``du_dt``, ``density``, ``pressure``, ``smoothing_length``, ...;
        :class:`~varsph.formulations.relativistic.SRRates`: ``dS_dt``, ``v``, ``N``, ``P``, ...)."""
        return self.integrator.rates(self.formulation, self.domain, self.state)

    def invalidate(self) -> None:
        """Forget cached rates (call after changing ``state`` arrays by hand)."""
        self._synced = None
        self.integrator.init(self.formulation, self.domain, self.state, self.state.time)

    @property
    def internal_energy(self) -> np.ndarray:
        """Specific internal energy of each particle, ``(N,)`` (the rest-frame one in SR)."""
        with threads_for(self.state.n):
            return self.formulation.internal_energy_of(self.domain, self.state, self._step_rates(),
                                                       self.integrator.matches(), self.rates)

    # ------------------------------------------------------------------ stepping
    def timestep(self) -> float:
        """The time step the next :meth:`step` takes: fixed ``dt`` or the formulation's CFL
        step and limits (SPEC §8)."""
        if self.dt is not None:
            return self.dt
        with threads_for(self.state.n):
            dt = self.formulation.timestep(self.domain, self.state, self._step_rates(),
                                           self.courant)
        if not (dt > 0.0 and np.isfinite(dt)):
            raise StateError(f"time step {dt!r} at t={self.state.time:.6g} is not positive")
        return dt

    def step(self, dt: float | None = None) -> float:
        """Advance one step of ``dt`` (default :meth:`timestep`) and return the step taken; the
        state is restored on failure."""
        if dt is None:
            dt = self.timestep()
        self._synced = None
        # the integrators replace the state's arrays, never write into them: sharing them is a
        # rollback point
        saved = self.state.shallow_copy()
        try:
            with threads_for(self.state.n):
                self.integrator.step(self.formulation, self.domain, self.state, float(dt),
                                     self.state.time)
            self._check_finite()
        except Exception:
            # leave the state as it was before the failed step (no half-updated arrays) and
            # forget what the integrator carried (evaluated again when needed)
            self.state = saved
            self.integrator.init(self.formulation, self.domain, self.state, self.state.time)
            raise
        del saved  # (the step succeeded; the reordering below writes into the state's arrays)
        if self.boundary is not None:  # (inflow: held particles that entered the fluid)
            self.boundary.release(self.state)
        if self.keep_cell_order:
            self._reorder()
        return float(dt)

    @property
    def ids(self) -> np.ndarray:
        """Particle identifiers ``(N,)`` (kept through restarts)."""
        return self.state.ids

    @property
    def state_size(self) -> int:
        return self.state.n

    def hold(self, held: np.ndarray, velocities: np.ndarray,
             boundary: OpenBoundary | None = None) -> None:
        """Hold the particles of the ``(N,)`` bool mask ``held`` (:attr:`State.held_velocity`):
        from now on they move at ``velocities`` (``(N, d)``, their rows read) and keep their
        momenta and thermal state; ``boundary`` (:class:`~varsph.boundaries.OpenBoundary`)
        releases those that enter the fluid's interval. Their momenta should be those of
        ``velocities`` (the far-field state they hold)."""
        s = self.state
        mask = np.asarray(held, dtype=bool)
        v = _as_array("velocities", velocities, (s.n, self.domain.dimension))
        if mask.shape != (s.n,):
            raise ConfigError(f"held must have shape ({s.n},), got {mask.shape}")
        if not np.isfinite(v[mask]).all():
            raise ConfigError("the velocities of held particles must be finite")
        hv = np.full((s.n, self.domain.dimension), np.nan)
        hv[mask] = v[mask]
        s.held_velocity = hv
        self.boundary = boundary
        self.invalidate()

    def snapshot_fields(self) -> dict[str, np.ndarray]:
        """Per-particle arrays a snapshot stores (``PartType0``), by GADGET/SWIFT name
        (``Held``: 1 for a held particle, when some are)."""
        fields = self.formulation.snapshot_fields(self.state, self.rates())
        if self.state.held_velocity is not None:
            fields["Held"] = np.isfinite(self.state.held_velocity[:, 0]).astype(np.float64)
        return fields

    def restart_arrays(self, smoothing_guess: np.ndarray) -> dict[str, np.ndarray | None]:
        """Arrays of group ``Restart``: with ``PartType0`` they determine the continuation."""
        s = self.state
        return {"SmoothingLength": smoothing_guess, "Momenta": s.momenta, "Thermal": s.thermal,
                "Alpha": s.alpha, "Entropy": s.entropy, "HeldVelocity": s.held_velocity,
                "BoundaryMomentum": s.boundary_momentum,
                "BoundaryEnergy": None if s.boundary_momentum is None
                else np.array([s.boundary_energy]),
                "Work": None if s.work == 0.0 else np.array([s.work])}

    def diagnostics(self) -> dict[str, Any]:
        """Totals of the current state (see :func:`varsph.diagnostics.totals`; the formulation
        says what they are)."""
        with threads_for(self.state.n):
            out = self.formulation.diagnostics(self.domain, self.state, self._step_rates(),
                                               self.integrator.matches(), self.rates)
        s = self.state
        if s.boundary_momentum is not None:  # (what held particles absorbed: State)
            out["momentum"] = out["momentum"] + s.boundary_momentum
            out["total"] = out["total"] + s.boundary_energy
        return out

    def run(
        self,
        t_end: float,
        output: str | Path | None = None,
        *,
        snapshots: int = 5,
        times: Sequence[float] | None = None,
        diagnostics_every: int = 1,
        max_steps: int | None = None,
        callback: Callable[[Simulation], None] | None = None,
        monitor: Monitor | dict[str, Any] | bool | None = True,
        progress: str = "off",
        log_every: float = 10.0,
        checkpoint_every: float | None = None,
        handle_signals: bool = False,
    ) -> Simulation:
        """Advance to time ``t_end``.

        Parameters
        ----------
        t_end:
            End time (> current time).
        output:
            Folder for ``snapshot_NNNN.h5``, ``diagnostics.csv`` and ``run.log``; ``None`` writes
            nothing.
        snapshots:
            Number of snapshots after the initial one, evenly spaced in time up to ``t_end``.
        times:
            Explicit snapshot times in ``(t, t_end]`` (replaces ``snapshots``).
        diagnostics_every:
            Record totals every this many steps (and at every snapshot).
        max_steps:
            Stop with :class:`ConvergenceError` if ``t_end`` is not reached in this many steps.
        callback:
            Called as ``callback(sim)`` after every step.
        monitor:
            Conservation monitor (:class:`~varsph.diagnostics.Monitor`, a dict of its fields, ``True``
            for the defaults, ``False`` to turn it off).
        progress, log_every:
            ``"off"``, ``"bar"``, ``"log"`` or ``"auto"`` (see :class:`~varsph.progress.Progress`),
            and the seconds between log lines.
        checkpoint_every:
            Wall-clock seconds between restart points ``checkpoint.h5`` in ``output``
            (:data:`CHECKPOINT_NAME`: one file, overwritten each time), written after the first
            step that ends that long after the start of the run or the last one; ``None`` or
            ``0``: none. Removed when the run reaches ``t_end``.
        handle_signals:
            Stop on SIGTERM or SIGINT after the current step: write ``checkpoint.h5`` and
            ``diagnostics.csv`` (with an output folder), log ``stopped by signal ...`` with the
            command that continues the run, and raise :class:`~varsph.errors.RunInterrupted`.
            A second signal of the same kind acts as it would without this. Only in the main
            thread (elsewhere signals cannot be caught, and this does nothing).

        Every snapshot is a restart point: the rates are re-evaluated from the stored state before
        it is written (the run goes on from them), so :meth:`from_snapshot` continues the run bit
        for bit. A checkpoint leaves the run as it is (so the run does not depend on when they
        are written; to rounding for the symplectic leapfrog, whose next H solve then starts
        from another guess); a run restarted from one starts from the exact rates of the stored
        state, where the run went on from those its integrator carried, so the two agree to the
        accuracy of the time integration, not bit for bit. A step that fails
        (non-finite values, negative density or pressure, an unconverged solve) stops the run after
        writing the last good state to ``last_good.h5``.
        """
        t0 = self.state.time
        try:
            t_end = float(t_end)
        except (TypeError, ValueError):
            raise ConfigError(f"t_end must be a number, got {t_end!r}") from None
        if not (np.isfinite(t_end) and t_end > t0):
            raise ConfigError(f"t_end must be finite and greater than the current time {t0}, got {t_end!r}")
        if int(snapshots) < 0 or int(diagnostics_every) < 1:
            raise ConfigError("snapshots must be >= 0 and diagnostics_every >= 1")
        every = 0.0 if checkpoint_every is None else float(checkpoint_every)
        if not (np.isfinite(every) and every >= 0.0):
            raise ConfigError(f"checkpoint_every must be finite and >= 0 seconds, got {checkpoint_every!r}")
        mon = Monitor.from_settings(monitor)
        eps = 1e-12 * max(1.0, abs(t_end))
        resume, self._resume = self._resume, None
        if times is None and resume is not None and resume.get("t_end") == t_end:
            times = [t for t in resume["times"] if t > t0 + eps]
        if times is None:
            snap_times = [float(t) for t in np.linspace(t0, t_end, int(snapshots) + 1)[1:]]
        else:
            snap_times = sorted(float(t) for t in times if t0 + eps < float(t) <= t_end + eps)
        index = 0 if resume is None else int(resume["index"]) + 1
        # what a restart needs to continue the schedule: "index" is the last numbered snapshot
        self._run_info = {"t_end": t_end, "times": list(snap_times), "index": index - 1,
                          "start": t0 if resume is None else resume.get("start", t0)}
        out = None if output is None else Path(output)
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
        prog = Progress(t0, t_end, progress, log_every,
                        None if out is None else out / "run.log")
        checkpoint = None if out is None else out / CHECKPOINT_NAME
        with prog, _StopRequest(handle_signals) as stop:
            last_checkpoint = _wall_clock()
            prog.info(f"varsph {__version__}: N={self.state_size}, d={self.domain.dimension}, "
                      f"t={t0:.6g} -> {t_end:.6g}, " + ("restart" if resume else "start"))
            if resume is None:
                if out is not None:
                    self._write_snapshot(out / f"snapshot_{index:04d}.h5", index)
                    index += 1
                self.log.record(self.state.step, self.state.time, 0.0, self.diagnostics())
            steps = 0
            while self.state.time < t_end - eps:
                dt = self.timestep()
                target = snap_times[0] if snap_times else t_end
                if self.state.time + dt > target - eps:
                    dt = target - self.state.time
                try:
                    self.step(dt)
                except VarsphError as e:
                    raise self._stopped(e, out, prog) from e
                steps += 1
                if callback is not None:
                    callback(self)
                prog.update(self.state.time, self.state.step, dt)
                reached = bool(snap_times) and self.state.time >= snap_times[0] - eps
                check = mon is not None and self.state.step % mon.every == 0
                if self.state.step % int(diagnostics_every) == 0 or reached or check:
                    row_totals = self.diagnostics()
                    self.log.record(self.state.step, self.state.time, dt, row_totals)
                    if check:
                        try:
                            mon.check(self.log.reference, row_totals, bool(self.domain.periodic.any()),
                                      self.state.time, self.state.step,
                                      hint=_HELD_HINT if self.state.held() is not None else "")
                        except ConservationError as e:
                            if out is not None:
                                self.log.write(out / "diagnostics.csv")
                            prog.info(f"stopped: {e}")
                            raise
                if reached:
                    snap_times.pop(0)
                    if out is not None:
                        path = self._write_snapshot(out / f"snapshot_{index:04d}.h5", index)
                        self.log.write(out / "diagnostics.csv")
                        prog.info(f"t={self.state.time:.6g} step={self.state.step}: wrote {path.name}")
                    index += 1
                going_on = self.state.time < t_end - eps
                if stop.signum is not None and going_on:
                    raise self._interrupted(stop.signum, out, prog)
                if max_steps is not None and steps >= max_steps and going_on:
                    raise ConvergenceError(
                        f"run reached max_steps={max_steps} at t={self.state.time:.6g} < t_end={t_end}"
                    )
                if every > 0.0 and checkpoint is not None and going_on \
                        and _wall_clock() - last_checkpoint >= every:
                    self._write_snapshot(checkpoint, sync=False)
                    last_checkpoint = _wall_clock()
                    prog.info(f"t={self.state.time:.6g} step={self.state.step}: wrote "
                              f"{checkpoint.name} (restart point)")
            if out is not None:
                self.log.write(out / "diagnostics.csv")
                # (the last snapshot is the restart point now: a checkpoint before it is stale)
                if checkpoint is not None:
                    checkpoint.unlink(missing_ok=True)
            if stop.signum is not None:
                prog.info(f"{signal.Signals(stop.signum).name} arrived during the last step; "
                          f"the run is complete")
            prog.info(f"done: t={self.state.time:.6g}, {steps} steps")
        return self

    def _interrupted(self, signum: int, out: Path | None, prog: Any) -> RunInterrupted:
        """The error that stops a run on a signal, after writing ``checkpoint.h5`` and
        ``diagnostics.csv`` to ``out`` (when there is one) and logging where to restart."""
        name = signal.Signals(signum).name
        where = f"stopped by signal {name} at t={self.state.time:.6g} (step {self.state.step})"
        path = None
        if out is None:
            msg = f"{where}; no output folder: nothing written"
        else:
            path = self._write_snapshot(out / CHECKPOINT_NAME, sync=False)
            self.log.write(out / "diagnostics.csv")
            msg = f"{where}; restart with: varsph run --restart {path}"
        prog.info(msg)
        return RunInterrupted(msg, signum, None if path is None else str(path))

    def _sync(self) -> np.ndarray:
        """Re-evaluate the step rates from the state alone (a restart point).

        Returns the smoothing lengths the H solve started from: together with the other state
        arrays they determine the rates exactly, so a run restarted from them repeats this one.
        A second call with nothing changed in between (no step, :meth:`invalidate` or
        reordering: a checkpoint at the step of a snapshot) returns the same guess and keeps
        the rates, so that both files are the same restart point.
        """
        if self._synced_here():
            return self._synced[2]
        s = self.state
        guess = s.smoothing_length.copy()
        self.invalidate()
        self.rates()
        self._synced = (s.positions, s.step, guess)
        return guess

    def _synced_here(self) -> bool:
        """Whether :meth:`_sync` ran at this step with nothing changed since."""
        return self._synced is not None and self._synced[0] is self.state.positions \
            and self._synced[1] == self.state.step

    def _write_snapshot(self, path: Path, index: int | None = None, sync: bool = True) -> Path:
        """Write a restart point to ``path`` (``index``: its number in the schedule).

        ``sync``: re-evaluate the rates from the state first (:meth:`_sync`): the run goes on
        from those rates, so a run restarted from the file repeats it bit for bit (a numbered
        snapshot, ``last_good.h5``). Without, the run is left as it is, so it does not depend on
        when such files are written; a restart from one starts from the exact rates of the
        state where the run went on from those its integrator carried (the predictor of
        :class:`~varsph.integrators.Leapfrog` with dissipation: the continuations differ at
        the level of the time-integration error) (``checkpoint.h5``).
        """
        # (after a snapshot at this step, a checkpoint is the same restart point)
        guess = self._sync() if sync or self._synced_here() else self.state.smoothing_length.copy()
        if self._run_info is not None and index is not None:
            self._run_info["index"] = index
        info = dict(self._run_info or {})
        return write_snapshot(path, self, restart={"smoothing_length": guess, "run": info,
                                                   "log_reference": self.log.reference_json()})

    def _stopped(self, e: VarsphError, out: Path | None, prog: Any) -> VarsphError:
        """The error that stops a run: ``e`` with the time, step and the last good snapshot."""
        where = f"run stopped at t={self.state.time:.6g} (step {self.state.step})"
        if out is not None:
            try:
                path = self._write_snapshot(out / "last_good.h5")
                self.log.write(out / "diagnostics.csv")
                where += f"; last good state written to {path}"
            except VarsphError as e2:  # pragma: no cover - the state before the step was good
                where += f"; could not write the last good state: {e2}"
        msg = f"{e} [{where}]"
        prog.info(f"stopped: {msg}")
        try:
            return type(e)(msg)
        except TypeError:  # pragma: no cover
            return VarsphError(msg)

    @classmethod
    def from_snapshot(cls, path: str | Path) -> Simulation:
        """Rebuild a simulation from a snapshot written by :meth:`run`, ready to continue it.

        ``run(t_end, output)`` with the original ``t_end`` then continues the snapshot schedule
        and the diagnostics log, and gives particle data bit-identical to the uninterrupted run
        (same machine, same number of threads).
        """
        data = read_restart(path)
        cfg = data["config"]
        domain = geometry_from_dict(cfg["domain"])
        form = formulation_from_dict(cfg["formulation"], domain.dimension)
        g, rs = data["fields"], data["restart"]
        # (snapshots of varsph <= 0.2 kept the momenta as Velocities or S, the thermal variable
        # of the Newtonian regime as ThermalVariable)
        momenta = rs["Momenta"] if "Momenta" in rs else rs.get("S", g.get("Velocities"))
        thermal = rs["Thermal"] if "Thermal" in rs else g.get("ThermalVariable")
        state = State(positions=g["Coordinates"], momenta=np.ascontiguousarray(momenta),
                      amounts=g["Masses"],
                      thermal=None if thermal is None else np.ascontiguousarray(thermal),
                      smoothing_length=rs["SmoothingLength"], ids=g["ParticleIDs"],
                      time=data["time"], step=data["step"], alpha=rs.get("Alpha"),
                      entropy=None if "Entropy" not in rs else np.ascontiguousarray(rs["Entropy"]),
                      held_velocity=rs.get("HeldVelocity"),
                      boundary_momentum=rs.get("BoundaryMomentum"),
                      boundary_energy=float(rs["BoundaryEnergy"][0]) if "BoundaryEnergy" in rs
                      else 0.0,
                      work=float(rs["Work"][0]) if "Work" in rs else 0.0)
        integ = cfg["integrator"]
        kind = INTEGRATORS.get(integ.get("name", ""))
        sim = cls(domain, form, state,
                  integrator=None if kind is None else kind(**integ.get("settings", {})),
                  courant=integ["courant"], dt=integ["dt"], parameters=cfg.get("parameters"),
                  boundary=OpenBoundary.from_dict(cfg.get("boundary")))
        sim.run_config = cfg.get("run_config")
        sim.notes = dict(cfg.get("notes") or {})
        sim._resume = data["run"]
        rows = None
        csv_path = Path(path).parent / "diagnostics.csv"
        if csv_path.exists():
            rows = [r for r in DiagnosticsLog.read(csv_path) if r["step"] <= data["step"]]
        sim.log.restore(data["log_reference"], rows)
        return sim

    def config(self) -> dict[str, Any]:
        """The full resolved configuration (formulation, domain, integrator, problem parameters).

        ``run_config`` holds the configuration-file sections (:mod:`varsph.config`): the ones the
        run was started with, or, for a problem built from Python, its parameters resolved.
        """
        resolver = _run_config_resolver  # (set_run_config_resolver)
        if self.run_config is None and self.parameters.get("problem") is not None \
                and resolver is not None:
            try:
                params = {k: v for k, v in self.parameters.items() if k != "problem"}
                self.run_config = resolver(self.parameters["problem"], params)
            except VarsphError:
                pass
        return {
            "varsph_version": __version__,
            "formulation": self.formulation.to_dict(),
            "domain": self.domain.to_dict(),
            "integrator": {"name": self.integrator.name, "courant": self.courant, "dt": self.dt,
                           "settings": self.integrator.settings()},
            "parameters": self.parameters,
            "boundary": None if self.boundary is None else self.boundary.to_dict(),
            "run_config": self.run_config,
            "notes": self.notes,
        }


_HELD_HINT = ("; some particles are held (open boundaries: the totals include what they absorbed, "
              "State.boundary_momentum and boundary_energy, the energy to the time-integration "
              "error)")


def dissipation_settings(value: Dissipation | dict[str, Any] | bool | None) -> Dissipation | None:
    """``None``/``False``: off; ``True``: the defaults; a dict of fields, or an instance."""
    if value is True:
        return Dissipation()
    if value is False or value is None:
        return None
    if isinstance(value, dict):
        try:
            return Dissipation(**value)
        except TypeError as e:
            raise ConfigError(f"bad dissipation settings: {e}") from None
    return value


def estimate_smoothing_length(domain: Domain, positions: np.ndarray, eta: float) -> np.ndarray:
    """Starting guess ``H = eta (V / N)^(1/d)`` from the box (periodic axes) or particle extent."""
    n, d = positions.shape
    ext = np.empty(d)
    for k in range(d):
        if domain.periodic[k]:
            ext[k] = domain.length[k]
        else:
            span = float(np.ptp(positions[:, k])) if n > 1 else 1.0
            ext[k] = span if span > 0 else 1.0
    vol = float(np.prod(ext))
    H = eta * (vol / n) ** (1.0 / d)
    if domain.periodic.any():
        H = min(H, 0.45 * float(domain.length[domain.periodic].min()))
    return np.full(n, H)


def initial_entropy(domain: Domain, form: NewtonianFormulation, pos: np.ndarray, m: np.ndarray,
                    u: np.ndarray, H: np.ndarray, tol: float = 1e-12, max_iter: int = 100) -> np.ndarray:
    """Entropy function ``A`` that reproduces the given internal energy at the initial density.

    For the pressure-entropy weight ``x = m A^(1/gamma)`` depends on ``A`` itself, so ``A`` is
    found by fixed-point iteration; raises :class:`ConvergenceError` if that fails.
    """
    eos = form.eos
    one = np.ones_like(m)
    x, z = form.reference.weights(m, one, u, form.gamma) if form.reference.name != "entropy" else (m, one)
    sm = form.smooth(domain, pos, x, z, H)
    rho = m * sm.y / x
    A = eos.entropy_from_internal_energy(rho, u)
    if form.reference.name != "entropy":
        return A
    # Pressure-entropy: x = m A^(1/gamma) with A = (gamma-1) u / rho^(gamma-1) and rho = m y(x) / x,
    # i.e. the fixed point x = (gamma-1) m u y(x)^(1-gamma). H does not depend on x (z = 1).
    # Iterate in log x with relaxation 1/gamma, which removes the slowest (uniform) error mode.
    g = eos.gamma
    x = m * A ** (1.0 / g)
    for _ in range(max_iter):
        y = resum(sm, x, z, form.kernel.id, domain.dimension).y
        x_map = (g - 1.0) * m * u * y ** (1.0 - g)
        x_new = x * (x_map / x) ** (1.0 / g)
        done = np.max(np.abs(x_new / x - 1.0)) < tol
        x = x_new
        if done:
            return (x / m) ** g
    raise ConvergenceError(
        f"initial entropy for the pressure-entropy weight did not converge in {max_iter} iterations"
    )
