"""SPEC §6.1 SR equations of state and §6.4 conserved -> primitive recovery (§9 T11 building block, T12)."""

from __future__ import annotations

import numpy as np
import pytest

from varsph.errors import ConfigError, ConvergenceError, StateError
from varsph.physics.eos import CONFORMAL_F_DEFAULT, ConformalGas, SRIdealGas
from varsph.physics.recovery import (
    conserved_from_primitive,
    lorentz_factor,
    recover_dual,
    recover_energy,
    recover_entropy,
)

EPS = np.finfo(np.float64).eps
M = 1500  # states per case


def rel(a: np.ndarray, b: np.ndarray) -> float:
    """Largest relative error of ``a`` against the reference ``b``."""
    return float(np.max(np.abs(np.asarray(a) - b) / np.abs(b)))


def random_velocities(rng: np.random.Generator, m: int, d: int, U_max: float) -> np.ndarray:
    """``(m, d)`` velocities with random directions and ``gamma |v|`` log-uniform up to ``U_max``.

    The last state has ``gamma |v| = U_max`` exactly, so the largest Lorentz factor is reached."""
    U = 10.0 ** rng.uniform(-3.0, np.log10(U_max), m)
    U[-1] = U_max
    dirs = rng.normal(size=(m, d))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    return (U / np.sqrt(1.0 + U * U))[:, None] * dirs


def gamma_law_states(rng, eos, d, U_max, log_u=(-6.0, 2.0)):
    v = random_velocities(rng, M, d, U_max)
    n = 10.0 ** rng.uniform(-3.0, 3.0, M)
    u = 10.0 ** rng.uniform(*log_u, M)
    return v, n, u, conserved_from_primitive(eos, v, n=n, u=u)


def reference_U(v: np.ndarray) -> np.ndarray:
    """``gamma |v|`` with the forward map's own Lorentz factor."""
    return lorentz_factor(v) * np.linalg.norm(v, axis=1)


# ------------------------------------------------------------------------------------------ EOS


@pytest.mark.parametrize("bad", [1.0, 0.5, 2.0 + 1e-12, 3.0, np.nan, np.inf, "abc", None])
def test_sr_ideal_gas_rejects_gamma_outside_1_2(bad):
    with pytest.raises(ConfigError, match="gamma"):
        SRIdealGas(bad)


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.inf, "x"])
def test_conformal_gas_rejects_nonpositive_f(bad):
    with pytest.raises(ConfigError, match="f"):
        ConformalGas(bad)


def test_sr_ideal_gas_relations():
    eos = SRIdealGas(5.0 / 3.0)
    assert SRIdealGas(2.0).gamma == 2.0
    n = np.array([0.5, 1.0, 3.0])
    u = np.array([1e-3, 1.5, 40.0])
    P = eos.pressure(n, u)
    np.testing.assert_allclose(P, (2.0 / 3.0) * n * u, rtol=1e-15)
    np.testing.assert_allclose(eos.enthalpy(u), eos.energy_per_baryon(u) + P / n, rtol=1e-15)
    np.testing.assert_allclose(eos.energy_density(n, u), n * eos.energy_per_baryon(u), rtol=1e-15)
    K = eos.entropy_from_internal_energy(n, u)
    np.testing.assert_allclose(eos.internal_energy_from_entropy(n, K), u, rtol=1e-15)
    np.testing.assert_allclose(eos.pressure_from_entropy(n, K), P, rtol=1e-15)
    # c_s^2 = Gamma P / (n w)
    np.testing.assert_allclose(eos.sound_speed(u) ** 2, eos.gamma * P / (n * eos.enthalpy(u)), rtol=1e-15)


def test_conformal_gas_relations():
    assert CONFORMAL_F_DEFAULT == pytest.approx(np.pi**2 / 30.0 * 42.25, rel=1e-15)
    assert CONFORMAL_F_DEFAULT == pytest.approx(13.89969, rel=1e-6)
    eos = ConformalGas()
    assert eos.kappa == eos.f / 3.0  # P = kappa T^4 with eps = f T^4 = 3 P
    T = np.array([0.15, 0.3, 0.6])
    P, eps, s = eos.pressure(T), eos.energy_density(T), eos.entropy_density(T)
    np.testing.assert_allclose(eps, 3.0 * P, rtol=1e-15)
    np.testing.assert_allclose(s, (eps + P) / T, rtol=1e-15)  # mu = 0 thermodynamics
    np.testing.assert_allclose(s, 4.0 * eos.kappa * T**3, rtol=1e-15)
    np.testing.assert_allclose(eos.energy_per_entropy(T), eps / s, rtol=1e-15)
    np.testing.assert_allclose(eos.enthalpy(T), (eps + P) / s, rtol=1e-15)
    np.testing.assert_allclose(eos.temperature(s), T, rtol=1e-15)
    np.testing.assert_allclose(eos.temperature_from_energy_density(eps), T, rtol=1e-15)
    np.testing.assert_allclose(eos.sound_speed(T), 1.0 / np.sqrt(3.0), rtol=1e-15)


def test_t11_sound_speed_values():
    """SPEC §9 T11: Gamma = 5/3, n = 1, P = 1 gives c_s = 0.690066; conformal 1/sqrt(3)."""
    eos = SRIdealGas(5.0 / 3.0)
    u = 1.0 / ((eos.gamma - 1.0) * 1.0)
    assert float(eos.sound_speed(np.array(u))) == pytest.approx(0.690066, abs=5e-7)
    assert float(eos.sound_speed(np.array(u))) == pytest.approx(np.sqrt(5.0 / 3.0 / 3.5), rel=1e-15)
    assert float(ConformalGas().sound_speed(np.array(0.2))) == pytest.approx(3.0**-0.5, rel=1e-15)


@pytest.mark.parametrize("gamma", [4.0 / 3.0, 5.0 / 3.0, 2.0])
def test_sr_sound_speed_is_dP_deps_at_fixed_entropy(gamma):
    """c_s^2 = (dP/d eps) along an isentrope, by central differences in n (T11 building block)."""
    eos = SRIdealGas(gamma)
    n = np.array([1e-2, 1.0, 1.0, 1.0, 30.0])
    u = np.array([1e-6, 1e-2, 1.5, 1e3, 0.3])
    K = eos.entropy_from_internal_energy(n, u)
    h = 1e-5 * n

    def p_eps(nn):
        uu = eos.internal_energy_from_entropy(nn, K)
        return eos.pressure(nn, uu), eos.energy_density(nn, uu)

    (Pp, ep), (Pm, em) = p_eps(n + h), p_eps(n - h)
    assert rel((Pp - Pm) / (ep - em), eos.sound_speed(u) ** 2) < 1e-8


def test_conformal_sound_speed_is_dP_deps():
    eos = ConformalGas()
    s = np.array([1e-3, 0.5, 20.0])
    h = 1e-5 * s
    T_p, T_m = eos.temperature(s + h), eos.temperature(s - h)
    c2 = (eos.pressure(T_p) - eos.pressure(T_m)) / (eos.energy_density(T_p) - eos.energy_density(T_m))
    assert rel(c2, eos.sound_speed(eos.temperature(s)) ** 2) < 1e-8


# --------------------------------------------------------------------------- entropy form (T12)


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("gamma", [5.0 / 3.0, 4.0 / 3.0])
def test_t12_entropy_round_trip_gamma_law(gamma, d):
    """Round trip primitive -> conserved -> primitive, gamma up to 1e4 (measured ~1.5e-15)."""
    rng = np.random.default_rng(12 + d)
    eos = SRIdealGas(gamma)
    v, n, u, c = gamma_law_states(rng, eos, d, U_max=1e4)
    K = eos.entropy_from_internal_energy(n, u)
    p = recover_entropy(c.N, c.S, eos, K)
    assert p.gamma.max() > 0.99e4
    errs = {
        "U": rel(p.U, reference_U(v)),
        "gamma": rel(p.gamma, lorentz_factor(v)),
        "n": rel(p.n, n),
        "P": rel(p.P, eos.pressure(n, u)),
        "u": rel(p.u, u),
        "w": rel(p.w, eos.enthalpy(u)),
        "v": float(np.max(np.abs(p.v - v))),
    }
    assert max(errs.values()) <= 1e-13, errs  # SPEC §9 T12
    assert max(errs.values()) <= 8e-15, errs  # rounding level (condition number <= 3)
    assert p.iterations <= 20


@pytest.mark.parametrize("d", [1, 2, 3])
def test_t12_entropy_round_trip_conformal(d):
    rng = np.random.default_rng(120 + d)
    eos = ConformalGas()
    v = random_velocities(rng, M, d, 1e4)
    T = 10.0 ** rng.uniform(-2.0, 1.0, M)
    c = conserved_from_primitive(eos, v, T=T)
    p = recover_entropy(c.N, c.S, eos)
    s = eos.entropy_density(T)
    errs = {
        "U": rel(p.U, reference_U(v)),
        "n": rel(p.n, s),
        "T": rel(p.T, T),
        "P": rel(p.P, eos.pressure(T)),
        "v": float(np.max(np.abs(p.v - v))),
    }
    assert max(errs.values()) <= 1e-13, errs
    assert max(errs.values()) <= 8e-15, errs
    np.testing.assert_array_equal(p.w, p.T)


def test_entropy_form_gamma_2_is_ill_conditioned_but_bounded():
    """Gamma = 2: the condition number of U(S) is w, so the error is ~ w eps (SPEC: 6e-9 for very hot
    states). Measured: error / (w eps) <= 2.7 with u up to 1e6."""
    rng = np.random.default_rng(7)
    eos = SRIdealGas(2.0)
    v, n, u, c = gamma_law_states(rng, eos, 2, U_max=1e4, log_u=(-2.0, 6.0))
    p = recover_entropy(c.N, c.S, eos, eos.entropy_from_internal_energy(n, u))
    err = np.abs(p.U - reference_U(v)) / reference_U(v)
    assert np.max(err / (eos.enthalpy(u) * EPS)) < 10.0
    assert err.max() > 1e-12  # genuinely worse than Gamma <= 5/3


def test_entropy_form_special_states():
    eos = SRIdealGas(5.0 / 3.0)
    N = np.array([1.0, 2.0, 3.0])
    S = np.array([[0.0, 0.0], [3.0, -4.0], [1e-12, 0.0]])
    K = np.array([0.7, 0.0, 0.2])  # rest; dust (w = 1, so U = |S|); nearly at rest
    p = recover_entropy(N, S, eos, K)
    np.testing.assert_array_equal(p.v[0], 0.0)
    assert p.gamma[0] == 1.0 and p.n[0] == 1.0
    assert p.U[1] == 5.0 and p.P[1] == 0.0
    np.testing.assert_allclose(p.v[1], np.array([3.0, -4.0]) / np.sqrt(26.0), rtol=1e-15)
    w = eos.enthalpy(eos.internal_energy_from_entropy(np.array(3.0), 0.2))
    assert p.U[2] == pytest.approx(1e-12 / w, rel=1e-15)


# ------------------------------------------------------------------------------ energy form


@pytest.mark.parametrize("gamma", [5.0 / 3.0, 4.0 / 3.0])
def test_energy_form_hot_states(gamma):
    """Energy form, hot states (u in [0.1, 100], gamma <= 1e3): SPEC bound 1e-8; error ~ gamma^2 eps
    (measured 2.7e-9 in P for Gamma = 5/3, 2.2e-9 for 4/3)."""
    rng = np.random.default_rng(30)
    eos = SRIdealGas(gamma)
    v, n, u, c = gamma_law_states(rng, eos, 3, U_max=1e3, log_u=(-1.0, 2.0))
    p = recover_energy(c.N, c.S, eos, e_tilde=c.e_tilde)
    errs = {
        "U": rel(p.U, reference_U(v)),
        "n": rel(p.n, n),
        "P": rel(p.P, eos.pressure(n, u)),
        "u": rel(p.u, u),
        "v": float(np.max(np.abs(p.v - v))),
    }
    assert max(errs.values()) <= 1e-8, errs
    assert errs["v"] <= 1e-14, errs
    # the error comes from 1 - |v|, so it grows like gamma^2: slow states are at rounding level
    slow = p.gamma < 2.0
    assert rel(p.P[slow], eos.pressure(n, u)[slow]) < 1e-13
    assert p.iterations <= 50


def test_energy_form_cold_fast_states_recover_with_inherent_loss():
    """Cold, fast states (u = 1e-8, gamma |v| <= 1e3): the bracket holds and Brent converges, but u
    is a small difference of large numbers (SPEC: 5e-3 in P). Velocity stays accurate."""
    rng = np.random.default_rng(31)
    eos = SRIdealGas(5.0 / 3.0)
    v, n, u, c = gamma_law_states(rng, eos, 3, U_max=1e3, log_u=(-8.0, -8.0))
    p = recover_energy(c.N, c.S, eos, e_tilde=c.e_tilde)
    assert rel(p.U, reference_U(v)) < 1e-8
    assert rel(p.P, eos.pressure(n, u)) < 0.1


def test_energy_form_accepts_e_with_rest_mass():
    eos = SRIdealGas(5.0 / 3.0)
    v = np.array([[0.3, 0.0], [0.0, -0.9]])
    n = np.array([1.0, 2.0])
    u = np.array([0.5, 3.0])
    c = conserved_from_primitive(eos, v, n=n, u=u)
    np.testing.assert_allclose(c.e_tilde, c.e - 1.0, rtol=1e-14)
    p = recover_energy(c.N, c.S, eos, e=c.e)
    np.testing.assert_allclose(p.P, eos.pressure(n, u), rtol=1e-13)


def test_energy_form_conformal_closed_form():
    """Closed form, gamma <= 1e3: v to rounding, T to ~gamma^2 eps (SPEC: 8e-16, 3e-10)."""
    rng = np.random.default_rng(40)
    eos = ConformalGas()
    v = random_velocities(rng, M, 3, 1e3)
    T = 10.0 ** rng.uniform(-2.0, 1.0, M)
    c = conserved_from_primitive(eos, v, T=T)
    p = recover_energy(c.N, c.S, eos, e=c.e)
    assert float(np.max(np.abs(p.v - v))) <= 2e-15
    assert rel(p.T, T) <= 1e-9
    assert rel(p.U, reference_U(v)) <= 2e-9
    assert rel(p.s, eos.entropy_density(T)) <= 3e-9  # ideal state: entropy density = base density
    assert rel(p.n, p.s) <= 3e-9
    # at rest the closed form is exact to rounding
    c0 = conserved_from_primitive(eos, np.zeros((2, 1)), T=np.array([0.2, 0.4]))
    p0 = recover_energy(c0.N, c0.S, eos, e=c0.e)
    np.testing.assert_array_equal(p0.v, 0.0)
    np.testing.assert_allclose(p0.T, [0.2, 0.4], rtol=1e-15)


def test_conformal_energy_and_entropy_forms_agree():
    rng = np.random.default_rng(41)
    eos = ConformalGas(5.0)
    v = random_velocities(rng, 200, 2, 10.0)
    c = conserved_from_primitive(eos, v, T=10.0 ** rng.uniform(-1.0, 0.0, 200))
    a = recover_entropy(c.N, c.S, eos)
    b = recover_energy(c.N, c.S, eos, e=c.e)
    np.testing.assert_allclose(b.v, a.v, rtol=0, atol=1e-14)
    np.testing.assert_allclose(b.T, a.T, rtol=1e-12)


# ------------------------------------------------------------------------------ failures


def _state(m=6, d=2):
    eos = SRIdealGas(5.0 / 3.0)
    rng = np.random.default_rng(50)
    v, n, u, c = gamma_law_states(rng, eos, d, U_max=10.0)
    c.N, c.S, c.e_tilde = c.N[:m].copy(), c.S[:m].copy(), c.e_tilde[:m].copy()
    return eos, c, eos.entropy_from_internal_energy(n[:m], u[:m])


def test_energy_form_rejects_e_not_above_S():
    eos, c, _ = _state()
    c.e_tilde[3] = np.linalg.norm(c.S[3]) - 1.0  # e = |S|
    c.e_tilde[4] = np.linalg.norm(c.S[4]) - 1.5  # e < |S|
    with pytest.raises(StateError, match=r"particle 3: .*e <= \|S\|.*N=.*\|S\|=.*e=") as info:
        recover_energy(c.N, c.S, eos, e_tilde=c.e_tilde)
    assert "1 more" in str(info.value)


def test_energy_form_rejects_states_without_a_pressure_root():
    eos = SRIdealGas(5.0 / 3.0)
    # e > |S| but e^2 - S^2 < 1: below the rest mass, no P >= 0 solves f(P) = 0
    with pytest.raises(StateError, match=r"particle 1: .*no pressure root"):
        recover_energy(np.ones(2), np.array([[0.0], [1.0]]), eos, e_tilde=np.array([0.1, 0.2]))


@pytest.mark.parametrize("form", ["entropy", "energy", "conformal_entropy", "conformal_energy"])
@pytest.mark.parametrize("fault", ["N_zero", "N_negative", "nan_S", "nan_N", "inf_e"])
def test_recovery_rejects_bad_states_naming_the_particle(form, fault):
    eos, c, K = _state()
    N, S, et = c.N, c.S, c.e_tilde
    e = et + 1.0
    i = 2
    if fault == "N_zero":
        N[i] = 0.0
    elif fault == "N_negative":
        N[i] = -1.0
    elif fault == "nan_S":
        S[i, 1] = np.nan
    elif fault == "nan_N":
        N[i] = np.nan
    elif fault == "inf_e":  # the entropy form has no e: an infinite momentum instead
        et[i] = e[i] = np.inf
        if form.endswith("entropy"):
            S[i, 0] = np.inf
    with pytest.raises(StateError, match=rf"particle {i}: .*N="):
        if form == "entropy":
            recover_entropy(N, S, eos, K)
        elif form == "energy":
            recover_energy(N, S, eos, e_tilde=et)
        elif form == "conformal_entropy":
            recover_entropy(N, S, ConformalGas())
        else:
            recover_energy(N, S, ConformalGas(), e=e)


def test_entropy_form_rejects_negative_K():
    eos, c, K = _state()
    K[5] = -1e-3
    with pytest.raises(StateError, match=r"particle 5: .*K.*K=-0.001"):
        recover_entropy(c.N, c.S, eos, K)


def test_iteration_limit_raises_convergence_error():
    eos, c, K = _state()
    with pytest.raises(ConvergenceError, match=r"particle \d+: .*did not converge"):
        recover_entropy(c.N, c.S, eos, K, max_iter=1)
    with pytest.raises(ConvergenceError, match=r"particle \d+: .*did not converge"):
        recover_energy(c.N, c.S, eos, e_tilde=c.e_tilde, max_iter=1)


def test_bad_arguments_raise_config_error():
    eos, c, K = _state()
    with pytest.raises(ConfigError):
        recover_entropy(c.N, c.S, eos)  # K missing
    with pytest.raises(ConfigError):
        recover_entropy(c.N, c.S, ConformalGas(), K)
    with pytest.raises(ConfigError):
        recover_entropy(c.N, c.S[:, 0], eos, K)  # S must be (N, d)
    with pytest.raises(ConfigError):
        recover_energy(c.N, c.S, eos)
    with pytest.raises(ConfigError):
        recover_energy(c.N, c.S, eos, e=c.e_tilde + 1.0, e_tilde=c.e_tilde)
    with pytest.raises(ConfigError):
        recover_energy(c.N, c.S, ConformalGas(), e_tilde=c.e_tilde)
    with pytest.raises(ConfigError):
        recover_entropy(c.N, c.S, object(), K)


def test_forward_map_rejects_superluminal_and_bad_primitives():
    eos = SRIdealGas(4.0 / 3.0)
    v = np.array([[0.5, 0.0], [0.8, 0.6]])
    with pytest.raises(StateError, match=r"particle 1: speed"):
        conserved_from_primitive(eos, v, n=np.ones(2), u=np.ones(2))
    with pytest.raises(StateError, match=r"particle 0: n"):
        conserved_from_primitive(eos, v[:1], n=np.zeros(1), u=np.ones(1))
    with pytest.raises(StateError, match=r"particle 0: T"):
        conserved_from_primitive(ConformalGas(), v[:1], T=np.array([-1.0]))


# ------------------------------------------------------------------------- dual-energy switch


def test_dual_recovery_picks_the_form_by_the_thermal_excess():
    """recover_dual (SPEC §6.4 dual-energy switch): the form is the explicit rule X >= eta e_tilde
    (energy) with X = e - sqrt(1 + S^2); energy-form particles equal recover_energy bit for bit,
    entropy-form ones recover_entropy (U bit for bit, P to rounding). States at rest and hot,
    slow states take the energy form; cold, fast states (u = 1e-8, gamma |v| in [10, 1e4]) the
    entropy form, with P to 1e-12 where the energy form alone loses most digits."""
    rng = np.random.default_rng(50)
    eos = SRIdealGas(5.0 / 3.0)
    v, n, u, _ = gamma_law_states(rng, eos, 3, U_max=1e3, log_u=(-8.0, 2.0))
    v[:10] = 0.0  # at rest: e_tilde is all thermal
    c = conserved_from_primitive(eos, v, n=n, u=u)
    K = eos.entropy_from_internal_energy(n, u)
    p = recover_dual(c.N, c.S, eos, e_tilde=c.e_tilde, K=K)
    s = np.linalg.norm(c.S, axis=1)
    X = c.e_tilde - s * s / (1.0 + np.sqrt(1.0 + s * s))
    assert np.array_equal(p.form == 1, X < 1e-3 * c.e_tilde)
    assert 0.2 < p.form.mean() < 0.8
    assert not p.form[:10].any() and not p.form[(p.gamma < 2.0) & (u > 0.1)].any()
    e, q = p.form == 0, recover_energy(c.N, c.S, eos, e_tilde=c.e_tilde)
    assert np.array_equal(p.P[e], q.P[e]) and np.array_equal(p.v[e], q.v[e])
    q = recover_entropy(c.N, c.S, eos, K)
    assert np.array_equal(p.U[~e], q.U[~e]) and rel(p.P[~e], q.P[~e]) <= 4 * EPS  # K n^Gamma

    v = random_velocities(rng, M, 3, 1e4)
    v = v[lorentz_factor(v) * np.linalg.norm(v, axis=1) > 10.0]
    n = np.ones(v.shape[0])
    u = np.full(n.size, 1e-8)
    c = conserved_from_primitive(eos, v, n=n, u=u)
    K = eos.entropy_from_internal_energy(n, u)
    p = recover_dual(c.N, c.S, eos, e_tilde=c.e_tilde, K=K)
    assert p.form.all()
    assert rel(p.P, eos.pressure(n, u)) < 1e-12 and rel(p.u, u) < 1e-12


def test_dual_recovery_threshold_and_errors():
    """The threshold is explicit: eta = 0 is the energy form wherever e >= sqrt(1 + S^2); e < 1,
    bad K and eta are refused naming the particle or the parameter."""
    eos = SRIdealGas(5.0 / 3.0)
    v = np.array([[0.999], [0.0], [0.5]])
    n = np.array([1.0, 2.0, 3.0])
    u = np.array([1e-6, 1.0, 0.3])
    c = conserved_from_primitive(eos, v, n=n, u=u)
    K = eos.entropy_from_internal_energy(n, u)
    assert recover_dual(c.N, c.S, eos, e_tilde=c.e_tilde, K=K).form.tolist() == [1, 0, 0]
    assert recover_dual(c.N, c.S, eos, e_tilde=c.e_tilde, K=K, eta=0.0).form.tolist() == [0, 0, 0]
    et = c.e_tilde.copy()
    et[2] = -1e-3
    with pytest.raises(StateError, match=r"particle 2: dual-energy .* e < 1"):
        recover_dual(c.N, c.S, eos, e_tilde=et, K=K)
    with pytest.raises(StateError, match="particle 1: .*entropy constant K"):
        recover_dual(c.N, c.S, eos, e_tilde=c.e_tilde, K=np.array([1.0, -1.0, 1.0]))
    with pytest.raises(ConfigError, match="eta must be in"):
        recover_dual(c.N, c.S, eos, e_tilde=c.e_tilde, K=K, eta=1.0)
    with pytest.raises(ConfigError, match="Gamma-law gas"):
        recover_dual(c.N, c.S, ConformalGas(), e_tilde=c.e_tilde, K=K)
