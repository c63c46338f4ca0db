"""The geometry contract of `varsph.engine.geometry` (docs/engine.md, "Geometry"): a Cartesian `Domain`
is its own frame with factors exactly 1; a `MetricDomain`'s frame is the Cartesian domain of its
box in proper lengths, in which the engine's sums equal those of that plain domain; the Milne
factors of SPEC_MILNE §2.1 and §3.1; loud checks; descriptions that read back."""

from __future__ import annotations

import numpy as np
import pytest

from varsph.engine.geometry import Domain, MetricDomain, geometry_from_dict, milne
from varsph.engine.kernels import Kernel
from varsph.engine.smoothing import solve_smoothing_length
from varsph.errors import ConfigError, StateError

ETA = 2.4  # the M4 2-D default of the formulations


def test_cartesian_domain_is_its_own_frame():
    dom = Domain(2, box=[1.0, 2.0], periodic=[True, False])
    pos = np.array([[0.1, 0.2], [0.5, 1.5]])
    assert not dom.time_dependent
    for t in (0.0, 3.5):
        s = dom.scale_factors(t)
        assert s.shape == (2,) and s.tolist() == [1.0, 1.0]
        assert dom.volume_factor(t) == 1.0 and type(dom.volume_factor(t)) is float
        assert dom.density_factor(t) == 1.0 and type(dom.density_factor(t)) is float
        assert dom.frame(t) is dom
        assert dom.to_frame(pos, t) is pos
        assert dom.from_frame(pos, t) is pos


def _lattice(n: int, box: np.ndarray, seed: int) -> np.ndarray:
    """A perturbed ``n x n`` lattice inside ``[0, box)``."""
    rng = np.random.default_rng(seed)
    g = (np.arange(n) + 0.5) / n
    pos = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    pos = (pos + rng.uniform(-0.3, 0.3, pos.shape) / n) * box
    return np.mod(pos, box)


def test_constant_scales_give_the_sums_of_the_scaled_plain_domain():
    box = np.array([1.0, 4.0])
    scales = np.array([2.0, 0.5])
    geo = MetricDomain(2, box=box, periodic=True, scale_factors=(2.0, 0.5), volume_factor=1.0)
    pos = _lattice(20, box, seed=5)
    geo.check_inside(pos)
    t = 0.7
    fr = geo.frame(t)
    assert type(fr) is Domain and fr is geo.frame(1.9)  # constant scales: one frame
    assert not geo.time_dependent
    np.testing.assert_array_equal(fr.lower, [0.0, 0.0])
    np.testing.assert_array_equal(fr.upper, [2.0, 2.0])
    np.testing.assert_array_equal(fr.length, [2.0, 2.0])
    assert fr.periodic.tolist() == [True, True]
    assert geo.density_factor(t) == 1.0  # 1 / (2 * 0.5)

    plain = Domain(2, box=box * scales, periodic=True)
    fpos = geo.to_frame(pos, t)
    np.testing.assert_array_equal(fpos, pos * scales)
    fr.check_inside(fpos)
    np.testing.assert_array_equal(geo.from_frame(fpos, t), pos)
    n = pos.shape[0]
    w = np.full(n, 1.0 / n)
    H0 = np.full(n, ETA * 2.0 / np.sqrt(n))
    kid = Kernel("M4", 2).id
    a = solve_smoothing_length(fr, fpos, w, w, H0, kid, ETA)
    b = solve_smoothing_length(plain, pos * scales, w, w, H0, kid, ETA)
    np.testing.assert_allclose(a.y, b.y, rtol=1e-14, atol=0)
    np.testing.assert_allclose(a.H, b.H, rtol=1e-14, atol=0)


def test_to_frame_keeps_periodic_positions_inside():
    """A coordinate just below the upper corner whose product rounds onto the frame's corner is
    put at the frame's lower corner (its image), so the frame's box check holds."""
    up = 0.7
    s = 3.0
    x = np.nextafter(up, 0.0)
    assert x * s == up * s  # rounds onto the corner
    geo = MetricDomain(1, box=[up], periodic=True, scale_factors=[s])
    f = geo.to_frame(np.array([[x], [0.5]]), 0.0)
    assert f[:, 0].tolist() == [0.0, 1.5]
    geo.frame(0.0).check_inside(f)


def test_milne_factors():
    g2 = milne(2, box=[10.0, 10.0])
    gm = milne(3, box=[[0.0, 0.0, -1.0], [10.0, 10.0, 1.0]], periodic=[False, False, True],
               kernel="metric")
    gc = milne(3, box=[[0.0, 0.0, -1.0], [10.0, 10.0, 1.0]], periodic=[False, False, True],
               kernel="coordinate", length=0.6)
    for g in (g2, gm, gc):
        assert g.time_dependent and g.name == "milne"
    for tau in (0.6, 1.0, 2.75, 13.0):
        assert g2.scale_factors(tau).tolist() == [1.0, 1.0]
        assert g2.volume_factor(tau) == tau
        assert g2.density_factor(tau) == tau  # N = sigma* / tau (SPEC_MILNE §2.1)
        assert gm.scale_factors(tau).tolist() == [1.0, 1.0, tau]
        assert gm.volume_factor(tau) == tau
        assert abs(gm.density_factor(tau) - 1.0) <= 1e-15  # m = mu = tau (§3.1)
        assert gc.scale_factors(tau).tolist() == [1.0, 1.0, 0.6]
        assert gc.volume_factor(tau) == tau
        assert abs(gc.density_factor(tau) - tau / 0.6) <= 1e-15 * tau / 0.6  # m = mu = lambda
    # 2-D: unit scales, so the engine's frame positions are the coordinates themselves
    pos = np.array([[1.0, 2.0], [3.0, 4.0]])
    assert g2.to_frame(pos, 1.5) is pos
    # the coordinate kernel's frame does not move with tau
    assert gc.frame(0.6) is gc.frame(5.0)
    np.testing.assert_array_equal(gc.frame(5.0).box, [[0.0, 0.0, -0.6], [10.0, 10.0, 0.6]])


def test_metric_kernel_frame_follows_tau():
    g = milne(3, box=[[0.0, 0.0, -1.0], [10.0, 10.0, 1.0]], periodic=[False, False, True],
              kernel="metric")
    f1 = g.frame(1.0)
    assert g.frame(1.0) is f1  # cached for the last tau
    f2 = g.frame(2.5)
    assert f2 is not f1
    np.testing.assert_array_equal(f1.lower, [0.0, 0.0, -1.0])
    np.testing.assert_array_equal(f2.lower, [0.0, 0.0, -2.5])
    assert f1.upper.tolist() == [10.0, 10.0, 1.0]
    assert f2.upper.tolist() == [10.0, 10.0, 2.5]
    assert f1.length.tolist() == [np.inf, np.inf, 2.0]
    assert f2.length.tolist() == [np.inf, np.inf, 5.0]
    assert f2.periodic.tolist() == [False, False, True]
    q = np.array([[1.0, 2.0, 0.5], [3.0, 4.0, -0.25]])
    np.testing.assert_array_equal(g.to_frame(q, 2.5), [[1.0, 2.0, 1.25], [3.0, 4.0, -0.625]])
    np.testing.assert_array_equal(g.from_frame(g.to_frame(q, 2.5), 2.5), q)
    np.testing.assert_array_equal(g.to_frame(q, 1.0), q)
    # proper separations: a coordinate difference d_eta is tau * d_eta long
    dq = f2.displacement(g.to_frame(q[:1], 2.5), g.to_frame(q[1:], 2.5))
    np.testing.assert_allclose(dq, [[-2.0, -2.0, 0.75 * 2.5]], rtol=1e-15)


def test_bad_factors_raise_config_error_naming_them():
    with pytest.raises(ConfigError, match="scale_factors must be finite and > 0"):
        MetricDomain(2, scale_factors=(1.0, 0.0))
    with pytest.raises(ConfigError, match="scale_factors must be finite and > 0"):
        MetricDomain(2, scale_factors=(1.0, np.nan))
    with pytest.raises(ConfigError, match=r"scale_factors must have shape \(2,\)"):
        MetricDomain(2, scale_factors=(1.0, 1.0, 1.0))
    with pytest.raises(ConfigError, match="volume_factor must be finite and > 0"):
        MetricDomain(2, volume_factor=-1.0)
    with pytest.raises(ConfigError, match="volume_factor must be finite and > 0"):
        MetricDomain(2, volume_factor=np.inf)
    # callables: checked when evaluated, the message naming t
    g = MetricDomain(2, scale_factors=lambda t: (1.0, t), volume_factor=lambda t: t - 1.0,
                     name="test")
    with pytest.raises(ConfigError, match=r"test geometry: scale_factors\(t=-2.0\) must be finite"):
        g.frame(-2.0)
    with pytest.raises(ConfigError, match=r"volume_factor\(t=0.5\) must be finite and > 0"):
        g.density_factor(0.5)
    bad_shape = MetricDomain(2, scale_factors=lambda t: (1.0,))
    with pytest.raises(ConfigError, match=r"scale_factors\(t=1.0\) must have shape \(2,\)"):
        bad_shape.scale_factors(1.0)
    # Milne: tau must be positive
    with pytest.raises(ConfigError, match=r"milne geometry: volume_factor\(t=0.0\)"):
        milne(2).volume_factor(0.0)
    with pytest.raises(ConfigError, match=r"milne geometry: scale_factors\(t=-1.0\)"):
        milne(3, kernel="metric").frame(-1.0)
    with pytest.raises(ConfigError, match="milne: dimension"):
        milne(1)
    with pytest.raises(ConfigError, match="milne: kernel"):
        milne(3, kernel="proper")
    with pytest.raises(ConfigError, match="milne: length"):
        milne(3, length=0.0)
    with pytest.raises(StateError, match=r"positions must have shape \(N, 2\)"):
        MetricDomain(2, scale_factors=(2.0, 1.0)).to_frame(np.zeros((3, 3)), 0.0)


def _same_geometry(a: Domain, b: Domain, times) -> None:
    assert type(a) is type(b)
    assert a.to_dict() == b.to_dict()
    for t in times:
        assert a.scale_factors(t).tolist() == b.scale_factors(t).tolist()
        assert a.volume_factor(t) == b.volume_factor(t)
        np.testing.assert_array_equal(a.frame(t).box, b.frame(t).box)


def test_descriptions_read_back():
    times = (0.6, 2.0)
    cart = Domain(3, box=[[0.0, -1.0, 0.0], [1.0, 1.0, 2.0]], periodic=[True, False, True])
    d = cart.to_dict()
    assert set(d) == {"dimension", "lower", "upper", "periodic"}  # as before geometries
    back = geometry_from_dict(d)
    _same_geometry(back, cart, times)
    assert geometry_from_dict(Domain(2).to_dict()).box.tolist() == Domain(2).box.tolist()
    for g in (milne(2, box=[5.0, 5.0], periodic=True),
              milne(3, box=[[0.0, 0.0, -2.0], [5.0, 5.0, 2.0]], periodic=True, kernel="metric"),
              milne(3, box=[[0.0, 0.0, -2.0], [5.0, 5.0, 2.0]], periodic=[False, False, True],
                    length=0.6)):
        d = g.to_dict()
        assert d["metric"]["name"] == "milne"
        back = geometry_from_dict(d)
        _same_geometry(back, g, times)
        assert back.density_factor(1.3) == g.density_factor(1.3)
    assert milne(3, length=0.6).to_dict()["metric"]["parameters"] == {"kernel": "coordinate",
                                                                      "length": 0.6}
    const = MetricDomain(2, box=[1.0, 4.0], periodic=True, scale_factors=(2.0, 0.5),
                         volume_factor=3.0, name="stretched")
    _same_geometry(geometry_from_dict(const.to_dict()), const, times)
    opaque = MetricDomain(2, scale_factors=lambda t: (1.0, t), name="opaque")
    with pytest.raises(ConfigError, match="geometry 'opaque' cannot be rebuilt"):
        geometry_from_dict(opaque.to_dict())
    bad = milne(2).to_dict()
    bad["metric"]["parameters"] = {"speed": 1.0}
    with pytest.raises(ConfigError, match="bad parameters of the 'milne' geometry"):
        geometry_from_dict(bad)


def test_the_engine_evaluates_in_the_frame_and_cartesian_formulations_refuse_metrics():
    """`engine.evaluate` runs the passes in the geometry's frame: a formulation evaluated in a
    constant-scale geometry gives the rates of the plain domain of the scaled box at the
    scaled positions (the same numbers in the same code: to rounding). The Newtonian and SR
    formulations have no metric terms, so a run of theirs refuses a metric geometry."""
    from varsph import Simulation
    from varsph.engine.evaluation import evaluate
    from varsph.formulations.newtonian import NewtonianFormulation
    from varsph.state import State

    box = np.array([1.0, 4.0])
    scales = np.array([2.0, 0.5])
    geo = MetricDomain(2, box=box, periodic=True, scale_factors=(2.0, 0.5), volume_factor=1.0)
    pos = _lattice(16, box, seed=2)
    n = pos.shape[0]
    rng = np.random.default_rng(3)
    vel = rng.normal(0.0, 0.1, (n, 2))
    m = np.full(n, 1.0 / n)
    u = rng.uniform(1.0, 1.5, n)
    H = np.full(n, ETA * 2.0 / np.sqrt(n))
    form = NewtonianFormulation(dimension=2)
    a = evaluate(form, geo, State(pos, vel, m, u, H), 0.3)
    b = evaluate(form, Domain(2, box=box * scales, periodic=True),
                 State(pos * scales, vel, m, u, H), 0.3)
    for name in ("acceleration", "du_dt", "density", "smoothing_length"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-13,
                                   atol=1e-13 * np.abs(getattr(b, name)).max())
    with pytest.raises(ConfigError, match="newtonian formulation runs in Cartesian geometry"):
        Simulation(geo, form, State(pos, vel, m, u, H))
