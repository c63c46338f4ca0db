"""Special-relativistic problems through the Simulation run loop: sound speed (T11), restarts,
conservation, the exact wall-shock jump, and named errors for bad input."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import varsph
from varsph import problems
from varsph.errors import ConfigError, StateError
from varsph.problems import sr_acoustic_wave, sr_shock_tube


@pytest.mark.parametrize("base, c_s", [("baryon", 0.690066), ("entropy", 1.0 / math.sqrt(3.0))])
def test_T11_relativistic_sound_speed_within_half_percent(base, c_s):
    """VALIDATION R4: the measured wave speed matches c_s^2 = Gamma P / (n w) (or 1/3) to 0.5 %."""
    sim = problems.get("sr_acoustic_wave").build(base=base)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c, exact = sr_acoustic_wave.measure_sound_speed(sim)
    assert exact == pytest.approx(c_s, rel=1e-6)
    assert abs(c / exact - 1.0) < 5e-3
    assert sim.log.max_drift("momentum_drift") < 1e-13
    assert sim.log.max_drift("energy_drift") < 1e-10  # symplectic leapfrog, smooth flow


def test_sr_restart_is_bit_identical(tmp_path):
    p = problems.get("sr_acoustic_wave")
    p.build(n=64).run(1.0, tmp_path / "A", snapshots=4)
    sim = varsph.Simulation.from_snapshot(tmp_path / "A" / "snapshot_0002.h5")
    assert type(sim).__name__ == "Simulation"
    assert sim.formulation.regime == "relativistic"
    sim.run(1.0, tmp_path / "B")
    a = varsph.load(tmp_path / "A" / "snapshot_0004.h5")
    b = varsph.load(tmp_path / "B" / "snapshot_0004.h5")
    for key, arr in a.fields.items():
        assert np.array_equal(arr, b.fields[key]), key


def test_sr_tube_initial_state_and_ideal_conservation():
    """Equal nu per particle; the lab density reproduces W rho on both sides; ideal flow (no
    viscosity) conserves sum nu S and sum nu (e - 1) over 50 steps of the generalised leapfrog."""
    sim = problems.get("sr_shock_tube").build(n_left=400, viscosity=False, vx_left=0.5)
    f = sim.snapshot_fields()
    x = f["Coordinates"][:, 0]
    assert np.ptp(sim.state.amounts) == 0.0
    W = 1.0 / math.sqrt(1.0 - 0.25)
    far_left = (x > 0.1) & (x < 0.4)
    # the kernel sum over a 1-D lattice with M4, eta = 2.4 differs from 1/dx by 0.17 %
    assert np.allclose(f["LabDensity"][far_left], W * 10.0 * 1.0017, rtol=5e-4)
    assert np.allclose(f["Velocities"][far_left, 0], 0.5, rtol=1e-10)
    for _ in range(50):
        sim.step()
    t = sim.diagnostics()
    sim.log.record(sim.state.step, sim.state.time, 0.0, t)
    assert sim.log.max_drift("momentum_drift") < 1e-13
    assert sim.log.max_drift("energy_drift") < 1e-6


def test_wall_jump_conditions():
    """The exact post-shock state of the wall shock: u = W0 - 1, rho = rho0 (Gamma W0 + 1)/(Gamma - 1)
    for a cold inflow (VALIDATION R3)."""
    for W0 in (2.0, 10.0, 100.0, 1000.0):
        jump = sr_shock_tube.wall_jump({"W0": W0, "rho0": 1.0, "P_over_rho": 1e-12, "gamma": 5.0 / 3.0})
        assert jump["internal_energy"] == pytest.approx(W0 - 1.0, rel=1e-6)
        assert jump["density"] == pytest.approx((5.0 / 3.0 * W0 + 1.0) / (2.0 / 3.0), rel=1e-6)


@pytest.mark.parametrize("name, params, message", [
    ("sr_shock_tube", {"vx_left": 1.0}, "speed must be < 1"),
    ("sr_shock_tube", {"vx_left": 0.8, "vt_left": 0.7}, "speed must be < 1"),
    ("sr_shock_tube", {"P_left": -1.0}, "P_left must be finite and >= 0"),
    ("sr_shock_tube", {"rho_right": 0.0}, "rho_right must be positive"),
    ("sr_shock_tube", {"gamma": 2.5}, r"gamma must be in \(1, 2\]"),
    ("sr_shock_tube", {"vt_left": 0.3}, "needs dimension = 2"),
    ("sr_shock_tube", {"reference": "mass", "viscosity": False}, "unknown SR reference 'mass'"),
    ("sr_wall_shock", {"W0": 0.5}, "W0 must be >= 1.0001"),
    ("sr_acoustic_wave", {"base": "baryons"}, "base must be 'baryon' or 'entropy'"),
])
def test_bad_sr_input_names_the_parameter(name, params, message):
    with pytest.raises(ConfigError, match=message):
        problems.get(name).build(**params)


def test_superluminal_state_stops_the_run(tmp_path):
    """A state that cannot be recovered stops the run naming the particle, after writing the last
    good snapshot."""
    sim = problems.get("sr_acoustic_wave").build(n=32)
    sim.run(0.05, tmp_path)
    sim.state.momenta[5, 0] = np.nan  # corrupt one particle's momentum
    sim.invalidate()
    with pytest.raises(StateError, match="particle 5"):
        sim.run(0.2, tmp_path)


def test_marti_muller_1():
    """VALIDATION R1 at n_left = 500 (1100 particles in the tube, 2200 with its mirror), t = 0.4:
    the shell density peak within 5 % of 5.071, L1 errors bounded, sum nu S and sum nu e conserved
    to rounding with the SR viscosity on. Measured: L1(rho) 0.051, L1(v) 4.5e-3, L1(P) 0.042,
    peak 1.012 x 5.071."""
    sim = problems.get("sr_shock_tube").build(n_left=500)
    sim.run(0.4, snapshots=0, diagnostics_every=20)
    err = sr_shock_tube.l1_errors(sim)
    assert abs(sr_shock_tube.shell_peak(sim) / 5.071 - 1.0) < 0.05
    assert err["rho"] < 0.07 and err["v"] < 0.01 and err["P"] < 0.06
    assert sim.log.max_drift("momentum_drift") < 1e-13
    assert sim.log.max_drift("energy_drift") < 1e-13


@pytest.mark.slow
@pytest.mark.parametrize("W0", [2.0, 10.0, 30.0, 100.0, 150.0, 1000.0, 1e4])
def test_wall_shock_jump_within_2_percent(W0):
    """VALIDATION R3 through the problem (defaults: dual energy on, eta = 1e-3; no conduction):
    density and specific internal energy next to the wall within 2 % of the jump conditions, the
    inflow ahead of the shock (0.52 < x < 0.62 at t = 0.5) still at gamma = W0 within 1 %, and
    sum nu S, sum nu e to rounding. Measured (n = 400, 1 thread, 13-30 s each): W0 = 2: -0.48 %,
    +0.77 % (3262 steps); 10: -0.43 %, +0.68 % (1834); 30: -0.52 %, +0.78 % (1530); 100: -0.64 %,
    +0.91 % (1419); 150: -0.68 %, +0.95 % (1404); 1000: -0.88 %, +1.16 % (1378); 1e4: -1.12 %,
    +1.40 % (1387); gamma / W0 = 1.0000 upstream. Without the dual-energy switch W0 >= 50 stops
    with an unrecoverable cold inflow state; without the time-step bound on the change of u
    (``RelativisticFormulation._enthalpy_limit``) W0 >= 150 stops in the first steps with e < 1."""
    sim = problems.get("sr_wall_shock").build(W0=W0)
    sim.run(sim.parameters["t_end"], snapshots=0, diagnostics_every=50)
    m = sr_shock_tube.measure_wall(sim)
    assert abs(m["density_error"]) < 0.02 and abs(m["internal_energy_error"]) < 0.02
    x = sim.state.positions[:, 0]
    ahead = (x > 0.52) & (x < 0.62)
    assert ahead.sum() > 10
    assert np.allclose(sim.rates().lorentz[ahead], W0, rtol=0.01)
    assert sim.log.max_drift("momentum_drift") < 1e-13
    assert sim.log.max_drift("energy_drift") < 1e-13
    assert sim.state.entropy is not None and sim.rates().primitives.form.any()


@pytest.mark.slow
@pytest.mark.parametrize("W0", [2.0, 10.0, 100.0])
def test_wall_shock_with_conduction(W0):
    """With the conductivity on (alpha_u = 1) the wall state still meets the jump within 2 %.
    Measured (n = 400, 1 thread): W0 = 2: -0.40 %, +0.63 % (2364 steps); 10: -0.39 %, +0.61 %
    (1314); 100: -0.76 %, +0.97 % (1339; -0.65 % and -0.73 % with the positions perturbed by
    1e-14). Known defect, why it is off by default: from W0 = 100 on the conduction heats the
    cold inflow ahead of the shock, a precursor faster than c that leaves the inflow at gamma ~ 10
    and 6 (W0 = 100, 1000) by t = 0.5 (energy per particle is conserved, so the wall state is
    right); W0 = 150 and 200 stop late (t = 0.21, 0.50) with e < 1 where that precursor reaches
    the vacuum edge (x = 0 = 2). W0 = 1000 is not tested: its outcome depends on rounding (the
    density off by 2.3 % as built, 0.9 % and 1.0 % with positions perturbed by 1e-14, a stop at
    t = 0.39 with e < 1 for a third perturbation)."""
    sim = problems.get("sr_wall_shock").build(W0=W0, alpha_u=1.0)
    sim.run(sim.parameters["t_end"], snapshots=0, diagnostics_every=50)
    m = sr_shock_tube.measure_wall(sim)
    assert abs(m["density_error"]) < 0.02 and abs(m["internal_energy_error"]) < 0.02
    assert sim.log.max_drift("momentum_drift") < 1e-13
    assert sim.log.max_drift("energy_drift") < 1e-13


def test_wall_shock_dual_energy_restart_is_bit_identical(tmp_path):
    """The dual-energy K travels in the restart arrays: W0 = 100, 100 particles, 40 steps in two
    halves equal 40 steps in one run, bit for bit."""
    p = problems.get("sr_wall_shock")
    sim = p.build(W0=100.0, n=100)
    t = 0.01
    sim.run(t, tmp_path / "A", snapshots=2)
    b = varsph.Simulation.from_snapshot(tmp_path / "A" / "snapshot_0001.h5")
    assert b.state.entropy is not None and b.formulation.dual_energy == 1e-3
    b.run(t, tmp_path / "B")
    ra = varsph.load(tmp_path / "A" / "snapshot_0002.h5")
    rb = varsph.load(tmp_path / "B" / "snapshot_0002.h5")
    for key, arr in ra.fields.items():
        assert np.array_equal(arr, rb.fields[key]), key


def test_transverse_velocity_slab():
    """A 2-D slab carries the transverse velocity: far from the interface v_y stays at vt_right
    and sum nu S (both components) is conserved to rounding with the viscosity on."""
    sim = problems.get("sr_shock_tube").build(dimension=2, n_left=60, layers=6, vt_right=0.5,
                                              P_right=0.01)
    sim.run(0.01, snapshots=0, diagnostics_every=1)
    f = sim.snapshot_fields()
    x = f["Coordinates"][:, 0]
    far = (x > 0.8) & (x < 0.95)
    assert np.allclose(f["Velocities"][far, 1], 0.5, atol=1e-9)
    assert sim.log.max_drift("momentum_drift") < 1e-13
