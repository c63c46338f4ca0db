"""The user's workflow: configuration files, restarts, the conservation monitor, failing loudly,
atomic snapshots, progress logs and plots."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import varsph
import varsph.diagnostics
import varsph.formulations.newtonian
import varsph.io
import varsph.plotting
from varsph import config, problems
from varsph.cli import main
from varsph.errors import ConfigError, ConservationError, StateError, VarsphError

# ----------------------------------------------------------------------------- configuration


@pytest.mark.parametrize("name", sorted(problems.available()))
def test_default_file_round_trips(name):
    """`varsph config NAME` parses back to the problem's defaults."""
    text = config.default_toml(name)
    cfg = config.resolve(config.parse_toml(text))
    assert cfg.problem == name
    assert cfg.params == problems.get(name).resolve()
    assert "#" in text and "[monitor]" in text


def test_config_file_and_set_overrides(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text(textwrap.dedent("""
        [problem]
        name = "shock_tube"
        n_left = 200
        [formulation]
        reference = "entropy"
        [output]
        times = [0.01, 0.02]
        [run]
        t_end = 0.03
    """))
    cfg = config.load(path, config.parse_set(["formulation.kernel=WC4", "x0=0.4", "monitor.every=5"]))
    assert cfg.params["n_left"] == 200 and cfg.params["reference"] == "entropy"
    assert cfg.params["kernel"] == "WC4" and cfg.params["x0"] == 0.4
    assert cfg.settings["monitor"]["every"] == 5
    assert cfg.snapshot_times() == [0.01, 0.02, 0.03]
    cfg2 = config.resolve(overrides={"output.interval": 0.01, "t_end": 0.035})
    assert np.allclose(cfg2.snapshot_times(), [0.01, 0.02, 0.03, 0.035])


@pytest.mark.parametrize("doc, overrides, message", [
    ({"formulaton": {}}, {}, "Did you mean 'formulation'"),
    ({"formulation": {"kernal": "M4"}}, {}, "Did you mean 'kernel'"),
    ({}, {"n_lef": 3}, "Did you mean 'n_left'"),
    ({}, {"output.snapshot": 3}, "Did you mean 'snapshots'"),
    ({"problem": {"n_left": "many"}}, {}, "'n_left' must be an integer"),
    ({"problem": {"n_left": 2.5}}, {}, "'n_left' must be an integer"),
    ({"formulation": {"kernel": 3}}, {}, "'kernel' must be a string"),
    ({"monitor": {"energy": -1.0}}, {}, "monitor.energy must be positive"),
    ({"monitor": {"every": 0}}, {}, "monitor.every must be >= 1"),
    ({"run": {"progress": "fancy"}}, {}, "unknown value of run.progress"),
    ({"output": {"times": [0.1, 0.05]}}, {}, "must be increasing"),
    ({"output": {"times": "soon"}}, {}, "must be a list of numbers"),
    ({"output": {"times": [1.0]}}, {}, "go beyond run.t_end"),
    ({"run": {"t_end": -1.0}}, {}, "t_end must be positive"),
    ({"problem": {"name": "nosuch"}}, {}, "unknown problem 'nosuch'"),
    ({"problem": 3}, {}, "must be a table"),
])
def test_config_errors_name_the_key(doc, overrides, message):
    with pytest.raises(ConfigError, match=message):
        config.resolve(doc, overrides)


def test_invalid_toml_is_a_config_error(tmp_path):
    (tmp_path / "bad.toml").write_text("[run\nt_end = 1")
    with pytest.raises(ConfigError, match="invalid TOML"):
        config.load(tmp_path / "bad.toml")
    with pytest.raises(ConfigError, match="cannot read"):
        config.load(tmp_path / "missing.toml")


_KEYS = ["name", "n_left", "kernel", "reference", "eta", "gamma", "viscosity", "alpha_min",
         "courant", "dt", "snapshots", "times", "interval", "t_end", "max_steps", "progress",
         "enabled", "every", "energy", "momentum", "x0", "rho_left", "bogus", "dimension", ""]
_SECTIONS = [*config.SECTIONS, "bogus"]
_scalars = (st.none() | st.booleans() | st.integers(-10**30, 10**30)
            | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12))
_values = st.recursive(_scalars, lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=5), c,
                                                                                         max_size=2),
                       max_leaves=6)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(_SECTIONS) | st.text(max_size=6),
                       st.dictionaries(st.sampled_from(_KEYS) | st.text(max_size=6), _values, max_size=4)
                       | _values, max_size=4),
       st.dictionaries(st.sampled_from(_KEYS + [f"{s}.{k}" for s in _SECTIONS for k in _KEYS[:8]])
                       | st.text(max_size=8), _values, max_size=3))
def test_fuzz_config_only_raises_config_errors(doc, overrides):
    """Arbitrary parsed TOML and overrides either resolve or raise ConfigError, nothing else."""
    try:
        cfg = config.resolve(doc, overrides)
    except ConfigError:
        return
    cfg.snapshot_times()
    config.to_toml(cfg)


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=80))
def test_fuzz_toml_text_and_set_strings(text):
    try:
        config.resolve(config.parse_toml(text))
    except ConfigError:
        pass
    try:
        config.resolve(overrides=config.parse_set([text]))
    except ConfigError:
        pass


@settings(max_examples=25, deadline=None)
@given(st.sampled_from(["n_left", "x0", "rho_left", "P_right", "gamma", "courant", "eta", "kernel",
                        "reference", "alpha_min", "alpha_max", "dimension", "layers"]),
       st.integers(-5, 300) | st.floats(-1e3, 1e3) | st.sampled_from([float("nan"), float("inf"), -0.0])
       | st.text(max_size=4))
def test_fuzz_build_only_raises_varsph_errors(key, value):
    """Building the problem from a fuzzed parameter fails only with a documented error."""
    try:
        cfg = config.resolve(overrides={key: value, "n_left": 40 if key != "n_left" else value})
        problems.get(cfg.problem).build(**cfg.params)
    except VarsphError:
        pass


@pytest.mark.parametrize("dimension", [1, 3])
@pytest.mark.parametrize("rho_left", [5.757679379753722e-231, 1e-6, 1e300])
def test_shock_tube_refuses_a_density_ratio_that_asks_for_too_many_particles(dimension, rho_left):
    """An extreme density ratio (a fuzzed example) is a ConfigError before any array is made,
    not numpy's size error or a memory error. (The mirrored tube: its count of rho_left = 1e-6
    in 1-D, twice the open tube's 5e6, is over the limit of 1e7.)"""
    cfg = config.resolve(overrides={"rho_left": rho_left, "n_left": 40, "dimension": dimension,
                                    "boundary": "mirrored"})
    with pytest.raises(ConfigError, match="particles"):
        problems.get("shock_tube").build(**cfg.params)


# ----------------------------------------------------------------------------- restarts

def _interrupted_then_restarted(tmp_path, name, t_end, **params):
    """Uninterrupted run into A; a run into B killed after 60 % of the time, restarted from its
    second snapshot. Returns the final snapshots of A and B."""
    p = problems.get(name)
    a_dir, b_dir = tmp_path / "A", tmp_path / "B"
    p.build(**params).run(t_end, a_dir, snapshots=4)

    class Kill(Exception):
        pass

    def kill(sim):
        if sim.state.time > 0.6 * t_end:
            raise Kill

    with pytest.raises(Kill):
        p.build(**params).run(t_end, b_dir, snapshots=4, callback=kill)
    assert not (b_dir / "snapshot_0004.h5").exists()
    sim = varsph.Simulation.from_snapshot(b_dir / "snapshot_0002.h5")
    sim.run(t_end, b_dir)
    return varsph.load(a_dir / "snapshot_0004.h5"), varsph.load(b_dir / "snapshot_0004.h5"), a_dir, b_dir


@pytest.mark.parametrize("name, t_end, params", [
    ("shock_tube", 0.03, {"n_left": 200, "reference": "energy"}),  # predictor KDK, dissipation
    ("random_blob", 0.2, {"n": 120, "reference": "entropy"}),      # symplectic KDK
    ("kelvin_helmholtz", 0.02, {"n": 16}),                         # 2-D, switch
])
def test_restart_is_bit_identical(tmp_path, name, t_end, params):
    a, b, a_dir, b_dir = _interrupted_then_restarted(tmp_path, name, t_end, **params)
    assert a.step == b.step and a.time == b.time
    for key, arr in a.fields.items():
        assert np.array_equal(arr, b.fields[key]), key
    # the diagnostics log continues as if never interrupted
    rows_a = varsph.diagnostics.DiagnosticsLog.read(a_dir / "diagnostics.csv")
    rows_b = varsph.diagnostics.DiagnosticsLog.read(b_dir / "diagnostics.csv")
    assert rows_a == rows_b


def test_cli_restart_continues_and_refuses_physics_changes(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "shock_tube", "--set", "n_left=200", "--set", "t_end=0.02", "--set", "snapshots=2",
            "--out", str(out), "-q"]
    assert main(args) == 0
    full = varsph.load(out / "snapshot_0002.h5")
    assert main(["run", "--restart", str(out / "snapshot_0001.h5"), "--out", str(tmp_path / "r"), "-q"]) == 0
    again = varsph.load(tmp_path / "r" / "snapshot_0002.h5")
    for key, arr in full.fields.items():
        assert np.array_equal(arr, again.fields[key]), key
    assert again.config["run_config"]["problem"]["n_left"] == 200
    assert again.config["varsph_version"] == varsph.__version__
    code = main(["run", "--restart", str(out / "snapshot_0001.h5"), "--set", "gamma=1.3", "-q"])
    assert code == 2 and "cannot change the physics" in capsys.readouterr().err


# ----------------------------------------------------------------------------- monitor, failures

class _ThirdLawBroken(varsph.formulations.newtonian.NewtonianFormulation):
    """A formulation whose forces on every other particle are weakened by 10 %: the pair
    forces no longer cancel (Newton's third law broken), so the total momentum drifts. (Through
    the public constructor, ``Simulation(domain, formulation, state)``, and the engine's
    end-of-force hook; no compiled pass of its own.)"""

    def end_force(self, *args, **kwargs):
        rates = super().end_force(*args, **kwargs)
        weaken = np.ones(rates.acceleration.shape[0])
        weaken[::2] = 0.9
        rates.acceleration = rates.acceleration * weaken[:, None]
        return rates


def _broken(sim):
    """``sim``'s particles and settings, run by :class:`_ThirdLawBroken`."""
    f = sim.formulation
    form = _ThirdLawBroken(kernel=f.kernel.name, dimension=f.dimension,
                           reference=f.reference.name, gamma=f.gamma, eta=f.eta,
                           h_tolerance=f.h_tolerance, fixed_h=f.fixed_h,
                           dissipation=f.dissipation)
    return varsph.Simulation(sim.domain, form, sim.state, courant=sim.courant, dt=sim.dt,
                             parameters=sim.parameters)


def test_monitor_stops_forces_that_break_the_third_law(tmp_path):
    sim = _broken(problems.get("random_blob").build(n=100))
    with pytest.raises(ConservationError, match="momentum drift .* exceeds monitor.momentum"):
        sim.run(0.2, tmp_path, monitor={"every": 2})
    assert (tmp_path / "diagnostics.csv").exists()
    # turned off, the same run goes on
    sim = _broken(problems.get("random_blob").build(n=100))
    sim.run(0.02, monitor=False)
    assert sim.state.time == pytest.approx(0.02)
    assert sim.log.max_drift("momentum_drift") > 1e-10  # (the drift the monitor would stop)


@pytest.mark.parametrize("name, params, t_end", [
    ("shock_tube", {"n_left": 200}, 0.05),
    ("shock_tube", {"n_left": 200, "reference": "energy"}, 0.05),
    ("sedov", {"dimension": 2, "n": 24}, None),
    ("gresho", {"n": 16}, 0.05),
    ("kelvin_helmholtz", {"n": 16}, 0.05),
    ("square", {"n": 16}, 0.05),
    ("acoustic_wave", {"n": 32}, 0.2),
    ("random_blob", {"n": 100}, 0.2),
])
def test_monitor_quiet_on_validation_problems(name, params, t_end):
    """The default thresholds, checked every step, do not stop the validation problems."""
    sim = problems.get(name).build(**params)
    sim.run(t_end or sim.parameters["t_end"], monitor={"every": 1})


def test_failed_step_writes_last_good_snapshot(tmp_path):
    sim = problems.get("shock_tube").build(n_left=200, reference="energy")
    sim.dt = 0.05  # far above the CFL step: the internal energy goes negative
    with pytest.raises(StateError, match=r"particle \d+: .*internal energy.*run stopped at t=") as e:
        sim.run(0.5, tmp_path)
    assert "last_good.h5" in str(e.value)
    good = varsph.load(tmp_path / "last_good.h5")
    assert np.all(good.internal_energy > 0) and np.all(np.isfinite(good.positions))
    assert varsph.Simulation.from_snapshot(tmp_path / "last_good.h5").state.time == good.time


def test_snapshot_refuses_non_finite_data(tmp_path):
    sim = problems.get("random_blob").build(n=50)
    sim.state.momenta[7, 0] = np.nan
    sim.invalidate()
    with pytest.raises(StateError, match="particle 7"):
        varsph.io.write_snapshot(tmp_path / "s.h5", sim)
    assert not list(tmp_path.iterdir())


_WRITER = """
import sys, varsph
sim = varsph.problems.get("shock_tube").build(n_left=20000, boundary="mirrored")
varsph.io.write_snapshot(sys.argv[1], sim)
print("ready", flush=True)
while True:
    sim.state.time += 1.0
    varsph.io.write_snapshot(sys.argv[1], sim)
"""


def test_killed_writer_leaves_previous_snapshot_readable(tmp_path):
    path = tmp_path / "snap.h5"
    rng = np.random.default_rng(3)
    for _ in range(3):
        proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(path)], stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.05, 0.4))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        snap = varsph.load(path)  # the last complete snapshot, never a truncated file
        assert snap.positions.shape == (45000, 1) and float(snap.time).is_integer()


# ----------------------------------------------------------------------------- progress, plots

def test_run_log_and_quiet(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--set", "n_left=200", "--set", "t_end=0.01", "--set", "run.progress=log",
                 "--set", "run.log_every=0.0001", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "varsph: t=" in err and "eta=" in err
    log = (out / "run.log").read_text()
    assert "wrote snapshot_0005.h5" in log and "done: t=0.01" in log
    assert main(["run", "--set", "n_left=200", "--set", "t_end=0.01", "--out", str(out), "-q"]) == 0
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err == ""


def test_interpolated_map_is_exact_for_a_constant_field():
    sim = problems.get("square").build(n=16)
    frame = varsph.plotting._frame_from_sim(sim)
    grid, extent = varsph.plotting.interpolate_map(frame, np.full(sim.state.n, 2.5), resolution=40)
    assert np.all(np.isfinite(grid)) and np.max(np.abs(grid - 2.5)) < 1e-13
    rho, _ = varsph.plotting.interpolate_map(frame, frame.field("density"), resolution=40)
    assert 0.9 < np.nanmin(rho) and np.nanmax(rho) < 4.4  # between the two densities (1 and 4)


@pytest.mark.parametrize("name, params", [
    ("shock_tube", {"n_left": 200, "t_end": 0.01}),  # (profiles)
    ("square", {"n": 16, "t_end": 0.01}),  # (maps)
    # (slices; the 3-D Sedov blast's first steps compile a force pass no other default test uses)
    pytest.param("sedov", {"dimension": 3, "n": 16, "t_end": 0.001}, marks=pytest.mark.slow),
])
def test_plot_command(tmp_path, name, params, capsys):
    out = tmp_path / "run"
    sets = [x for k, v in params.items() for x in ("--set", f"{k}={v}")]
    assert main(["run", name, *sets, "--set", "snapshots=1", "--out", str(out), "-q"]) == 0
    assert main(["plot", str(out / "snapshot_0001.h5"), "--field", "density", "--field", "pressure",
                 "-o", str(tmp_path / "s.png")]) == 0
    assert main(["plot", str(out), "--diagnostics", "-o", str(tmp_path / "d.png")]) == 0
    for f in ("s.png", "d.png"):
        assert (tmp_path / f).stat().st_size > 5000
    assert main(["plot", str(out), "--field", "nosuch"]) == 2
    assert "unknown field 'nosuch'" in capsys.readouterr().err


def test_snapshot_opens_in_yt(tmp_path):
    """Interoperability: yt's GADGET HDF5 reader loads the snapshot with the same particle data."""
    yt = pytest.importorskip("yt")
    yt.set_log_level(40)
    sim = problems.get("sedov").build(dimension=2, n=16)
    path = varsph.io.write_snapshot(tmp_path / "snapshot_0000.h5", sim)
    ds = yt.load(str(path), unit_base={"length": (1.0, "cm"), "velocity": (1.0, "cm/s"), "mass": (1.0, "g")},
                 bounding_box=[[-0.5, 0.5], [-0.5, 0.5], [-0.5, 0.5]])
    ad = ds.all_data()
    order = np.argsort(ad["PartType0", "ParticleIDs"].d)
    snap = varsph.load(path)
    assert np.array_equal(ad["PartType0", "Density"].d[order], snap.density[np.argsort(snap.ids)])
    assert np.array_equal(ad["PartType0", "SmoothingLength"].d[order],
                          snap.smoothing_length[np.argsort(snap.ids)])
    assert float(ds.current_time.d) == snap.time
