"""Public API, snapshots and the errors raised for bad input."""

from __future__ import annotations

import numpy as np
import pytest

import varsph
from varsph.engine.smoothing import solve_smoothing_length
from varsph.errors import ConfigError, ConvergenceError, StateError


def _lattice_1d(n=64):
    x = (np.arange(n) + 0.5) / n
    return x, np.zeros(n), np.full(n, 1.0 / n), np.full(n, 1.5)


def test_from_arrays_and_rates_shapes():
    rng = np.random.default_rng(0)
    n = 300
    pos = rng.random((n, 2))
    sim = varsph.Simulation.from_arrays(pos, np.zeros((n, 2)), np.full(n, 1.0 / n), 1.0,
                                        dimension=2, box=[1.0, 1.0], periodic=True)
    r = sim.rates()
    assert r.acceleration.shape == (n, 2)
    for name in ("du_dt", "density", "pressure", "smoothing_length"):
        assert getattr(r, name).shape == (n,)
    # rates() does not advance time
    assert sim.state.time == 0.0 and sim.state.step == 0
    assert np.all(r.density > 0) and np.all(r.pressure > 0)
    # calling rates() again gives the same arrays and leaves the state alone
    H = sim.state.smoothing_length.copy()
    r2 = sim.rates()
    assert np.array_equal(r2.acceleration, r.acceleration)
    assert np.array_equal(sim.state.smoothing_length, H)


def test_periodic_uniform_lattice_is_in_equilibrium():
    x, v, m, u = _lattice_1d()
    sim = varsph.Simulation.from_arrays(x, v, m, u, dimension=1, box=[1.0], periodic=True)
    r = sim.rates()
    assert np.max(np.abs(r.acceleration)) < 1e-10
    # uniform to rounding; the M4 lattice sum at eta = 2.4 is 1.8e-3 above the true density
    assert np.ptp(r.density) < 1e-12
    assert abs(r.density.mean() - 1.0) < 3e-3


@pytest.mark.parametrize(
    "kwargs, exc, pattern",
    [
        ({"kernel": "M7"}, ConfigError, "unknown kernel 'M7'"),
        ({"reference": "volume"}, ConfigError, "unknown reference 'volume'"),
        ({"gamma": 1.0}, ConfigError, "gamma must be > 1"),
        ({"eta": 0.5}, ConfigError, "eta=0.5 is too small"),
        ({"courant": 0.0}, ConfigError, "courant"),
    ],
)
def test_bad_configuration(kwargs, exc, pattern):
    x, v, m, u = _lattice_1d()
    with pytest.raises(exc, match=pattern):
        varsph.Simulation.from_arrays(x, v, m, u, dimension=1, box=[1.0], periodic=True, **kwargs)


def test_bad_particles_name_the_index():
    x, v, m, u = _lattice_1d()
    m2 = m.copy()
    m2[5] = 0.0
    with pytest.raises(StateError, match="particle 5: mass"):
        varsph.Simulation.from_arrays(x, v, m2, u, dimension=1, box=[1.0], periodic=True)
    u2 = u.copy()
    u2[9] = -1.0
    with pytest.raises(StateError, match="particle 9: internal energy"):
        varsph.Simulation.from_arrays(x, v, m, u2, dimension=1, box=[1.0], periodic=True)
    x2 = x.copy()
    x2[3] = 1.5
    with pytest.raises(StateError, match="particle 3 lies outside the periodic box"):
        varsph.Simulation.from_arrays(x2, v, m, u, dimension=1, box=[1.0], periodic=True)
    v2 = v.copy()
    v2[7] = np.nan
    with pytest.raises(StateError, match="particle 7: velocities not finite"):
        varsph.Simulation.from_arrays(x, v2, m, u, dimension=1, box=[1.0], periodic=True)
    with pytest.raises(ConfigError, match="periodic axes need a box"):
        varsph.Simulation.from_arrays(x, v, m, u, dimension=1, periodic=True)


def test_too_few_particles_for_the_periodic_box():
    x, v, m, u = _lattice_1d(3)
    with pytest.raises(StateError, match="exceeds half the periodic box"):
        varsph.Simulation.from_arrays(x, v, m, u, dimension=1, box=[1.0], periodic=True)


def test_unconverged_smoothing_length_raises():
    sim = varsph.problems.get("random_blob").build(n=50)
    s = sim.state
    with pytest.raises(ConvergenceError, match="smoothing length of particle"):
        solve_smoothing_length(sim.domain, s.positions, s.amounts, s.amounts,
                               s.smoothing_length * 3.0, 0, 2.4, tol=1e-10, max_iter=1)


def test_run_writes_snapshots_and_diagnostics(tmp_path):
    sim = varsph.problems.get("acoustic_wave").build(n=64, t_end=0.1)
    sim.run(0.1, output=tmp_path, snapshots=2)
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["diagnostics.csv", "run.log", "snapshot_0000.h5", "snapshot_0001.h5", "snapshot_0002.h5"]
    snap = varsph.load(tmp_path / "snapshot_0002.h5")
    assert snap.time == pytest.approx(0.1, abs=1e-12)
    assert snap.positions.shape == (64, 1)
    assert np.array_equal(snap.positions, sim.state.positions)
    assert np.array_equal(snap.density, sim.rates().density)
    assert snap.config["formulation"]["reference"] == "mass"
    assert snap.config["parameters"]["problem"] == "acoustic_wave"
    assert snap.config["varsph_version"] == varsph.__version__
    import h5py

    with h5py.File(tmp_path / "snapshot_0002.h5") as f:
        assert f["PartType0/Coordinates"].shape == (64, 3)
        assert list(f["Header"].attrs["NumPart_ThisFile"]) == [64, 0, 0, 0, 0, 0]
        for key in ("Velocities", "Masses", "Density", "InternalEnergy", "Pressure",
                    "SmoothingLength", "ParticleIDs"):
            assert key in f["PartType0"]
    lines = (tmp_path / "diagnostics.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert {"time", "E_tot", "momentum_drift", "energy_drift"} <= set(header)
    assert float(lines[-1].split(",")[header.index("time")]) == pytest.approx(0.1)


def test_snapshot_refuses_non_finite_data(tmp_path):
    from varsph.io import write_snapshot

    sim = varsph.problems.get("acoustic_wave").build(n=64)
    sim.rates().density[4] = np.nan
    with pytest.raises(StateError, match="particle 4 has non-finite Density"):
        write_snapshot(tmp_path / "bad.h5", sim)
    assert list(tmp_path.iterdir()) == []  # nothing left behind


def test_problem_parameters_are_checked():
    p = varsph.problems.get("acoustic_wave")
    with pytest.raises(ConfigError, match="Did you mean 'amplitude'"):
        p.build(amplitud=1e-3)
    with pytest.raises(ConfigError, match="'n' must be an integer"):
        p.build(n=10.5)
    with pytest.raises(ConfigError, match="unknown problem 'sodd'"):
        varsph.problems.get("sodd")
    with pytest.raises(ConfigError, match="t_end must be finite and greater"):
        p.build(n=32).run(-1.0)


def test_failed_step_leaves_the_state_unchanged():
    sim = varsph.problems.get("shock_tube").build(n_left=200)
    sim.step()
    before = sim.state.copy()
    with pytest.raises(StateError, match="became"):
        sim.step(dt=10.0)  # absurdly large: the predicted thermal state goes negative
    for name in ("positions", "momenta", "thermal", "smoothing_length", "alpha"):
        assert np.array_equal(getattr(sim.state, name), getattr(before, name))
    assert sim.state.time == before.time and sim.state.step == before.step
    sim.step()  # and the run can go on


def test_wrap_never_returns_the_upper_corner():
    from varsph.engine.geometry import Domain

    dom = Domain(1, box=[[0.1], [0.4]], periodic=True)
    x = np.array([[0.4 - 1e-17], [0.1 - 1e-17], [0.7], [-0.2]])
    dom.wrap(x)
    assert np.all((x >= 0.1) & (x < 0.4))


# ----------------------------------------------------------------------------- particle order

def _shuffled_box(keep: bool, n: int = 4000, **kw) -> varsph.Simulation:
    from varsph.bench import make_box

    pos, vel, n = make_box(n, shuffle=True)  # (a random order: far from the cell order)
    sim = varsph.Simulation.from_arrays(pos, vel, 1.0 / n, 1.5, dimension=3, box=np.ones(3),
                                        periodic=True, dissipation=True, **kw)
    sim.keep_cell_order = keep
    return sim


def test_keeping_the_cell_order_changes_indices_not_results():
    """``keep_cell_order`` (the default) puts the particles in the cell order of the
    neighbour search, ``ids`` with them; per particle the run is the same bit for bit as one
    in the order given."""
    from varsph.engine.loops import displaced

    a, b = _shuffled_box(True), _shuffled_box(False)
    n = a.state.n
    for _ in range(3):
        a.step(2e-4)
        b.step(2e-4)
    assert np.array_equal(b.ids, np.arange(n))
    assert not np.array_equal(a.ids, np.arange(n))
    assert np.array_equal(np.sort(a.ids), np.arange(n))
    for name in ("positions", "momenta", "amounts", "thermal", "smoothing_length", "alpha"):
        assert np.array_equal(getattr(a.state, name), getattr(b.state, name)[a.ids]), name
    ra, rb = a.rates(), b.rates()
    for name in ("acceleration", "du_dt", "density", "pressure", "internal_energy",
                 "smoothing_length", "div_v", "dalpha_dt", "viscous_heating", "conduction"):
        assert np.array_equal(getattr(ra, name), getattr(rb, name)[a.ids]), name
    # the passes' frame: about the state's order for a, a random permutation of it for b
    assert displaced(ra.smoothing.order, 64) * 8 <= n
    assert displaced(rb.smoothing.order, 64) > 0.9 * n
    # the pairs, as particle indices, are those of the new indices
    pa = set(zip(a.ids[ra.smoothing.pi].tolist(), a.ids[ra.smoothing.pj].tolist(), strict=True))
    pb = set(zip(rb.smoothing.pi.tolist(), rb.smoothing.pj.tolist(), strict=True))
    assert {tuple(sorted(p)) for p in pa} == pb


def test_restart_after_the_order_changed_is_bit_identical(tmp_path):
    """A run in a random order is put in cell order by its first step; a restart from a
    later snapshot (stored in the new order) repeats the run bit for bit, and the queries
    in between (rates, snapshots) leave the order alone."""
    a = _shuffled_box(True, n=1500, dt=2e-4)
    a.run(1e-3, tmp_path / "A", snapshots=2)
    given = varsph.load(tmp_path / "A" / "snapshot_0000.h5").fields["ParticleIDs"]
    middle = varsph.load(tmp_path / "A" / "snapshot_0001.h5").fields["ParticleIDs"]
    assert np.array_equal(given, np.arange(a.state.n))
    assert not np.array_equal(middle, given)
    b = varsph.Simulation.from_snapshot(tmp_path / "A" / "snapshot_0001.h5")
    ids = b.ids.copy()
    b.rates()
    assert np.array_equal(b.ids, ids)
    b.run(1e-3, tmp_path / "B")
    fa = varsph.load(tmp_path / "A" / "snapshot_0002.h5").fields
    fb = varsph.load(tmp_path / "B" / "snapshot_0002.h5").fields
    assert np.array_equal(fa["ParticleIDs"], a.ids)
    for key, arr in fa.items():
        assert np.array_equal(arr, fb[key]), key


def test_sort_particles_puts_a_state_in_cell_order_now():
    """:meth:`Simulation.sort_particles` sorts a state given in a random order at once (the
    rates then in the same order, and unchanged per particle)."""
    from varsph.engine.loops import displaced

    sim = _shuffled_box(False)
    before = sim.rates().acceleration.copy()
    sim.sort_particles()
    assert displaced(sim.rates().smoothing.order, 0) == 0
    assert np.array_equal(sim.rates().acceleration, before[sim.ids])
