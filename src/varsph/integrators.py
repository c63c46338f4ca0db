"""Time integration (SPEC §8): kick-drift-kick leapfrog and the CFL time step (Newtonian), the
generalised leapfrog for special-relativistic ideal flow (:class:`SRLeapfrog`) and Heun's RK2
for dissipative SR runs in the energy form (:class:`SRHeun`); :func:`sr_integrator` picks one."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from .engine.evaluation import evaluate
from .engine.geometry import Domain
from .errors import ConfigError, ConvergenceError, StateError
from .state import State, held_drift, hold

if TYPE_CHECKING:  # pragma: no cover
    from .formulations.relativistic import RelativisticFormulation, SRRates


MATCHES_ALL = frozenset({"positions", "momenta", "thermal"})
"""What :meth:`Integrator.matches` says of rates evaluated at the state as it is."""


class Integrator(Protocol):
    """What the simulation uses of an integrator (:class:`Leapfrog`, :class:`SRLeapfrog`,
    :class:`SRHeun`): objects with ``init`` and ``step`` that take the formulation, the
    geometry, the state and the time, and carry between steps what the next one reuses."""

    name: str

    def settings(self) -> dict[str, Any]:
        """The constructor's arguments (what a snapshot records, so that a restart builds
        the same integrator)."""

    def init(self, form: Any, domain: Domain, state: State, t: float | None = None) -> None:
        """Forget what is carried: the next step starts from the state alone (a restart
        point; also after the state's arrays were changed by hand)."""

    def step(self, form: Any, domain: Domain, state: State, dt: float,
             t: float | None = None) -> Any:
        """Advance ``state`` in place by ``dt`` from time ``t`` (default ``state.time``)."""

    def step_rates(self, form: Any, domain: Domain, state: State) -> Any:
        """The rates the next step and its time step start from (evaluated if none are
        carried)."""

    def rates(self, form: Any, domain: Domain, state: State) -> Any:
        """The rates of the state as it is (evaluated if those carried are not)."""

    def matches(self) -> frozenset[str]:
        """The fields of the state (``"positions"``, ``"momenta"``, ``"thermal"``) that the
        rates of :meth:`step_rates` were evaluated at (the smoothing always matches the
        positions); empty when none are carried."""

    def carried_arrays(self) -> list[np.ndarray | None] | None:
        """The per-particle arrays carried (permuted with the state's when the particles are
        put in another order), or ``None``: then :meth:`init` forgets them instead."""


def check_thermal(form: Any, state: State, values: np.ndarray, what: str = "") -> None:
    """Raise :class:`StateError` naming the first particle with a non-positive thermal value."""
    bad = ~np.isfinite(values) | (values <= 0.0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise StateError(f"particle {i}: {what}{form.thermal_name} became {values[i]!r} "
                         f"at t={state.time:.6g}; the time step may be too large")


def absorb(form: Any, state: State, rates: Any, held: np.ndarray | None, h: float,
           dmomenta: np.ndarray, dthermal: np.ndarray | None = None) -> None:
    """Add to :attr:`State.boundary_momentum` and :attr:`State.boundary_energy` what the held
    particles absorb from a kick of ``h`` times the rates ``dmomenta`` (``(N, d)``) and
    ``dthermal`` (``(N,)``) that they are not advanced by (the rates of ``rates``; the energy
    by :meth:`~varsph.engine.evaluation.Formulation.energy_gradient`). The pair terms are
    antisymmetric, so what the fluid gains from them is what the held particles would have:
    total momentum plus the absorbed one is conserved to rounding."""
    if held is None:
        return
    amt = state.amounts[held]
    J = h * np.sum(amt[:, None] * dmomenta[held], axis=0)
    state.boundary_momentum = J if state.boundary_momentum is None else state.boundary_momentum + J
    dp_e, dth_e = form.energy_gradient(state, rates)
    e = 0.0
    if dp_e is not None:
        e += float(np.sum(amt * np.einsum("ij,ij->i", dp_e[held], dmomenta[held])))
    if dth_e is not None and dthermal is not None:
        e += float(np.sum(amt * dth_e[held] * dthermal[held]))
    state.boundary_energy = state.boundary_energy + h * e


class Leapfrog:
    """Kick-drift-kick leapfrog (SPEC §8) for the Newtonian formulation.

    Ideal flow in the entropy form (thermal variable ``A`` constant, no dissipation): the
    symplectic, time-reversible KDK for the separable Hamiltonian ``T(p) + U(r)``.

    Otherwise (thermal variable ``u``, or dissipation on): half-kick ``v``, the thermal variable
    and ``alpha``; drift; evaluate the rates at the predicted ``v* = v^n + dt a^n`` (and likewise
    for the thermal variable and ``alpha``); close with the second half-kick. The rates of the
    predicted state start the next step, so each step costs one evaluation.

    A step replaces the state's arrays and never writes into them (so
    :meth:`~varsph.state.State.shallow_copy` is a rollback point), and it drops its reference to
    the rates it started from once they are used (peak memory).
    """

    name = "leapfrog"

    def settings(self) -> dict[str, Any]:
        return {}

    def __init__(self) -> None:
        self._step: Any = None
        self._kind = "exact"

    def init(self, form: Any, domain: Domain, state: State, t: float | None = None) -> None:
        self._step = None
        self._kind = "exact"

    def _set(self, state: State, rates: Any, kind: str = "exact") -> None:
        """Carry the rates the next step starts from. ``kind`` says what they are exact for:
        ``"exact"`` (the state), ``"stale_momenta"`` (positions and thermal state current,
        velocities changed since) or ``"predicted"`` (evaluated at the predicted velocities and
        thermal state of the last step)."""
        self._step = rates
        self._kind = kind
        if rates is not None:
            state.smoothing_length = rates.smoothing_length

    def step_rates(self, form: Any, domain: Domain, state: State) -> Any:
        if self._step is None:
            self._set(state, evaluate(form, domain, state, state.time), "exact")
        return self._step

    def rates(self, form: Any, domain: Domain, state: State) -> Any:
        step = self.step_rates(form, domain, state)
        if self._kind == "exact":
            return step
        if self._kind == "stale_momenta":
            # Positions, H and densities still hold: redo the velocity-dependent pair pass only.
            exact = evaluate(form, domain, state, state.time, smoothing=step.smoothing)
            self._set(state, exact, "exact")
            return exact
        # after a predictor step: a full evaluation, the carried rates kept for the next step
        return evaluate(form, domain, state, state.time)

    def matches(self) -> frozenset[str]:
        if self._step is None:
            return frozenset()
        return {"exact": MATCHES_ALL, "stale_momenta": frozenset({"positions", "thermal"}),
                "predicted": frozenset({"positions"})}[self._kind]

    def carried_arrays(self) -> list[np.ndarray | None] | None:
        return [] if self._step is None else self._step.particle_arrays()

    def step(self, form: Any, domain: Domain, state: State, dt: float,
             t: float | None = None) -> Any:
        """Advance ``state`` by ``dt`` in place; return the rates the next step starts from."""
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ConfigError(f"time step must be positive and finite, got {dt!r}")
        if self._step is not None:
            # the step builds its own lists: free the last ones first (peak memory)
            self._step.smoothing.release_lists(domain)
        try:
            if form.dissipation is None and form.thermal == "entropy":
                self._symplectic(form, domain, state, dt)
            else:
                self._predictor(form, domain, state, dt)
        except Exception:
            self.init(form, domain, state)  # (the rates it started from were dropped)
            raise
        return self._step

    @staticmethod
    def _drift(form: Any, domain: Domain, state: State, dt: float, velocities: np.ndarray,
               div_v: np.ndarray) -> None:
        positions = state.positions + dt * velocities
        domain.wrap(positions)
        state.positions = positions
        state.time += dt
        state.step += 1
        if not form.fixed_h:
            # Starting guess of the next H solve: H ~ rho^(-1/d), so d ln H / dt = div v / d.
            # (Only the guess: the solve converges to the same root, in fewer Newton steps.)
            state.smoothing_length = (state.smoothing_length
                                      * np.exp(dt * div_v / domain.dimension))

    def _symplectic(self, form: Any, domain: Domain, state: State, dt: float) -> None:
        held = state.held()
        r0 = self.step_rates(form, domain, state)
        absorb(form, state, r0, held, 0.5 * dt, r0.acceleration)
        state.momenta = state.momenta + 0.5 * dt * hold(r0.acceleration, held)
        self._drift(form, domain, state, dt, held_drift(state.momenta, state, held), r0.div_v)
        del r0
        self._set(state, None)
        r1 = evaluate(form, domain, state, state.time)
        absorb(form, state, r1, held, 0.5 * dt, r1.acceleration)
        state.momenta = state.momenta + 0.5 * dt * hold(r1.acceleration, held)
        # The accelerations depend on positions only and stay valid for the next step.
        self._set(state, r1, "stale_momenta")

    def _predictor(self, form: Any, domain: Domain, state: State, dt: float) -> None:
        diss = form.dissipation
        held = state.held()  # (no rate acts on a held particle: State.held_velocity)
        r0 = self.step_rates(form, domain, state)
        absorb(form, state, r0, held, 0.5 * dt, r0.acceleration, r0.dthermal_dt)
        acc0, dth0 = hold(r0.acceleration, held), hold(r0.dthermal_dt, held)
        v_half = state.momenta + 0.5 * dt * acc0
        v_pred = state.momenta + dt * acc0
        th_half = state.thermal + 0.5 * dt * dth0
        th_pred = state.thermal + dt * dth0
        a_half = a_pred = None
        if diss is not None:
            da0 = hold(r0.dalpha_dt, held)
            a_half = state.alpha + 0.5 * dt * da0
            a_pred = diss.clip(state.alpha + dt * da0)
        check_thermal(form, state, th_pred, "predicted ")
        self._drift(form, domain, state, dt, held_drift(v_half, state, held), r0.div_v)
        del r0  # (used up: free its arrays before the evaluation)
        self._set(state, None)
        predicted = replace(state, momenta=v_pred, thermal=th_pred,
                            alpha=state.alpha if a_pred is None else a_pred)
        r1 = evaluate(form, domain, predicted, state.time)
        del predicted
        absorb(form, state, r1, held, 0.5 * dt, r1.acceleration, r1.dthermal_dt)
        state.momenta = v_half + 0.5 * dt * hold(r1.acceleration, held)
        state.thermal = th_half + 0.5 * dt * hold(r1.dthermal_dt, held)
        if diss is not None:
            state.alpha = diss.clip(a_half + 0.5 * dt * hold(r1.dalpha_dt, held))
        check_thermal(form, state, state.thermal)
        self._set(state, r1, "predicted")


class _SRCarry:
    """What both SR integrators carry between steps: the rates the last step ended with (for
    the next time step) and the exact rates of the state, evaluated when asked for."""

    _exact_after_step = False
    """Whether the rates a step ends with are those of the new state (Heun) or of an
    intermediate stage (the leapfrog's ``(r^{n+1}, S')``)."""

    def init(self, form: Any, domain: Domain, state: State, t: float | None = None) -> None:
        self._cache = None
        self._step_rates = None
        self._rates = None

    def reset(self) -> None:
        """Forget the rates carried from the last step: the next step starts from the state
        alone, as a run restarted from it does (:meth:`init`)."""
        self._cache = None
        self._step_rates = None
        self._rates = None

    def rates(self, form: Any, domain: Domain, state: State) -> SRRates:
        if self._rates is None:
            self._rates = evaluate(form, domain, state, state.time)
        return self._rates

    def step_rates(self, form: Any, domain: Domain, state: State) -> SRRates:
        if self._step_rates is None:
            self._step_rates = self.rates(form, domain, state)
        return self._step_rates

    def matches(self) -> frozenset[str]:
        if self._step_rates is None:
            return frozenset()
        if self._step_rates is self._rates:
            return MATCHES_ALL
        return frozenset({"positions", "thermal"})

    def carried_arrays(self) -> list[np.ndarray | None]:
        out: list[np.ndarray | None] = []
        for r in (self._step_rates, self._rates):
            if r is not None:
                out += r.particle_arrays()
        c = self._cache
        if isinstance(c, dict):  # (the leapfrog's start of the next step)
            out += [c["r"], c["nu"], c["K"], c["dS_dt"], c["U"]]
        elif c is not None:  # (Heun's: the state it was evaluated at, and its rates)
            out += list(c[0][1:]) + c[1].particle_arrays()  # (c[0][0] is the time)
        return out

    def _stepped(self, rates: SRRates) -> SRRates:
        self._step_rates = rates
        self._rates = rates if self._exact_after_step else None
        return rates


class SRLeapfrog(_SRCarry):
    """Generalised leapfrog (Stoermer-Verlet for non-separable ``H``) for SR ideal flow (SPEC §8).

    ``H(r, p) = sum nu e`` is not separable: ``v`` depends on ``r`` through ``N`` and the force on
    ``S`` through ``n = N / gamma``. One step of length ``dt``:

    ``S' = S^n + dt/2 Sdot(r^n, S')`` (fixed point),
    ``r^{n+1} = r^n + dt/2 [v(r^n, S') + v(r^{n+1}, S')]`` (fixed point),
    ``S^{n+1} = S' + dt/2 Sdot(r^{n+1}, S')``.

    Symplectic, symmetric (time-reversible: flipping ``S`` retraces the path) and second order.
    Every iterate conserves ``sum nu S`` (pair forces are antisymmetric) and ``sum nu r x S``
    (central forces; the drift moves each particle along its own ``S``). For the ``energy``
    weight, ``x = nu e`` is frozen at the start of each step (then the step is that of the
    frozen-weight Hamiltonian, and the scheme is not exactly symplectic over many steps).

    Parameters
    ----------
    tol:
        Each fixed point stops when the estimated error of its last iterate (from the last two
        changes, :meth:`_fixed_point`) or its last change is below ``tol`` times the largest
        ``|S|`` (kick) or the largest of ``|r|`` and ``H`` (drift).
    max_iter:
        Iteration limit per fixed point; a fixed point that has not reached ``1e-10`` by then
        raises :class:`~varsph.errors.ConvergenceError` (``dt`` too large).
    warm:
        Start each iterate's primitive recovery from the last iterate's ``U`` and run each
        drift iterate's H solve on the last one's neighbour lists (where they hold every
        root; see :func:`~varsph.engine.smoothing.solve_smoothing_length`). The same step to rounding;
        ``False`` evaluates every iterate from scratch (for comparisons).
    """

    name = "sr_leapfrog"

    def __init__(self, tol: float = 1e-14, max_iter: int = 60, warm: bool = True) -> None:
        if not 0.0 < tol < 1e-6:
            raise ConfigError(f"tol must be in (0, 1e-6), got {tol!r}")
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.warm = bool(warm)
        self.iterations: tuple[int, int] = (0, 0)
        """Iterations of the last step's kick and drift fixed points."""
        self._cache: dict | None = None  # the end of the last step (see step)
        self._step_rates: SRRates | None = None
        self._rates: SRRates | None = None

    def settings(self) -> dict[str, Any]:
        return {"tol": self.tol, "max_iter": self.max_iter, "warm": self.warm}

    def _fixed_point(self, update, start, scale0, what):
        """Iterate ``X <- update(X)`` from ``start`` until the error of the last iterate is
        below ``tol * scale`` with ``scale = max(scale0, max |X|)``.

        The iteration contracts linearly (factor ``rho ~ dt`` times the rates' sensitivity, about
        ``4e-3`` at the CFL step): with ``rho`` estimated from the last two changes, the error of
        ``X_{k+1} = update(X_k)`` is at most ``rho / (1 - rho) |X_{k+1} - X_k|``, so the iteration
        stops once that is below the tolerance (one update earlier than waiting for a change
        below it), or once the change itself is.
        """
        X = start
        prev = np.inf
        scale = scale0
        for it in range(1, self.max_iter + 1):
            Xn = update(X)
            change = float(np.max(np.abs(Xn - X))) if X.size else 0.0
            X = Xn
            scale = max(scale0, float(np.max(np.abs(X))) if X.size else 0.0, 1e-300)
            if change <= self.tol * scale:
                return X, it
            rho = change / prev  # (0 on the first update: no estimate yet)
            if 0.0 < rho < 0.5 and change * rho / (1.0 - rho) <= self.tol * scale:
                return X, it
            if change >= prev and change <= 1e-10 * scale:  # stagnated at rounding level
                return X, it
            prev = change
        raise ConvergenceError(f"SR leapfrog {what} fixed point did not converge in {self.max_iter} "
                               f"iterations (last relative change {prev / scale:.3g}); reduce dt")

    def step(self, form: RelativisticFormulation, domain: Domain, state: State,
             dt: float, t: float | None = None) -> SRRates:
        """Advance ``state`` (a :class:`~varsph.state.State`) by ``dt`` in place, from time
        ``t`` (default ``state.time``) to ``t + dt``.

        ``form`` is a :class:`~varsph.formulations.relativistic.RelativisticFormulation` (or
        one of a time-dependent Lagrangian, as in Milne coordinates). The step is the
        generalised leapfrog in the extended phase space (SPEC_MILNE §6): the opening kick and
        the drift's first velocity at ``t``, the drift's second velocity and the closing kick
        at ``t + dt``, and the work integral ``W`` (``state.work``) advanced by ``-dt/2`` times
        the sum of the explicit ``dH/dt`` (:meth:`~varsph.formulations.relativistic.
        RelativisticFormulation.hamiltonian_rate`) at ``(r^n, S', t)`` and ``(r^{n+1}, S',
        t + dt)``, so that ``H + W`` is the conserved quantity (``W`` stays 0 in SR). Returns
        the rates at ``(r^{n+1}, S', t + dt)`` (their ``dS_dt`` made the closing half-kick).
        """
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ConfigError(f"time step must be positive and finite, got {dt!r}")
        if form.thermal != "entropy":
            raise ConfigError("SRLeapfrog integrates ideal flow in the entropy form; with "
                              "dissipation use SRHeun (see sr_integrator)")
        r0, S0, nu, K = state.positions, state.momenta, state.amounts, state.thermal
        held = state.held()  # (no rate acts on a held particle: State.held_velocity)
        t0 = state.time if t is None else float(t)
        t1 = t0 + dt
        c = self._cache
        reuse = (c is not None and c["t"] == t0 and form.reference.name != "energy"
                 and c["r"].shape == r0.shape and np.array_equal(c["r"], r0) and np.array_equal(c["nu"], nu)
                 and (K is None or np.array_equal(c["K"], K)))
        if reuse:
            sm0, Sdot, U = c["smoothing"], c["dS_dt"], c["U"]
            x = form.prepare(domain, r0, S0, nu, K, sm0.H, smoothing=sm0, t=t0)[0]
        else:
            x, _, sm0 = form.prepare(domain, r0, S0, nu, K, state.smoothing_length, t=t0)
            start = form.evaluate(domain, r0, S0, nu, K, sm0.H, x=x, smoothing=sm0, t=t0)
            Sdot, U = start.dS_dt, start.primitives.U
        last = [U if self.warm else None]  # (each recovery starts from the last iterate's U)
        h = 0.5 * dt
        # kick: S' = S^n + dt/2 Sdot(r^n, S')
        S_scale = float(np.max(np.abs(S0)))

        kicked = [None]  # (the rates of the last kick iterate: they made S')

        def kick(S1):
            r = form.evaluate(domain, r0, S1, nu, K, sm0.H, x=x, smoothing=sm0, guess=last[0],
                              t=t0)
            last[0] = r.primitives.U if self.warm else None
            kicked[0] = r
            return S0 + h * hold(r.dS_dt, held)

        S1, it_k = self._fixed_point(kick, S0 + h * hold(Sdot, held), S_scale, "kick")
        absorb(form, state, kicked[0], held, h, kicked[0].dS_dt)
        kicked[0] = None
        # drift: r^{n+1} = r^n + dt/2 [v(r^n, S') + v(r^{n+1}, S')]
        v0, _, prim = form.velocity(domain, r0, S1, nu, K, sm0.H, x=x, smoothing=sm0,
                                    guess=last[0], t=t0)
        v0 = held_drift(v0, state, held)
        power0 = form.hamiltonian_rate(nu, prim, t0)
        last[0] = prim.U if self.warm else None
        H1 = [sm0.H]
        near = [None]  # (the last drift iterate's smoothing: its lists serve the next H solve)
        r_scale = max(float(np.max(np.abs(r0))), float(np.max(sm0.H)))

        def drift(r1):
            rw = r1.copy()
            domain.wrap(rw)
            v1, sm1, prim = form.velocity(domain, rw, S1, nu, K, H1[0], x=x, guess=last[0],
                                          near=near[0], t=t1)
            H1[0] = sm1.H
            if self.warm:
                last[0], near[0] = prim.U, sm1
            return r0 + h * (v0 + held_drift(v1, state, held))

        r1, it_d = self._fixed_point(drift, r0 + dt * v0, r_scale, "drift")
        domain.wrap(r1)
        # closing kick: S^{n+1} = S' + dt/2 Sdot(r^{n+1}, S')
        rates = form.evaluate(domain, r1, S1, nu, K, H1[0], x=x, guess=last[0], near=near[0],
                              t=t1)
        if power0 != 0.0 or rates.power != 0.0:  # (SPEC_MILNE §6: W^{n+1} = W^n - h [...])
            state.work = state.work - h * (power0 + rates.power)
        state.positions = r1
        absorb(form, state, rates, held, h, rates.dS_dt)
        state.momenta = S1 + h * hold(rates.dS_dt, held)
        state.smoothing_length = rates.smoothing_length
        state.time += dt
        state.step += 1
        self.iterations = (it_k, it_d)
        self._cache = {"t": t1, "r": r1.copy(), "nu": nu.copy(), "K": None if K is None else np.array(K),
                       "smoothing": rates.smoothing, "dS_dt": rates.dS_dt,
                       "U": rates.primitives.U}
        return self._stepped(rates)


class SRHeun(_SRCarry):
    """Heun's method (RK2) for SR runs, state ``(r, S, thermal, alpha)`` (SPEC §8): the
    integrator of the energy form (dissipation on), and an explicit alternative to the
    generalised leapfrog for ideal flow in the entropy form (``K`` constant).

    With ``f = (v, dS/dt, de/dt, dalpha/dt)`` evaluated by the formulation (dissipation
    included), one step of length ``dt`` is

    ``y* = y^n + dt f(y^n)``,  ``y^{n+1} = y^n + dt/2 [f(y^n) + f(y*)]``,

    where the positions drift with the recovered velocities of each stage and are wrapped into
    periodic boxes, and ``alpha`` is clipped to ``[alpha_min, alpha_max]`` after each stage
    (:meth:`~varsph.physics.dissipation.Dissipation.clip`). ``sum nu dS/dt = sum nu de/dt = 0``
    to rounding at every stage (antisymmetric pair terms), so ``sum nu S`` (and in the energy
    form ``sum nu e``) are conserved to rounding (SPEC §8). Second order, neither symplectic
    nor reversible: in ideal flow the energy ``sum nu e`` drifts by ``O(dt**2)`` over a run,
    where the generalised leapfrog keeps it bounded; a step costs two evaluations instead of
    the leapfrog's fixed-point iterations.

    With the dual-energy scheme (``state.entropy`` set, :attr:`~varsph.formulations.relativistic.
    RelativisticFormulation.dual_energy` > 0) the entropy constants ``K`` are a further stage
    variable with the rate ``dK/dt >= 0`` of the viscous heating (SPEC §7); being averaged with
    non-negative weights, ``K`` never decreases. ``S`` and ``e_tilde`` are advanced as without it.

    The rates at ``y^{n+1}`` are evaluated at the end of the step, returned (for the time step)
    and reused as ``f(y^n)`` of the next step while the state is unchanged: two evaluations per
    step.
    """

    name = "sr_heun"
    _exact_after_step = True

    def settings(self) -> dict[str, Any]:
        return {}

    def __init__(self) -> None:
        self._cache = None  # (state arrays, rates) at the end of the last step
        self._step_rates: SRRates | None = None
        self._rates: SRRates | None = None

    @staticmethod
    def _key(state: State) -> tuple:
        return (np.array(state.time),) + tuple(
            None if a is None else np.array(a, copy=True)
            for a in (state.positions, state.momenta, state.amounts, state.thermal, state.alpha,
                      state.entropy))

    def _cached(self, state: State):
        c = self._cache
        if c is None:
            return None
        key = self._key(state)
        for a, b in zip(c[0], key, strict=True):
            if (a is None) != (b is None) or (a is not None and (a.shape != b.shape
                                                                  or not np.array_equal(a, b))):
                return None
        return c[1]

    def step(self, form: RelativisticFormulation, domain: Domain, state: State,
             dt: float, t: float | None = None) -> SRRates:
        """Advance ``state`` (:class:`~varsph.state.State`, energy form: ``thermal`` is
        ``e_tilde`` or ``e``, ``alpha`` set, ``entropy`` set with the dual-energy scheme) by ``dt``
        in place; return the rates at the new state."""
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ConfigError(f"time step must be positive and finite, got {dt!r}")
        diss = form.dissipation
        if diss is not None and state.alpha is None:
            raise ConfigError("SRHeun with dissipation needs state.alpha (the viscosity "
                              "parameters)")
        evolve = form.thermal == "energy"  # (the entropy form's K, or None, stays)
        r0, S0, th0, a0, nu = state.positions, state.momenta, state.thermal, state.alpha, state.amounts
        K0 = state.entropy
        held = state.held()  # (no rate acts on a held particle: State.held_velocity)
        t0 = state.time if t is None else float(t)
        t1 = t0 + dt
        k1 = self._cached(state) if t0 == state.time else None
        if k1 is None:
            k1 = form.evaluate(domain, r0, S0, nu, th0, state.smoothing_length, alpha=a0,
                               entropy=K0, t=t0)
        f1 = _held_rates(k1, state, held)
        # predictor: y* = y^n + dt f(y^n)
        r1 = r0 + dt * f1["v"]
        domain.wrap(r1)
        S1 = S0 + dt * f1["dS_dt"]
        th1 = th0 + dt * f1["dthermal_dt"] if evolve else th0
        a1 = None if diss is None else diss.clip(a0 + dt * f1["dalpha_dt"])
        K1 = None if K0 is None else K0 + dt * f1["dentropy_dt"]
        k2 = form.evaluate(domain, r1, S1, nu, th1, k1.smoothing_length, alpha=a1, entropy=K1,
                           t=t1)
        f2 = _held_rates(k2, state, held)
        for k in (k1, k2):
            absorb(form, state, k, held, 0.5 * dt, k.dS_dt, k.dthermal_dt if evolve else None)
        # corrector: y^{n+1} = y^n + dt/2 [f(y^n) + f(y*)]
        h = 0.5 * dt
        r2 = r0 + h * (f1["v"] + f2["v"])
        domain.wrap(r2)
        state.positions = r2
        state.momenta = S0 + h * (f1["dS_dt"] + f2["dS_dt"])
        if evolve:
            state.thermal = th0 + h * (f1["dthermal_dt"] + f2["dthermal_dt"])
        if diss is not None:
            state.alpha = diss.clip(a0 + h * (f1["dalpha_dt"] + f2["dalpha_dt"]))
        if K0 is not None:
            state.entropy = K0 + h * (f1["dentropy_dt"] + f2["dentropy_dt"])
        if k1.power != 0.0 or k2.power != 0.0:  # (the work integral, as the stages' dH/dt)
            state.work = state.work - h * (k1.power + k2.power)
        state.time += dt
        state.step += 1
        rates = form.evaluate(domain, state.positions, state.momenta, nu, state.thermal,
                              k2.smoothing_length, alpha=state.alpha, entropy=state.entropy,
                              t=state.time)
        state.smoothing_length = rates.smoothing_length
        self._cache = (self._key(state), rates)
        return self._stepped(rates)


def _held_rates(rates: SRRates, state: State, held: np.ndarray | None) -> dict[str, Any]:
    """The stage rates :class:`SRHeun` advances the state by: those of ``rates``, with the held
    particles' zero and their drift at their held velocity (:attr:`State.held_velocity`)."""
    return {"v": held_drift(rates.v, state, held), "dS_dt": hold(rates.dS_dt, held),
            "dthermal_dt": hold(rates.dthermal_dt, held), "dalpha_dt": hold(rates.dalpha_dt, held),
            "dentropy_dt": hold(rates.dentropy_dt, held)}


INTEGRATORS: dict[str, type] = {"leapfrog": Leapfrog, "sr_leapfrog": SRLeapfrog, "sr_heun": SRHeun}
"""The integrators by their ``name`` (what a snapshot's configuration records)."""


def sr_integrator(form: RelativisticFormulation) -> SRLeapfrog | SRHeun:
    """The SR integrator for ``form`` (SPEC §8): :class:`SRLeapfrog` for ideal flow
    (``form.thermal == "entropy"``), :class:`SRHeun` for the energy form (dissipation on)."""
    return SRLeapfrog() if form.thermal == "entropy" else SRHeun()
