"""SPEC §7 (SR viscosity, conductivity, switch), §6.4 energy form and §8 (Heun RK2) for SR runs.

Random states come from ``test_relativistic.sr_random_set`` (open boundaries, Lorentz factors up to
10, solid-body rotation), converted to the energy form with
:meth:`RelativisticFormulation.initial_conditions`. The wall shock is SPEC §9 T15 with ``W0 = 2``.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_relativistic import sr_random_set

from varsph.engine.evaluation import evaluate
from varsph.engine.geometry import Domain
from varsph.engine.kernels import kernel_F
from varsph.errors import ConfigError
from varsph.formulations.relativistic import RelativisticFormulation
from varsph.integrators import SRHeun, SRLeapfrog, sr_integrator
from varsph.physics.dissipation import Dissipation, dissipation_pair, sr_dissipation_pair
from varsph.physics.eos import SRIdealGas
from varsph.state import State

NO_DISSIPATION = Dissipation(alpha_min=0.0, alpha_max=0.0, switch=False, alpha_u=0.0)


def energy_form_set(d: int, base: str, n: int = 80, seed: int = 3,
                    dissipation: Dissipation | None = None, **kw):
    """``sr_random_set`` in the energy form: ``(form, domain, state)``, random ``alpha``."""
    ideal, dom, st = sr_random_set(d, base, "base", n=n, seed=seed, **kw)
    v = ideal.evaluate(dom, st.positions, st.momenta, st.amounts, st.thermal, st.smoothing_length).v
    diss = Dissipation() if dissipation is None else dissipation
    form = RelativisticFormulation(kernel="M4", dimension=d, base=base, dissipation=diss)
    S, th, H = form.initial_conditions(dom, st.positions, v, st.amounts, st.thermal, st.smoothing_length)
    alpha = np.random.default_rng(seed).uniform(diss.alpha_min, diss.alpha_max, st.amounts.shape[0])
    return form, dom, State(st.positions, S, st.amounts, th, H, alpha=alpha)


def rates(form, dom, st):
    return evaluate(form, dom, st)


# ------------------------------------------------------------------- pair term, T2 / T14


@pytest.mark.parametrize("d", [pytest.param(1, marks=pytest.mark.slow), 2, 3])  # (1-D: see T2)
def test_pair_terms_antisymmetric_and_heating_nonnegative(d):
    """Two particles (fixed H; the production force pass, SPEC §7): the viscous heating is the
    same on both (``nu_a heating_a = nu_b heating_b``) and ``>= 0``, the conduction and the
    momentum and energy rates are opposite, to rounding: each side is computed from its own
    particle under fast-math flags (contraction), so the bound is 8 eps of the pair's scale
    (``|F|``; ``|F| max |v| + |q|`` for the energy; the viscous terms have one sign)."""
    from test_relativistic import two_particle_rates

    rng = np.random.default_rng(2)
    eps = np.finfo(np.float64).eps
    n_heated = 0
    for _ in range(120):
        st, r = two_particle_rates(d, rng, "baryon", Dissipation())
        F = st.amounts[:, None] * r.dS_dt
        E = st.amounts * r.de_dt
        heat = st.amounts * r.viscous_heating
        q = st.amounts * r.conduction
        f = np.abs(F[0]).max()
        assert np.abs(F[0] + F[1]).max() <= 8.0 * eps * f
        assert abs(E[0] + E[1]) <= 8.0 * eps * (f * np.abs(r.v).max() + abs(q[0]))
        assert abs(q[0] + q[1]) <= 8.0 * eps * abs(q[0])
        assert heat.min() >= 0.0 and abs(heat[0] - heat[1]) <= 8.0 * eps * heat.max()
        n_heated += heat[0] > 0.0
    assert 20 < n_heated < 100  # (about half of the random pairs approach)


@pytest.mark.parametrize("base", ["baryon", "entropy"])
@pytest.mark.parametrize("d", [2, 3])
def test_heating_nonnegative_and_conservation_random_states(base, d):
    """SPEC §7/T14: per-particle viscous heating >= 0 on random relativistic states (gamma up
    to 10, five seeds); sum nu dS/dt, sum nu r x dS/dt, sum nu de/dt and sum nu conduction vanish
    (1e-13 relative); the heating equals (de/dt - v . dS/dt) of the viscosity."""
    worst = np.inf
    for seed in range(5):
        form, dom, st = energy_form_set(d, base, seed=seed)
        r = rates(form, dom, st)
        assert r.lorentz.max() > 9.0
        worst = min(worst, float(r.viscous_heating.min()))
        assert r.viscous_heating.max() > 0.0
        F = st.amounts[:, None] * r.dS_dt
        assert np.linalg.norm(F.sum(axis=0)) <= 1e-13 * np.linalg.norm(F, axis=1).sum()
        x = st.positions
        tau = x[:, 0] * F[:, 1] - x[:, 1] * F[:, 0] if d == 2 else np.cross(x, F)
        tau = np.atleast_2d(tau.T).T
        assert np.linalg.norm(tau.sum(axis=0)) <= 1e-13 * np.linalg.norm(tau, axis=1).sum()
        E = st.amounts * r.de_dt
        assert abs(E.sum()) <= 1e-13 * np.abs(E).sum()
        C = st.amounts * r.conduction
        assert abs(C.sum()) <= 1e-13 * np.abs(C).sum()
        assert np.array_equal(r.dthermal_dt, r.de_dt)
        # the ideal part alone (alpha = alpha_u = 0) and the viscous part by difference
        ideal = RelativisticFormulation(kernel="M4", dimension=d, base=base, dissipation=NO_DISSIPATION)
        r0 = ideal.evaluate(dom, st.positions, st.momenta, st.amounts, st.thermal,
                            st.smoothing_length, alpha=np.zeros(st.amounts.size))
        assert np.all(r0.viscous_heating == 0.0) and np.all(r0.conduction == 0.0)
        dS = r.dS_dt - r0.dS_dt
        de = r.de_dt - r0.de_dt - r.conduction
        heat = de - np.sum(r.v * dS, axis=1)
        scale = np.abs(de) + np.abs(np.sum(r.v * dS, axis=1)) + np.abs(r0.de_dt)
        assert np.max(np.abs(heat - r.viscous_heating) / scale) <= 1e-9
    assert worst >= 0.0


def test_energy_form_rates_equal_entropy_form_without_dissipation():
    """With alpha = alpha_u = 0 the energy form's rates are the entropy form's (same state)."""
    for base in ("baryon", "entropy"):
        ideal, dom, st = sr_random_set(2, base, "base", n=80)
        form = RelativisticFormulation(kernel="M4", dimension=2, base=base, dissipation=NO_DISSIPATION)
        v = ideal.evaluate(dom, st.positions, st.momenta, st.amounts, st.thermal, st.smoothing_length).v
        S, th, H = form.initial_conditions(dom, st.positions, v, st.amounts, st.thermal, st.smoothing_length)
        assert np.max(np.abs(S - st.momenta)) <= 1e-13 * np.max(np.abs(st.momenta))
        r_s = ideal.evaluate(dom, st.positions, S, st.amounts, st.thermal, H)
        r_e = form.evaluate(dom, st.positions, S, st.amounts, th, H, alpha=np.zeros(st.amounts.size))
        assert np.max(np.abs(r_e.v - r_s.v)) <= 1e-12
        assert np.max(np.abs(r_e.P / r_s.P - 1.0)) <= 1e-9  # energy-form recovery, gamma <= 10
        assert np.max(np.abs(r_e.e_tilde - r_s.e_tilde)) <= 1e-12 * np.max(np.abs(r_s.e_tilde))
        for a, b in ((r_e.dS_dt, r_s.dS_dt), (r_e.de_dt, r_s.de_dt)):
            assert np.max(np.abs(a - b)) <= 1e-8 * np.max(np.abs(b))
        assert np.all(r_s.dthermal_dt == 0.0)


def test_energy_weight_in_the_energy_form():
    """x = nu e with the state's own e (SPEC §6.6) in the energy form: the rates conserve
    sum nu S and sum nu e exactly and heat every particle non-negatively."""
    ideal, dom, st = sr_random_set(2, "baryon", "energy", n=80)
    v = ideal.evaluate(dom, st.positions, st.momenta, st.amounts, st.thermal, st.smoothing_length).v
    form = RelativisticFormulation(kernel="M4", dimension=2, reference="energy", dissipation=Dissipation())
    S, th, H = form.initial_conditions(dom, st.positions, v, st.amounts, st.thermal, st.smoothing_length)
    r = form.evaluate(dom, st.positions, S, st.amounts, th, H, alpha=np.ones(st.amounts.size))
    assert np.allclose(r.x, st.amounts * (1.0 + th), rtol=1e-15, atol=0.0)
    F = st.amounts[:, None] * r.dS_dt
    assert np.linalg.norm(F.sum(axis=0)) <= 1e-13 * np.linalg.norm(F, axis=1).sum()
    E = st.amounts * r.de_dt
    assert abs(E.sum()) <= 1e-13 * np.abs(E).sum()
    assert r.viscous_heating.min() >= 0.0 and r.viscous_heating.max() > 0.0


def test_energy_recovery_at_rest_and_cold():
    """Energy-form recovery of states at rest (f(P_hi) = 0 analytically) and of cold moving gas
    (f(0) = 0): a bracket end off by rounding is accepted as the root (SPEC §6.4)."""
    from varsph.physics.recovery import conserved_from_primitive, recover_energy

    rng = np.random.default_rng(0)
    m = 2000
    eos = SRIdealGas(5.0 / 3.0)
    N, et = rng.uniform(0.5, 10.0, m), rng.uniform(1e-3, 2.0, m)
    S = rng.normal(0.0, 1e-8, (m, 1))
    p = recover_energy(N, S, eos, e_tilde=et)  # 18 % of these failed with NO_BRACKET before
    assert np.max(np.abs(p.u / et - 1.0)) <= 1e-12
    v = rng.uniform(-0.7, 0.7, (m, 2))
    c = conserved_from_primitive(eos, v, n=rng.uniform(0.5, 2.0, m), u=np.zeros(m))
    p = recover_energy(c.N, c.S, eos, e_tilde=c.e_tilde)
    assert np.max(np.abs(p.v - v)) <= 1e-15 and np.max(p.P) <= 1e-13


# ------------------------------------------------------------------------- NR limit


def test_nr_limit_of_the_pair_term():
    """Slow, cold pairs: the SR terms equal the Newtonian ones (SPEC §7) with rho = N, m = nu,
    once the viscosity is divided by its signal speed (their normalisations differ at O(1))."""
    rng = np.random.default_rng(7)
    d = 2
    H = np.array([1.0, 1.2])
    G = 5.0 / 3.0
    for _ in range(50):
        v = rng.normal(0.0, 1e-5, (2, d))
        nu = rng.uniform(0.5, 1.5, 2)
        N = rng.uniform(0.5, 2.0, 2)
        u = rng.uniform(1e-8, 2e-8, 2)
        P = (G - 1.0) * N * u
        c = np.sqrt(G * (G - 1.0) * u)
        alpha = rng.uniform(0.1, 1.0, 2)
        w = 1.0 + G * u
        dx = rng.normal(size=d) * 0.4
        r = float(np.linalg.norm(dx))
        Fbar = 0.5 * (kernel_F(r, H[0], 0, d) + kernel_F(r, H[1], 0, d))
        # the SR and the Newtonian pair functions (those the production force passes inline),
        # rho = N, m = nu: force on a -fc r_ab, the viscous de and heating, the conduction
        fc, de, heat_sr, q_sr = sr_dissipation_pair(
            r, 1.0 / r, v[0] @ dx, v[1] @ dx, Fbar, nu[0] * nu[1], 0.5 * (N[0] + N[1]),
            0.5 * (w[0] + w[1]), 0.5 * (alpha[0] + alpha[1]), c[0], c[1], P[0] - P[1],
            0.5 * (N[0] * w[0] + N[1] * w[1]), u[0] - u[1], 1.0)
        sa = np.concatenate([-fc * dx, [de, heat_sr, q_sr]])
        fv, heat, q = dissipation_pair(r, 1.0 / r, (v[0] - v[1]) @ dx, Fbar, nu[0] * nu[1],
                                       0.5 * (N[0] + N[1]), 0.5 * (alpha[0] + alpha[1]),
                                       c[0] + c[1], P[0] - P[1], u[0] - u[1], 1.0)
        na = np.concatenate([-fv * dx, [heat, q]])
        assert sa[d + 2] == pytest.approx(na[d + 1], rel=1e-6)  # conduction
        vr = (v[0] - v[1]) @ dx / r
        if vr >= 0.0:
            assert np.all(sa[: d + 2] == 0.0) and np.all(na[: d + 1] == 0.0)
            continue
        vpar = v @ dx / r
        lam = np.abs(vpar + np.array([[1.0], [-1.0]]) * c) / (1.0 + np.array([[1.0], [-1.0]]) * vpar * c)
        ratio = lam.max() / (c[0] + c[1] - 3.0 * vr)
        np.testing.assert_allclose(sa[:d], ratio * na[:d], rtol=1e-6)
        assert sa[d + 1] == pytest.approx(ratio * na[d], rel=1e-6)  # heating


# ---------------------------------------------------------------- Heun, SPEC §8


def totals(st):
    p = st.amounts[:, None] * st.momenta
    return p.sum(axis=0), float(np.linalg.norm(p, axis=1).sum()), float(np.sum(st.amounts * st.thermal))


@pytest.mark.parametrize("base", ["baryon", "entropy"])
def test_heun_conserves_momentum_and_energy(base):
    """100 Heun steps of an open random blob with dissipation on (gamma up to 3, switch on):
    sum nu S within 1e-13 of sum |nu S|, sum nu e_tilde within 1e-13 of itself (e_tilde = e - 1
    for the Gamma-law gas, so sum nu e is kept at least as well); heating >= 0 throughout."""
    form, dom, st = energy_form_set(2, base, n=60, gamma_max=3.0)
    p0, p_scale, E0 = totals(st)
    heun = sr_integrator(form)
    assert isinstance(heun, SRHeun)
    dt = 0.1 * st.smoothing_length.min()
    dp = dE = 0.0
    heat_min = np.inf
    for _ in range(100):
        r = heun.step(form, dom, st, dt)
        p, _, E = totals(st)
        dp = max(dp, float(np.linalg.norm(p - p0)) / p_scale)
        dE = max(dE, abs(E / E0 - 1.0))
        heat_min = min(heat_min, float(r.viscous_heating.min()))
    assert dp <= 1e-13
    assert dE <= 1e-13
    assert heat_min >= 0.0
    assert st.alpha.min() >= form.dissipation.alpha_min and st.alpha.max() <= form.dissipation.alpha_max
    assert st.step == 100 and st.time == pytest.approx(100 * dt)
    assert form.totals(dom, st.positions, st.momenta, st.amounts, st.thermal,
                       st.smoothing_length)["energy"] == E


def test_heun_dual_energy_conserves_and_K_never_decreases():
    """Dual energy on (eta = 0.01, Gamma-law, gamma up to 3): 100 Heun steps keep sum nu S and
    sum nu e_tilde to 1e-13 as without it; dK/dt >= 0 for every particle at every step, so K never
    decreases; the state's K and the form of each particle come back with the rates."""
    ideal, dom, st0 = sr_random_set(2, "baryon", "base", n=60, gamma_max=3.0)
    v = ideal.evaluate(dom, st0.positions, st0.momenta, st0.amounts, st0.thermal, st0.smoothing_length).v
    form = RelativisticFormulation(kernel="M4", dimension=2, dissipation=Dissipation(),
                                   dual_energy=0.01)
    S, th, H = form.initial_conditions(dom, st0.positions, v, st0.amounts, st0.thermal, st0.smoothing_length)
    st = State(st0.positions, S, st0.amounts, th, H, alpha=Dissipation().initial_alpha(60),
                 entropy=st0.thermal.copy())
    p0, p_scale, E0 = totals(st)
    heun = sr_integrator(form)
    dt = 0.1 * st.smoothing_length.min()
    dp = dE = 0.0
    forms = set()
    for _ in range(100):
        K_before = st.entropy.copy()
        r = heun.step(form, dom, st, dt)
        assert r.dentropy_dt.min() >= 0.0 and np.all(st.entropy >= K_before)
        forms.update(np.unique(r.primitives.form).tolist())
        p, _, E = totals(st)
        dp = max(dp, float(np.linalg.norm(p - p0)) / p_scale)
        dE = max(dE, abs(E / E0 - 1.0))
    assert dp <= 1e-13 and dE <= 1e-13
    assert forms == {0, 1}  # both forms in use
    assert np.any(st.entropy > st0.thermal)  # heated somewhere
    with pytest.raises(ConfigError, match="no entropy constants K"):  # (entropy not given)
        form.evaluate(dom, st.positions, st.momenta, st.amounts, st.thermal,
                      st.smoothing_length, alpha=st.alpha)
    with pytest.raises(ConfigError, match="dual_energy needs the energy form"):
        RelativisticFormulation(dual_energy=1e-3)
    c = st.copy()
    assert c.entropy is not st.entropy and np.array_equal(c.entropy, st.entropy)


def test_energy_form_agrees_with_entropy_form_to_dt_squared():
    """No dissipation (alpha = alpha_u = 0), open blob with gamma up to 3: Heun on
    (r, S, e_tilde) converges at second order to the generalised-leapfrog solution on (r, S; K).
    Against a leapfrog reference at dt/32, the rms position error falls by 3.4-4.6 per halving of
    dt (measured 3.74, 3.73), and Heun and leapfrog at the same dt differ by O(dt^2)."""
    ideal, dom, st0 = sr_random_set(2, "baryon", "base", n=60, gamma_max=3.0)
    form = RelativisticFormulation(kernel="M4", dimension=2, dissipation=NO_DISSIPATION)
    v = ideal.evaluate(dom, st0.positions, st0.momenta, st0.amounts, st0.thermal, st0.smoothing_length).v
    S, th, H = form.initial_conditions(dom, st0.positions, v, st0.amounts, st0.thermal, st0.smoothing_length)
    dt0, steps = 0.1 * st0.smoothing_length.min(), 10
    ref = st0.copy()
    lf = SRLeapfrog()
    for _ in range(32 * steps):
        lf.step(ideal, dom, ref, dt0 / 32)
    err, diff = [], []
    for k in (1, 2, 4):
        a = st0.copy()
        b = State(st0.positions.copy(), S.copy(), st0.amounts, th.copy(), H.copy(),
                    alpha=np.zeros(st0.amounts.size))
        lf, heun = SRLeapfrog(), SRHeun()
        for _ in range(steps * k):
            lf.step(ideal, dom, a, dt0 / k)
            heun.step(form, dom, b, dt0 / k)
        err.append(float(np.sqrt(np.mean((b.positions - ref.positions) ** 2))))
        diff.append(float(np.sqrt(np.mean((b.positions - a.positions) ** 2))))
    assert diff[0] < 1e-3 * np.ptp(st0.positions)
    for coarse, fine in ((err[0], err[1]), (err[1], err[2])):
        assert 3.4 <= coarse / fine <= 4.6
    assert 3.0 <= diff[1] / diff[2] <= 5.0


# ---------------------------------------------------------------- T15 wall shock


def wall_shock(n: int = 400, W0: float = 2.0, G: float = 5.0 / 3.0, u1: float = 1e-4,
               t_end: float = 0.5, courant: float = 0.3, dissipation: Dissipation | None = None):
    """Colliding cold streams ``v = +-V`` (``gamma = W0``) in the periodic tube ``[0, 2)``:
    ``v > 0`` on ``[0, 1)``, ``v < 0`` on ``[1, 2)``; they meet at ``x = 1`` (a wall, by symmetry).
    Rest-frame ``n1 = 1``, ``u1`` tiny. Returns the post-shock ``n, u`` averaged over
    ``0.25-0.75 V_s t`` from ``x = 1``, the shock position, the largest drifts of ``sum nu S``
    and ``sum nu e`` and the smallest heating."""
    diss = Dissipation(switch=False) if dissipation is None else dissipation
    form = RelativisticFormulation(kernel="M4", dimension=1, eos=SRIdealGas(G), dissipation=diss)
    dom = Domain(1, box=[2.0], periodic=True)
    dx = 2.0 / n
    x = ((np.arange(n) + 0.5) * dx)[:, None]
    V = np.sqrt(1.0 - 1.0 / W0**2)
    v = np.where(x < 1.0, V, -V)
    nu = np.full(n, W0 * dx)  # lab-frame N1 = W0 n1
    K = np.full(n, (G - 1.0) * u1)  # P = (G - 1) n u = K n^G at n1 = 1
    S, th, H = form.initial_conditions(dom, x, v, nu, K, np.full(n, form.eta * dx))
    st = State(x, S, nu, th, H, alpha=diss.initial_alpha(n))
    heun = sr_integrator(form)
    r = rates(form, dom, st)
    p0, _, E0 = totals(st)
    dp = dE = 0.0
    heat_min = np.inf
    while st.time < t_end * (1.0 - 1e-12):
        dt = min(form.cfl_timestep(dom, st.positions, r, courant), t_end - st.time)
        r = heun.step(form, dom, st, dt)
        p, p_scale, E = totals(st)
        dp = max(dp, float(np.abs(p - p0).max()) / p_scale)
        dE = max(dE, abs(E - E0) / abs(E0))
        heat_min = min(heat_min, float(r.viscous_heating.min()))
    Vs = (G - 1.0) * W0 * V / (W0 + 1.0)
    dist = np.abs(st.positions[:, 0] - 1.0)
    sel = (dist > 0.25 * Vs * t_end) & (dist < 0.75 * Vs * t_end)
    n2 = (G * W0 + 1.0) / (G - 1.0)
    shocked = r.n > 0.5 * (1.0 + n2)
    return {"n": float(r.n[sel].mean()), "u": float(r.primitives.u[sel].mean()), "n_exact": n2,
            "u_exact": W0 - 1.0, "x_shock": float(dist[shocked].max()), "x_exact": Vs * t_end,
            "dp": dp, "dE": dE, "heat_min": heat_min, "samples": int(sel.sum())}


@pytest.mark.parametrize(("W0", "t_end"), [(2.0, 0.5), (10.0, 0.4)])
def test_T15_wall_shock(W0, t_end):
    """Gamma = 5/3, 400 particles, M4, alpha = 1 (no switch), alpha_u = 1, C = 0.3: compression
    (Gamma W0 + 1)/(Gamma - 1) and u = W0 - 1 within 2 % (W0 = 2, t = 0.5: 6.508 vs 6.5, +0.13 %,
    and 1.0006 vs 1, +0.06 %; W0 = 10, t = 0.4: +0.12 %, +0.06 %), shock position within 2 %
    (+0.5 %, +0.8 %), sum nu S and sum nu e to 1e-13, heating >= 0 throughout."""
    res = wall_shock(W0=W0, t_end=t_end)
    assert res["samples"] > 50
    assert abs(res["n"] / res["n_exact"] - 1.0) < 0.02
    assert abs(res["u"] / res["u_exact"] - 1.0) < 0.02
    assert abs(res["x_shock"] / res["x_exact"] - 1.0) < 0.02
    assert res["dp"] <= 1e-13 and res["dE"] <= 1e-13
    assert res["heat_min"] >= 0.0


# ------------------------------------------------------------------------ API, bad input


def test_api_and_bad_input():
    ideal = RelativisticFormulation(dimension=2)
    assert ideal.thermal == "entropy" and ideal.to_dict()["dissipation"] is None
    assert isinstance(sr_integrator(ideal), SRLeapfrog)
    form, dom, st = energy_form_set(2, "baryon", n=30)
    assert form.thermal == "energy"
    assert form.to_dict()["dissipation"] == Dissipation().to_dict()
    with pytest.raises(ConfigError, match="no alpha"):
        form.evaluate(dom, st.positions, st.momenta, st.amounts, st.thermal, st.smoothing_length)
    with pytest.raises(ConfigError, match="needs the energies per base e_tilde"):
        form.evaluate(dom, st.positions, st.momenta, st.amounts, None, st.smoothing_length, alpha=st.alpha)
    with pytest.raises(ConfigError, match="SRLeapfrog integrates ideal flow"):
        SRLeapfrog().step(form, dom, st, 0.01)
    no_alpha = st.copy()
    no_alpha.alpha = None
    with pytest.raises(ConfigError, match="SRHeun with dissipation needs state.alpha"):
        SRHeun().step(form, dom, no_alpha, 0.01)
    with pytest.raises(ConfigError, match="'entropy_weighted' needs the entropy form"):
        RelativisticFormulation(reference="entropy_weighted", dissipation=Dissipation())
    with pytest.raises(ConfigError, match="Dissipation instance"):
        RelativisticFormulation(dissipation={"alpha_min": 0.1})
    c = st.copy()
    assert c.alpha is not st.alpha and np.array_equal(c.alpha, st.alpha)
