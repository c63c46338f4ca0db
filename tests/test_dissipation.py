"""SPEC §7 and §9 T14: artificial viscosity/conductivity conserve momentum, angular momentum and
energy to rounding, heat every particle non-negatively, and the switch behaves."""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import REFERENCES, matrix

import varsph
from varsph.errors import ConfigError
from varsph.physics.dissipation import Dissipation


def _blob(d, reference, seed=4):
    sim = varsph.problems.get("random_blob").build(dimension=d, n=200, seed=seed,
                                                   reference=reference, viscosity=True,
                                                   velocity=1.0)
    rng = np.random.default_rng(seed)
    sim.state.alpha = rng.uniform(0.1, 1.0, sim.state.n)  # random switch values
    sim.invalidate()
    return sim


@pytest.mark.parametrize("reference", REFERENCES)
@pytest.mark.parametrize("d", [2, 3])
def test_T14_conservation_and_positive_heating(reference, d):
    sim = _blob(d, reference)
    r = sim.rates()
    s = sim.state
    F = s.amounts[:, None] * r.acceleration
    assert np.linalg.norm(F.sum(axis=0)) <= 1e-13 * np.sqrt((F**2).sum(axis=1)).sum()
    tau = np.cross(s.positions, F) if d == 3 else s.positions[:, 0] * F[:, 1] - s.positions[:, 1] * F[:, 0]
    assert np.linalg.norm(np.sum(tau, axis=0)) <= 1e-13 * np.abs(tau).sum()
    kin = s.amounts * np.sum(s.momenta * r.acceleration, axis=1)
    th = s.amounts * r.du_dt
    assert abs(kin.sum() + th.sum()) <= 1e-13 * (np.abs(kin).sum() + np.abs(th).sum())
    cond = s.amounts * r.conduction
    assert abs(cond.sum()) <= 1e-13 * np.abs(cond).sum()
    assert r.viscous_heating.min() >= 0.0
    assert r.viscous_heating.max() > 0.0  # the test state does have approaching pairs


def test_dissipation_vanishes_for_uniform_flow():
    """A uniformly moving, uniform periodic lattice: no viscous force, no heating."""
    n = 64
    x = (np.arange(n) + 0.5) / n
    sim = varsph.Simulation.from_arrays(x, np.full(n, 0.7), 1.0 / n, 1.0, dimension=1, box=[1.0],
                                        periodic=True, dissipation=True)
    r = sim.rates()
    assert np.max(np.abs(r.viscous_heating)) == 0.0
    assert np.max(np.abs(r.conduction)) < 1e-14
    assert np.max(np.abs(r.acceleration)) < 1e-10


def test_switch_rises_in_compression_and_decays_at_rest():
    diss = Dissipation()
    alpha = np.array([0.1, 0.5, 1.0])
    H = np.ones(3)
    c = np.ones(3)
    rate_comp = diss.alpha_rate(alpha, np.array([-50.0, -50.0, -50.0]), H, c)
    rate_rest = diss.alpha_rate(alpha, np.zeros(3), H, c)
    assert rate_comp[0] > 0 and rate_comp[1] > 0 and rate_comp[2] <= 0
    assert rate_rest[0] == 0 and rate_rest[1] < 0 and rate_rest[2] < 0
    assert np.array_equal(diss.clip(np.array([0.0, 2.0])), [0.1, 1.0])


def test_alpha_stays_within_bounds_during_a_shock():
    sim = varsph.problems.get("shock_tube").build(n_left=200, t_end=0.05)
    sim.run(0.05, snapshots=0)
    a = sim.state.alpha
    assert a.min() >= 0.1 and a.max() <= 1.0
    assert a.max() > 3 * 0.1  # the shock raised it well above alpha_min


def test_bad_dissipation_settings():
    with pytest.raises(ConfigError, match="alpha_min=0.5 exceeds alpha_max=0.2"):
        Dissipation(alpha_min=0.5, alpha_max=0.2)
    with pytest.raises(ConfigError, match="alpha_u must be"):
        Dissipation(alpha_u=-1.0)


def _variant(uniform, reference, fixed_h, dissipation, terms):
    """The ``opt`` of the force pass that the case below compiles: its terms and flags."""
    from varsph.engine import smoothing
    from varsph.formulations import newtonian
    from varsph.physics import dissipation as pair_terms

    return (getattr(pair_terms, terms) | (newtonian._MASS_WEIGHTS if reference == "mass" else 0)
            | (smoothing.NO_PSI if fixed_h else 0)
            | (smoothing.EQUAL_H if uniform and fixed_h else 0)
            | (newtonian._EQUAL_ALPHA if uniform and dissipation is not None else 0))


_COMPILED_BY_OTHER_TESTS = {0, 2, 4, 6, 8, 14, 28, 38, 61}
"""Force-pass options (3-D M4) that other default tests compile: the ideal and dissipative
passes of random sets (T3, T14: 0, 2, 4, 6), unequal fixed H (T2: 8, 14), one fixed H with the
mass weight (T4, fixed H kept: 28; ``varsph bench --mode equal``, viscosity alone: 61) and the
mass weight without the switch (``varsph bench``: 38). The cases of other variants (each a
compile of 15-30 s) are ``slow``."""


@pytest.mark.parametrize(*matrix(
    {"uniform": [False, True], "reference": ["mass", "entropy"], "fixed_h": [False, True],
     "dissipation, terms": [(None, "IDEAL"), ({"alpha_u": 0.0}, "VISCOUS"),
                            (True, "DISSIPATIVE")]},
    lambda **case: _variant(**case) in _COMPILED_BY_OTHER_TESTS))
def test_force_pass_variants_equal_the_full_term(dissipation, terms, fixed_h, reference,
                                                 uniform):
    """The force pass compiled without the dissipation terms that are off (no dissipation; no
    conduction) and with the flags that read the masses for the weights (mass reference), 0
    for psi (fixed H), and the particle's own H and alpha for the neighbour's (the same for
    all: a uniform fixed H; no switch) gives the rates of the full, unflagged term, whose
    left-out parts are exact zeros (and whose table columns that a variant does not read are
    left unwritten for it)."""
    from varsph.formulations import newtonian

    base = _blob(3, reference)
    s = base.state
    H = np.full(s.n, s.smoothing_length.mean())
    if not uniform:
        H *= np.random.default_rng(1).uniform(0.9, 1.1, s.n)
    sim = varsph.Simulation.from_arrays(s.positions, s.momenta, s.amounts, base.internal_energy,
                                        dimension=3, dissipation=dissipation, reference=reference,
                                        fixed_h=fixed_h, smoothing_length=H if fixed_h else None)
    if dissipation is not None:
        sim.state.alpha = np.full(s.n, 0.7) if uniform else s.alpha
    fast = sim.rates()
    # the variant the state's evaluation ran (the columns its table wrote)
    chosen = newtonian._force_options(sim.formulation.dissipation, fast.x, fast.z,
                                      sim.state.amounts, fast.smoothing, sim.state.alpha)
    assert chosen == _variant(uniform, reference, fixed_h, dissipation, terms)
    sim.formulation.full_force_table = True  # (the full term, every column written)
    sim.invalidate()
    ref = sim.rates()
    scale = np.abs(ref.acceleration).max()
    assert np.abs(fast.acceleration - ref.acceleration).max() < 1e-13 * scale
    assert np.abs(fast.du_dt - ref.du_dt).max() < 1e-13 * np.abs(ref.du_dt).max()
