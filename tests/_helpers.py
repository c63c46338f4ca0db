"""Shared helpers: small random particle sets in 1/2/3-D for the formulation checks."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import varsph

REFERENCES = ["mass", "number", "entropy", "energy"]


def matrix(axes: dict[str, list[Any]], default: Callable[..., bool],
           ids: dict[str, list[str]] | None = None) -> tuple[str, list[Any]]:
    """``@pytest.mark.parametrize(*matrix(...))``: every combination of ``axes`` (argument name
    -> values; the first axis varies slowest, ids joined in this order, as stacked
    ``parametrize`` decorators give them), the cases for which ``default(**case)`` is false
    marked ``slow``.

    Each compiled variant of a gather pass (a kernel, dimension and option flags) costs 15-30 s
    of a cold start, so the default run keeps the cases whose variants other default tests
    compile too, and the whole matrix runs with ``-m slow``. An axis ``"a, b"`` takes pairs of
    values. ``ids`` gives an argument's ids (else ``str`` of a plain value, the name and the
    value's index for any other, as pytest writes them)."""
    names = [n.strip() for axis in axes for n in axis.split(",")]
    params = []
    for combo in itertools.product(*(list(enumerate(v)) for v in axes.values())):
        parts, values = [], []
        for axis, (i, v) in zip(axes, combo, strict=True):
            sub = [n.strip() for n in axis.split(",")]
            vals = list(v) if len(sub) > 1 else [v]  # (an axis "a, b": values are pairs)
            values += vals
            for name, x in zip(sub, vals, strict=True):
                if ids and name in ids:
                    parts.append(ids[name][i])
                elif x is None or isinstance(x, str | int | float | bool):
                    parts.append(str(x))
                else:
                    parts.append(f"{name}{i}")
        marks = () if default(**dict(zip(names, values, strict=True))) else pytest.mark.slow
        params.append(pytest.param(*values, id="-".join(parts), marks=marks))
    return ",".join(names), params


def random_set(dimension: int, reference: str, n: int = 60, seed: int = 3, **kw) -> varsph.Simulation:
    """A random, non-uniform, open-boundary particle set (random masses, u, velocities)."""
    if dimension == 1:
        rng = np.random.default_rng(seed)
        # jittered lattice on [-2, 2] (random Gaussian points come arbitrarily close in 1-D)
        dx = 4.0 / n
        x = (-2.0 + (np.arange(n) + 0.5 + rng.uniform(-0.3, 0.3, n)) * dx)[:, None]
        m = rng.uniform(0.5, 1.5, n)
        u = rng.uniform(0.5, 1.5, n)
        v = rng.normal(0.0, 0.3, (n, 1))
        return varsph.Simulation.from_arrays(x, v, m, u, dimension=1, reference=reference, **kw)
    sim = varsph.problems.get("random_blob").build(dimension=dimension, n=n, seed=seed,
                                                   reference=reference)
    if kw:
        s = sim.state
        return varsph.Simulation.from_arrays(s.positions, s.momenta, s.amounts,
                                             sim.internal_energy, dimension=dimension,
                                             reference=reference, **kw)
    return sim




def max_energy_error(d: int, reference: str, dt: float, t_end: float = 0.4) -> float:
    """Largest |E(t)/E(0) - 1| over a fixed-step run of the random set (SPEC §9 T8)."""
    sim = random_set(d, reference, n=200, dt=dt)
    E0 = sim.diagnostics()["total"]
    worst = 0.0
    for _ in range(int(round(t_end / dt))):
        sim.step()
        worst = max(worst, abs(sim.diagnostics()["total"] / E0 - 1.0))
    return worst


def reversal_error(d: int, reference: str, steps: int = 100) -> tuple[float, float]:
    """Run ``steps``, flip v, run ``steps`` again (SPEC §9 T9).

    Returns ``(max |r - r0| / size, max |v + v0| / max |v0|)``.
    """
    sim = random_set(d, reference, n=100)
    sim.dt = 0.5 * sim.timestep()
    x0 = sim.state.positions.copy()
    v0 = sim.state.momenta.copy()
    for _ in range(steps):
        sim.step()
    sim.state.momenta *= -1.0
    sim.invalidate()
    for _ in range(steps):
        sim.step()
    size = np.ptp(x0, axis=0).max()
    x0, v0 = x0[sim.ids], v0[sim.ids]  # (by particle id: the steps may have changed the order)
    return (float(np.abs(sim.state.positions - x0).max() / size),
            float(np.abs(sim.state.momenta + v0).max() / np.abs(v0).max()))


def two_particle_pair(rng, d: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``(2, d)`` of a pair at a random separation (0.2-0.9) in a random direction,
    and fixed support radii ``(2,)`` between 1.05 and 1.9 times it (each particle the other's
    only neighbour, radii unequal)."""
    dx = rng.normal(size=d)
    dx *= rng.uniform(0.2, 0.9) / np.linalg.norm(dx)
    a = 0.1 * rng.normal(size=d)
    r = float(np.linalg.norm(dx))
    return np.array([a, a + dx]), r * rng.uniform(1.05, 1.9, 2)
