"""Time integration (SPEC §8): kick-drift-kick leapfrog and the CFL time step (Newtonian), the
generalised leapfrog for special-relativistic ideal flow (:class:`SRLeapfrog`) and Heun's RK2
for dissipative SR runs in the energy form (:class:`SRHeun`); :func:`sr_integrator` picks one."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from .domain import Domain
from .errors import ConfigError, ConvergenceError

if TYPE_CHECKING:  # pragma: no cover
    from .newtonian import NewtonianFormulation, Rates
    from .relativistic import RelativisticFormulation, SRRates, SRState
    from .state import State


class Stepped(Protocol):
    """What :class:`Leapfrog` and :func:`cfl_timestep` use of the simulation they advance
    (:class:`varsph.simulation.Simulation` is one). Spelled out here so that this module needs
    nothing from the simulation module, which sits above it."""

    domain: Domain
    formulation: NewtonianFormulation
    state: State

    def _rates_for_step(self) -> Rates:
        """The rates the step starts from (evaluated if not at hand)."""

    def _evaluate(self, velocities: np.ndarray | None = None, thermal: np.ndarray | None = None,
                  alpha: np.ndarray | None = None, smoothing=None) -> Rates:
        """The rates at the current positions, other fields optionally overridden."""

    def _set_step_rates(self, rates: Rates | None, kind: str = "exact") -> None:
        """Store the rates the next step starts from and what they are exact for."""

    def _check_thermal(self, values: np.ndarray | None = None, what: str = "") -> None:
        """Raise :class:`~varsph.errors.StateError` on a non-positive thermal value."""


def cfl_timestep(sim: Stepped, courant: float) -> float:
    """``dt = C min_a H_a / v_dt_a``, also ``dt <= 0.25 min_a sqrt(H_a / |a_a|)`` (SPEC §8)."""
    rates = sim._rates_for_step()
    vdt = sim.formulation.signal_speed(sim.domain, sim.state.positions, sim.state.velocities, rates)
    H = rates.smoothing_length
    dt = courant * float(np.min(H / vdt))
    a = rates.acceleration
    amag = np.sqrt(np.einsum("ij,ij->i", a, a))
    with np.errstate(divide="ignore"):
        dt_acc = 0.25 * float(np.min(np.sqrt(H / amag)))
    return min(dt, dt_acc)


class Leapfrog:
    """Kick-drift-kick leapfrog (SPEC §8).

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

    def step(self, sim: Stepped, dt: float) -> None:
        """Advance ``sim`` by ``dt`` in place."""
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ConfigError(f"time step must be positive and finite, got {dt!r}")
        form = sim.formulation
        if form.dissipation is None and form.thermal == "entropy":
            self._symplectic(sim, dt)
        else:
            self._predictor(sim, dt)

    @staticmethod
    def _drift(sim: Stepped, dt: float, velocities: np.ndarray, div_v: np.ndarray) -> None:
        s = sim.state
        positions = s.positions + dt * velocities
        sim.domain.wrap(positions)
        s.positions = positions
        s.time += dt
        s.step += 1
        if not sim.formulation.fixed_h:
            # Starting guess of the next H solve: H ~ rho^(-1/d), so d ln H / dt = div v / d.
            # (Only the guess: the solve converges to the same root, in fewer Newton steps.)
            s.smoothing_length = s.smoothing_length * np.exp(dt * div_v / sim.domain.dimension)

    def _symplectic(self, sim: Stepped, dt: float) -> None:
        s = sim.state
        r0 = sim._rates_for_step()
        s.velocities = s.velocities + 0.5 * dt * r0.acceleration
        self._drift(sim, dt, s.velocities, r0.div_v)
        del r0
        sim._set_step_rates(None)
        r1 = sim._evaluate()
        s.velocities = s.velocities + 0.5 * dt * r1.acceleration
        # The accelerations depend on positions only and stay valid for the next step.
        sim._set_step_rates(r1, "stale_velocities")

    def _predictor(self, sim: Stepped, dt: float) -> None:
        s = sim.state
        diss = sim.formulation.dissipation
        r0 = sim._rates_for_step()
        v_half = s.velocities + 0.5 * dt * r0.acceleration
        v_pred = s.velocities + dt * r0.acceleration
        th_half = s.thermal + 0.5 * dt * r0.dthermal_dt
        th_pred = s.thermal + dt * r0.dthermal_dt
        a_half = a_pred = None
        if diss is not None:
            a_half = s.alpha + 0.5 * dt * r0.dalpha_dt
            a_pred = diss.clip(s.alpha + dt * r0.dalpha_dt)
        sim._check_thermal(th_pred, "predicted ")
        self._drift(sim, dt, v_half, r0.div_v)
        del r0  # (used up: free its arrays before the evaluation)
        sim._set_step_rates(None)
        r1 = sim._evaluate(velocities=v_pred, thermal=th_pred, alpha=a_pred)
        s.velocities = v_half + 0.5 * dt * r1.acceleration
        s.thermal = th_half + 0.5 * dt * r1.dthermal_dt
        if diss is not None:
            s.alpha = diss.clip(a_half + 0.5 * dt * r1.dalpha_dt)
        sim._check_thermal(s.thermal)
        sim._set_step_rates(r1, "predicted")


class SRLeapfrog:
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
        root; see :func:`~varsph.smoothing.solve_smoothing_length`). The same step to rounding;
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

    def step(self, form: RelativisticFormulation, domain: Domain, state: SRState,
             dt: float) -> SRRates:
        """Advance ``state`` (a :class:`~varsph.relativistic.SRState`) by ``dt`` in place.

        ``form`` is a :class:`~varsph.relativistic.RelativisticFormulation`. Returns the rates
        at ``(r^{n+1}, S')`` (their ``dS_dt`` made the closing half-kick).
        """
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ConfigError(f"time step must be positive and finite, got {dt!r}")
        if form.thermal != "entropy":
            raise ConfigError("SRLeapfrog integrates ideal flow in the entropy form; with "
                              "dissipation use SRHeun (see sr_integrator)")
        r0, S0, nu, K = state.positions, state.S, state.nu, state.thermal
        c = self._cache
        reuse = (c is not None and form.reference.name != "energy" and c["r"].shape == r0.shape
                 and np.array_equal(c["r"], r0) and np.array_equal(c["nu"], nu)
                 and (K is None or np.array_equal(c["K"], K)))
        if reuse:
            sm0, Sdot, U = c["smoothing"], c["dS_dt"], c["U"]
            x = form.prepare(domain, r0, S0, nu, K, sm0.H, smoothing=sm0)[0]
        else:
            x, _, sm0 = form.prepare(domain, r0, S0, nu, K, state.H)
            start = form.evaluate(domain, r0, S0, nu, K, sm0.H, x=x, smoothing=sm0)
            Sdot, U = start.dS_dt, start.primitives.U
        last = [U if self.warm else None]  # (each recovery starts from the last iterate's U)
        h = 0.5 * dt
        # kick: S' = S^n + dt/2 Sdot(r^n, S')
        S_scale = float(np.max(np.abs(S0)))

        def kick(S1):
            r = form.evaluate(domain, r0, S1, nu, K, sm0.H, x=x, smoothing=sm0, guess=last[0])
            last[0] = r.primitives.U if self.warm else None
            return S0 + h * r.dS_dt

        S1, it_k = self._fixed_point(kick, S0 + h * Sdot, S_scale, "kick")
        # drift: r^{n+1} = r^n + dt/2 [v(r^n, S') + v(r^{n+1}, S')]
        v0, _, prim = form.velocity(domain, r0, S1, nu, K, sm0.H, x=x, smoothing=sm0,
                                    guess=last[0])
        last[0] = prim.U if self.warm else None
        H1 = [sm0.H]
        near = [None]  # (the last drift iterate's smoothing: its lists serve the next H solve)
        r_scale = max(float(np.max(np.abs(r0))), float(np.max(sm0.H)))

        def drift(r1):
            rw = r1.copy()
            domain.wrap(rw)
            v1, sm1, prim = form.velocity(domain, rw, S1, nu, K, H1[0], x=x, guess=last[0],
                                          near=near[0])
            H1[0] = sm1.H
            if self.warm:
                last[0], near[0] = prim.U, sm1
            return r0 + h * (v0 + v1)

        r1, it_d = self._fixed_point(drift, r0 + dt * v0, r_scale, "drift")
        domain.wrap(r1)
        # closing kick: S^{n+1} = S' + dt/2 Sdot(r^{n+1}, S')
        rates = form.evaluate(domain, r1, S1, nu, K, H1[0], x=x, guess=last[0], near=near[0])
        state.positions = r1
        state.S = S1 + h * rates.dS_dt
        state.H = rates.smoothing_length
        state.time += dt
        state.step += 1
        self.iterations = (it_k, it_d)
        self._cache = {"r": r1.copy(), "nu": nu.copy(), "K": None if K is None else np.array(K),
                       "smoothing": rates.smoothing, "dS_dt": rates.dS_dt,
                       "U": rates.primitives.U}
        return rates

    def reset(self) -> None:
        """Forget the rates carried from the last step: the next step starts from the state
        alone, as a run restarted from it does."""
        self._cache = None


class SRHeun:
    """Heun's method (RK2) for SR runs in the energy form, state ``(r, S, e_tilde, alpha)`` (SPEC §8).

    With ``f = (v, dS/dt, de/dt, dalpha/dt)`` evaluated by the formulation (dissipation included),
    one step of length ``dt`` is

    ``y* = y^n + dt f(y^n)``,  ``y^{n+1} = y^n + dt/2 [f(y^n) + f(y*)]``,

    where the positions drift with the recovered velocities of each stage and are wrapped into
    periodic boxes, and ``alpha`` is clipped to ``[alpha_min, alpha_max]`` after each stage
    (:meth:`~varsph.dissipation.Dissipation.clip`). ``sum nu dS/dt = sum nu de/dt = 0`` to rounding
    at every stage (antisymmetric pair terms), so ``sum nu S`` and ``sum nu e`` are conserved to
    rounding (SPEC §8). Second order, neither symplectic nor reversible.

    With the dual-energy scheme (``state.entropy`` set, :attr:`~varsph.relativistic.
    RelativisticFormulation.dual_energy` > 0) the entropy constants ``K`` are a further stage
    variable with the rate ``dK/dt >= 0`` of the viscous heating (SPEC §7); being averaged with
    non-negative weights, ``K`` never decreases. ``S`` and ``e_tilde`` are advanced as without it.

    The rates at ``y^{n+1}`` are evaluated at the end of the step, returned (for the time step)
    and reused as ``f(y^n)`` of the next step while the state is unchanged: two evaluations per
    step.
    """

    name = "sr_heun"

    def __init__(self) -> None:
        self._cache = None  # (state arrays, rates) at the end of the last step

    def reset(self) -> None:
        """Forget the rates carried from the last step (see :meth:`SRLeapfrog.reset`)."""
        self._cache = None

    @staticmethod
    def _key(state: SRState) -> tuple:
        return tuple(None if a is None else np.array(a, copy=True)
                     for a in (state.positions, state.S, state.nu, state.thermal, state.alpha,
                               state.entropy))

    def _cached(self, state: SRState):
        c = self._cache
        if c is None:
            return None
        key = self._key(state)
        for a, b in zip(c[0], key, strict=True):
            if (a is None) != (b is None) or (a is not None and (a.shape != b.shape
                                                                  or not np.array_equal(a, b))):
                return None
        return c[1]

    def step(self, form: RelativisticFormulation, domain: Domain, state: SRState,
             dt: float) -> SRRates:
        """Advance ``state`` (:class:`~varsph.relativistic.SRState`, energy form: ``thermal`` is
        ``e_tilde`` or ``e``, ``alpha`` set, ``entropy`` set with the dual-energy scheme) by ``dt``
        in place; return the rates at the new state."""
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ConfigError(f"time step must be positive and finite, got {dt!r}")
        diss = form.dissipation
        if form.thermal != "energy" or diss is None:
            raise ConfigError("SRHeun integrates the energy form (a formulation with dissipation); "
                              "use SRLeapfrog for ideal flow")
        if state.alpha is None:
            raise ConfigError("SRHeun needs state.alpha (the viscosity parameters)")
        r0, S0, th0, a0, nu = state.positions, state.S, state.thermal, state.alpha, state.nu
        K0 = state.entropy
        k1 = self._cached(state)
        if k1 is None:
            k1 = form.evaluate(domain, r0, S0, nu, th0, state.H, alpha=a0, entropy=K0)
        # predictor: y* = y^n + dt f(y^n)
        r1 = r0 + dt * k1.v
        domain.wrap(r1)
        S1 = S0 + dt * k1.dS_dt
        th1 = th0 + dt * k1.dthermal_dt
        a1 = diss.clip(a0 + dt * k1.dalpha_dt)
        K1 = None if K0 is None else K0 + dt * k1.dentropy_dt
        k2 = form.evaluate(domain, r1, S1, nu, th1, k1.smoothing_length, alpha=a1, entropy=K1)
        # corrector: y^{n+1} = y^n + dt/2 [f(y^n) + f(y*)]
        h = 0.5 * dt
        r2 = r0 + h * (k1.v + k2.v)
        domain.wrap(r2)
        state.positions = r2
        state.S = S0 + h * (k1.dS_dt + k2.dS_dt)
        state.thermal = th0 + h * (k1.dthermal_dt + k2.dthermal_dt)
        state.alpha = diss.clip(a0 + h * (k1.dalpha_dt + k2.dalpha_dt))
        if K0 is not None:
            state.entropy = K0 + h * (k1.dentropy_dt + k2.dentropy_dt)
        state.time += dt
        state.step += 1
        rates = form.evaluate(domain, state.positions, state.S, nu, state.thermal,
                              k2.smoothing_length, alpha=state.alpha, entropy=state.entropy)
        state.H = rates.smoothing_length
        self._cache = (self._key(state), rates)
        return rates


def sr_integrator(form: RelativisticFormulation) -> SRLeapfrog | SRHeun:
    """The SR integrator for ``form`` (SPEC §8): :class:`SRLeapfrog` for ideal flow
    (``form.thermal == "entropy"``), :class:`SRHeun` for the energy form (dissipation on)."""
    return SRLeapfrog() if form.thermal == "entropy" else SRHeun()
