"""The viscosity switches (issue 29 item 3): the Cullen & Dehnen (2010) option
(``switch = "cullen_dehnen"``) next to Morris-Monaghan (``True``) and a constant alpha
(``False``). Its pair terms are those of SPEC §7, so momentum and energy stay exact to rounding
and the heating ``>= 0``; its indicator stays at ``alpha_min`` in a steady shear flow and rises
at a shock. Long runs (Kelvin-Helmholtz growth, Gresho at n = 48) are ``slow``; the measured
tables are in docs/dissipation.md (``benchmarks/switches.py``)."""

from __future__ import annotations

import numpy as np
import pytest

import varsph
from varsph.errors import ConfigError
from varsph.formulations.newtonian import NewtonianFormulation
from varsph.physics.dissipation import Dissipation, cullen_dehnen_local, switch_value

CD = "cullen_dehnen"


def test_switch_values_and_errors():
    assert switch_value(True) is True and switch_value("false") is False
    assert switch_value("Morris-Monaghan") is True and switch_value("constant") is False
    assert Dissipation(switch="cullen-dehnen").switch == CD
    assert Dissipation().to_dict()["switch"] is True  # (the default is unchanged)
    with pytest.raises(ConfigError, match="switch must be true .* or 'cullen_dehnen'"):
        Dissipation(switch="balsara")
    with pytest.raises(ConfigError, match="switch must be"):
        varsph.problems.get("shock_tube").build(n_left=20, switch="nope")
    # old configurations stay valid, the new value is a problem parameter
    p = varsph.problems.get("shock_tube").resolve(switch="false")
    assert p["switch"] is False
    assert varsph.problems.get("shock_tube").resolve(switch=CD)["switch"] == CD
    # the regimes without the gradients refuse it by name
    with pytest.raises(ConfigError, match="Cullen-Dehnen switch needs"):
        Dissipation(switch=CD).alpha_rate(np.ones(2), np.zeros(2), np.ones(2), np.ones(2))


def test_restart_rebuilds_the_switch():
    form = NewtonianFormulation(dimension=2, dissipation=Dissipation(switch=CD, alpha_min=0.0))
    again = NewtonianFormulation.from_dict(form.to_dict(), 2)
    assert again.dissipation == form.dissipation and again.dissipation.cullen_dehnen


def test_indicator_is_exact_for_linear_fields():
    """``cullen_dehnen_local`` on the sums of exactly linear fields: ``V = grad v`` and
    ``A = grad a`` are recovered, ``D_t div v = tr A - tr(V V)`` and the limiter follow."""
    rng = np.random.default_rng(3)
    D = rng.normal(size=(3, 3))
    D = D @ D.T + 3 * np.eye(3)
    V = rng.normal(size=(3, 3))
    A = rng.normal(size=(3, 3))
    sums = np.concatenate([D.ravel(), (V @ D).ravel(), (A @ D).ravel()])[None, :]
    al, dv, dd, xi = cullen_dehnen_local(sums, np.zeros(1), np.ones(1), np.ones(1), 1.0, 3)
    assert abs(dv[0] - np.trace(V)) < 1e-12
    assert abs(dd[0] - (np.trace(A) - np.trace(V @ V))) < 1e-11
    S = 0.5 * (V + V.T) - np.trace(V) / 3 * np.eye(3)
    f = 2 * np.trace(V)
    assert abs(xi[0] - f * f / (f * f + np.sum(S * S))) < 1e-12
    Aa = xi[0] * max(-dd[0], 0.0)
    assert abs(al[0] - Aa / (Aa + 1.0)) < 1e-12


def _blob(d, seed=4):
    sim = varsph.problems.get("random_blob").build(dimension=d, n=200, seed=seed, viscosity=True,
                                                   velocity=1.0, switch=CD)
    sim.state.alpha = np.random.default_rng(seed).uniform(0.1, 1.0, sim.state.n)
    sim.invalidate()
    return sim


@pytest.mark.parametrize("d", [2])
def test_conservation_and_positive_heating(d):
    sim = _blob(d)
    r = sim.rates()
    s = sim.state
    F = s.amounts[:, None] * r.acceleration
    assert np.linalg.norm(F.sum(axis=0)) <= 1e-12 * np.sqrt((F**2).sum(axis=1)).sum()
    kin = s.amounts * np.sum(s.momenta * r.acceleration, axis=1)
    th = s.amounts * r.du_dt
    assert abs(kin.sum() + th.sum()) <= 1e-12 * (np.abs(kin).sum() + np.abs(th).sum())
    cond = s.amounts * r.conduction
    assert abs(cond.sum()) <= 1e-12 * np.abs(cond).sum()
    assert r.viscous_heating.min() >= 0.0 and r.viscous_heating.max() > 0.0
    assert np.all((r.alpha_loc >= 0.0) & (r.alpha_loc <= 1.0)) and np.all(np.isfinite(r.dalpha_dt))


def test_momentum_and_heating_over_a_run():
    """Colliding streams in a periodic 1-D box (two shocks at x = 1/2, a rarefaction pair at
    x = 0) with the new switch: total momentum stays at its start to 1e-12 of sum m |v|, no
    particle is ever cooled by the viscosity, and alpha rises above alpha_min."""
    n = 200
    x = (np.arange(n) + 0.5) / n
    v = np.where(x < 0.5, 0.5, -0.5) + 0.01 * np.sin(2 * np.pi * x)
    sim = varsph.Simulation.from_arrays(x, v, 1.0 / n, 1.0, dimension=1, box=[1.0],
                                        periodic=True, dissipation={"switch": CD})
    p0 = float(np.sum(sim.state.amounts * sim.state.momenta[:, 0]))
    scale = float(np.sum(sim.state.amounts * np.abs(sim.state.momenta[:, 0])))
    worst = [0.0, 0.0]

    def check(s):
        r = s.rates()
        worst[0] = min(worst[0], float(r.viscous_heating.min()))
        p = float(np.sum(s.state.amounts * s.state.momenta[:, 0]))
        worst[1] = max(worst[1], abs(p - p0) / scale)

    sim.run(0.1, snapshots=0, diagnostics_every=10**9, callback=check)
    assert worst[0] >= 0.0
    assert worst[1] < 1e-12
    assert sim.state.alpha.max() > 0.2  # (measured 0.28)


def test_alpha_stays_at_min_in_shear_but_rises_at_a_shock():
    """Gresho (a steady shear flow, n = 24, t = 0.3): alpha stays within 0.03 of alpha_min with
    the new switch, its mean within 1e-3 (measured: max 0.116, mean 0.10005; Morris-Monaghan
    0.153 and 0.115); Sod: it rises to > 0.3 at the shock."""
    g = varsph.problems.get("gresho").build(n=24, viscosity=True, switch=CD)
    g.run(0.3, snapshots=0, diagnostics_every=10**9)
    assert g.state.alpha.max() - 0.1 < 0.03
    assert g.state.alpha.mean() - 0.1 < 1e-3
    sod = varsph.problems.get("shock_tube").build(n_left=200, switch=CD, t_end=0.1)
    sod.run(0.1, snapshots=0, diagnostics_every=10**9)
    a, x = sod.state.alpha, sod.state.positions[:, 0]
    assert a.max() > 0.3
    # where it rose: the shock (x ~ 0.5 + 1.75 t), not the rarefaction
    assert abs(x[np.argmax(a)] - (0.5 + 1.752 * 0.1)) < 0.03


def test_sod_l1_with_the_new_switch():
    """Sod, n_left = 200, t = 0.2: L1(rho) <= 7.3e-3 (measured 7.06e-3; Morris-Monaghan
    7.31e-3)."""
    from varsph.problems.shock_tube import l1_errors

    sim = varsph.problems.get("shock_tube").build(n_left=200, switch=CD)
    sim.run(0.2, snapshots=0, diagnostics_every=10**9)
    assert l1_errors(sim)["rho"] <= 7.3e-3


@pytest.mark.slow
def test_gresho_n48_not_worse_than_morris_monaghan():
    from varsph.problems.gresho import l1_vphi

    out = {}
    for sw in (True, CD):
        sim = varsph.problems.get("gresho").build(n=48, viscosity=True, switch=sw)
        sim.run(1.0, snapshots=0, diagnostics_every=10**9)
        out[sw] = l1_vphi(sim)
    assert out[CD] <= 1.01 * out[True]  # measured 0.0973 against 0.0957-0.098


@pytest.mark.slow
def test_kelvin_helmholtz_grows_at_n64():
    from varsph.problems.kelvin_helmholtz import growth_curve, growth_time

    sim = varsph.problems.get("kelvin_helmholtz").build(n=64, switch=CD)
    t, a = growth_curve(sim, 1.5, samples=30)
    assert growth_time(t, a, 0.5, 1.5) < 0.8  # measured 0.65 (Morris-Monaghan 0.89)


def test_sr_formulation_refuses_the_newtonian_switch():
    """The Cullen-Dehnen indicator is written for the Newtonian formulation: an SR run with it
    is refused when it is built, naming the switch."""
    with pytest.raises(ConfigError, match="switch = 'cullen_dehnen' is written for the Newtonian"):
        varsph.problems.get("sr_shock_tube").build(n_left=200, switch="cullen_dehnen")
