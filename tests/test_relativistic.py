"""SPEC §6 SR formulation and §8 generalised leapfrog: T2-T5, T7-T9 (§9) and bad input.

The random sets have open boundaries, random base amounts ``nu``, entropy constants ``K``,
velocities with Lorentz factors up to 10 and a solid-body rotation, so nothing cancels by
symmetry. Cases: base ``baryon`` (Gamma-law gas, ``K`` per particle) with the weights ``base``,
``entropy_weighted`` and ``energy``; base ``entropy`` (conformal gas) with ``base`` and ``energy``.
"""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import matrix, two_particle_pair

from varsph.engine.geometry import Domain
from varsph.errors import ConfigError, StateError
from varsph.formulations.relativistic import RelativisticFormulation
from varsph.integrators import SRLeapfrog
from varsph.physics.eos import ConformalGas, SRIdealGas
from varsph.simulation import estimate_smoothing_length
from varsph.state import State

CASES = [("baryon", "base"), ("baryon", "entropy_weighted"), ("baryon", "energy"),
         ("entropy", "base"), ("entropy", "energy")]
CASE_IDS = [f"{b}-{r}" for b, r in CASES]
VARIATIONAL = [c for c in CASES if c[1] != "energy"]
VARIATIONAL_IDS = [f"{b}-{r}" for b, r in VARIATIONAL]
FIXED_H_CASES = matrix({"base, reference": CASES, "fixed_h": [False, True]},
                       lambda base, reference, fixed_h: not fixed_h or reference == "base",
                       ids={"base": [b for b, _ in CASES], "reference": [r for _, r in CASES],
                            "fixed_h": ["variable_H", "fixed_H"]})
"""Every case with variable ``H``; with fixed ``H`` the default run keeps the ``base`` weight
(the other weights' fixed-H kernel sums are a pass variant no other default test compiles:
``slow``)."""


def sr_random_set(d: int, base: str = "baryon", reference: str = "base", n: int = 60,
                  seed: int = 3, gamma_max: float = 10.0, rotation: float = 0.5, **kw):
    """A random open-boundary SR particle set; the largest initial Lorentz factor is ``gamma_max``.

    Returns ``(form, domain, state)``. ``gamma U = gamma |v|`` is log-uniform over two decades
    below the largest value, plus a solid-body rotation (2-D/3-D).
    """
    rng = np.random.default_rng(seed)
    form = RelativisticFormulation(kernel="M4", dimension=d, base=base, reference=reference, **kw)
    dom = Domain(d)
    if d == 1:  # jittered lattice (random points come arbitrarily close in 1-D)
        dx = 4.0 / n
        pos = (-2.0 + (np.arange(n) + 0.5 + rng.uniform(-0.3, 0.3, n)) * dx)[:, None]
    else:
        pos = rng.normal(0.0, 1.0, (n, d))
    nu = rng.uniform(0.5, 1.5, n)
    K = rng.uniform(0.5, 1.5, n) if base == "baryon" else None
    dirs = rng.normal(size=(n, d))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    u = (10.0 ** rng.uniform(-2.0, 0.0, n))[:, None] * dirs  # u = gamma v
    if d >= 2:
        u[:, 0] += -rotation * 0.1 * pos[:, 1]
        u[:, 1] += rotation * 0.1 * pos[:, 0]
    u *= np.sqrt(gamma_max**2 - 1.0) / np.linalg.norm(u, axis=1).max()
    v = u / np.sqrt(1.0 + np.sum(u * u, axis=1))[:, None]
    S, H = form.momentum_from_velocity(dom, pos, v, nu, K, estimate_smoothing_length(dom, pos, form.eta))
    return form, dom, State(pos, S, nu, K, H)


def rates(form, dom, st):
    return form.evaluate(dom, st.positions, st.momenta, st.amounts, st.thermal, st.smoothing_length)


# ------------------------------------------------------------------------- T2, T3, T5


def two_particle_rates(d: int, rng, base: str = "baryon", dissipation=None):
    """Rates of two particles, each the other's only neighbour (fixed H, different radii), with
    random velocities (``|v|`` up to 0.95), base amounts and entropy constants:
    ``(state, rates)`` of the production passes."""
    pos, H = two_particle_pair(rng, d)
    v = rng.normal(size=(2, d))
    v *= (rng.uniform(0.0, 0.95, 2) / np.linalg.norm(v, axis=1))[:, None]
    nu = rng.uniform(0.5, 1.5, 2)
    K = rng.uniform(0.5, 1.5, 2) if base == "baryon" else None
    form = RelativisticFormulation(kernel="M4", dimension=d, base=base, fixed_h=True,
                                   dissipation=dissipation)
    dom = Domain(d)
    S, th, H = form.initial_conditions(dom, pos, v, nu, K, H)
    alpha = None if dissipation is None else rng.uniform(0.1, 1.0, 2)
    st = State(pos, S, nu, th, H, alpha=alpha)
    return st, form.evaluate(dom, pos, S, nu, th, H, alpha=alpha)


# (1-D: the fixed-H kernel sums in 1-D, a compile no other default test needs, are `slow`)
@pytest.mark.parametrize(*matrix({"d": [1, 2, 3], "base": ["baryon", "entropy"]},
                                 lambda d, base: d > 1))
def test_T2_production_pair_terms_are_opposite_to_rounding(d, base):
    """Two particles, the production force pass: the pair's ``nu dS/dt`` and ``nu de/dt`` on
    ``b`` (computed from ``b``'s side) are minus those on ``a`` to rounding. The pass is
    compiled with fast-math flags (contraction, reassociation), so each side rounds its own
    way: ``|F_a + F_b| <= 8 eps |F_a|`` (the terms of ``Q_a g_a + Q_b g_b`` have one sign at
    psi = 0) and ``|E_a + E_b| <= 8 eps |F_a| max |v|`` (``|nu de/dt| <= |F| |v|``)."""
    rng = np.random.default_rng(1 + d)
    eps = np.finfo(np.float64).eps
    worst_f = worst_e = 0.0
    for _ in range(24):
        st, r = two_particle_rates(d, rng, base)
        F = st.amounts[:, None] * r.dS_dt
        E = st.amounts * r.de_dt
        scale = np.abs(F[0]).max()
        assert scale > 0.0
        worst_f = max(worst_f, float(np.abs(F[0] + F[1]).max() / scale))
        worst_e = max(worst_e, float(abs(E[0] + E[1]) / (scale * np.abs(r.v).max())))
    assert worst_f <= 8.0 * eps, f"{worst_f / eps:.2f} eps"
    assert worst_e <= 8.0 * eps, f"{worst_e / eps:.2f} eps"


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize(("base", "reference"), CASES, ids=CASE_IDS)
def test_T3_T5_momentum_angular_momentum_energy_rates(base, reference, d):
    """T3: sum nu dS/dt = 0 and sum nu r x dS/dt = 0; T5: sum nu de/dt = 0 (all 1e-13 relative);
    and the energy equation per particle: de/dt = v . dS/dt + (P / N**2) dN/dt (SPEC §6.3)."""
    form, dom, st = sr_random_set(d, base, reference, n=120)
    r = rates(form, dom, st)
    assert r.lorentz.max() > 5.0
    F = st.amounts[:, None] * r.dS_dt
    assert np.linalg.norm(F.sum(axis=0)) <= 1e-13 * np.linalg.norm(F, axis=1).sum()
    x = st.positions
    tau = x[:, 0] * F[:, 1] - x[:, 1] * F[:, 0] if d == 2 else np.cross(x, F)
    tau_sum = np.linalg.norm(np.atleast_2d(tau.T).T.sum(axis=0))
    assert tau_sum <= 1e-13 * np.linalg.norm(np.atleast_2d(tau.T).T, axis=1).sum()
    E = st.amounts * r.de_dt
    assert abs(E.sum()) <= 1e-13 * np.abs(E).sum()
    first_law = np.sum(r.v * r.dS_dt, axis=1) + r.P / r.N**2 * r.dN_dt
    assert np.max(np.abs(first_law - r.de_dt)) <= 1e-13 * np.max(np.abs(r.de_dt))


@pytest.mark.parametrize(*FIXED_H_CASES)
def test_T5_energy_rate_is_time_derivative_along_the_flow(base, reference, fixed_h):
    """de_a/dt = d/dt e_a(r + t v, S + t dS/dt) per particle (central difference, rel 1e-6)."""
    form, dom, st = sr_random_set(2, base, reference, n=60, h_tolerance=1e-14, fixed_h=fixed_h)
    r = rates(form, dom, st)
    h = 1e-6 * st.smoothing_length.min()
    e = [form.evaluate(dom, st.positions + s * h * r.v, st.momenta + s * h * r.dS_dt, st.amounts, st.thermal,
                       r.smoothing_length, x=r.x).e for s in (1.0, -1.0)]
    fd = (e[0] - e[1]) / (2.0 * h)
    assert np.max(np.abs(fd - r.de_dt)) <= 1e-6 * np.max(np.abs(r.de_dt))


# ------------------------------------------------------------------------------- T4


def t4_errors(form, dom, st, n_check=6, seed=5):
    """Worst relative errors of ``nu dS/dt`` against ``-dH/dr`` and of ``v`` against ``dH/dp``
    (central differences; ``x`` frozen, ``H`` re-solved unless fixed)."""
    r = rates(form, dom, st)
    nu, d = st.amounts, form.dimension
    F = nu[:, None] * r.dS_dt
    H = r.smoothing_length

    def ham(pos, S):
        return form.hamiltonian(dom, pos, S, nu, st.thermal, H, x=r.x)

    rng = np.random.default_rng(seed)
    err_r = err_p = 0.0
    for a in rng.choice(nu.size, n_check, replace=False):
        for k in range(d):
            h = 1e-5 * H[a]
            p = st.positions.copy()
            p[a, k] += h
            up = ham(p, st.momenta)
            p[a, k] -= 2.0 * h
            um = ham(p, st.momenta)
            err_r = max(err_r, abs(-(up - um) / (2.0 * h) - F[a, k]) / np.linalg.norm(F[a]))
            hS = 1e-6 * max(np.linalg.norm(st.momenta[a]), 1.0)
            S = st.momenta.copy()
            S[a, k] += hS
            up = ham(st.positions, S)
            S[a, k] -= 2.0 * hS
            um = ham(st.positions, S)
            dHdp = (up - um) / (2.0 * hS) / nu[a]  # p = nu S
            err_p = max(err_p, abs(dHdp - r.v[a, k]) / np.linalg.norm(r.v[a]))
    return err_r, err_p, float(r.lorentz.max())


@pytest.mark.parametrize(*FIXED_H_CASES)
def test_T4_eom_from_hamiltonian(base, reference, fixed_h):
    """dS/dt = -(1/nu) dH/dr and dr/dt = v = dH/dp, H = sum nu e, relative <= 1e-6 (2-D)."""
    form, dom, st = sr_random_set(2, base, reference, n=60, h_tolerance=1e-14, fixed_h=fixed_h)
    err_r, err_p, gmax = t4_errors(form, dom, st)
    assert gmax > 5.0
    assert err_r <= 1e-6
    assert err_p <= 1e-6


@pytest.mark.parametrize("d", [1, 3])
def test_T4_other_dimensions(d):
    form, dom, st = sr_random_set(d, "baryon", "entropy_weighted", n=40 if d == 1 else 80,
                                  h_tolerance=1e-14)
    err_r, err_p, _ = t4_errors(form, dom, st, n_check=4)
    assert err_r <= 1e-6
    assert err_p <= 1e-6


# -------------------------------------------------------------------------- T7, T8, T9


def run_blob(form, dom, st, dt, steps):
    """Generalised-leapfrog run: largest |dE/E|, momentum and angular-momentum drifts."""
    lf = SRLeapfrog()
    T0 = form.totals(dom, st.positions, st.momenta, st.amounts, st.thermal, st.smoothing_length)
    dE = dp = dL = 0.0
    for _ in range(steps):
        lf.step(form, dom, st, dt)
        T = form.totals(dom, st.positions, st.momenta, st.amounts, st.thermal, st.smoothing_length)
        dE = max(dE, abs(T["energy"] / T0["energy"] - 1.0))
        dp = max(dp, np.linalg.norm(T["momentum"] - T0["momentum"]) / T0["momentum_scale"])
        dL = max(dL, np.linalg.norm(T["angular_momentum"] - T0["angular_momentum"])
                 / T0["angular_momentum_scale"])
    return dE, dp, dL


@pytest.mark.parametrize(("base", "reference"), CASES, ids=CASE_IDS)
def test_T7_momentum_and_angular_momentum(base, reference):
    """200 steps of an open random blob, gamma up to 10: drifts <= 1e-13 and <= 1e-12."""
    form, dom, st = sr_random_set(2, base, reference, n=100)
    _, dp, dL = run_blob(form, dom, st, 0.1 * st.smoothing_length.min(), 200)
    assert dp <= 1e-13
    assert dL <= 1e-12


def test_T7_three_dimensions():
    form, dom, st = sr_random_set(3, "baryon", "base", n=100)
    _, dp, dL = run_blob(form, dom, st, 0.1 * st.smoothing_length.min(), 100)
    assert dp <= 1e-13
    assert dL <= 1e-12


@pytest.mark.parametrize(("base", "reference"), VARIATIONAL, ids=VARIATIONAL_IDS)
def test_T8_energy_error_scales_as_dt_squared(base, reference):
    form, dom, st = sr_random_set(2, base, reference, n=100)
    dt = 0.08 * st.smoothing_length.min()
    e1 = run_blob(form, dom, st.copy(), dt, 60)[0]
    e2 = run_blob(form, dom, st.copy(), 0.5 * dt, 120)[0]
    assert 3.6 <= e1 / e2 <= 4.4


@pytest.mark.parametrize(("base", "reference"), VARIATIONAL, ids=VARIATIONAL_IDS)
def test_T9_time_reversibility(base, reference):
    """100 steps, flip S, 100 steps: positions back to 1e-10 of the blob size."""
    form, dom, st = sr_random_set(2, base, reference, n=100)
    r0, S0 = st.positions.copy(), st.momenta.copy()
    lf = SRLeapfrog()
    dt = 0.1 * st.smoothing_length.min()
    for _ in range(100):
        lf.step(form, dom, st, dt)
    st.momenta = -st.momenta
    for _ in range(100):
        lf.step(form, dom, st, dt)
    assert np.abs(st.positions - r0).max() <= 1e-10 * np.ptp(r0, axis=0).max()
    assert np.abs(st.momenta + S0).max() <= 1e-10 * np.abs(S0).max()


# ------------------------------------------------------------------------------------ T11


def sr_sound_speed(base: str, n: int = 200, amplitude: float = 1e-4, t_end: float = 1.5,
                   cfl: float = 0.25) -> tuple[float, float]:
    """Standing wave in a periodic unit box from rest (1-D, ``n`` particles per wavelength,
    ``n0 = 1``; Gamma-law ``P0 = 1``). Returns the fitted ``omega / k`` and the exact ``c_s``."""
    from scipy.optimize import curve_fit

    form = RelativisticFormulation(kernel="M4", dimension=1, base=base)
    dom = Domain(1, box=[1.0], periodic=True)
    dx = 1.0 / n
    x0 = ((np.arange(n) + 0.5) * dx)[:, None]
    k = 2.0 * np.pi
    pos = np.mod(x0 - amplitude / k * np.sin(k * x0), 1.0)
    if base == "baryon":  # SPEC §9 T11: c_s = sqrt(Gamma P / (n w)), w = 1 + Gamma u
        G = form.eos.gamma
        K = np.ones(n)
        c_s = np.sqrt(G / (1.0 + G / (G - 1.0)))
    else:
        K, c_s = None, 1.0 / np.sqrt(3.0)
    st = State(pos, np.zeros((n, 1)), np.full(n, dx), K, np.full(n, form.eta * dx))
    lf = SRLeapfrog()
    dt = cfl * form.eta * dx
    steps = int(np.ceil(t_end / dt))
    t, amp = np.empty(steps + 1), np.empty(steps + 1)
    for i in range(steps + 1):
        xi = dom.displacement(st.positions, x0)[:, 0]
        t[i], amp[i] = st.time, 2.0 * np.mean(xi * np.sin(k * x0[:, 0]))
        if i < steps:
            lf.step(form, dom, st, dt)
    popt, _ = curve_fit(lambda t, a, w, p: a * np.cos(w * t + p), t, amp, p0=[amp[0], k * c_s, 0.0])
    return abs(popt[1]) / k, float(c_s)


@pytest.mark.filterwarnings("ignore::scipy.optimize.OptimizeWarning")
@pytest.mark.parametrize("base", ["baryon", "entropy"])
def test_T11_sound_speed_1d(base):
    """Gamma = 5/3, n = 1, P = 1: c_s = 0.690066; conformal: 1/sqrt(3); within 1 %."""
    c, c_s = sr_sound_speed(base)
    assert abs(c / c_s - 1.0) < 1e-2


# ------------------------------------------------------------------------------- bad input


def test_bad_names_and_eos():
    with pytest.raises(ConfigError, match="unknown base 'baryons'.*Did you mean 'baryon'"):
        RelativisticFormulation(base="baryons")
    with pytest.raises(ConfigError, match="unknown SR reference 'energi'"):
        RelativisticFormulation(reference="energi")
    with pytest.raises(ConfigError, match="needs an EOS of type ConformalGas"):
        RelativisticFormulation(base="entropy", eos=SRIdealGas(4.0 / 3.0))
    with pytest.raises(ConfigError, match="entropy_weighted"):
        RelativisticFormulation(base="entropy", reference="entropy_weighted", eos=ConformalGas())
    for g in (1.0, 2.5):
        with pytest.raises(ConfigError, match="gamma"):
            RelativisticFormulation(eos=SRIdealGas(g))


def test_bad_states_name_the_particle():
    form, dom, st = sr_random_set(2, "baryon", "entropy_weighted", n=30)
    v = np.zeros_like(st.momenta)
    v[4, 0] = 1.0
    with pytest.raises(StateError, match="particle 4: speed must be < 1"):
        form.momentum_from_velocity(dom, st.positions, v, st.amounts, st.thermal, st.smoothing_length)
    K = st.thermal.copy()
    K[7] = -1.0
    with pytest.raises(StateError, match="particle 7: entropy constant K"):
        form.evaluate(dom, st.positions, st.momenta, st.amounts, K, st.smoothing_length)
    nu = st.amounts.copy()
    nu[2] = -0.5
    with pytest.raises(StateError, match="particle 2: nu"):
        form.evaluate(dom, st.positions, st.momenta, nu, st.thermal, st.smoothing_length)
    S = st.momenta.copy()
    S[3, 1] = np.nan
    with pytest.raises(StateError, match="particle 3: S"):
        form.evaluate(dom, st.positions, S, st.amounts, st.thermal, st.smoothing_length)
    x = np.ones(30)
    x[5] = -1.0
    with pytest.raises(StateError, match="particle 5: lab-frame density"):
        form.evaluate(dom, st.positions, st.momenta, st.amounts, st.thermal, st.smoothing_length, x=x)
    with pytest.raises(ConfigError, match="needs the entropy constants"):
        form.evaluate(dom, st.positions, st.momenta, st.amounts, None, st.smoothing_length)


def test_signal_speed_and_timestep():
    """v_dt = max_b (lambda_a + lambda_b) lies in [2 c_s-ish, 2]; dt = C min H / v_dt (SPEC §8)."""
    form, dom, st = sr_random_set(2, "baryon", "base", n=60)
    r = rates(form, dom, st)
    vdt = form.signal_speed(dom, st.positions, r)
    assert np.all(vdt <= 2.0) and np.all(vdt >= 2.0 * r.sound_speed)
    fast = int(np.argmax(r.lorentz))
    assert vdt[fast] > 1.99  # gamma = 10: lambda ~ 1 along the motion
    dt = form.cfl_timestep(dom, st.positions, r)
    assert dt == pytest.approx(0.3 * np.min(r.smoothing_length / vdt))
    assert dt >= 0.15 * r.smoothing_length.min()


@pytest.mark.slow
def test_T7_1000_steps():
    """SPEC §9 T7 as written: 1000 steps (about 20 s; the default run has the 200-step
    :func:`test_T7_momentum_and_angular_momentum` for every case)."""
    form, dom, st = sr_random_set(2, "baryon", "base", n=100)
    _, dp, dL = run_blob(form, dom, st, 0.1 * st.smoothing_length.min(), 1000)
    assert dp <= 1e-13
    assert dL <= 1e-12
