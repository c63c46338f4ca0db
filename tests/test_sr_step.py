"""The generalised leapfrog's shortcuts (SPEC §8): an H solve on a nearby iterate's neighbour
lists, and a primitive recovery started from a nearby state's ``U``, give the same results as
the plain solve and recovery (to rounding: the order of additions differs), and fall back to
them where they cannot serve."""

from __future__ import annotations

import numpy as np
import pytest

from varsph import bench
from varsph.engine.geometry import Domain
from varsph.engine.kernels import Kernel
from varsph.engine.smoothing import solve_smoothing_length
from varsph.formulations.relativistic import RelativisticFormulation
from varsph.integrators import SRHeun, SRLeapfrog
from varsph.physics.eos import ConformalGas, SRIdealGas
from varsph.physics.recovery import conserved_from_primitive, recover_entropy
from varsph.simulation import Simulation

ETA = RelativisticFormulation(kernel="M4", dimension=2).eta


def _box(n: int = 900, seed: int = 3):
    """A perturbed lattice in the periodic unit square (M4, 2-D) and its H solve."""
    pos, _, N = bench.make_sr_box(n, 2, seed)
    dom = Domain(2, box=[1.0, 1.0], periodic=True)
    w = np.full(N, 1.0 / N)
    kid = Kernel("M4", 2).id
    H0 = np.full(N, ETA / np.sqrt(N))
    sm0 = solve_smoothing_length(dom, pos, w, w, H0, kid, ETA)
    return dom, pos, w, kid, sm0


def _same(a, b, bound):
    for name in ("H", "y", "n_tilde", "omega", "psi"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.max(np.abs(x - y)) <= bound * np.max(np.abs(y)), name


def test_h_solve_on_a_nearby_iterates_lists_equals_a_fresh_solve():
    """Moves of 1e-3 H (the drift iterations move far less), some across the periodic
    boundary: the solve runs on the lists of the last one (no search), and its H and grad-h
    sums equal a fresh solve's to 1e-13 relative."""
    dom, pos, w, kid, sm0 = _box()
    rng = np.random.default_rng(1)
    H = sm0.H
    moved = pos + 1e-3 * H[:, None] * rng.uniform(-1.0, 1.0, pos.shape)
    edge = np.flatnonzero(pos[:, 0] < 5e-4 * H)  # (pushed across x = 0 and wrapped)
    moved[edge, 0] -= 1e-3 * H[edge]
    dom.wrap(moved)
    near = solve_smoothing_length(dom, moved, w, w, H, kid, ETA, near=sm0)
    fresh = solve_smoothing_length(dom, moved, w, w, H, kid, ETA)
    assert near.lists.nbr is sm0.lists.nbr  # (reused, not searched again)
    _same(near, fresh, 1e-13)
    # and the lists serve once more from there (the skin is measured from where they were built)
    again = solve_smoothing_length(dom, moved, w, w, near.H, kid, ETA, near=near)
    assert again.lists.nbr is sm0.lists.nbr
    _same(again, fresh, 1e-13)


def test_h_solve_searches_again_where_the_lists_cannot_serve():
    """Moves of 0.3 H exceed the lists' margin: the solve searches again (new lists) and
    equals the fresh solve."""
    dom, pos, w, kid, sm0 = _box()
    rng = np.random.default_rng(2)
    moved = pos + 0.3 * sm0.H[:, None] * rng.uniform(-1.0, 1.0, pos.shape)
    dom.wrap(moved)
    near = solve_smoothing_length(dom, moved, w, w, sm0.H, kid, ETA, near=sm0)
    fresh = solve_smoothing_length(dom, moved, w, w, sm0.H, kid, ETA)
    assert near.lists.nbr is not sm0.lists.nbr
    _same(near, fresh, 1e-13)


@pytest.mark.parametrize("eos", [SRIdealGas(5.0 / 3.0), ConformalGas()], ids=["gamma", "conformal"])
def test_recovery_from_a_guess_equals_the_plain_recovery(eos):
    """Lorentz factors up to ~10; guesses off by 1e-3 relative, by 50 % and outside the
    bracket (0): the same primitives to 1e-14 relative."""
    rng = np.random.default_rng(4)
    m = 2000
    v = rng.normal(0.0, 1.0, (m, 2))
    v *= (0.995 * rng.random(m) / np.linalg.norm(v, axis=1))[:, None]
    if isinstance(eos, SRIdealGas):
        n, u = rng.uniform(0.5, 2.0, m), rng.uniform(0.1, 2.0, m)
        K = eos.entropy_from_internal_energy(n, u)
        c = conserved_from_primitive(eos, v, n, u=u)
    else:
        K = None
        c = conserved_from_primitive(eos, v, T=rng.uniform(0.5, 2.0, m))
    plain = recover_entropy(c.N, c.S, eos, K)
    U = plain.U
    for guess in (U * (1.0 + 1e-3 * rng.normal(size=m)), 1.5 * U, np.zeros(m)):
        p = recover_entropy(c.N, c.S, eos, K, guess=guess)
        for name in ("U", "n", "P", "w", "gamma"):
            a, b = getattr(p, name), getattr(plain, name)
            assert np.max(np.abs(a - b) / np.abs(b)) <= 1e-14, name
        assert np.max(np.abs(p.v - plain.v)) <= 1e-14


def test_leapfrog_steps_equal_with_and_without_the_shortcuts():
    """Five steps of the SR benchmark box (baryon, 2-D): the integrator with its shortcuts
    (recovery guesses, list reuse) against ``SRLeapfrog(warm=False)`` (every evaluation from
    scratch): positions and momenta agree to 1e-12 of their scales, and momentum is conserved
    to 1e-13 in both."""
    pos, vel, N = bench.make_sr_box(400, 2, 5)
    runs = []
    for warm in (True, False):
        sim = Simulation.from_primitives(pos, vel, np.full(N, 1.0 / N), dimension=2,
                                                     K=np.ones(N), box=np.ones(2), periodic=True)
        sim.integrator = SRLeapfrog(warm=warm)
        form, s = sim.formulation, sim.state
        p0 = form.totals(sim.domain, s.positions, s.momenta, s.amounts, s.thermal,
                         s.smoothing_length)["momentum"]
        for _ in range(5):
            sim.step(0.002)
        s = sim.state
        p1 = form.totals(sim.domain, s.positions, s.momenta, s.amounts, s.thermal, s.smoothing_length)
        assert np.max(np.abs(p1["momentum"] - p0)) <= 1e-13 * p1["momentum_scale"]
        k = np.argsort(s.ids)  # (by particle: each run keeps its own cell order)
        runs.append((s.positions[k], s.momenta[k]))
    (ra, Sa), (rb, Sb) = runs
    assert np.max(np.abs(Domain(2, box=[1.0, 1.0], periodic=True).displacement(ra, rb))) <= 1e-12
    assert np.max(np.abs(Sa - Sb)) <= 1e-12 * np.max(np.abs(Sb))


def test_sr_runs_keep_the_cell_order_with_the_same_results():
    """An SR run from particles in random order puts them in the cell order of the neighbour
    search (``keep_cell_order``, as Newtonian runs do), with what its integrator carries
    (permuted, not thrown away: the step after the reordering reuses the last step's end, so
    it costs no more evaluations than the others), and its particles, followed by ``ids``,
    move as in the run that keeps the order given: to 1e-12 of the scales."""
    pos, vel, N = bench.make_sr_box(400, 2, 7)
    shuffle = np.random.default_rng(1).permutation(N)
    runs = {}
    for keep in (True, False):
        sim = Simulation.from_primitives(pos[shuffle], vel[shuffle], np.full(N, 1.0 / N),
                                         dimension=2, K=np.ones(N), box=np.ones(2),
                                         periodic=True)
        sim.keep_cell_order = keep
        form = sim.formulation
        evals = []
        for _ in range(4):
            e0 = form.density_evaluations
            sim.step(0.002)
            evals.append(form.density_evaluations - e0)
        s = sim.state
        k = np.argsort(s.ids)
        runs[keep] = (s.positions[k], s.momenta[k], s.ids.copy(), evals)
    (ra, Sa, ids, ea), (rb, Sb, ids_given, eb) = runs[True], runs[False]
    assert not np.array_equal(ids, ids_given)  # (reordered)
    assert ea[1:] == eb[1:]  # (nothing forgotten at the reordering)
    assert np.max(np.abs(Domain(2, box=[1.0, 1.0], periodic=True).displacement(ra, rb))) <= 1e-12
    assert np.max(np.abs(Sa - Sb)) <= 1e-12 * np.max(np.abs(Sb))


def test_heun_for_ideal_flow_is_second_order_and_conserves_momentum():
    """Heun's method as the explicit alternative for ideal SR flow (entropy form, ``K``
    fixed): ``sum nu S`` is conserved to rounding at every step; the energy ``sum nu e``,
    which the generalised leapfrog keeps bounded, drifts at least at second order (halving
    ``dt`` divides the drift over the same time by >= 3; measured ~9, the leading term of the
    local error changes the energy little in this smooth flow); and the positions approach the
    leapfrog's at second order (ratio ~4)."""
    pos, vel, N = bench.make_sr_box(400, 2, 3)

    def run(integrator, dt, steps):
        sim = Simulation.from_primitives(pos, vel, np.full(N, 1.0 / N), dimension=2,
                                         K=np.ones(N), box=np.ones(2), periodic=True,
                                         integrator=integrator)
        sim.keep_cell_order = False
        form, s = sim.formulation, sim.state
        T0 = form.totals(sim.domain, s.positions, s.momenta, s.amounts, s.thermal,
                         s.smoothing_length)
        for _ in range(steps):
            sim.step(dt)
            s = sim.state
            p = np.asarray(s.amounts)[:, None] * s.momenta
            assert np.max(np.abs(p.sum(axis=0) - T0["momentum"])) <= 1e-13 * T0["momentum_scale"]
        assert np.array_equal(s.thermal, np.ones(N))  # (K stays)
        T1 = form.totals(sim.domain, s.positions, s.momenta, s.amounts, s.thermal,
                         s.smoothing_length)
        return s.positions.copy(), abs(T1["energy"] - T0["energy"]) / abs(T0["energy"])

    dt = 0.004
    ref, _ = run(SRLeapfrog(), dt / 8, 64)
    (r1, e1), (r2, e2) = run(SRHeun(), dt, 8), run(SRHeun(), dt / 2, 16)
    dom = Domain(2, box=[1.0, 1.0], periodic=True)
    d1 = np.max(np.abs(dom.displacement(r1, ref)))
    d2 = np.max(np.abs(dom.displacement(r2, ref)))
    assert e1 <= 1e-6 and e1 / e2 >= 3.0, (e1, e2)
    assert 3.0 <= d1 / d2 <= 5.5, (d1, d2)
