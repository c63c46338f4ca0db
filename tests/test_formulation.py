"""SPEC §9 T2-T6 for every reference weight in 1, 2 and 3 dimensions.

The random sets have open boundaries, random masses, internal energies and velocities, so
nothing cancels by symmetry.
"""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import REFERENCES, matrix, random_set, two_particle_pair

import varsph
from varsph.engine.smoothing import constraint_residual

DIMS = [1, 2, 3]


def forces(sim):
    r = sim.rates()
    return sim.state.amounts[:, None] * r.acceleration, r


@pytest.mark.parametrize("reference", REFERENCES)
@pytest.mark.parametrize("d", DIMS)
def test_T3_momentum_and_angular_momentum_sums(reference, d):
    sim = random_set(d, reference, n=150)
    F, _ = forces(sim)
    mag = np.sqrt((F**2).sum(axis=1)).sum()
    assert np.linalg.norm(F.sum(axis=0)) <= 1e-13 * mag
    x = sim.state.positions
    if d == 2:
        tau = x[:, 0] * F[:, 1] - x[:, 1] * F[:, 0]
        assert abs(tau.sum()) <= 1e-13 * np.abs(tau).sum()
    elif d == 3:
        tau = np.cross(x, F)
        assert np.linalg.norm(tau.sum(axis=0)) <= 1e-13 * np.sqrt((tau**2).sum(axis=1)).sum()


@pytest.mark.parametrize("reference", REFERENCES)
@pytest.mark.parametrize("d", DIMS)
def test_T5_continuous_time_energy_rate(reference, d):
    sim = random_set(d, reference, n=150)
    r = sim.rates()
    s = sim.state
    kin = s.amounts * np.sum(s.momenta * r.acceleration, axis=1)
    th = s.amounts * r.du_dt
    assert abs(kin.sum() + th.sum()) <= 1e-13 * (np.abs(kin).sum() + np.abs(th).sum())


@pytest.mark.parametrize("reference", REFERENCES)
@pytest.mark.parametrize("d", DIMS)
def test_T6_smoothing_length_constraint(reference, d):
    sim = random_set(d, reference, n=150)
    r = sim.rates()
    f = sim.formulation
    sm = r.smoothing
    res = constraint_residual(sm.H, sm.n_tilde, r.z, f.eta, d)
    assert res.max() <= 1e-10


# (fixed H: each dimension and reference compiles force and kernel-sum passes of its own, flagged
# psi = 0 and one H for all; the default run keeps 3-D with the mass weight, whose passes other
# default tests compile too)
@pytest.mark.parametrize(*matrix({"d": DIMS, "reference": REFERENCES, "fixed_h": [False, True]},
                                 lambda d, reference, fixed_h: not fixed_h or (d == 3
                                                                               and reference == "mass"),
                                 ids={"fixed_h": ["variable_H", "fixed_H"]}))
def test_T4_force_is_minus_gradient_of_hamiltonian(reference, d, fixed_h):
    """Accelerations equal -dU/dr of the discrete Hamiltonian (central differences, rel 1e-6).

    U = sum m u(rho, A) with x, z and A frozen at their current values (for the energy weight this
    freezes the weights, SPEC §5); H is re-solved at every displaced position unless fixed.
    """
    n = {1: 40, 2: 60, 3: 80}[d]
    sim = random_set(d, reference, n=n, h_tolerance=1e-14, fixed_h=fixed_h)
    F, r = forces(sim)
    s = sim.state
    form = sim.formulation
    H = r.smoothing_length

    def U(pos):
        return form.internal_energy_total(sim.domain, pos, s.amounts, r.x, r.z, r.entropy, H)

    rng = np.random.default_rng(5)
    worst = 0.0
    for a in rng.choice(n, 6, replace=False):
        scale = np.linalg.norm(F[a])
        for k in range(d):
            h = 1e-5 * H[a]
            p = s.positions.copy()
            p[a, k] += h
            up = U(p)
            p[a, k] -= 2 * h
            um = U(p)
            fd = -(up - um) / (2 * h)
            worst = max(worst, abs(fd - F[a, k]) / scale)
    assert worst <= 1e-6


@pytest.mark.parametrize("d, reference, dissipation",
                         [pytest.param(1, "energy", False, marks=pytest.mark.slow),
                          pytest.param(2, "energy", False, marks=pytest.mark.slow),
                          (3, "energy", False), (3, "mass", True),
                          pytest.param(3, "entropy", True, marks=pytest.mark.slow)])
def test_T2_production_pair_forces_are_opposite_to_rounding(d, reference, dissipation):
    """Two particles, each the other's only neighbour (fixed H): the production force pass
    gives the pair's force on ``a`` (computed from ``a``'s side) and on ``b`` (from ``b``'s).

    Each side evaluates the same symmetric expressions (SPEC §5 and §7) in its own order: the
    pass is compiled with fast-math flags (contraction into fused multiply-adds, reassociation),
    so the two forces are opposite to rounding, not bit for bit. With psi = 0 (fixed H) the
    terms of ``Q_a g_a + Q_b g_b`` (and of the viscosity) have one sign, so no cancellation
    magnifies it: ``|F_a + F_b| <= 8 eps |F_a|`` (measured: at most 1.6 eps). (Each case is a
    pass variant of its own, unequal fixed H: psi = 0; the default run keeps the ideal energy
    weight and the dissipative mass weight in 3-D, the others are ``slow``.)"""
    rng = np.random.default_rng(11 + d)
    eps = np.finfo(np.float64).eps
    worst = 0.0
    for _ in range(24):
        pos, H = two_particle_pair(rng, d)
        sim = varsph.Simulation.from_arrays(pos, rng.normal(0.0, 0.5, (2, d)),
                                            rng.uniform(0.5, 1.5, 2), rng.uniform(0.5, 1.5, 2),
                                            dimension=d, reference=reference, fixed_h=True,
                                            smoothing_length=H, dissipation=dissipation)
        if dissipation:
            sim.state.alpha = rng.uniform(0.1, 1.0, 2)
            sim.invalidate()
        F, _ = forces(sim)
        assert np.abs(F[0]).max() > 0.0
        worst = max(worst, float(np.abs(F[0] + F[1]).max() / np.abs(F[0]).max()))
    assert worst <= 8.0 * eps, f"{worst / eps:.2f} eps"


def test_step_rates_do_not_depend_on_the_thread_count():
    """The gather passes split the particles between threads without races: the rates on 2
    threads equal those on 1 to rounding (measured 2.6e-15 relative; the compiled code of the
    two cases differs, so not bit for bit), and the neighbour lists are identical."""
    import numba

    from varsph import problems
    from varsph.engine.threads import n_threads, set_threads

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 threads")
    sim = problems.get("kelvin_helmholtz").build(n=16)
    old = n_threads()
    out = []
    try:
        for t in (1, 2):
            set_threads(t)
            r = sim.formulation.evaluate(sim.domain, sim.state.positions, sim.state.momenta,
                                         sim.state.amounts, sim.state.thermal,
                                         sim.state.smoothing_length, alpha=sim.state.alpha)
            out.append((r.smoothing.lists.off, r.smoothing.lists.nbr, r.acceleration, r.du_dt,
                        r.density, r.smoothing_length,
                        sim.formulation.signal_speed(sim.domain, sim.state.positions,
                                                     sim.state.momenta, r)))
    finally:
        set_threads(old)
    (off1, nbr1, *rates1), (off2, nbr2, *rates2) = out
    assert np.array_equal(off1, off2) and np.array_equal(nbr1, nbr2)
    for a, b in zip(rates1, rates2, strict=True):
        assert np.abs(a - b).max() <= 1e-13 * np.abs(a).max()


def test_signal_speed_equals_pairwise_maximum_and_keeps_nan():
    """The signal-speed pass (a maximum taken on the bits of the floats) equals a brute-force
    maximum over pairs (SPEC §8), and a NaN sound speed comes out as NaN, not hidden."""
    import dataclasses

    from varsph import problems
    from varsph.engine.neighbours import brute_force_pairs

    sim = problems.get("kelvin_helmholtz").build(n=16)
    st = sim.state
    r = sim.formulation.evaluate(sim.domain, st.positions, st.momenta, st.amounts, st.thermal,
                                 st.smoothing_length, alpha=st.alpha)
    got = sim.formulation.signal_speed(sim.domain, st.positions, st.momenta, r)
    H, c, v = r.smoothing_length, r.sound_speed, st.momenta
    pairs = np.array(sorted(brute_force_pairs(sim.domain, st.positions, H)))
    i, j = pairs[:, 0], pairs[:, 1]
    dx = sim.domain.displacement(st.positions[i], st.positions[j])
    rr = np.linalg.norm(dx, axis=1)
    vsig = c[i] + c[j] - 3.0 * np.minimum(0.0, ((v[i] - v[j]) * dx).sum(axis=1) / rr)
    ref = 2.0 * c
    np.maximum.at(ref, i, vsig)
    np.maximum.at(ref, j, vsig)
    assert np.abs(got / ref - 1.0).max() < 1e-13
    bad = c.copy()
    bad[5] = np.copysign(np.nan, -1.0)  # (the sign of the NaNs that arithmetic makes on x86)
    out = sim.formulation.signal_speed(sim.domain, st.positions, v,
                                       dataclasses.replace(r, sound_speed=bad))
    assert np.isnan(out[5]) and np.isnan(out[j[i == 5]]).all()


@pytest.mark.parametrize("derivatives", [True, False])
@pytest.mark.parametrize("with_active", [False, True])
def test_kernel_sums_with_one_weight_array_equal_two(derivatives, with_active):
    """``list_sums`` with ``x is z`` (the mass and number references: one pass for both
    weights) equals the sums of two equal arrays, to rounding; with ``active`` only those rows
    are written."""
    from varsph.engine.geometry import Domain
    from varsph.engine.neighbours import NeighbourLists
    from varsph.engine.smoothing import list_sums

    rng = np.random.default_rng(2)
    n = 600
    x = rng.random((n, 3))
    H = rng.uniform(0.15, 0.25, n)
    z = rng.uniform(0.5, 1.5, n)
    dom = Domain(3, box=[1.0] * 3, periodic=True)
    lists = NeighbourLists.build(dom, x, H)
    active = rng.random(n) < 0.5 if with_active else None
    fill = np.full((n, 4), 7.0)
    one = list_sums(lists, H, z, z, 0, 3, active=active, out=fill.copy(), derivatives=derivatives)
    two = list_sums(lists, H, z, z.copy(), 0, 3, active=active, out=fill.copy(),
                    derivatives=derivatives)
    rows = slice(None) if active is None else active
    assert np.allclose(one[rows], two[rows], rtol=1e-14, atol=0.0)
    if active is not None:
        assert (one[~active] == 7.0).all()
    assert np.abs(one[rows, 0]).min() > 0.0


# ("two uniform": the two-weight pass with the flag, a compile that only this case needs, `slow`)
@pytest.mark.parametrize(*matrix({"weights": ["x is z", "two uniform", "z only", "x varies"],
                                  "derivatives": [True, False]},
                                 lambda weights, derivatives: weights != "two uniform"))
def test_kernel_sums_with_uniform_weights_read_the_slots_own(derivatives, weights):
    """Where every weight has one value (``smoothing._UNIFORM``), ``list_sums`` reads the
    slot's own weights for its neighbours': the pass recorded (``recording_passes``) takes the
    flag exactly then (not where one weight varies, nor with ``uniform_weights=False``), and
    the sums equal those of the pass that gathers them to rounding. The two
    are differently compiled loops under fast-math flags (reassociation, contraction): bit for
    bit on one instruction set (AVX-512), not on another (AVX2), so the bound is 1e-14 of each
    column's largest value."""
    from varsph.engine import smoothing
    from varsph.engine.geometry import Domain
    from varsph.engine.neighbours import NeighbourLists

    rng = np.random.default_rng(3)
    n = 500
    pos = rng.random((n, 3))
    H = rng.uniform(0.15, 0.25, n)
    z = np.full(n, 0.37)
    x = {"x is z": z, "two uniform": np.full(n, 1.9), "z only": None,
         "x varies": rng.uniform(0.5, 1.5, n)}[weights]
    lists = NeighbourLists.build(Domain(3, box=[1.0] * 3, periodic=True), pos, H)
    with smoothing.recording_passes() as log:
        got = smoothing.list_sums(lists, H, z, x, 0, 3, derivatives=derivatives)
        gathered = smoothing.list_sums(lists, H, z, x, 0, 3, derivatives=derivatives,
                                       uniform_weights=False)
    assert [p.uniform for p in log] == [weights != "x varies", False]
    scale = np.abs(gathered).max(axis=0)
    assert (np.abs(got - gathered).max(axis=0) <= 1e-14 * scale).all()
    assert np.abs(got[:, 0]).min() > 0.0


# (3-D entropy: a force pass variant, dissipation without the switch, no other default test compiles)
@pytest.mark.parametrize(*matrix({"d": [1, 3], "reference": ["mass", "entropy"]},
                                 lambda d, reference: d == 1 or reference == "mass"))
def test_search_lists_kept_give_the_rates_of_compacted_lists(reference, d):
    """Below ``smoothing._COMPACT_ABOVE`` particles (``smoothing.compacting_above`` sets it:
    never, always) the H solve's lists keep the candidates of
    the search radius (``lists_wider``): they hold more entries than the pairs within
    ``max(H_a, H_b)``, the step's rates (acceleration, du/dt, density, H, signal speed, with
    viscosity and conduction) equal those over the compacted lists to rounding, and the pair
    list ``si``, ``sj`` and ``n_pairs`` are exactly the pairs within ``max(H_a, H_b)``."""
    from varsph.engine import smoothing

    sim = random_set(d, reference, n=300, dissipation=True)
    s = sim.state
    out = {}
    for above in (10**9, 0):  # (kept; compacted)
        with smoothing.compacting_above(above):
            r = sim.formulation.evaluate(sim.domain, s.positions, s.momenta, s.amounts,
                                         s.thermal, s.smoothing_length, alpha=s.alpha)
            sig = sim.formulation.signal_speed(sim.domain, s.positions, s.momenta, r)
        out[above] = (r, sig)
    (wide, sig_w), (exact, sig_e) = out[10**9], out[0]
    assert wide.smoothing.lists_wider and not exact.smoothing.lists_wider
    assert wide.smoothing.lists.nbr.size > exact.smoothing.lists.nbr.size
    for a, b in ((wide.acceleration, exact.acceleration), (wide.du_dt, exact.du_dt),
                 (wide.density, exact.density), (wide.smoothing_length, exact.smoothing_length),
                 (sig_w, sig_e)):
        assert np.abs(a - b).max() <= 1e-13 * np.abs(b).max()
    sm = wide.smoothing
    x, H = s.positions, sm.H
    i, j = np.triu_indices(x.shape[0], 1)
    dx = x[i] - x[j]  # (open boundaries)
    inside = (dx**2).sum(axis=1) < np.maximum(H[i], H[j]) ** 2
    expect = set(zip(i[inside].tolist(), j[inside].tolist(), strict=True))
    assert set(zip(sm.pi.tolist(), sm.pj.tolist(), strict=True)) == expect
    assert sm.n_pairs == exact.smoothing.n_pairs == len(expect)


@pytest.mark.parametrize("guess", ["perturbed", "solved"])
@pytest.mark.parametrize("reference", ["mass", "energy"])
@pytest.mark.parametrize("d", [1, 3])
def test_h_solve_sums_are_those_at_the_returned_H(reference, d, guess):
    """Slots whose last Newton correction is at rounding level keep the ``H`` of their last
    sums and skip the closing pass (``smoothing._CLOSED``): the solve's ``y``, ``n_tilde``,
    ``Omega`` and ``psi`` are still exactly the sums at the ``H`` it returns (a pass over all
    slots, same lists: bit for bit), for one weight array (mass) and two (energy), and the
    constraint holds to rounding. From a perturbed guess the closing pass runs over fewer than
    all slots; from the solved ``H`` it does not run."""
    from varsph.engine import smoothing

    sim = random_set(d, reference, n=300)
    s, f = sim.state, sim.formulation
    x, z = f.reference.weights(s.amounts, s.thermal, sim.internal_energy, f.gamma)
    H0 = f.smooth(sim.domain, s.positions, x, z, s.smoothing_length).H
    rng = np.random.default_rng(5)
    start = H0 * (1.0 + 1e-4 * rng.uniform(-1.0, 1.0, H0.size)) if guess == "perturbed" else H0
    with smoothing.recording_passes() as log:
        sm = smoothing.solve_smoothing_length(sim.domain, s.positions, x, z, start, f.kernel.id,
                                              f.eta, tol=f.h_tolerance)
    calls = [p.slots for p in log]  # (the slots each pass of the solve summed)
    again = smoothing.resum(sm, x, z, f.kernel.id, d)
    for name in ("y", "n_tilde", "omega", "psi"):
        assert np.array_equal(getattr(sm, name), getattr(again, name)), name
    assert constraint_residual(sm.H, sm.n_tilde, z, f.eta, d).max() <= 1e-13
    assert np.abs(sm.H / H0 - 1.0).max() <= 1e-13
    if guess == "perturbed":
        assert sm.iterations >= 3 and len(calls) == sm.iterations + 1
        assert 0 < calls[-1] < 0.5 * H0.size  # (the closing pass: most slots closed)
    else:
        assert len(calls) == sm.iterations  # (every slot closed: no closing pass)
