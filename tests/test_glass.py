"""Glass initial conditions (issue 29, item 2): :mod:`varsph.ics.glass` and ``lattice = "glass"``
in the problems.

The numbers asserted are the measured ones of ``docs/initial_conditions.md`` with a margin:
the quality of small glasses (density error, force, pairs), that a tiled glass is as good as
its block, the on-disk cache, the errors, a gas at rest on a glass, and the problems built on
glasses. The long measurements (a 16^3 glass evolved at rest, 3-D Sod on a glass) are slow.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import varsph
from varsph.errors import ConfigError, ConvergenceError
from varsph.ics import glass as gl
from varsph.simulation import Simulation


@pytest.fixture(scope="module", autouse=True)
def glass_cache(tmp_path_factory):
    """One cache folder for the module's glasses (the cache tests use their own)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("VARSPH_CACHE", str(tmp_path_factory.mktemp("glass_cache")))
        yield


# ----------------------------------------------------------------------------- quality
def test_m6_glass_2d_meets_the_density_targets():
    """M6, 16^2: rms 1.3e-4, max 4.7e-4 (measured), force below the tolerance, no pairs."""
    g = gl.cached_glass(2, 16, kernel="M6")
    assert g.converged and g.pairs == 0
    assert g.positions.shape == (256, 2)
    assert g.rms_error <= 1e-3 and g.max_error <= 1e-2
    assert g.rms_error <= 3e-4 and g.max_error <= 1e-3
    assert g.acceleration_rms <= gl.DEFAULT_TOLERANCE["pressure"]
    # the report is what the production density sum gives on the returned positions
    e = gl.density_error(g.positions, 1.0, kernel="M6")
    assert e["rms"] == pytest.approx(g.rms_error, rel=1e-6)


def test_m6_glass_3d_meets_the_density_targets():
    """M6, 10^3: rms 2.1e-4, max 7.7e-4 (measured)."""
    g = gl.cached_glass(3, 10, kernel="M6")
    assert g.converged and g.pairs == 0
    assert g.rms_error <= 1e-3 and g.max_error <= 1e-2
    assert g.rms_error <= 4e-4 and g.max_error <= 2e-3


def test_m4_glass_2d_is_at_rest_with_a_larger_density_error():
    """M4 (the default kernel), 16^2: the isothermal equilibrium has rms 2.8e-3, max 8.9e-3
    (measured): above the issue's 1e-3, the price of M4's 18 neighbours in 2-D."""
    g = gl.cached_glass(2, 16)
    assert g.converged and g.pairs == 0
    assert 1e-3 < g.rms_error <= 5e-3 and g.max_error <= 2e-2


def test_m4_in_3d_pairs_and_is_refused():
    """M4 at the default eta = 2.4 in 3-D pairs particles on a glass (pairing instability):
    the relaxation stops and :func:`glass` raises, naming the cause and the remedy."""
    g = gl.make_glass(3, 12, kernel="M4")
    assert not g.converged and g.pairs > 0
    with pytest.raises(ConvergenceError, match="pairing instability.*M6"):
        gl.glass(3, 12, kernel="M4", cache=False)


def test_density_objective_gives_a_small_density_error():
    g = gl.cached_glass(2, 16, objective="density")
    assert g.converged
    assert g.rms_error <= 1e-3 and g.max_error <= 1e-2


def test_a_random_start_gives_a_glass_too():
    """M4, 16^2 from a uniform random start: rms 3.3e-3, max 9.2e-3 (measured)."""
    g = gl.cached_glass(2, 16, start="random")
    assert g.converged and g.pairs == 0
    assert g.rms_error <= 5e-3 and g.max_error <= 2e-2


# ----------------------------------------------------------------------------- periodic, tiles
def test_tiled_glass_has_the_same_density_error():
    """A glass is periodic: 2 x 3 copies have the particle densities of one, to rounding."""
    pos = gl.glass(2, 16, kernel="M6")
    one = gl.density_error(pos, 1.0, kernel="M6")
    tiled = gl.tile(pos, 1.0, [2, 3])
    assert tiled.shape == (6 * 256, 2)
    assert tiled.min() >= 0.0 and tiled[:, 0].max() < 2.0 and tiled[:, 1].max() < 3.0
    many = gl.density_error(tiled, [2.0, 3.0], kernel="M6")
    for k in ("rms", "max", "mean"):
        assert many[k] == pytest.approx(one[k], rel=1e-9, abs=1e-12)


def test_glass_of_a_box_of_unequal_sides_and_its_scale():
    """Counts per axis and box lengths: positions in the box; the same glass in a box twice
    as large is the same array times 2 (the cache key is in spacings)."""
    a = gl.glass(2, [24, 12], [2.0, 1.0], kernel="M6")
    assert a.shape == (288, 2)
    assert a.min() >= 0.0 and a[:, 0].max() < 2.0 and a[:, 1].max() < 1.0
    b = gl.glass(2, [24, 12], [4.0, 2.0], kernel="M6")
    assert np.array_equal(b, 2.0 * a)
    assert gl.density_error(a, [2.0, 1.0], kernel="M6")["rms"] <= 1e-3


def test_fill_puts_a_glass_in_a_region():
    p = gl.fill([-0.5, 0.25], [0.5, 0.75], 1.0 / 16, kernel="M6")
    assert p.shape == (16 * 8, 2)
    assert np.all(p >= [-0.5, 0.25]) and np.all(p < [0.5, 0.75])


# ----------------------------------------------------------------------------- the cache
def test_cache_reads_the_same_array_and_misses_on_a_change(tmp_path, monkeypatch):
    monkeypatch.setenv("VARSPH_CACHE", str(tmp_path))
    first = gl.cached_glass(2, 12, kernel="M6", seed=3)
    assert not first.cached
    files = sorted(tmp_path.glob("glass_2d_144_*.npz"))
    assert len(files) == 1 and files[0] == gl.glass_path(2, 12, kernel="M6", seed=3)
    stored = json.loads(str(np.load(files[0])["parameters"]))
    assert stored["seed"] == 3 and stored["kernel"] == "M6" and stored["version"]

    def no_relaxing(*args, **kwargs):
        raise AssertionError("relaxed although the glass is cached")

    with monkeypatch.context() as mp:
        mp.setattr(gl, "make_glass", no_relaxing)
        again = gl.cached_glass(2, 12, kernel="M6", seed=3)
        assert again.cached and again.rms_error == first.rms_error
        assert np.array_equal(again.positions, first.positions)  # bit for bit
        with pytest.raises(AssertionError, match="relaxed"):
            gl.glass(2, 12, kernel="M6", seed=4)  # another seed: a miss
        with pytest.raises(AssertionError, match="relaxed"):
            gl.glass(2, 12, kernel="M6", seed=3, tolerance=1e-6)  # another tolerance
    assert gl.glass_path(2, 12, kernel="M6", seed=4) != files[0]
    assert gl.glass_path(2, 12, kernel="M6", seed=3, eta=2.6) != files[0]
    assert gl.glass_path(2, 12, kernel="M4", seed=3) != files[0]
    assert gl.glass_path(2, 12, kernel="M6", seed=3, box=5.0) == files[0]  # (scale-free)
    # no temporary file left behind; a damaged file is rebuilt
    assert [f.name for f in tmp_path.iterdir()] == [files[0].name]
    files[0].write_bytes(b"not a glass")
    rebuilt = gl.cached_glass(2, 12, kernel="M6", seed=3)
    assert not rebuilt.cached and np.array_equal(rebuilt.positions, first.positions)


def test_cache_false_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("VARSPH_CACHE", str(tmp_path / "none"))
    gl.glass(2, 12, kernel="M6", seed=5, cache=False)
    assert not (tmp_path / "none").exists()


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize("args, kwargs, pattern", [
    ((4, 16), {}, "dimension must be 1, 2 or 3"),
    ((True, 16), {}, "dimension must be 1, 2 or 3"),
    ((2, 0), {}, "n must be an integer >= 1"),
    ((2, 16.5), {}, "n must be an integer"),
    ((3, [16, 16]), {}, "n must be one particle count per side or 3 counts"),
    ((2, 16), {"box": -1.0}, "box must be one positive length"),
    ((2, 16), {"box": [1.0, 2.0, 3.0]}, "box must be one positive length or 2"),
    ((2, 16), {"kernel": "M5"}, "kernel"),
    ((2, 16), {"eta": -1.0}, "eta"),
    ((2, 16), {"seed": -1}, "seed must be an integer >= 0"),
    ((2, 16), {"objective": "energy"}, "objective must be one of pressure, density"),
    ((2, 16), {"tolerance": 0.0}, "tolerance must be positive"),
    ((2, 16), {"start": "grid"}, "start must be one of lattice, random"),
    ((2, 8), {"start": "random"}, "at most 0.25 of it with the random start.*10 spacings"),
    ((2, 16), {"max_iterations": 0}, "max_iterations must be an integer >= 1"),
    ((2, 5), {}, "the box is too small for the kernel.*6 spacings or more"),
    ((3, 200), {}, "more than 2000000"),
])
def test_bad_arguments_are_named(args, kwargs, pattern):
    with pytest.raises(ConfigError, match=pattern):
        gl.glass(*args, **kwargs)


def test_not_converged_raises_with_what_was_reached():
    with pytest.raises(ConvergenceError, match="max_iterations=5.*raise max_iterations"):
        gl.glass(2, 12, kernel="M6", max_iterations=5, cache=False)


def test_save_writes_the_positions(tmp_path):
    g = gl.cached_glass(2, 12, kernel="M6")
    assert np.array_equal(np.load(gl.save(tmp_path / "g.npy", g)), g.positions)
    with np.load(gl.save(tmp_path / "g.npz", g)) as z:
        assert np.array_equal(z["positions"], g.positions)
        assert json.loads(str(z["report"]))["rms_error"] == g.rms_error
    text = np.loadtxt(gl.save(tmp_path / "g.txt", g))
    assert np.allclose(text, g.positions, rtol=1e-15, atol=0)
    with pytest.raises(ConfigError, match="unknown glass file type '.h5'"):
        gl.save(tmp_path / "g.h5", g)


def test_tile_and_density_error_bad_input():
    with pytest.raises(ConfigError, match="reps must be an integer >= 1"):
        gl.tile(np.zeros((4, 2)), 1.0, [2, 0])
    with pytest.raises(ConfigError, match="positions must be"):
        gl.tile(np.zeros(4), 1.0, 2)
    with pytest.raises(ConfigError, match="spacing must be positive"):
        gl.fill([0.0, 0.0], [1.0, 1.0], 0.0)


# ----------------------------------------------------------------------------- at rest
def _at_rest(positions: np.ndarray, d: int, kernel: str, crossings: float = 5.0) -> float:
    """The largest ``v_rms / c_s`` of a gas at rest (one ``u``, ``c_s = 1``, unit box) on the
    glass, sampled 10 times over ``crossings`` sound-crossing times."""
    g = 5.0 / 3.0
    u = 1.0 / (g * (g - 1.0))  # (c_s^2 = gamma (gamma - 1) u = 1 at rho = 1)
    sim = Simulation.from_arrays(positions, np.zeros_like(positions), 1.0 / len(positions), u,
                                 dimension=d, box=[1.0] * d, periodic=True, gamma=g,
                                 kernel=kernel)
    worst = 0.0
    for k in range(1, 11):
        sim.run(crossings * k / 10, snapshots=0, diagnostics_every=10**9)
        worst = max(worst, float(np.sqrt(np.mean(np.sum(sim.state.momenta**2, axis=1)))))
    return worst


def test_gas_at_rest_stays_at_rest_on_a_2d_glass():
    """M4, 16^2, 5 sound-crossing times: v_rms / c_s stays far below 1e-3."""
    assert _at_rest(gl.glass(2, 16), 2, "M4") <= 1e-3


@pytest.mark.slow
def test_gas_at_rest_stays_at_rest_on_a_3d_glass():
    """M6, 16^3 (about a minute to relax): measured v_rms / c_s = 2.9e-4 over 5 sound
    crossings; the glass has rms density error 2.1e-4, max 9.9e-4."""
    g = gl.cached_glass(3, 16, kernel="M6")
    assert g.rms_error <= 1e-3 and g.max_error <= 1e-2
    assert _at_rest(g.positions, 3, "M6") <= 1e-3


# ----------------------------------------------------------------------------- problems
def test_problems_build_on_glasses():
    """lattice = "glass" in gresho, sedov (2-D), kelvin_helmholtz and square: the particles
    are the glass's (or two glasses'), with equal masses and the densities asked for."""
    gr = varsph.problems.get("gresho").build(n=16, lattice="glass")
    assert gr.state.n == 256
    assert gl.density_error(gr.state.positions, 1.0)["rms"] <= 5e-3
    se = varsph.problems.get("sedov").build(dimension=2, n=16, lattice="glass")
    assert se.state.n == 256 and np.all(np.abs(se.state.positions) <= 0.5)
    kh = varsph.problems.get("kelvin_helmholtz").build(n=16, lattice="glass")
    y = kh.state.positions[:, 1]
    assert np.all((y >= 0.0) & (y < 1.0))
    rho = kh.rates().density
    band = (y > 0.35) & (y < 0.65)
    outside = (y < 0.15) | (y > 0.85)
    assert np.median(rho[band]) == pytest.approx(2.0, rel=0.03)
    assert np.median(rho[outside]) == pytest.approx(1.0, rel=0.03)
    sq = varsph.problems.get("square").build(n=16, lattice="glass")
    p = sq.state.positions
    assert np.ptp(sq.state.amounts) == 0.0
    inner = np.all((p > 0.35) & (p < 0.65), axis=1)
    far = np.all((p < 0.15) | (p > 0.85), axis=1)
    rho = sq.rates().density
    assert np.median(rho[inner]) == pytest.approx(4.0, rel=0.02)
    assert np.median(rho[far]) == pytest.approx(1.0, rel=0.02)


@pytest.mark.parametrize("boundary", ["mirrored", "open"])
def test_shock_tube_slab_on_two_glasses(boundary):
    """2-D Sod slab on glasses: equal masses, both states at their densities (to 1 %), the
    spacings in the ratio (rho_left / rho_right)^(1/2); the mirrored tube's image likewise, the
    open tube's held zones continue the glasses (periodic) at the same densities where the
    fluid sees them (within a support radius of the tube's ends)."""
    sim = varsph.problems.get("shock_tube").build(dimension=2, n_left=40, layers=8,
                                                  lattice="glass", boundary=boundary)
    x = sim.state.positions[:, 0]
    rho = sim.rates().density
    ranges = [(0.05, 0.4, 1.0), (0.6, 0.95, 0.125)]
    if boundary == "mirrored":
        ranges += [(1.05, 1.4, 0.125), (1.6, 1.95, 1.0)]
        n_left = np.count_nonzero((x < 0.5) | (x >= 1.5))
    else:
        held = sim.state.held()
        assert held is not None and np.array_equal(held, (x < 0.0) | (x >= 1.0))
        H = sim.rates().smoothing_length
        ranges += [(-H[x < 0].mean(), 0.0, 1.0), (1.0, 1.0 + H[x >= 1].mean(), 0.125)]
        n_left = np.count_nonzero((x >= 0.0) & (x < 0.5))
    for lo, hi, exact in ranges:
        sel = (x > lo) & (x < hi)
        assert abs(np.mean(rho[sel]) / exact - 1.0) <= 0.01  # (count rounding: 0.4 %)
    tube = (x >= 0.0) & (x < 1.0) if boundary == "open" else np.ones(x.size, dtype=bool)
    n_right = np.count_nonzero(tube) - n_left
    assert n_left / n_right == pytest.approx(8.0, rel=0.02)


@pytest.mark.parametrize("problem, params, pattern", [
    ("shock_tube", {"dimension": 1, "lattice": "glass"}, "needs dimension 2 or 3"),
    ("shock_tube", {"dimension": 2, "lattice": "hexagonal"}, "lattice must be one of cubic, glass"),
    ("shock_tube", {"dimension": 2, "lattice": "glass", "relax_contacts": -1}, "relax_contacts"),
    ("square", {"lattice": "hex"}, "lattice must be one of cubic, glass"),
    ("kelvin_helmholtz", {"lattice": "hex"}, "lattice must be 'cubic', 'hexagonal' or 'glass'"),
])
def test_problem_lattice_errors(problem, params, pattern):
    with pytest.raises(ConfigError, match=pattern):
        varsph.problems.get(problem).build(**params)


@pytest.mark.slow
def test_sod_3d_on_a_glass_plateau():
    """3-D Sod slab on M6 glasses (n_left = 40, layers = 8, t = 0.2; about 80 s): the
    post-shock plateau within 2 % of the exact 0.26557 (measured -1.3 %, L1(rho) = 1.1e-2; on
    the cubic lattice -9.2 % with M6, -6.9 % with M4)."""
    sim = varsph.problems.get("shock_tube").build(dimension=3, n_left=40, layers=8,
                                                  lattice="glass", kernel="M6")
    sim.run(0.2, snapshots=0, diagnostics_every=10**9)
    obs = varsph.problems.get("shock_tube").observe(sim)
    assert math.isfinite(obs["plateau_density"])
    assert abs(obs["plateau_density"] / obs["plateau_density_exact"] - 1.0) <= 0.02
    assert obs["L1_rho"] <= 1.5e-2
