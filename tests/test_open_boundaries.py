"""Open tube ends (issue "accuracy", item 1): zones of held particles that keep the far-field
states (varsph.boundaries, varsph.problems._tube), Newtonian and SR.

Measured (2-core AMD EPYC, M4): Sod n_left = 400: L1(rho) 4.0086e-3 open and mirrored (the
same to 1e-11); RZP bulk-motion tube (SR, t = 0.4) L1(rho) over |x - 0.5| <= 0.4: 8.5e-3 at
n_left = 400, 4.94e-3 at 800 (mirrored: 0.163); Toro 123 (t = 0.15, n_left = 400): L1(rho)
2.7e-3 open, 0.62 mirrored. Momentum with what the held particles absorbed: drift <= 7e-16.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import varsph
from varsph.boundaries import OpenBoundary
from varsph.errors import ConfigError, StateError
from varsph.problems import shock_tube, sr_shock_tube
from varsph.state import State

RZP = {"rho_left": 1.0, "vx_left": 0.5, "P_left": 1.0, "rho_right": 0.125, "P_right": 0.1}
TORO_123 = {"rho_left": 1.0, "v_left": -2.0, "P_left": 0.4, "rho_right": 1.0, "v_right": 2.0,
            "P_right": 0.4, "t_end": 0.15}


def _quiet_build(name, **params):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (a default tube must not warn)
        return varsph.problems.get(name).build(**params)


def _rzp_l1(sim):
    """L1(rho) over |x - 0.5| <= 0.4 (the issue's window)."""
    x = sim.state.positions[:, 0]
    return sr_shock_tube.l1_errors(sim, np.abs(x - 0.5) <= 0.4)["rho"]


@pytest.mark.parametrize("name, params", [
    ("shock_tube", {"rho_left": 1.0, "rho_right": 1.0, "P_left": 1.0, "P_right": 1.0,
                    "v_left": 0.5, "v_right": 0.5, "n_left": 100}),
    ("sr_shock_tube", {"rho_left": 1.0, "rho_right": 1.0, "P_left": 1.0, "P_right": 1.0,
                       "vx_left": 0.5, "vx_right": 0.5, "n_left": 100, "t_end": 0.2}),
])
def test_uniform_flow_passes_the_open_ends_unchanged(name, params):
    """A uniform flow through the open tube: the particles enter from the left zone (released
    at x = 0) and leave to the right, and the flow stays uniform to rounding."""
    sim = _quiet_build(name, **params)
    n_held0 = int(sim.state.held().sum())
    sim.run(0.2, snapshots=0, diagnostics_every=10)
    r = sim.rates()
    x = sim.state.positions[:, 0]
    held = sim.state.held()
    assert int(held.sum()) < n_held0  # (some were released: inflow)
    assert not held[(x >= 0.0) & (x < 1.0)].any()
    if name == "shock_tube":
        rho, v = r.density, sim.state.momenta[:, 0]
    else:
        rho, v = r.n, r.v[:, 0]
    live = ~held
    rho_inner = rho[live & (x > 0.05) & (x < 1.05)]
    assert np.max(np.abs(rho_inner / np.median(rho_inner) - 1.0)) < 1e-10
    assert np.max(np.abs(v[live] - 0.5)) < 1e-10
    assert sim.log.max_drift("momentum_drift") < 1e-13


@pytest.fixture(scope="module")
def sod_pair():
    out = {}
    for boundary in ("open", "mirrored"):
        sim = _quiet_build("shock_tube", n_left=400, boundary=boundary)
        sim.run(0.2, snapshots=0, diagnostics_every=10)
        out[boundary] = sim
    return out


def test_open_sod_matches_the_mirrored_tube(sod_pair):
    """Sod's waves do not reach the ends by t = 0.2: the open tube (half the particles) gives
    the mirrored tube's solution inside the tube: the same to 1e-8 away from the ends (different
    particle sets and sums), and its L1 errors to 1e-6 (measured 7e-8: the shock's smoothed
    foot, 0.15 ahead of x = 1, feels the wall or the held zone beyond it at rounding level)."""
    op, mi = sod_pair["open"], sod_pair["mirrored"]
    e_open, e_mirr = shock_tube.l1_errors(op), shock_tube.l1_errors(mi)
    for k in ("rho", "v", "P"):
        assert e_open[k] == pytest.approx(e_mirr[k], rel=1e-6)
    sel = []
    for sim in (op, mi):
        x = sim.state.positions[:, 0]
        keep = shock_tube.in_tube(sim) & (x < 0.9)
        order = np.argsort(x[keep])
        sel.append((x[keep][order], sim.rates().density[keep][order]))
    assert sel[0][0].shape == sel[1][0].shape
    assert np.max(np.abs(sel[0][0] - sel[1][0])) < 1e-8
    assert np.max(np.abs(sel[0][1] - sel[1][1])) < 1e-8
    assert op.state.n < 0.6 * mi.state.n


def test_open_sod_conserves_momentum_with_what_the_ends_absorb(sod_pair):
    """The tube's momentum grows by (P_left - P_right) t (the pressures on its ends); the held
    zones absorb the opposite, so the totals with it are conserved to rounding."""
    sim = sod_pair["open"]
    J = sim.state.boundary_momentum
    assert J is not None and J[0] == pytest.approx(-(1.0 - 0.1) * 0.2, rel=1e-9)
    assert sim.log.max_drift("momentum_drift") < 1e-14
    assert sim.log.max_drift("energy_drift") < 1e-4  # (the leapfrog's, as for the mirrored)
    assert sod_pair["mirrored"].state.boundary_momentum is None


def test_rzp_bulk_motion_tube_is_the_riemann_problem():
    """The mildly relativistic tube with bulk motion (RZP 2003) at n_left = 400: L1(rho) over
    |x - 0.5| <= 0.4 measured 8.5e-3 (the mirrored tube: 0.163, from its wall's rarefaction);
    momentum and energy (energy form, Heun) with what the ends absorb to rounding."""
    sim = _quiet_build("sr_shock_tube", n_left=400, **RZP)
    sim.run(0.4, snapshots=0, diagnostics_every=10)
    assert _rzp_l1(sim) <= 1.0e-2
    assert sim.log.max_drift("momentum_drift") < 1e-13
    assert sim.log.max_drift("energy_drift") < 1e-12


@pytest.mark.slow
def test_rzp_bulk_motion_tube_at_800():
    """Issue target: L1(rho) <= 5e-3 over |x - 0.5| <= 0.4 at n_left = 800 (measured 4.94e-3)."""
    sim = _quiet_build("sr_shock_tube", n_left=800, **RZP)
    sim.run(0.4, snapshots=0, diagnostics_every=10)
    assert _rzp_l1(sim) <= 5.0e-3


def test_toro_123_through_the_open_tube():
    """Toro's 123 problem (two rarefactions, near vacuum in the middle) at n_left = 200: the
    exact solution over the whole tube (measured L1 of rho, v, P: 5.8e-3, 5.4e-3, 2.3e-3; at
    n_left = 400 L1(rho) 2.7e-3; the mirrored tube's walls make it 0.62)."""
    sim = _quiet_build("shock_tube", n_left=200, **TORO_123)
    sim.run(0.15, snapshots=0, diagnostics_every=10)
    err = shock_tube.l1_errors(sim)
    assert err["rho"] <= 8e-3 and err["v"] <= 8e-3 and err["P"] <= 3.5e-3
    assert sim.log.max_drift("momentum_drift") < 1e-13
    rho_min = sim.rates().density[shock_tube.in_tube(sim)].min()
    assert 0.0 < rho_min < 0.05  # (exact: 0.0219 in the middle)


def test_mirrored_tube_with_bulk_motion_warns_and_masks_the_exact_solution():
    """The mirrored tube's wall starts a rarefaction into the moving left state at t = 0; its
    head moves at (v + c) / (1 + v c) (c^2 = Gamma P / (rho h)): the problem warns and the exact
    solution is drawn only ahead of it."""
    with pytest.warns(UserWarning, match="the left wall starts a wave at t = 0"):
        sim = varsph.problems.get("sr_shock_tube").build(n_left=200, boundary="mirrored", **RZP)
    p = sim.parameters
    c = math.sqrt((5.0 / 3.0) * 1.0 / (1.0 * 3.5))
    head = (0.5 + c) / (1.0 + 0.5 * c)
    a, b = sr_shock_tube.tube_validity(p).interval(0.4)
    assert a == pytest.approx(0.4 * head, abs=2e-5) and b == math.inf
    x = np.linspace(0.0, 1.0, 101)
    ex = sr_shock_tube.exact_tube(p, x, 0.4)
    assert np.isnan(ex["density"][x < 0.35]).all()
    assert np.isfinite(ex["density"][x > 0.36]).all()


def test_open_tube_warns_when_a_wave_reaches_an_end():
    """Sod's shock (speed 1.7522) reaches the right end at t = 0.5 / 1.7522 = 0.2854."""
    with pytest.warns(UserWarning, match=r"a wave reaches the right end at t = 0\.285"):
        sim = varsph.problems.get("shock_tube").build(n_left=160, t_end=0.4)
    v = shock_tube.tube_validity(sim.parameters)
    assert v.t_hit[1] == pytest.approx(0.5 / 1.75216, rel=1e-4)
    # rarefaction head at -c_L = -1.1832: reaches x = 0 at t = 0.4226
    assert v.t_hit[0] == pytest.approx(0.5 / math.sqrt(1.4), rel=1e-4)
    a, b = v.interval(0.4)
    assert a == -math.inf and b < 1.0
    assert np.isnan(shock_tube.exact_tube(sim.parameters, np.array([0.99]), 0.4)["density"]).all()


def test_restart_of_an_open_tube_repeats_the_run(tmp_path):
    """Held particles, the boundary and what the ends absorbed go through a snapshot: the
    restarted run continues bit for bit (same compiled code, same machine)."""
    params = dict(n_left=200, **RZP, t_end=0.2)
    full = _quiet_build("sr_shock_tube", **params)
    full.run(0.2, tmp_path / "a", snapshots=2)
    half = varsph.Simulation.from_snapshot(tmp_path / "a" / "snapshot_0001.h5")
    assert half.boundary == OpenBoundary(0, 0.0, 1.0)
    assert half.state.held() is not None and half.state.boundary_momentum is not None
    half.run(0.2, tmp_path / "a", snapshots=2)
    np.testing.assert_array_equal(half.state.positions, full.state.positions)
    np.testing.assert_array_equal(half.state.momenta, full.state.momenta)
    np.testing.assert_array_equal(half.state.held_velocity, full.state.held_velocity)
    np.testing.assert_array_equal(half.state.boundary_momentum, full.state.boundary_momentum)
    assert "Held" in varsph.io.load(tmp_path / "a" / "snapshot_0002.h5").fields


def test_bad_boundary_input():
    with pytest.raises(ConfigError, match="boundary must be one of open, mirrored"):
        varsph.problems.get("shock_tube").build(boundary="periodic")
    with pytest.raises(ConfigError, match="boundary must be one of open, mirrored"):
        varsph.problems.get("sr_shock_tube").build(boundary="walls")
    with pytest.raises(ConfigError, match="lower < upper"):
        OpenBoundary(0, 1.0, 0.0)
    dom = varsph.engine.geometry.Domain(1)
    s = State(np.zeros((2, 1)), np.zeros((2, 1)), np.ones(2), np.ones(2), np.ones(2),
              held_velocity=np.zeros((2, 2)))
    with pytest.raises(StateError, match=r"held_velocity must have shape \(2, 1\)"):
        s.validate(dom)
    s.held_velocity = np.array([[0.5, np.nan], [np.nan, np.nan]]).reshape(2, 2)
    dom2 = varsph.engine.geometry.Domain(2)
    s2 = State(np.zeros((2, 2)), np.zeros((2, 2)), np.ones(2), np.ones(2), np.ones(2),
               held_velocity=s.held_velocity)
    with pytest.raises(StateError, match="particle 0: held_velocity must be finite"):
        s2.validate(dom2)
