"""Heavy-ion initial conditions (SPEC_MILNE §8.1, §10 M12): the TRENTo reader, the Monte
Carlo Glauber model, eccentricities and the ``heavy_ion`` problem."""

from __future__ import annotations

import numpy as np
import pytest

from varsph.errors import ConfigError
from varsph.ics.glauber import NUCLEI, glauber_event, sample_nucleus, sigma_nn
from varsph.ics.grid import EntropyGrid, eccentricities
from varsph.ics.trento import read_trento
from varsph.problems import get
from varsph.problems.heavy_ion import momentum_anisotropy


def _synthetic_event(step=0.2, n=40):
    """A TRENTo-like grid (two offset Gaussians) with its header values, as upstream writes it:
    ``mult = step**2 sum(grid)``."""
    x = (np.arange(n) + 0.5) * step - n * step / 2.0
    X, Y = np.meshgrid(x, x, indexing="xy")  # (rows are y)
    grid = 40.0 * np.exp(-((X - 0.5) ** 2 / 4.0 + Y**2 / 2.0)) + 20.0 * np.exp(-(X**2 + (Y - 1) ** 2))
    return grid, {"b": 6.5, "npart": 120, "mult": step**2 * grid.sum(), "e2": 0.21, "e3": 0.07}


def _write_text(path, grid, info):
    with open(path, "w") as f:
        f.write("# event 0\n")
        for k in ("b", "npart", "mult", "e2", "e3"):
            f.write(f"# {k} = {float(info[k])!r}\n")
        np.savetxt(f, grid, fmt="%.17g")


def test_trento_reader_infers_the_step_from_text_and_hdf5(tmp_path):
    """M12: the grid step from ``sqrt(mult / sum(grid))`` equals the true step to <= 1e-12 in
    both formats, and the particles' ``sum nu`` equals ``mult`` to <= 1e-6 (threshold 1e-8)."""
    h5py = pytest.importorskip("h5py")
    grid, info = _synthetic_event()
    _write_text(tmp_path / "0.dat", grid, info)
    with h5py.File(tmp_path / "events.hdf", "w") as f:
        for i in range(2):
            ds = f.create_dataset(f"event_{i}", data=grid * (1 + i))
            for k, v in info.items():
                ds.attrs[k] = v * (1 + i) if k == "mult" else v
    for path, event in ((tmp_path / "0.dat", 0), (tmp_path / "events.hdf", 1)):
        g = read_trento(path, event=event)
        assert abs(g.step - 0.2) <= 1e-12 * 0.2
        assert g.info["npart"] == 120 and g.info["b"] == 6.5
        _, nu = g.particles(threshold=1e-8)
        assert abs(nu.sum() - g.info["mult"]) <= 1e-6 * g.info["mult"]
        x, y = g.centres()
        assert x[0] == pytest.approx(-0.2 * 40 / 2 + 0.1) and np.allclose(x, y)
    with pytest.raises(ConfigError, match="differs from the given step"):
        read_trento(tmp_path / "0.dat", step=0.1)
    with pytest.raises(ConfigError, match="event_5"):
        read_trento(tmp_path / "events.hdf", event=5)
    with pytest.raises(ConfigError, match="does not exist"):
        read_trento(tmp_path / "missing.dat")


def test_eccentricity_of_an_elliptic_gaussian():
    """For a Gaussian of widths ``sx``, ``sy``, ``eps_2 = |sy**2 - sx**2| / (sy**2 + sx**2)``
    with its plane along the short axis; ``eps_3 = 0`` by symmetry."""
    d = 0.05
    x = (np.arange(400) + 0.5) * d - 10.0
    X, Y = np.meshgrid(x, x, indexing="xy")
    sx, sy = 1.0, 1.5
    w = np.exp(-(X**2) / (2 * sx**2) - Y**2 / (2 * sy**2)).ravel()
    pos = np.stack([X.ravel() + 0.3, Y.ravel() - 0.2], axis=1)  # (off centre: about the centre)
    ecc = eccentricities(pos, w)
    assert ecc[2][0] == pytest.approx((sy**2 - sx**2) / (sy**2 + sx**2), rel=1e-8)
    assert ecc[3][0] <= 1e-12
    assert abs(np.cos(2 * ecc[2][1])) == pytest.approx(1.0, abs=1e-9)


def test_glauber_events():
    """sigma_NN of the fit (42 mb at 200 GeV, 67 mb at 5.02 TeV); Woods-Saxon nuclei of the
    right size; central Pb-Pb has most nucleons participating and a round overlap, a
    mid-central one fewer participants and a larger eps_2; the same seed gives the same event."""
    assert sigma_nn(200.0) == pytest.approx(41.3, abs=0.3)
    assert sigma_nn(5020.0) == pytest.approx(67.3, abs=0.3)
    rng = np.random.default_rng(5)
    nuc = sample_nucleus(rng, "Pb")
    assert nuc.shape == (208, 3)
    r_rms = np.sqrt(np.mean(np.sum(nuc**2, axis=1)))
    assert 5.0 < r_rms < 5.9  # (Woods-Saxon R = 6.62, a = 0.546: <r^2>^(1/2) = 5.44 fm)
    central = glauber_event("Pb", 5020.0, 0.0, seed=2)
    mid = glauber_event("Pb", 5020.0, 9.0, seed=2)
    assert central.info["npart"] > 360 and 60 < mid.info["npart"] < 240
    e_c = eccentricities(*central.particles(1e-8))[2][0]
    e_m = eccentricities(*mid.particles(1e-8))[2][0]
    assert e_c < 0.15 and e_m > 0.2
    again = glauber_event("Pb", 5020.0, 9.0, seed=2)
    assert np.array_equal(again.values, mid.values)
    assert central.total() == pytest.approx(central.info["mult"])
    assert 1.0e4 < central.total() < 2.2e4  # (norm 75: ~7.5 dN_ch/deta for 0-5 % at 5.02 TeV)
    au = glauber_event("Au", 200.0, 0.0, seed=1)
    assert au.info["npart"] <= 2 * NUCLEI["Au"][0]
    with pytest.raises(ConfigError, match="nucleus"):
        glauber_event("U", 200.0)
    with pytest.raises(ConfigError, match="overlap"):
        glauber_event("Pb", 5020.0, 20.0)
    with pytest.raises(ConfigError, match="sqrt_s"):
        sigma_nn(1.0)


def test_heavy_ion_problem_runs_and_conserves(tmp_path):
    """A coarse Pb-Pb event (dx = 0.5 fm) from the Glauber model: it reports its event,
    runs a few steps with the transverse momentum and angular momentum exact to rounding
    and K = H + W to the time-step error; the same event read back from a TRENTo text file
    of its grid gives the same particles."""
    sim = get("heavy_ion").build(dx=0.5, b=6.0, t_end=1.0)
    notes = sim.notes
    assert notes["source"] == "glauber" and notes["npart"] > 100
    assert 0.0 < notes["eps_2"] < 1.0 and 0.3 < notes["T_max_GeV"] < 0.8
    d0 = sim.diagnostics()
    for _ in range(5):
        sim.step()
    d = sim.diagnostics()
    assert np.max(np.abs(d["momentum"] - d0["momentum"])) <= 1e-13 * d0["mass"]
    assert abs(d["angular_momentum"][0] - d0["angular_momentum"][0]) <= \
        1e-13 * d["angular_momentum_scale"]
    assert abs(d["total"] - d0["total"]) <= 1e-3 * abs(d0["total"])
    # the same grid through the TRENTo reader
    grid = glauber_event("Pb", 5020.0, 6.0, seed=1, step=0.5)
    info = {"b": 6.0, "npart": grid.info["npart"], "mult": grid.total(), "e2": 0.0, "e3": 0.0}
    _write_text(tmp_path / "ev.dat", grid.values, info)
    other = get("heavy_ion").build(dx=0.5, t_end=1.0, trento_file=str(tmp_path / "ev.dat"))
    assert other.notes["source"] == "trento"
    base = get("heavy_ion").build(dx=0.5, b=6.0, t_end=1.0)
    assert other.state.n == base.state.n
    o, q = np.lexsort(other.state.positions.T), np.lexsort(base.state.positions.T)
    assert np.allclose(other.state.positions[o], base.state.positions[q], rtol=0, atol=1e-12)
    assert np.allclose(other.state.amounts[o], base.state.amounts[q], rtol=1e-12)


def test_heavy_ion_bad_input():
    hi = get("heavy_ion")
    with pytest.raises(ConfigError, match="nucleus"):
        hi.build(nucleus="Xe")
    with pytest.raises(ConfigError, match="t_end"):
        hi.build(tau0=1.0, t_end=0.5)
    with pytest.raises(ConfigError, match="does not exist"):
        hi.build(trento_file="/nonexistent/event.dat")
    with pytest.raises(ConfigError, match="norm"):
        hi.build(norm=-1.0)
    with pytest.raises(ConfigError, match="b must be finite and >= 0"):
        hi.build(b=-1.0)
    with pytest.raises(ConfigError, match="threshold"):
        EntropyGrid(np.ones((4, 4)), 0.1).particles(threshold=1.5)
    with pytest.raises(ConfigError, match="cell"):
        EntropyGrid(np.full((4, 4), -1.0), 0.1)


def test_flow_builds_up_along_the_short_axis():
    """A mid-central event (b = 8 fm: the overlap is longer along y) develops a positive
    momentum anisotropy ``<T^xx - T^yy> / <T^xx + T^yy>``, which is ~0 at the start (at
    rest: only the pressure, isotropic)."""
    sim = get("heavy_ion").build(dx=0.5, b=8.0, t_end=3.0)
    assert abs(momentum_anisotropy(sim)) <= 1e-12
    assert sim.notes["eps_2"] > 0.2
    sim.run(3.0, snapshots=0)
    assert momentum_anisotropy(sim) > 0.02


def test_trento_energy_grid_is_converted_through_the_eos(tmp_path):
    """A TRENTo grid of ``tau0 eps`` [GeV/fm^2] (``trento_grid = "energy"``) gives the particles
    of the ``tau0 s`` grid it was made from, for the conformal gas and the QCD table."""
    from varsph.physics.eos import HBARC, ConformalGas
    from varsph.physics.qcd_eos import qcd_eos

    grid = glauber_event("Pb", 5020.0, 6.0, seed=1, step=0.5)
    tau0 = 0.6
    for name, eos in (("conformal", ConformalGas()), ("hotqcd", qcd_eos("hotqcd"))):
        s = grid.values / tau0
        hot = s > 0.0
        eps = np.zeros_like(s)
        if name == "conformal":
            T = eos.temperature(s[hot])
            eps[hot] = T * s[hot] - eos.pressure(T)
        else:
            eps[hot] = eos.energy_density(s[hot])
        info = {"b": 6.0, "npart": 1, "mult": grid.total(), "e2": 0.0, "e3": 0.0}
        _write_text(tmp_path / "s.dat", grid.values, info)
        ev = eps * tau0 * HBARC
        _write_text(tmp_path / "e.dat", ev, {**info, "mult": float(ev.sum() * 0.25)})
        a = get("heavy_ion").build(dx=0.5, t_end=1.0, eos=name, trento_file=str(tmp_path / "s.dat"))
        b = get("heavy_ion").build(dx=0.5, t_end=1.0, eos=name, trento_file=str(tmp_path / "e.dat"),
                                   trento_grid="energy")
        oa, ob = np.lexsort(a.state.positions.T), np.lexsort(b.state.positions.T)
        assert np.allclose(b.state.amounts[ob], a.state.amounts[oa], rtol=1e-12), name
