"""Boost-invariant 2+1-D Milne formulation (SPEC_MILNE §2, §6, §9-§10: M2, M3, M4, M6, M6b).

Reference values are those of the verified reference implementation (SPEC_MILNE §9); the
bounds are §10's.
"""

from __future__ import annotations

import numpy as np
import pytest

from varsph.engine.geometry import Domain, milne
from varsph.errors import ConfigError
from varsph.exact import bjorken_temperature
from varsph.formulations.milne import HBARC, MilneFormulation
from varsph.integrators import SRLeapfrog
from varsph.problems import get
from varsph.problems.bjorken import cooling_ratio, temperatures_by_id
from varsph.problems.gubser import errors_against_exact
from varsph.simulation import Simulation
from varsph.state import State
from varsph.validate import run_validation


def _blob(dx=0.3, R=1.5, tau0=1.0, jitter=0.2, seed=3, h_tolerance=1e-10):
    """An open Gubser blob at ``tau0`` with jittered positions (a generic configuration)."""
    sim = get("gubser").build(dx=dx, R=R, tau0=tau0)
    s = sim.state
    rng = np.random.default_rng(seed)
    pos = s.positions + jitter * dx * rng.uniform(-1.0, 1.0, s.positions.shape)
    form = MilneFormulation(h_tolerance=h_tolerance)
    v = sim.rates().v
    S, _, H = form.initial_conditions(sim.domain, pos, v, s.amounts, None, s.smoothing_length,
                                      t=tau0)
    return form, sim.domain, pos, S, s.amounts.copy(), H


def _tau_step(sim: Simulation, tau: float) -> None:
    while sim.state.time < tau - 1e-12:
        sim.step(min(sim.dt, tau - sim.state.time))


@pytest.mark.parametrize("generic", [False, True], ids=["x=z=nu", "x=nu*random"])
def test_forces_and_power_are_derivatives_of_the_hamiltonian(generic):
    """M1 by central differences (the complex-step check of the reference is sharper), for
    ``x = z = nu`` and for a generic volume weight: with
    ``H(q, S, tau) = sum nu e``, ``nu dS/dtau = -dH/dq`` (the factor ``tau`` of §2.2), and the
    explicit ``dH/dtau`` at fixed ``(q, p)`` equals ``rates.power = -sum nu P / sigma*``
    (§2.3); the instantaneous sums (M2): ``sum nu dS/dtau``, the torque and
    ``sum nu de/dtau - dH/dtau`` vanish to rounding."""
    tau = 1.3
    form, dom, pos, S, nu, H = _blob(h_tolerance=1e-14)
    # (generic weights, SPEC §3.2: a frozen volume weight x, the constraint weight z = nu)
    x = nu * np.random.default_rng(8).uniform(0.7, 1.3, nu.size) if generic else None
    rates = form.evaluate(dom, pos, S, nu, None, H, x=x, t=tau)

    def ham(p=pos, t=tau):
        return form.hamiltonian(dom, p, S, nu, None, rates.smoothing_length, x=x, t=t)

    F = nu[:, None] * rates.dS_dt
    delta = 1e-5
    for a in (0, 7, len(nu) // 2):
        for k in range(2):
            up, dn = pos.copy(), pos.copy()
            up[a, k] += delta
            dn[a, k] -= delta
            fd = -(ham(up) - ham(dn)) / (2.0 * delta)
            assert abs(fd - F[a, k]) <= 1e-6 * np.max(np.abs(F)), (a, k, fd, F[a, k])
    dH_dtau = (ham(t=tau + 1e-5) - ham(t=tau - 1e-5)) / 2e-5
    assert abs(dH_dtau - rates.power) <= 1e-7 * abs(rates.power)
    assert rates.power < 0.0  # (the longitudinal work: H decreases)
    # M2: the instantaneous sums
    scale = np.sum(np.abs(F))
    assert np.max(np.abs(F.sum(axis=0))) <= 1e-13 * scale
    torque = pos[:, 0] * F[:, 1] - pos[:, 1] * F[:, 0]
    assert abs(torque.sum()) <= 1e-13 * np.sum(np.abs(torque))
    pe = nu * rates.de_dt
    assert abs(pe.sum() - rates.power) <= 1e-13 * np.sum(np.abs(pe))


def test_leapfrog_in_extended_phase_space_is_second_order_and_conserves():
    """M3 on an open jittered blob, tau 1 -> 1.2: the error of ``K = H + W`` falls by ~4 when
    ``h`` halves ([3.6, 4.4]), positions self-converge at second order (ratio in [4.5, 5.5]),
    and ``sum nu S`` and ``L_z`` stay to rounding (<= 1e-13) at every step."""
    form, dom, pos, S, nu, H = _blob()

    def run(h):
        state = State(pos.copy(), S.copy(), nu, None, H.copy(), time=1.0)
        sim = Simulation(dom, form, state, integrator=SRLeapfrog(), dt=h)
        sim.keep_cell_order = False
        K0 = sim.diagnostics()
        worst = 0.0
        for _ in range(round(0.2 / h)):
            sim.step(h)
            d = sim.diagnostics()
            worst = max(worst, abs(d["total"] - K0["total"]) / abs(K0["total"]))
            p_scale = K0["momentum_scale"]
            assert np.max(np.abs(d["momentum"] - K0["momentum"])) <= 1e-13 * p_scale
            assert abs(d["angular_momentum"][0] - K0["angular_momentum"][0]) <= \
                1e-13 * K0["angular_momentum_scale"]
        assert sim.state.work > 0.0
        return sim.state.positions.copy(), worst

    (r1, k1), (r2, k2), (r4, _) = run(0.02), run(0.01), run(0.005)
    assert 3.6 <= k1 / k2 <= 4.4, (k1, k2)
    ratio = np.max(np.abs(r1 - r4)) / np.max(np.abs(r2 - r4))
    assert 4.5 <= ratio <= 5.5, ratio


def test_bjorken_lattice_follows_the_exact_cooling_to_rounding():
    """M4: periodic 20 x 20 lattice, T0 = 0.4 GeV, tau 0.6 -> 10 fm with the run's time step
    (``min(0.04 tau, H/4)`` binds): every particle's ``T(tau) / (T(tau0) (tau0/tau)**(1/3))``
    is 1 to <= 1e-12 (reference 2.7e-15), the lattice offset ``|T(tau0)/T0 - 1|`` <= 1e-3
    (8.2e-5) and ``max |K - K0| / H0`` <= 1e-3 (1.5e-4)."""
    sim = get("bjorken").build()
    T0 = temperatures_by_id(sim)
    K0 = sim.diagnostics()["total"]
    worst_K = 0.0
    while sim.state.time < 10.0 - 1e-12:
        sim.step(min(sim.timestep(), 10.0 - sim.state.time))
        worst_K = max(worst_K, abs(sim.diagnostics()["total"] - K0) / abs(K0))
    assert np.max(np.abs(cooling_ratio(sim, T0))) <= 1e-12
    assert np.max(np.abs(HBARC * T0 / 0.4 - 1.0)) <= 1e-3
    assert worst_K <= 1e-3
    exact = bjorken_temperature(0.4, 0.6, 10.0)  # [GeV]: 0.156595 (SPEC_MILNE §7.4)
    assert abs(float(exact) - 0.156595) <= 1e-6
    assert np.max(np.abs(HBARC * sim.rates().w / exact - 1.0)) <= 1e-3  # (the lattice offset)
    assert np.max(np.abs(sim.state.momenta)) <= 1e-12


def _gubser_errors(dx: float, reference: str = "number") -> dict[str, float]:
    sim = get("gubser").build(dx=dx, reference=reference)
    sim.dt = dx / 4.0
    d0 = sim.diagnostics()
    out: dict[str, float] = {}
    for tau in (1.5, 2.0):
        _tau_step(sim, tau)
        for k, v in errors_against_exact(sim).items():
            out[f"{k}_{tau}"] = v
    d = sim.diagnostics()
    out["K"] = abs(d["total"] - d0["total"]) / abs(d0["total"])
    out["momentum"] = float(np.max(np.abs(d["momentum"]))) / d["momentum_scale"]
    return out


@pytest.mark.parametrize("reference", ["base", "number"])
def test_ideal_gubser_dx_0_1(reference):
    """M6 at dx = 0.1 fm (N = 2828, h = dx/4): T against the exact solution in the core at
    tau = 1.5 and 2 fm and on the ring r = 2 +- 0.1 at 2 fm, u^r on the ring at 1.5 fm, the
    energy balance K and the momentum. ``base`` (x = z = nu) is the scheme of the reference
    implementation and reproduces its values (7.26e-3 / 1.94e-2; 5.63e-3; 2.58e-3; 2.2e-5;
    3e-17); ``number`` (x = z = 1, the problems' default) measured 1.51e-2 at tau = 2 in the
    core, 1.82e-3 on the ring, 1.81e-3 in u^r and 2.2e-5 in K. The bounds fail for the scheme
    without the factor tau (u^r 4.0e-2, K 2.1e-2) or without grad-h (K 3.0e-4)."""
    e = _gubser_errors(0.1, reference)
    assert e["T_core_1.5"] <= 1.2e-2 and e["T_core_2.0"] <= 3e-2, e
    assert e["T_ring_2.0"] <= 8e-3, e
    assert e["u_ring_1.5"] <= 6e-3, e
    assert e["K"] <= 1e-4, e
    assert e["momentum"] <= 1e-13, e
    if reference == "base":  # (the reference implementation's numbers, SPEC_MILNE §9)
        assert e["T_core_2.0"] == pytest.approx(1.94e-2, rel=0.02), e
        assert e["T_ring_2.0"] == pytest.approx(5.63e-3, rel=0.02), e


def test_ideal_gubser_dx_0_05_converges():
    """M6b at dx = 0.05 fm (N = 11304), the default ``number`` weights: core and ring errors
    at tau = 2 fm and the order of the core error between dx 0.1 and 0.05 (measured 5.95e-3,
    1.27e-3, 1.34; the reference implementation 7.2e-3, 1.6e-3, 1.44)."""
    coarse, fine = _gubser_errors(0.1), _gubser_errors(0.05)
    assert fine["T_core_2.0"] <= 1.2e-2 and fine["T_ring_2.0"] <= 3e-3, fine
    order = np.log2(coarse["T_core_2.0"] / fine["T_core_2.0"])
    assert order >= 1.2, (coarse, fine, order)


def test_snapshot_restart_continues_bit_for_bit(tmp_path):
    """A Milne run restarted from a snapshot (tau, the work integral W and the integrator with
    its settings kept) continues as the uninterrupted run, bit for bit."""
    full = get("gubser").build(dx=0.3, R=1.5, t_end=1.2)
    full.integrator = SRLeapfrog(tol=1e-12)  # (a setting the restart must keep)
    full.invalidate()
    full.run(1.2, tmp_path / "a", snapshots=2)
    half = Simulation.from_snapshot(tmp_path / "a" / "snapshot_0001.h5")
    assert half.state.time == pytest.approx(1.1) and half.state.work > 0.0
    assert isinstance(half.integrator, SRLeapfrog) and half.integrator.tol == 1e-12
    assert half.formulation.regime == "milne"
    half.run(1.2, tmp_path / "b", snapshots=1)
    assert half.state.work == full.state.work
    assert np.array_equal(half.state.positions, full.state.positions)
    assert np.array_equal(half.state.momenta, full.state.momenta)


def test_bad_input_is_refused():
    form = MilneFormulation()
    pos = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]])
    state = State(pos, np.zeros_like(pos), np.ones(3), None, np.full(3, 0.3), time=1.0)
    with pytest.raises(ConfigError, match="Milne coordinates"):
        Simulation(Domain(2), form, state)
    bad = State(pos, np.zeros_like(pos), np.ones(3), None, np.full(3, 0.3), time=0.0)
    with pytest.raises(ConfigError, match="tau > 0"):
        Simulation(milne(2), form, bad)
    with pytest.raises(ConfigError, match="t_end"):
        get("bjorken").build(tau0=1.0, t_end=0.5)
    with pytest.raises(ConfigError, match="reference"):
        get("gubser").build(reference="energy")
    with pytest.raises(ConfigError, match="eos"):
        get("bjorken").build(eos="nonsense")
    with pytest.raises(ConfigError, match="conformal"):
        get("gubser").build(eos="hotqcd")
    with pytest.raises(ConfigError, match="h_fraction"):
        MilneFormulation(h_fraction=0.0)


def test_snapshot_fields_are_in_gev_and_fm():
    sim = get("bjorken").build(n=8, T0=0.3)
    f = sim.snapshot_fields()
    T = f["Temperature"]
    assert np.allclose(T, 0.3, rtol=1e-3)
    s = f["EntropyDensity"]
    f_c = 13.8997  # (eps = f T^4, s = 4/3 f T^3 with T in 1/fm)
    assert np.allclose(s, 4.0 / 3.0 * f_c * (T / HBARC) ** 3, rtol=1e-4)
    assert np.allclose(f["EnergyDensity"], 0.75 * s * T, rtol=1e-12)  # (eps = 3/4 T s)
    assert f["Velocities"].shape == (64, 2)


def test_validate_bjorken_writes_its_report_and_figure(tmp_path):
    """``varsph validate bjorken`` (quick): the report's table holds the M4 ratio and the
    T(tau) figure is written."""
    report = run_validation(["bjorken"], "quick", tmp_path)
    text = report.read_text()
    assert "bjorken" in text and "max |T/(T(tau0)(tau0/tau)^(1/3)) - 1|" in text
    assert (tmp_path / "bjorken_T_tau.png").stat().st_size > 0


def test_varsph_run_writes_the_plots(tmp_path):
    """``varsph run gubser`` and ``varsph run heavy_ion`` (coarse) write snapshots and their
    temperature maps; an initial temperature above the QCD table is refused."""
    from varsph.cli import main

    assert main(["run", "gubser", "--set", "dx=0.3", "--set", "R=1.5", "--set", "t_end=1.1",
                 "--out", str(tmp_path / "g"), "-q"]) == 0
    assert (tmp_path / "g" / "final.png").stat().st_size > 0
    assert main(["run", "heavy_ion", "--set", "dx=0.5", "--set", "t_end=0.8", "--set",
                 "eos=hotqcd", "--out", str(tmp_path / "h"), "-q"]) == 0
    assert (tmp_path / "h" / "final.png").stat().st_size > 0
    snap = Simulation.from_snapshot(tmp_path / "h" / "snapshot_0005.h5")
    assert snap.notes["npart"] > 0 and snap.formulation.eos.name == "hotqcd"
    with pytest.raises(ConfigError, match="above the hotqcd EOS table"):
        get("bjorken").build(eos="hotqcd", T0=1.5, n=6)


def test_frozen_weights_keep_the_references_constraint_weight():
    """The leapfrog evaluates with the volume weights frozen at the start of a step: those
    evaluations are the plain ones (the same x and the reference's own z: ones for
    ``number``), so the rates a step integrates are those the outputs report."""
    sim = get("gubser").build(dx=0.3, R=1.5)
    form, s = sim.formulation, sim.state
    assert form.reference.name == "number"
    x, _, sm = form.prepare(sim.domain, s.positions, s.momenta, s.amounts, None,
                            s.smoothing_length, t=s.time)
    frozen = form.evaluate(sim.domain, s.positions, s.momenta, s.amounts, None,
                           s.smoothing_length, x=x, t=s.time)
    plain = form.evaluate(sim.domain, s.positions, s.momenta, s.amounts, None,
                          s.smoothing_length, t=s.time)
    assert np.allclose(frozen.dS_dt, plain.dS_dt, rtol=0, atol=1e-13 * np.abs(plain.dS_dt).max())
    assert np.allclose(frozen.w, plain.w, rtol=1e-13)
