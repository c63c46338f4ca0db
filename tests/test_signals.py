"""Batch-job friendly runs (issue 28, item 5): SIGTERM and SIGINT stop `varsph run` after the
current step with a restart point `checkpoint.h5`, and `run.checkpoint_every` writes one every
so much wall-clock time. The signal tests send the signal to a real `varsph run` process and
restart from what it left."""

from __future__ import annotations

import itertools
import pickle
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import varsph
from varsph import config, problems
from varsph.errors import ConfigError, RunInterrupted

# A restart from checkpoint.h5 starts from the exact rates of the stored state, where the
# uninterrupted run went on from the rates its predictor leapfrog carried (evaluated at the
# predicted velocities and energies of the last step: SPEC §8): the two continuations differ at
# the level of the time-integration error, not of rounding. Measured for this shock tube
# (n_left=800, t_end=0.2, varsph 0.1.0, restarts after steps 1 to 1000): largest relative
# density difference per particle at t_end 2.4e-6, largest position difference 3.7e-8 (the
# tube is [0, 1]); for n_left=200, t_end=0.05, restarted after 4 and 27 steps: 2.2e-5 and 3.1e-7,
# 9.2e-6 and 8.1e-8. The bounds are 2-3 orders above what was measured. (Writing a checkpoint
# does not change the run that goes on: test_checkpoints_leave_the_run_unchanged_and_restart_it.)
DENSITY_RTOL = 1e-3
POSITION_ATOL = 1e-5

_PROGRESS = re.compile(r"\(\d+\.\d %\) step=")
_ARGS = ["shock_tube", "--set", "n_left=800", "--set", "run.progress=log",
         "--set", "run.log_every=0.2"]
"""A 1-D run of a few seconds after compiling (about 1100 steps of 1800 particles)."""
_T_END = 0.2
_TIMEOUT = 300.0  # s: a cold numba cache compiles for about a minute first


def _varsph(*args: str, cwd: Path, name: str) -> subprocess.Popen:
    """``python -m varsph ARGS`` in the background, its output in files ``name.out/.err``."""
    out = (cwd / f"{name}.out").open("w")
    err = (cwd / f"{name}.err").open("w")
    return subprocess.Popen([sys.executable, "-m", "varsph", *args], cwd=cwd, stdout=out,
                            stderr=err, text=True)


def _wait_for_progress(proc: subprocess.Popen, log: Path) -> None:
    """Wait until the run has logged a progress line (it is stepping, its handlers are in)."""
    deadline = time.monotonic() + _TIMEOUT
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"varsph run ended with status {proc.returncode} before any progress line")
        if log.exists() and _PROGRESS.search(log.read_text()):
            return
        time.sleep(0.02)
    proc.kill()
    pytest.fail(f"no progress line in {log} after {_TIMEOUT} s")


def _by_id(snap: varsph.io.Snapshot, field: str) -> np.ndarray:
    return snap.fields[field][np.argsort(snap.fields["ParticleIDs"])]


@pytest.mark.parametrize("sig, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)],
                         ids=["SIGTERM", "SIGINT"])
def test_signal_stops_the_run_with_a_restart_point(tmp_path, sig, status):
    if signal.getsignal(sig) == signal.SIG_IGN:  # (inherited: varsph leaves it ignored)
        pytest.skip(f"{sig.name} is ignored in this process and so in its children")
    out, ref = tmp_path / "run", tmp_path / "ref"
    proc = _varsph("run", *_ARGS, "--out", str(out), cwd=tmp_path, name="run")
    # the uninterrupted run, alongside (SIGTERM only: one comparison is enough)
    full = _varsph("run", *_ARGS, "--out", str(ref), "-q", cwd=tmp_path, name="ref") \
        if sig == signal.SIGTERM else None
    try:
        _wait_for_progress(proc, out / "run.log")
        proc.send_signal(sig)
        assert proc.wait(timeout=_TIMEOUT) == status
    finally:
        proc.kill()
    err = (tmp_path / "run.err").read_text()
    ckpt = out / "checkpoint.h5"
    line = rf"stopped by signal {sig.name} at t=\S+ \(step \d+\); restart with: " \
           rf"varsph run --restart {re.escape(str(ckpt))}"
    assert re.search(line, (out / "run.log").read_text()), (out / "run.log").read_text()
    assert re.search("varsph: " + line, err) and "Traceback" not in err, err
    stopped = varsph.load(ckpt)
    assert 0.0 < stopped.time < _T_END
    assert not (out / "snapshot_0005.h5").exists()
    assert (out / "diagnostics.csv").exists()

    # the restart the log line names continues to t_end and the snapshot numbering
    done = subprocess.run([sys.executable, "-m", "varsph", "run", "--restart", str(ckpt), "-q"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=_TIMEOUT)
    assert done.returncode == 0, done.stderr
    final = varsph.load(out / "snapshot_0005.h5")
    assert final.time == pytest.approx(_T_END, rel=1e-12)
    assert not ckpt.exists()  # (the last snapshot is the restart point now)
    assert "done: t=0.2" in (out / "run.log").read_text()
    if full is None:
        return
    assert full.wait(timeout=_TIMEOUT) == 0, (tmp_path / "ref.err").read_text()
    whole = varsph.load(ref / "snapshot_0005.h5")
    # (not bit for bit: see DENSITY_RTOL)
    np.testing.assert_allclose(_by_id(final, "Density"), _by_id(whole, "Density"),
                               rtol=DENSITY_RTOL, atol=0)
    np.testing.assert_allclose(_by_id(final, "Coordinates"), _by_id(whole, "Coordinates"),
                               rtol=0, atol=POSITION_ATOL)


def _shock_tube() -> varsph.Simulation:
    return problems.get("shock_tube").build(n_left=200)


def test_checkpoints_leave_the_run_unchanged_and_restart_it(tmp_path, monkeypatch):
    """``checkpoint_every`` writes checkpoint.h5 during the run without changing it (bit for
    bit the run without), removes it at the end, and a run restarted from one continues the
    snapshot numbering to t_end."""
    t_end = 0.05
    plain = _shock_tube().run(t_end, tmp_path / "plain", snapshots=2)
    ticks = itertools.count()  # (a clock that advances one second per reading: deterministic)
    monkeypatch.setattr(varsph.simulation, "_wall_clock", lambda: float(next(ticks)))
    out, copy = tmp_path / "A", tmp_path / "B" / "checkpoint.h5"
    seen = []

    def keep_one(sim):
        if not seen and sim.state.step >= 30 and (out / "checkpoint.h5").exists():
            copy.parent.mkdir()
            shutil.copy(out / "checkpoint.h5", copy)
            seen.append(sim.state.step)

    sim = _shock_tube().run(t_end, out, snapshots=2, checkpoint_every=3.0, callback=keep_one)
    assert seen and sim.state.step == plain.state.step
    assert not (out / "checkpoint.h5").exists()
    assert "wrote checkpoint.h5 (restart point)" in (out / "run.log").read_text()
    a = varsph.load(out / "snapshot_0002.h5")
    b = varsph.load(tmp_path / "plain" / "snapshot_0002.h5")
    for key, arr in a.fields.items():
        assert np.array_equal(arr, b.fields[key]), key

    restarted = varsph.Simulation.from_snapshot(copy)
    assert 0.0 < restarted.state.time < 0.5 * t_end
    restarted.run(t_end, copy.parent)
    assert sorted(p.name for p in copy.parent.glob("snapshot_*.h5")) == \
        ["snapshot_0001.h5", "snapshot_0002.h5"]
    c = varsph.load(copy.parent / "snapshot_0002.h5")
    assert c.time == a.time
    np.testing.assert_allclose(_by_id(c, "Density"), _by_id(a, "Density"), rtol=DENSITY_RTOL, atol=0)
    np.testing.assert_allclose(_by_id(c, "Coordinates"), _by_id(a, "Coordinates"), rtol=0,
                               atol=POSITION_ATOL)


def _raise_in_handler(sig: signal.Signals) -> None:
    """Send ``sig`` to this process, but only while varsph's handler is in (else it would end
    the test process)."""
    handler = signal.getsignal(sig)
    if not isinstance(getattr(handler, "__self__", None), varsph.simulation._StopRequest):
        pytest.fail(f"varsph's {sig.name} handler is not installed: {handler!r}")
    signal.raise_signal(sig)


def test_stop_at_a_snapshot_is_the_snapshots_restart_point(tmp_path):
    """A signal during the step that reaches a snapshot time: the checkpoint is that
    snapshot's restart point, so the restart repeats the uninterrupted run bit for bit."""
    t_end = 0.05
    plain = _shock_tube().run(t_end, tmp_path / "plain", snapshots=2)
    before = signal.getsignal(signal.SIGTERM)

    def stop_at_first_snapshot(sim):
        if sim.state.time >= 0.5 * t_end - 1e-12 and sim.state.time < t_end:
            _raise_in_handler(signal.SIGTERM)

    out = tmp_path / "run"
    with pytest.raises(RunInterrupted, match=r"stopped by signal SIGTERM at t=0\.025 ") as e:
        _shock_tube().run(t_end, out, snapshots=2, callback=stop_at_first_snapshot,
                          handle_signals=True)
    assert e.value.signum == signal.SIGTERM and e.value.checkpoint == str(out / "checkpoint.h5")
    assert signal.getsignal(signal.SIGTERM) == before
    ckpt, snap = varsph.load(out / "checkpoint.h5"), varsph.load(out / "snapshot_0001.h5")
    for key, arr in snap.fields.items():
        assert np.array_equal(arr, ckpt.fields[key]), key
    sim = varsph.Simulation.from_snapshot(out / "checkpoint.h5").run(t_end, out)
    assert sim.state.step == plain.state.step
    a, b = varsph.load(out / "snapshot_0002.h5"), varsph.load(tmp_path / "plain" / "snapshot_0002.h5")
    for key, arr in a.fields.items():
        assert np.array_equal(arr, b.fields[key]), key


def test_stop_without_output_folder_and_second_signal_falls_back():
    """Without an output folder nothing is written, the run still stops after the step; after
    the first SIGINT the handler before the run is back (a second Ctrl-C acts as without
    varsph: Python's KeyboardInterrupt)."""
    before = signal.getsignal(signal.SIGINT)
    seen = []

    def stop(sim):
        if sim.state.step == 3:
            _raise_in_handler(signal.SIGINT)
            seen.append(signal.getsignal(signal.SIGINT))

    with pytest.raises(RunInterrupted, match=r"SIGINT .*\(step 3\); no output folder") as e:
        _shock_tube().run(0.05, callback=stop, handle_signals=True)
    assert e.value.signum == signal.SIGINT and e.value.checkpoint is None
    assert seen == [before] and signal.getsignal(signal.SIGINT) == before
    # picklable (from a worker process) with what it carries
    again = pickle.loads(pickle.dumps(e.value))
    assert (again.signum, again.checkpoint, str(again)) == (e.value.signum, None, str(e.value))


def test_handle_signals_outside_the_main_thread_does_nothing():
    """``signal.signal`` works only in the main thread: elsewhere (a Dask worker) the run goes
    on without handlers and without an error."""
    before = signal.getsignal(signal.SIGTERM)
    seen, errors = [], []

    def work():
        try:
            _shock_tube().run(0.01, handle_signals=True,
                              callback=lambda sim: seen.append(signal.getsignal(signal.SIGTERM)))
        except Exception as e:  # pragma: no cover - reported below
            errors.append(e)

    t = threading.Thread(target=work)
    t.start()
    t.join()
    assert not errors and seen and all(h == before for h in seen)


@pytest.mark.parametrize("value, seconds", [
    ("30min", 1800.0), ("2h", 7200.0), ("1h30min", 5400.0), ("90s", 90.0), ("1h 30m", 5400.0),
    ("1.5d", 129600.0), ("1800", 1800.0), (1800, 1800.0), (12.5, 12.5), ("0", 0.0), ("", 0.0),
    ("off", 0.0), ("2H", 7200.0),
])
def test_checkpoint_every_durations(value, seconds):
    assert config.parse_duration("run.checkpoint_every", value) == seconds
    cfg = config.resolve(overrides={"run.checkpoint_every": value}, problem="shock_tube")
    assert config.parse_duration("x", cfg.settings["run"]["checkpoint_every"]) == seconds


@pytest.mark.parametrize("value", ["half an hour", "1h30", "-5", "-1h", "inf", "nan", "5 parsecs",
                                   True, [30]])
def test_bad_checkpoint_every_is_a_config_error_naming_the_key(value):
    with pytest.raises(ConfigError, match=r"run\.checkpoint_every must be a wall-clock duration.*30min"):
        config.resolve(overrides={"run.checkpoint_every": value}, problem="shock_tube")


def test_checkpoint_every_in_a_file_and_the_default_is_off(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('[problem]\nname = "shock_tube"\n[run]\ncheckpoint_every = "1h30min"\n')
    cfg = config.load(path)
    assert cfg.settings["run"]["checkpoint_every"] == "1h30min"
    assert config.parse_duration("run.checkpoint_every", cfg.settings["run"]["checkpoint_every"]) == 5400.0
    default = config.resolve(problem="shock_tube").settings["run"]["checkpoint_every"]
    assert config.parse_duration("run.checkpoint_every", default) == 0.0
    assert 'checkpoint_every = "1h30min"' in config.to_toml(cfg)
    with pytest.raises(ConfigError, match="checkpoint_every"):
        _shock_tube().run(0.01, checkpoint_every=-1.0)
