"""Glass initial conditions: equal-mass particles relaxed to a uniform SPH density.

A *glass* is a disordered arrangement whose SPH density is uniform and on which a gas at rest
stays at rest: it has no lattice directions (on a cubic lattice a shock along an axis sees
other neighbours than one along a diagonal) and little particle noise in the density.
:func:`glass` makes one in a periodic box from a jittered-lattice (or random) start with the
production engine: the periodic :class:`~varsph.engine.geometry.Domain`, and the H solve, the
density sum and the force pass of :class:`~varsph.formulations.newtonian.NewtonianFormulation`
(mass weight). The particles go down an energy of their SPH densities by a damped dynamics
(:func:`relax`, FIRE) until the force has vanished (objective ``"pressure"``, the internal
energy of an isothermal gas: a run that starts on the glass with one ``u`` everywhere starts
in equilibrium, at rest) or until the density error is below the tolerance (``"density"``:
the smallest density error, but not at rest).

The glass is periodic in every axis, so it tiles (:func:`tile`) and fills a box of any size
with the same spacing (SPH is scale-free: a glass of spacing ``s`` is one of every spacing,
with the same density error); :func:`fill` puts one in a region. Glasses are cached on disk
by their parameters (:mod:`varsph.cache`): a second call with the same parameters reads the
file.

What to expect (``docs/initial_conditions.md`` has the measurements): with the M6 kernel the
density error is ``~2e-4`` rms in 2-D and 3-D and a gas on the glass stays at rest; with M4 it
is ``~3e-3`` rms in 2-D, and in 3-D at the default ``eta = 2.4`` M4 pairs particles on any
disordered arrangement (the pairing instability, Dehnen & Aly 2012): its relaxation does not
converge, and :func:`glass` refuses it (use M6 or a Wendland kernel in 3-D).

Units: the relaxation works in units of the mean spacing ``s = (V / N)^(1/d)``, with
``rho_0 = 1`` and the isothermal sound speed 1; the returned positions are in the box's length
units. Shapes: positions ``(N, d)``, ``N = prod(n)``.
"""

from __future__ import annotations

import json
import math
import time
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from ..cache import cache_dir, digest, save_npz
from ..engine.evaluation import density_pass, force_pass
from ..engine.geometry import Domain
from ..engine.kernels import Kernel
from ..engine.neighbours import find_pairs
from ..engine.threads import threads_for
from ..errors import ConfigError, ConvergenceError
from ..formulations.newtonian import NewtonianFormulation, Rates
from ..state import State

ALGORITHM = 1
"""Version of the relaxation: part of the cache key (a change of the algorithm that changes
its result must increase it)."""

STARTS = ("lattice", "random")
"""Start positions: a cubic lattice jittered by up to half a spacing in each axis (one point
uniform in each cell), or uniform random (its voids need a box of more spacings:
:data:`BOX_MARGIN`)."""

DEFAULT_TOLERANCE = {"pressure": 1e-5, "density": 1e-3}
"""The default ``tolerance`` of each objective: the rms acceleration [``c^2 / s``] at which
the isothermal glass counts as at rest (measured: a gas on an M6 glass of ``16^3`` relaxed
to ``1e-5`` then keeps ``v_rms / c_s <= 4.2e-4`` for 5 sound-crossing times, one relaxed to
``5e-5`` reaches ``1.0e-3``), and the rms density error of the density objective (its
largest error must be below ten times that)."""

MAX_PARTICLES = 2_000_000
"""The largest glass :func:`glass` makes (a larger one is refused before any work)."""

BOX_MARGIN = {"lattice": 0.4, "random": 0.25}
"""The kernel support ``eta`` (in mean spacings) may be at most this fraction of the box's
shortest side, by start: a start's voids need ``H`` above ``eta``, and the H solve keeps
``H`` below half the periodic box."""

PAIR_DISTANCE = 0.5
"""Particles closer than this many mean spacings count as a pair (:attr:`Glass.pairs`)."""


@dataclass
class Glass:
    """A relaxed glass and how it was made.

    Attributes
    ----------
    positions:
        ``(N, d)`` positions in ``[0, box_k)`` [length].
    box:
        ``(d,)`` box lengths [length].
    rms_error, max_error, mean_error:
        ``sqrt(mean(e^2))``, ``max |e|`` and ``mean(e)`` of ``e = rho_a / rho_0 - 1``, the SPH
        density against ``rho_0 = N m / V``.
    acceleration_rms:
        ``sqrt(mean |dv/dt|^2)`` of the objective's force at the end, in units of ``c^2 / s``
        (the isothermal sound speed and the mean spacing).
    pairs:
        Pairs of particles closer than :data:`PAIR_DISTANCE` mean spacings at the end (the
        pairing instability; 0 for a good glass).
    iterations:
        Steps of the relaxation.
    seconds:
        Wall-clock time of the relaxation [s] (of the one that made it, when read from the
        cache).
    converged:
        Whether the tolerance was met.
    stopped:
        Why the relaxation stopped: ``"converged"``, ``"pairs"`` (pairs persisted: the
        pairing instability) or ``"iterations"`` (``max_iterations`` ran out).
    cached:
        Whether it was read from the on-disk cache.
    parameters:
        What the glass was made with (the cache key).
    """

    positions: np.ndarray
    box: np.ndarray
    rms_error: float
    max_error: float
    mean_error: float
    acceleration_rms: float
    pairs: int
    iterations: int
    seconds: float
    converged: bool
    stopped: str = "converged"
    cached: bool = False
    parameters: dict[str, Any] = field(default_factory=dict)

    def report(self) -> dict[str, Any]:
        """The numbers (JSON types), without the positions."""
        return {"rms_error": self.rms_error, "max_error": self.max_error,
                "mean_error": self.mean_error, "acceleration_rms": self.acceleration_rms,
                "pairs": self.pairs, "iterations": self.iterations, "seconds": self.seconds,
                "converged": self.converged, "stopped": self.stopped}

    def summary(self) -> str:
        """One line: size, density error, force, iterations and time."""
        N, d = self.positions.shape
        return (f"glass of {N} particles in {d}-D ({self.parameters.get('kernel', '?')}, "
                f"objective {self.parameters.get('objective', '?')}): density error rms "
                f"{self.rms_error:.2e}, max {self.max_error:.2e}, mean {self.mean_error:+.2e}; "
                f"rms acceleration {self.acceleration_rms:.1e} c^2/s; {self.iterations} "
                f"iterations, {self.seconds:.1f} s" + (" (from the cache)" if self.cached else "")
                + ("" if self.converged else " (NOT converged)"))


# ----------------------------------------------------------------------------- arguments
def _whole(name: str, value: Any, low: int) -> int:
    """``value`` as an int ``>= low``, or :class:`ConfigError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, float)) \
            or not float(value).is_integer() or value < low:
        raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _counts(dimension: Any, n: Any) -> tuple[int, tuple[int, ...]]:
    """``(d, counts)`` checked: ``n`` is one count for every axis or ``d`` counts."""
    if isinstance(dimension, bool) or dimension not in (1, 2, 3):
        raise ConfigError(f"dimension must be 1, 2 or 3, got {dimension!r}")
    d = int(dimension)
    seq = list(n) if isinstance(n, (Sequence, np.ndarray)) and not isinstance(n, str) else [n] * d
    if len(seq) != d:
        raise ConfigError(f"n must be one particle count per side or {d} counts, got {n!r}")
    counts = tuple(_whole("n", c, 1) for c in seq)
    if math.prod(counts) > MAX_PARTICLES:
        raise ConfigError(f"n={n!r} asks for {math.prod(counts)} particles, more than "
                          f"{MAX_PARTICLES}: tile a smaller glass (varsph.ics.glass.tile)")
    return d, counts


def _box(d: int, box: Any) -> np.ndarray:
    """``(d,)`` box lengths from one length or ``d`` of them, each positive and finite."""
    try:
        b = np.asarray(box, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise ConfigError(f"box must be a length or {d} lengths, got {box!r}") from None
    if b.size == 1:
        b = np.full(d, float(b[0]))
    if b.size != d or not np.all(np.isfinite(b) & (b > 0)):
        raise ConfigError(f"box must be one positive length or {d} of them, got {box!r}")
    return b


def _settings(d: int, counts: tuple[int, ...], box: np.ndarray, kernel: str, eta: float | None,
              seed: Any, objective: str, tolerance: float | None, start: str,
              max_iterations: Any) -> dict[str, Any]:
    """The checked parameters of a glass: its cache key (JSON types; the box in mean
    spacings, as the glass does not depend on the scale)."""
    k = Kernel(kernel, d)  # (ConfigError for an unknown kernel)
    form = NewtonianFormulation(kernel=k.name, dimension=d, eta=eta)  # (eta checked)
    seed = _whole("seed", seed, 0)
    if objective not in DEFAULT_TOLERANCE:
        raise ConfigError(f"objective must be one of {', '.join(DEFAULT_TOLERANCE)}, "
                          f"got {objective!r}")
    tol = DEFAULT_TOLERANCE[objective] if tolerance is None else tolerance
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not (
            math.isfinite(tol) and tol > 0):
        raise ConfigError(f"tolerance must be positive, got {tolerance!r}")
    if start not in STARTS:
        raise ConfigError(f"start must be one of {', '.join(STARTS)}, got {start!r}")
    max_iterations = _whole("max_iterations", max_iterations, 1)
    N = math.prod(counts)
    if N < 2:
        raise ConfigError(f"n must give at least 2 particles, got {list(counts)}")
    spacing = float(np.prod(box) / N) ** (1.0 / d)
    lengths = box / spacing
    margin = BOX_MARGIN[start]
    if form.eta > margin * float(lengths.min()):
        raise ConfigError(
            f"the box is too small for the kernel: n={list(counts)} in box={box.tolist()} gives "
            f"{float(lengths.min()):.3g} mean spacings along its shortest side; the kernel "
            f"support, {form.eta:.3g} spacings, must be at most {margin} of it with the "
            f"{start} start (so that its H solve stays below half the box): "
            f"{math.ceil(form.eta / margin)} spacings or more")
    return {"dimension": d, "n": list(counts), "lengths": [round(float(x), 12) for x in lengths],
            "kernel": k.name, "eta": round(float(form.eta), 12), "seed": seed,
            "objective": objective, "tolerance": float(tol), "start": start,
            "max_iterations": max_iterations, "algorithm": ALGORITHM, "version": __version__}


# ----------------------------------------------------------------------------- relaxation
OBJECTIVES = ("pressure", "density")
"""What :func:`relax` minimises: ``"pressure"``, the internal energy of an isothermal gas
(``P_a = T_a rho_a``: the force of a run whose particles start with one ``u`` per region is
zero at its minimum, so such a run starts at rest); ``"density"``, the squared density error
``sum_a (rho_a / rho_t,a - 1)^2 / 2`` (the smallest density error; not at rest)."""


@dataclass
class Relaxed:
    """The result of :func:`relax`: ``positions (N, d)``, the ``rates`` there (their
    ``density`` and ``acceleration``), the ``iterations`` taken and whether ``done`` said
    so (``converged``)."""

    positions: np.ndarray
    rates: Rates
    iterations: int
    converged: bool


def _force_of(form: NewtonianFormulation, domain: Domain, state: State, x: np.ndarray,
              z: np.ndarray, sm: Any, Q: np.ndarray) -> Rates:
    """The rates of the production force pass with the pressure factor ``Q_a = P_a / rho_a^2``
    (``(N,)``, > 0): with ``gamma = 2`` and the mass weight ``Q_a = A_a``, so the state's
    entropy function is set to it; ``m_a dv_a/dt = -sum_b Q_b d rho_b / d r_a`` (SPEC §3.2)."""
    st = replace(state, thermal=Q)
    thermo, table = form.end_density(domain, st, x, z, sm, 0.0, None)
    return force_pass(form, domain, st, x, z, sm, thermo, table, 0.0)


def relax(domain: Domain, positions: np.ndarray, masses: np.ndarray, *,
          temperature: np.ndarray | float = 1.0, target: np.ndarray | float | None = None,
          kernel: str = "M4", eta: float | None = None, max_iterations: int = 1000,
          max_move: float = 0.1, max_step: float = 0.3,
          done: Callable[[int, np.ndarray, Rates], bool] | None = None) -> Relaxed:
    """Move the particles down an energy of their SPH densities until ``done``.

    The energy is ``E = sum_a m_a g_a(rho_a)`` with the production H solve and density sum
    (:class:`~varsph.formulations.newtonian.NewtonianFormulation`, mass weight), its force
    ``-dE/dr_a = -sum_b m_b g_b'(rho_b) d rho_b / d r_a`` the production force pass with the
    pressure factor ``Q_b = P_b / rho_b^2 = g_b'(rho_b)`` (SPEC §3.2, §4; the identity that
    gives the equations of motion gives this force for any ``g``):

    * ``target=None`` (objective ``"pressure"``): ``g_a = T_a ln rho_a``, an isothermal gas
      ``P_a = T_a rho_a`` [(length/time)^2 times density]; equal ``T_a rho_a`` on both sides
      of a density jump make its minimum a pressure equilibrium;
    * ``target`` (objective ``"density"``): ``g_a = (rho_a / t_a - 1)^2 t_a / (2 m_a)``, the
      squared density error; its uniform part is taken out (the force of ``Q + C`` less that
      of the constant ``C`` that keeps the pass's pressures positive), so no term pulls the
      mean density.

    The dynamics is FIRE (Bitzek et al. 2006, PRL 97, 170201; the order of FIRE 2.0,
    Guenole et al. 2020): a symplectic-Euler step whose velocity is turned towards the force
    by a fraction ``alpha`` and set to zero when it points uphill (``F . v < 0``), with a step
    that grows while the descent goes on, up to ``max_step H / c`` (``c^2 = T`` or ``t / m``). No
    step moves a particle by more than ``max_move`` times the median ``H``.

    Parameters
    ----------
    domain:
        Periodic box (:class:`~varsph.engine.geometry.Domain`).
    positions:
        ``(N, d)`` start [length] (not changed).
    masses:
        ``(N,)`` [mass].
    temperature, target:
        ``(N,)`` or one value: ``T_a`` of the isothermal gas, or the target densities
        ``t_a`` [mass/length^d] (then ``temperature`` is not used).
    kernel, eta:
        The kernel and smoothing-length parameter of the runs the particles are for.
    max_iterations:
        Steps at most.
    max_move, max_step:
        The largest move of a step, in median ``H``; the largest step, in ``H / c``.
    done:
        ``done(iteration, positions, rates) -> bool`` after each evaluation (``None``: run
        them all).
    """
    form = NewtonianFormulation(kernel=kernel, dimension=domain.dimension, gamma=2.0, eta=eta)
    pos = np.array(positions, dtype=np.float64, copy=True)
    n, d = pos.shape
    m = np.broadcast_to(np.asarray(masses, dtype=np.float64), (n,)).copy()
    T = np.broadcast_to(np.asarray(temperature, dtype=np.float64), (n,))
    t = None if target is None else np.broadcast_to(np.asarray(target, dtype=np.float64), (n,))
    v = np.zeros_like(pos)
    V = float(np.prod(domain.length))
    H = np.full(n, min(form.eta * (V / n) ** (1.0 / d), 0.45 * float(domain.length.min())))

    def rates_at(p: np.ndarray, H: np.ndarray, near: Any) -> Rates:
        with threads_for(n):
            state = State(p, v, m, np.ones(n), H)
            state, x, z, sm = density_pass(form, domain, state, 0.0, near=near)
            rho = sm.y  # (mass weight: rho = m y / x = y)
            if t is None:
                return _force_of(form, domain, state, x, z, sm, T / rho)
            Q = (rho / t - 1.0) / m
            C = max(0.0, -float(Q.min())) + 1e-3 * float(np.median(1.0 / m))
            r = _force_of(form, domain, state, x, z, sm, Q + C)
            r.acceleration -= _force_of(form, domain, state, x, z, sm,
                                        np.full(n, C)).acceleration
            return r

    r = rates_at(pos, H, None)
    if done is not None and done(0, pos, r):
        return Relaxed(pos, r, 0, True)
    c = np.sqrt(T if t is None else t / m)  # (the sound speed of the objective's gas)
    t_unit = float(np.min(r.smoothing_length / c))
    dt, dt_max, dt_min = 0.05 * t_unit, max_step * t_unit, 1e-3 * t_unit
    alpha0, alpha, f_alpha, f_inc, f_dec, delay, since = 0.1, 0.1, 0.99, 1.1, 0.5, 5, 0
    limit = max_move * float(np.median(r.smoothing_length))
    for it in range(1, max_iterations + 1):
        a = r.acceleration
        if float(np.vdot(a, v)) > 0.0:  # (downhill: speed up)
            since += 1
            if since > delay:
                dt = min(dt * f_inc, dt_max)
                alpha *= f_alpha
        elif it > 1:  # (uphill: stop, go back half a step, slow down)
            since = 0
            dt = max(dt * f_dec, dt_min)
            alpha = alpha0
            pos -= 0.5 * dt * v
            domain.wrap(pos)
            v[:] = 0.0
        v += dt * a
        a_norm = math.sqrt(float(np.vdot(a, a)))
        if a_norm > 0.0:  # v = (1 - alpha) v + alpha |v| a / |a|
            v_norm = math.sqrt(float(np.vdot(v, v)))
            v *= 1.0 - alpha
            v += (alpha * v_norm / a_norm) * a
        step = dt * v
        longest = math.sqrt(float(np.max(np.einsum("ij,ij->i", step, step))))
        if longest > limit:
            step *= limit / longest
        pos += step
        domain.wrap(pos)
        r = rates_at(pos, r.smoothing_length, r.smoothing)
        if done is not None and done(it, pos, r):
            return Relaxed(pos, r, it, True)
    return Relaxed(pos, r, max_iterations, False)


def _start(d: int, counts: tuple[int, ...], lengths: np.ndarray, start: str,
           rng: np.random.Generator) -> np.ndarray:
    """``N = prod(counts)`` start positions in ``[0, lengths)`` (lengths in mean spacings):
    uniform random, or one point uniform in each of ``N`` cells of a lattice of about unit
    cells (``ceil(lengths)`` along each side; where that makes more cells than ``N``, ``N``
    of them drawn at random)."""
    N = math.prod(counts)
    if start == "random":
        return rng.random((N, d)) * lengths
    cells = np.maximum(1, np.ceil(lengths - 1e-9)).astype(np.int64)
    size = lengths / cells
    index = np.arange(N) if math.prod(cells) == N else np.sort(
        rng.choice(math.prod(cells), size=N, replace=False))
    corner = np.stack(np.unravel_index(index, tuple(cells)), axis=1) * size
    return np.minimum(corner + rng.random((N, d)) * size, np.nextafter(lengths, 0.0))


def close_pairs(domain: Domain, positions: np.ndarray, distance: float) -> int:
    """The number of pairs of particles closer than ``distance`` [length] (the engine's cell
    lists; ``positions (N, d)`` inside the periodic box)."""
    n = positions.shape[0]
    with threads_for(n):
        pi, _ = find_pairs(domain, positions, np.full(n, float(distance)))
    return int(pi.size)


def make_glass(dimension: int, n: int | Sequence[int], box: float | Sequence[float] = 1.0,
               kernel: str = "M4", eta: float | None = None, seed: int = 1, *,
               objective: str = "pressure", tolerance: float | None = None,
               start: str = "lattice", max_iterations: int = 20000) -> Glass:
    """Relax a glass without the cache (:func:`glass` caches); arguments as :func:`glass`.

    Returns the :class:`Glass` with its measured quality, converged or not. The ``pressure``
    objective also stops (not converged) when pairs of particles closer than
    :data:`PAIR_DISTANCE` spacings persist after 500 steps: the pairing instability.
    """
    d, counts = _counts(dimension, n)
    b = _box(d, box)
    key = _settings(d, counts, b, kernel, eta, seed, objective, tolerance, start, max_iterations)
    lengths = np.asarray(key["lengths"])
    pos = _start(d, counts, lengths, start, np.random.default_rng(key["seed"]))
    N = len(pos)
    domain = Domain(d, box=lengths, periodic=True)
    tol = key["tolerance"]
    paired = False

    def done(it: int, p: np.ndarray, r: Rates) -> bool:
        nonlocal paired
        if objective == "density":
            err = np.abs(r.density - 1.0)
            return bool(np.sqrt(np.mean(err**2)) <= tol and err.max() <= 10.0 * tol)
        if _rms(r.acceleration) <= tol:
            return True
        if it >= 500 and it % 250 == 0 and close_pairs(domain, p, PAIR_DISTANCE) > 0:
            paired = True
            return True
        return False

    t0 = time.perf_counter()
    out = relax(domain, pos, np.ones(N), target=1.0 if objective == "density" else None,
                kernel=key["kernel"], eta=key["eta"], max_iterations=key["max_iterations"],
                done=done)
    seconds = time.perf_counter() - t0
    err = out.rates.density - 1.0
    spacing = float(np.prod(b) / N) ** (1.0 / d)
    return Glass(positions=_scaled(out.positions, spacing, b), box=b,
                 rms_error=_rms(err), max_error=float(np.abs(err).max()),
                 mean_error=float(err.mean()), acceleration_rms=_rms(out.rates.acceleration),
                 pairs=close_pairs(domain, out.positions, PAIR_DISTANCE),
                 iterations=out.iterations, seconds=seconds,
                 converged=out.converged and not paired,
                 stopped="pairs" if paired else "converged" if out.converged else "iterations",
                 parameters=key)


def _rms(a: np.ndarray) -> float:
    """``sqrt(mean |a_i|^2)`` of ``(N,)`` or ``(N, d)`` values."""
    a = np.asarray(a)
    return float(np.sqrt(np.mean(a * a) * (a.shape[1] if a.ndim == 2 else 1)))


def _scaled(positions: np.ndarray, factor: float, box: np.ndarray) -> np.ndarray:
    """``positions * factor`` kept in ``[0, box)`` (rounding could put a point on ``box``)."""
    p = positions * factor
    over = p >= box
    if over.any():
        p[over] -= np.broadcast_to(box, p.shape)[over]
    np.maximum(p, 0.0, out=p)
    return p


# ----------------------------------------------------------------------------- the cache
def _key(dimension: Any, n: Any, box: Any, kernel: str, eta: float | None, seed: Any,
         objective: str, tolerance: float | None, start: str, max_iterations: Any
         ) -> tuple[dict[str, Any], np.ndarray, Path]:
    """The cache key, the box lengths ``(d,)`` and the cache file of a glass."""
    d, counts = _counts(dimension, n)
    b = _box(d, box)
    key = _settings(d, counts, b, kernel, eta, seed, objective, tolerance, start, max_iterations)
    return key, b, cache_dir() / f"glass_{d}d_{math.prod(counts)}_{digest(key)}.npz"


def glass_path(dimension: int, n: int | Sequence[int], box: float | Sequence[float] = 1.0,
               kernel: str = "M4", eta: float | None = None, seed: int = 1, *,
               objective: str = "pressure", tolerance: float | None = None,
               start: str = "lattice", max_iterations: int = 20000) -> Path:
    """The cache file of the glass these arguments (as :func:`glass`) describe."""
    return _key(dimension, n, box, kernel, eta, seed, objective, tolerance, start,
                max_iterations)[2]


def _load(path: Path, key: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]] | None:
    """The positions in mean spacings and the report stored at ``path`` for ``key``, or
    ``None`` (missing, damaged, or made for another key)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            stored = json.loads(str(z["parameters"]))
            report = json.loads(str(z["report"]))
            pos = np.array(z["positions"], dtype=np.float64)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):
        return None
    if stored != key or pos.shape != (math.prod(key["n"]), key["dimension"]):
        return None
    return pos, report


def cached_glass(dimension: int, n: int | Sequence[int], box: float | Sequence[float] = 1.0,
                 kernel: str = "M4", eta: float | None = None, seed: int = 1, *,
                 objective: str = "pressure", tolerance: float | None = None,
                 start: str = "lattice", max_iterations: int = 20000,
                 cache: bool = True) -> Glass:
    """:func:`glass` with its :class:`Glass` report (``cached`` says whether it was read
    from the cache). Raises as :func:`glass`."""
    key, b, path = _key(dimension, n, box, kernel, eta, seed, objective, tolerance, start,
                        max_iterations)
    N = math.prod(key["n"])
    spacing = float(np.prod(b) / N) ** (1.0 / key["dimension"])
    if cache:
        stored = _load(path, key)
        if stored is not None:
            unit, report = stored
            return Glass(positions=_scaled(unit, spacing, b), box=b, cached=True,
                         parameters=key, **report)
    g = make_glass(dimension, key["n"], b, kernel, eta, seed, objective=objective,
                   tolerance=tolerance, start=start, max_iterations=max_iterations)
    if not g.converged:
        why = (f"{g.pairs} pairs of particles closer than {PAIR_DISTANCE} spacings formed (the "
               f"pairing instability of {key['kernel']} at eta={key['eta']:g} in "
               f"{key['dimension']}-D: use kernel M6 or a Wendland kernel, or a smaller eta)"
               if g.stopped == "pairs" else
               f"the tolerance {key['tolerance']:g} was not reached in max_iterations="
               f"{key['max_iterations']} (rms acceleration {g.acceleration_rms:.3g}, density "
               f"error rms {g.rms_error:.3g}): raise max_iterations or tolerance")
    # (a glass that stopped on pairs: ConvergenceError above, never cached)
        raise ConvergenceError(f"the glass did not converge: {why}")
    if cache:
        unit = g.positions / spacing
        save_npz(path, positions=unit, parameters=json.dumps(key), report=json.dumps(g.report()))
        g.positions = _scaled(unit, spacing, b)  # (bit for bit what a later read gives)
    return g


def glass(dimension: int, n: int | Sequence[int], box: float | Sequence[float] = 1.0,
          kernel: str = "M4", eta: float | None = None, seed: int = 1, *,
          objective: str = "pressure", tolerance: float | None = None, start: str = "lattice",
          max_iterations: int = 20000, cache: bool = True) -> np.ndarray:
    """A periodic glass of ``prod(n)`` equal-mass particles in the box ``[0, box)``.

    Parameters
    ----------
    dimension:
        1, 2 or 3.
    n:
        Particles per side (``n^d`` particles), or ``d`` counts: only their product, the
        number of particles ``N``, matters (the glass is isotropic and its start fills the box
        whatever they are), so ``[N, 1, 1]`` asks for ``N`` particles in any box.
    box:
        Box side, or ``d`` box lengths [length].
    kernel, eta:
        Kernel and smoothing-length parameter of the runs that will use the glass (``None``:
        the kernel's default, :func:`varsph.engine.evaluation.default_eta`).
    seed:
        Seed of the start positions (``numpy.random.default_rng(seed)``).
    objective:
        ``"pressure"`` (default): relax until the rms force of an isothermal gas is below
        ``tolerance`` (units ``c^2 / s``, default 1e-5): a gas with one ``u`` on the glass is
        at rest. ``"density"``: until the rms density error is below ``tolerance`` (default
        1e-3) and the largest below ``10 tolerance``.
    start:
        ``"lattice"`` (default: a cubic lattice jittered by up to half a spacing in each axis,
        one point uniform in each cell) or ``"random"`` (uniform; needs more spacings across
        the box, :data:`BOX_MARGIN`).
    max_iterations:
        Steps at most.
    cache:
        Read and write the on-disk cache (:mod:`varsph.cache`; the file is named by a digest
        of these arguments, the box in mean spacings, and the package version).

    Returns
    -------
    ``(N, d)`` positions in ``[0, box_k)`` [length].

    Raises
    ------
    ConfigError
        A bad argument, named.
    ConvergenceError
        The tolerance was not met in ``max_iterations``, or pairs formed (M4 in 3-D).
    """
    return cached_glass(dimension, n, box, kernel, eta, seed, objective=objective,
                        tolerance=tolerance, start=start, max_iterations=max_iterations,
                        cache=cache).positions


# ----------------------------------------------------------------------------- using glasses
def tile(positions: np.ndarray, box: float | Sequence[float], reps: int | Sequence[int]
         ) -> np.ndarray:
    """``reps[k]`` copies of a periodic arrangement along each axis ``k``.

    ``positions (N, d)`` in ``[0, box)``; returns ``(N prod(reps), d)`` positions in
    ``[0, reps * box)`` (a periodic glass stays a glass).
    """
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2:
        raise ConfigError(f"positions must be (N, d), got shape {pos.shape}")
    d = pos.shape[1]
    b = _box(d, box)
    r = np.asarray(reps).ravel()
    if r.size == 1:
        r = np.full(d, r[0])
    if r.size != d:
        raise ConfigError(f"reps must be one or {d} positive integers, got {reps!r}")
    counts = [_whole("reps", k, 1) for k in r]
    shifts = np.stack([g.ravel() for g in np.meshgrid(*[np.arange(k) for k in counts],
                                                       indexing="ij")], axis=1) * b
    return (shifts[:, None, :] + pos[None, :, :]).reshape(-1, d)


def fill(lower: Sequence[float], upper: Sequence[float], spacing: float, kernel: str = "M4",
         eta: float | None = None, seed: int = 1, **options: Any) -> np.ndarray:
    """A glass filling the box ``[lower, upper)`` with about ``spacing`` between particles:
    ``round((upper - lower) / spacing)`` particles along each side (at least 1), shifted to
    ``lower``. ``options`` go to :func:`glass`. Returns ``(N, d)`` positions [length]."""
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    if not (math.isfinite(spacing) and spacing > 0):
        raise ConfigError(f"spacing must be positive, got {spacing!r}")
    L = hi - lo
    counts = [max(1, int(round(x / spacing))) for x in L]
    p = glass(lo.size, counts, L, kernel, eta, seed, **options) + lo
    return np.minimum(p, np.nextafter(hi, lo))  # (lower + x may round up to upper)


def density_error(positions: np.ndarray, box: float | Sequence[float], kernel: str = "M4",
                  eta: float | None = None) -> dict[str, float]:
    """Density error of equal-mass particles filling the periodic box ``[0, box)``:
    ``rms``, ``max`` and ``mean`` of ``rho_a / rho_0 - 1`` (``rho_0 = N m / V``) with the
    production H solve and density sum (mass weight)."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    if pos.ndim != 2:
        raise ConfigError(f"positions must be (N, d), got shape {pos.shape}")
    n, d = pos.shape
    b = _box(d, box)
    domain = Domain(d, box=b, periodic=True)
    domain.check_inside(pos)
    form = NewtonianFormulation(kernel=kernel, dimension=d, eta=eta)
    V = float(np.prod(b))
    H = np.full(n, min(form.eta * (V / n) ** (1.0 / d), 0.45 * float(b.min())))
    m = np.full(n, 1.0 / n)
    with threads_for(n):
        sm = form.smooth(domain, pos, m, m, H)
    err = sm.y * V - 1.0  # (rho = m y / x = y with x = m; rho_0 = N m / V = 1 / V)
    return {"rms": _rms(err), "max": float(np.abs(err).max()), "mean": float(err.mean())}


def save(path: str | Path, g: Glass) -> Path:
    """Write a glass's positions to ``path``: ``.npy`` (the ``(N, d)`` array), ``.npz``
    (``positions``, ``box`` and the JSON ``report`` and ``parameters``) or text (``.txt``,
    ``.csv``: one particle per row, the summary as a ``#`` header); returns the path."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npy":
        np.save(path, g.positions)
    elif suffix == ".npz":
        np.savez(path, positions=g.positions, box=g.box, report=json.dumps(g.report()),
                 parameters=json.dumps(g.parameters))
    elif suffix in (".txt", ".csv"):
        np.savetxt(path, g.positions, delimiter="," if suffix == ".csv" else " ",
                   header=g.summary())
    else:
        raise ConfigError(f"unknown glass file type {path.suffix!r} of {str(path)!r} (use .npy, "
                          f".npz, .txt or .csv)")
    return path
