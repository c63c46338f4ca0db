"""SPEC §9 T7-T10: leapfrog conservation, energy-error order, reversibility, sound speed."""

from __future__ import annotations

import pytest
from _helpers import REFERENCES, max_energy_error, reversal_error

import varsph
from varsph.problems.acoustic_wave import measure_sound_speed

# References whose thermal variable is the (constant) entropy: KDK is symplectic and reversible.
VARIATIONAL = ["mass", "number", "entropy"]


@pytest.mark.parametrize("reference", REFERENCES)
@pytest.mark.parametrize("d", [2, 3])
def test_T7_momentum_and_angular_momentum_over_1000_steps(reference, d):
    sim = varsph.problems.get("random_blob").build(dimension=d, n=200 if d == 2 else 150,
                                                   reference=reference)
    sim.dt = 1e-3
    sim.run(1.0, snapshots=0, diagnostics_every=50)
    assert sim.state.step == 1000
    assert sim.log.max_drift("momentum_drift") <= 1e-13
    assert sim.log.max_drift("angular_momentum_drift") <= 1e-12


@pytest.mark.parametrize("reference", REFERENCES)
@pytest.mark.parametrize("d", [2, 3])
def test_T8_energy_error_scales_as_dt_squared(reference, d):
    """Entropy-form weights: symplectic KDK; energy weight: KDK with predictor (SPEC §8)."""
    e1 = max_energy_error(d, reference, 4e-3)
    e2 = max_energy_error(d, reference, 2e-3)
    assert 3.6 <= e1 / e2 <= 4.4


@pytest.mark.parametrize("reference", VARIATIONAL)
@pytest.mark.parametrize("d", [1, 2, 3])
def test_T9_time_reversibility(reference, d):
    dr, dv = reversal_error(d, reference)
    assert dr <= 1e-10
    assert dv <= 1e-10


@pytest.mark.parametrize("reference", REFERENCES)
def test_T10_sound_speed_1d(reference):
    sim = varsph.problems.get("acoustic_wave").build(dimension=1, n=200, reference=reference)
    c, cs = measure_sound_speed(sim)
    assert abs(c / cs - 1.0) < 5e-3


@pytest.mark.parametrize("d", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_T10_sound_speed_multi_d(d):
    """2-D/3-D lattices: Wendland C4 with eta = 3.6 keeps lattice-sum errors below 1 %. (The
    Wendland C4 passes are compiled for these cases alone, 3 variants a dimension: 3-D is
    ``slow``.)"""
    sim = varsph.problems.get("acoustic_wave").build(dimension=d, n=48 if d == 2 else 24,
                                                     layers=10 if d == 2 else 8, kernel="WC4",
                                                     eta=3.6, lattice="cubic")
    c, cs = measure_sound_speed(sim)
    assert abs(c / cs - 1.0) < 1e-2


def test_fixed_smoothing_lengths_stay_fixed_through_steps():
    """With ``fixed_h`` the prescribed H is kept: the drift's H guess (from the velocity
    divergence, for the H solve) is not applied."""
    import numpy as np

    from varsph import Simulation
    from varsph.bench import make_box

    pos, vel, n = make_box(512, seed=3)
    vel = vel - 0.5 * (pos - 0.5)  # (a converging flow: div v < 0 everywhere)
    H = np.full(n, 2.4 / 8)
    sim = Simulation.from_arrays(pos, vel, 1.0 / n, 1.5, dimension=3, box=np.ones(3),
                                 periodic=True, fixed_h=True, smoothing_length=H, dt=1e-3)
    for _ in range(3):
        sim.step()
    assert np.array_equal(sim.state.smoothing_length, H)
    assert np.array_equal(sim.rates().smoothing_length, H)
