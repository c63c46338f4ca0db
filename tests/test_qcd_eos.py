"""The QCD equation of state (SPEC_MILNE §5, §10 M7-M8): HotQCD 2014 against the reference
values, the joined EOS's thermodynamic consistency, the ln-s table against it, the recovery
with the table, and Bjorken flow with it."""

from __future__ import annotations

import numpy as np
import pytest

from varsph.errors import ConfigError
from varsph.physics.eos import HBARC
from varsph.physics.qcd_eos import JOIN_WINDOW, JoinedQCD, TabulatedEOS, hadron_gas, hotqcd, qcd_eos
from varsph.physics.recovery import recover_entropy
from varsph.problems import get

# SPEC_MILNE §5.5 (equal to latqcdtools to the digits shown)
_T = np.array([0.10, 0.15, 0.20, 0.30, 0.50])
_HOTQCD = {
    "p": [0.272887, 0.655982, 1.622363, 3.081906, 4.169155],
    "e": [1.236542, 4.076370, 8.914648, 12.198468, 13.934352],
    "s": [1.509429, 4.732353, 10.537011, 15.280373, 18.103507],
    "cs2": [0.206297, 0.144685, 0.219576, 0.282254, 0.313003],
}


@pytest.fixture(scope="module")
def joined():
    return JoinedQCD()


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    import os
    os.environ.setdefault("VARSPH_CACHE", str(tmp_path_factory.mktemp("cache")))
    return qcd_eos("hotqcd")


def test_hotqcd_matches_the_reference_values():
    """M8: the own HotQCD 2014 equals the §5.5 table (latqcdtools) to its 6 digits, and
    ``ds/dT`` of the analytic form equals a complex-free central difference."""
    h = hotqcd(_T)
    for k, ref in _HOTQCD.items():
        assert np.max(np.abs(h[k] - np.asarray(ref))) <= 6e-7, k
    T = np.linspace(0.13, 0.6, 50)
    d = 1e-6
    P = lambda t: hotqcd(t)["p"] * t**4  # noqa: E731
    s = hotqcd(T)["s"] * T**3
    assert np.max(np.abs((P(T + d) - P(T - d)) / (2 * d) / s - 1.0)) <= 1e-8


def test_hadron_gas_is_an_ideal_gas_of_pdg_hadrons():
    """The HRG at low T is dominated by pions (three of mass ~0.137 GeV); ``s/T**3`` of a
    massless boson is ``2 pi**2 / 45`` each, a bound it stays below; ``P/T**4`` at 0.15 GeV is
    within 3 % of the UrQMD species list of §5.5 (0.660744: the PDG list has more states)."""
    m = np.array([0.1349768, 0.13957, 0.13957])
    pions = hadron_gas(np.array([0.05]), (m, np.ones(3), np.ones(3)))
    assert pions["s"][0] < 3 * 2 * np.pi**2 / 45
    full = hadron_gas(np.array([0.15]))
    assert abs(full["p"][0] / 0.660744 - 1.0) <= 0.03
    # the Bessel series equals a direct integral for one species
    from scipy.integrate import quad
    T, mass = 0.15, 0.7755
    P = quad(lambda k: k**2 * np.log1p(-np.exp(-np.sqrt(k * k + mass * mass) / T)), 0, 20)[0]
    P *= -3 * T / (2 * np.pi**2)
    one = hadron_gas(np.array([T]), (np.array([mass]), np.array([3.0]), np.array([1.0])))
    assert one["p"][0] * T**4 == pytest.approx(P, rel=1e-10)


def test_joined_eos_is_thermodynamically_consistent(joined):
    """M8: ``dP/dT = s`` (central differences) to <= 1e-6 and ``(T s - P) / eps = 1`` to
    <= 1e-14 over 0.06-0.9 GeV; HotQCD above the window, the hadron gas below it."""
    T = np.geomspace(0.06, 0.9, 3000)
    th = joined(T)
    d = 1e-5
    P = lambda t: joined(t)["p"] * t**4  # noqa: E731
    assert np.max(np.abs((P(T + d) - P(T - d)) / (2 * d) / (th["s"] * T**3) - 1.0)) <= 1e-6
    assert np.max(np.abs((th["s"] - th["p"]) / th["e"] - 1.0)) <= 1e-14
    low = T < 0.16
    assert np.allclose(th["I"][low], hadron_gas(T[low])["I"], rtol=1e-6)
    high = T > 0.21
    assert np.allclose(th["I"][high], hotqcd(T[high])["I"], rtol=1e-6)
    assert np.all(th["cs2"] > 0.1) and np.all(th["cs2"] < 1.0 / 3.0)
    # (the trace anomaly rises through the window, so c_s^2 has no spurious maximum there:
    # matching 4 derivatives, as the Duke EOS does, gave a bump to 0.22 at 0.19 GeV)
    window = (T > 0.166) & (T < 0.3)
    assert np.all(np.diff(th["cs2"][window]) > 0.0)
    assert np.all(th["dI_dlnT"][(T > 0.165) & (T < 0.2)] > 0.0)


def test_table_against_the_eos(joined, table):
    """M8: the ln-s table's T, P and c_s**2 against the joined EOS over 0.061-0.949 GeV
    (bounds 1e-9, 1e-9, 1e-7; SPEC_MILNE §10), the continuations outside it, and the cache."""
    T = np.geomspace(0.061, 0.949, 20000)
    th = joined(T)
    s = th["s"] * (T / HBARC) ** 3
    assert np.max(np.abs(table.temperature(s) * HBARC / T - 1.0)) <= 1e-9
    assert np.max(np.abs(table.pressure_of_entropy(s) / (th["p"] * (T / HBARC) ** 4) - 1.0)) <= 1e-9
    assert np.max(np.abs(table.sound_speed(s) ** 2 / th["cs2"] - 1.0)) <= 1e-7
    # below the table: T and P continuous, the first law, P and T -> 0 with s
    x0 = table.x0
    s_lo = np.exp(x0 - np.array([1e-9, 1.0, 5.0]))
    T_lo, P_lo = table.temperature(s_lo), table.pressure_of_entropy(s_lo)
    assert np.all(np.diff(T_lo) < 0) and np.all(P_lo > 0)
    assert T_lo[0] == pytest.approx(np.exp(table.lnT[0]), rel=1e-8)
    ds = 1e-7 * s_lo[1]
    dP = table.pressure_of_entropy(s_lo[1] + ds) - table.pressure_of_entropy(s_lo[1] - ds)
    dT = table.temperature(s_lo[1] + ds) - table.temperature(s_lo[1] - ds)
    assert dP / dT == pytest.approx(s_lo[1], rel=1e-6)
    # above: conformal
    s_hi = np.exp(x0 + table.dx * (table.nodes - 1)) * np.array([1.0, 8.0])
    T_hi = table.temperature(s_hi)
    assert T_hi[1] / T_hi[0] == pytest.approx(2.0, rel=1e-12)
    again = qcd_eos("hotqcd")  # (from the cache)
    assert np.array_equal(again.tab, table.tab)
    with pytest.raises(ConfigError, match="unknown QCD EOS"):
        qcd_eos("nonsense")
    with pytest.raises(ConfigError, match="window"):
        JoinedQCD(window=(0.2, 0.1))
    with pytest.raises(ConfigError, match="nodes"):
        TabulatedEOS("x", 0.0, 0.1, np.zeros(2), np.ones(2), np.zeros(2), np.ones(2))


def test_recovery_with_the_table_round_trips(table):
    """M7: entropy-form recovery through the table, U up to 1e4 and T in 0.07-0.9 GeV, 2-D:
    ``U`` (as ``gamma |v|``), ``T`` and ``v`` to <= 1e-13 relative."""
    rng = np.random.default_rng(4)
    n = 4000
    T = np.exp(rng.uniform(np.log(0.07), np.log(0.9), n)) / HBARC
    U = np.exp(rng.uniform(np.log(1e-6), np.log(1e4), n))
    phi = rng.uniform(0, 2 * np.pi, n)
    gam = np.sqrt(1 + U * U)
    v = (U / gam)[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    s = table.entropy_density(T)
    T_in = table.temperature(s)  # (the table's own T(s))
    N = gam * s
    S = (gam * T_in)[:, None] * v
    prim = recover_entropy(N, S, table)
    U_out = prim.gamma * np.sqrt(np.sum(prim.v**2, axis=1))
    assert np.max(np.abs(U_out / U - 1.0)) <= 1e-13
    assert np.max(np.abs(prim.T / T_in - 1.0)) <= 1e-13
    assert np.max(np.abs(prim.v - v)) <= 1e-13


def test_bjorken_with_the_lattice_eos():
    """Bjorken flow with the QCD EOS: ``s tau`` of every particle stays constant to rounding
    (the exact solution for any EOS), ``T = T(s)`` of the table, K = H + W to the time-step
    error; the lattice EOS cools more slowly than the conformal gas."""
    sim = get("bjorken").build(eos="hotqcd", n=10)
    r = sim.rates()
    s0 = np.empty(sim.state.n)
    s0[sim.ids] = r.n
    K0 = sim.diagnostics()["total"]
    sim.run(5.0, snapshots=0)
    r = sim.rates()
    assert np.max(np.abs(r.n * 5.0 / (s0[sim.ids] * 0.6) - 1.0)) <= 1e-12
    assert np.max(np.abs(sim.formulation.eos.temperature(r.n) / r.w - 1.0)) <= 1e-15
    assert abs(sim.diagnostics()["total"] - K0) <= 1e-3 * abs(K0)
    conformal = get("bjorken").build(n=10)
    conformal.run(5.0, snapshots=0)
    assert r.w.mean() > conformal.rates().w.mean()


def test_join_window_as_a_problem_parameter():
    """The Milne problems take the join window as eos_T_A, eos_T_B [GeV]: the default is the
    EOS's own (the same cached table), another window builds its own table, whose EOS differs
    inside the windows and only slightly above them, and a bad window names the parameters."""
    default = get("bjorken").build(eos="hotqcd", n=8).formulation.eos
    assert default.info["window"] == list(JOIN_WINDOW)
    wide = get("bjorken").build(eos="hotqcd", n=8, eos_T_A=0.155, eos_T_B=0.22).formulation.eos
    assert wide.info["window"] == [0.155, 0.22]
    s = np.array([default.entropy_density(np.array([T / HBARC]))[0] for T in (0.18, 0.35)])
    T_default, T_wide = default.temperature(s), wide.temperature(s)
    assert abs(T_wide[0] / T_default[0] - 1.0) > 1e-4  # (inside the windows: another join)
    # (above both windows the pressure is the trace anomaly's integral from the hadron gas, so
    # the windows shift it slightly: measured 1.33e-3 in T(s) at 0.35 GeV)
    assert abs(T_wide[1] / T_default[1] - 1.0) < 5e-3
    with pytest.raises(ConfigError, match="eos_T_A = 0.25, eos_T_B = 0.2: join window"):
        get("bjorken").build(eos="hotqcd", eos_T_A=0.25, eos_T_B=0.2)
