"""Ensembles (varsph.ensemble): the spec and its bad input, the design, the summary, and runs on
a two-worker Dask LocalCluster: bit-identical to serial `varsph run`, a killed worker, a failed
event, resuming an interrupted ensemble command."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from varsph import cli, ensemble, problems
from varsph.errors import ConfigError

SOD = {"problem": {"name": "shock_tube", "n_left": 200}, "output": {"snapshots": 1}}
"""A small base configuration: the Sod tube, 450 particles, ~300 steps (about 1 s)."""


def spec(sweep=None, base=SOD, **ens):
    doc = {s: dict(t) for s, t in base.items()}
    doc["ensemble"] = {**ens, **({"sweep": sweep} if sweep is not None else {})}
    return ensemble.from_dict(doc)


# ------------------------------------------------------------------------ spec and design
def test_unknown_sweep_key_is_named_with_a_suggestion():
    with pytest.raises(ConfigError, match=r"unknown sweep key 'n_lft' for problem 'shock_tube'.*"
                                          r"Did you mean 'n_left'"):
        spec({"n_lft": [100, 200]})
    with pytest.raises(ConfigError, match="unknown key in \\[ensemble\\] 'event'.*Did you mean 'events'"):
        spec(event=3)


@pytest.mark.parametrize("sweep, ens, message", [
    ({"n_left": []}, {}, "empty list"),
    ({"gamma": {"min": 1.6, "max": 1.4}}, {"samples": 4}, "empty range"),
    ({"gamma": {"min": 1.4, "max": 1.4}}, {"samples": 4}, "empty range"),
    ({"gamma": {"min": 1.3, "max": 1.6}}, {}, "samples >= 1"),
    ({}, {"samples": 3}, "no range"),
    ({"gamma": {"lo": 1.3, "hi": 1.6}}, {"samples": 2}, "a range is"),
    ({"gamma": 1.4}, {}, "must be a list of values or a range"),
    ({}, {"events": 3}, "needs a problem with a seed parameter"),
    ({}, {"events": 0}, "events must be >= 1"),
])
def test_bad_ensemble_input_is_refused(sweep, ens, message):
    with pytest.raises(ConfigError, match=message):
        spec(sweep, **ens)


def test_latin_hypercube_has_one_point_per_stratum():
    u = ensemble.latin_hypercube(16, 3, seed=5)
    assert u.shape == (16, 3) and np.all((u >= 0) & (u < 1))
    for j in range(3):
        assert sorted(np.floor(u[:, j] * 16).astype(int)) == list(range(16))
    assert np.array_equal(u, ensemble.latin_hypercube(16, 3, seed=5))
    assert not np.array_equal(u, ensemble.latin_hypercube(16, 3, seed=6))


def test_design_is_lists_times_hypercube_and_seeds_count_up():
    s = spec({"P_left": [1.0, 2.0], "gamma": {"min": 1.3, "max": 1.7}, "n_left": {"min": 200, "max": 300}},
             samples=3)
    points = ensemble.design_points(s)
    assert len(points) == 6
    assert [p["P_left"] for p in points] == [1.0] * 3 + [2.0] * 3
    assert all(1.3 <= p["gamma"] < 1.7 and isinstance(p["n_left"], int) for p in points)
    assert [p["gamma"] for p in points[:3]] == [p["gamma"] for p in points[3:]]
    blob = {"problem": {"name": "random_blob", "n": 60, "seed": 7}}
    events = ensemble.expand(spec({"rotation": [0.1, 0.2]}, base=blob, events=3))
    assert [e.values["seed"] for e in events] == [7, 8, 9, 7, 8, 9]
    assert [e.name for e in events] == [f"event_{i:04d}" for i in range(6)]
    assert len({e.digest for e in events}) == 6
    assert [e.config["problem"]["seed"] for e in events] == [7, 8, 9, 7, 8, 9]


def test_invalid_value_becomes_a_failed_event_not_an_error():
    events = ensemble.expand(spec({"n_left": [200, "many"]}))
    assert events[0].config is not None and events[0].error == ""
    assert events[1].config is None and "n_left" in events[1].error and "integer" in events[1].error


def test_an_output_folder_of_another_ensemble_is_refused(tmp_path):
    s = spec({"n_left": [200]})
    events = ensemble.expand(s, tmp_path / "a")
    ensemble._prepare(tmp_path / "a", events, s, resume=False)
    ensemble._prepare(tmp_path / "a", events, s, resume=False)  # the same ensemble continues
    other = spec({"n_left": [300]})
    with pytest.raises(ConfigError, match="holds another ensemble.*--resume"):
        ensemble._prepare(tmp_path / "a", ensemble.expand(other, tmp_path / "a"), other, resume=False)
    ensemble._prepare(tmp_path / "a", ensemble.expand(other, tmp_path / "a"), other, resume=True)
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "snapshot_0000.h5").write_text("x")
    with pytest.raises(ConfigError, match="holds no ensemble"):
        ensemble._prepare(tmp_path / "b", events, s, resume=True)


def test_unreachable_scheduler_is_a_clear_error_within_the_timeout(tmp_path):
    pytest.importorskip("distributed")
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'"):
        ensemble.run(spec({"n_left": [200]}), out=tmp_path / "e", scheduler="tcp://127.0.0.1:9",
                     connect_timeout=2.0)
    assert time.perf_counter() - t0 < 60  # (2 s asked; generous for a loaded machine)
    with pytest.raises(ConfigError, match="--workers sets the size of a LocalCluster"):
        ensemble.run(spec({"n_left": [200]}), out=tmp_path / "e", scheduler="tcp://127.0.0.1:9", workers=2)


def test_sod_observables_measure_the_plateau():
    sim = problems.get("shock_tube").build(n_left=200)
    sim.run(0.2)
    obs = problems.get("shock_tube").observe(sim)
    assert obs["plateau_density_exact"] == pytest.approx(0.26557371, rel=1e-7)
    # (measured 0.26398: the plateau is resolved to 0.6 % at n_left = 200)
    assert abs(obs["plateau_density"] / obs["plateau_density_exact"] - 1) < 1.5e-2
    assert 1e-3 < obs["L1_rho"] < 1.2e-2


def test_summary_files_agree(tmp_path):
    events = ensemble.expand(spec({"n_left": [200, 300]}), tmp_path)
    rows = [{"event": "event_0000", "status": "done", "error": "", "point": 0, "n_left": 200,
             "steps": 10, "wall_s": 1.5, "plateau_density": 0.25},
            {"event": "event_0001", "status": "failed", "error": "ConfigError: bad", "point": 1,
             "n_left": 300}]
    csv_path, h5_path = ensemble.write_summary(tmp_path, rows, events)
    back = ensemble.read_summary(tmp_path)
    assert [r["event"] for r in back] == ["event_0000", "event_0001"]
    assert back[0]["plateau_density"] == 0.25 and back[1]["error"] == "ConfigError: bad"
    with h5py.File(h5_path) as f:
        g = f["summary"]
        assert list(g.attrs["columns"])[:5] == ["event", "status", "error", "point", "n_left"]
        assert g["n_left"][:].tolist() == [200, 300]
        assert g["plateau_density"][0] == 0.25 and np.isnan(g["plateau_density"][1])
        assert g["error"].asstr()[1] == "ConfigError: bad"


# ------------------------------------------------------------------------ runs on Dask
@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", silence_logs=40) as cluster, \
            distributed.Client(cluster) as c:
        yield c


def _same_run(a: Path, b: Path) -> None:
    """Every dataset of every snapshot, and the diagnostics, are identical."""
    snaps = sorted(p.name for p in a.glob("snapshot_*.h5"))
    assert snaps and snaps == sorted(p.name for p in b.glob("snapshot_*.h5"))
    for name in snaps:
        with h5py.File(a / name) as fa, h5py.File(b / name) as fb:
            keys: list[str] = []
            fa.visititems(lambda k, o, found=keys: found.append(k) if isinstance(o, h5py.Dataset) else None)
            assert keys
            for k in keys:
                va, vb = fa[k][()], fb[k][()]
                nan = np.issubdtype(np.asarray(va).dtype, np.floating)  # (held: NaN rows)
                assert np.array_equal(va, vb, equal_nan=nan), f"{name}:{k}"
    assert (a / "diagnostics.csv").read_text() == (b / "diagnostics.csv").read_text()


SERIAL = """
import sys
from varsph import cli
for i, (n_left, gamma) in enumerate(zip(sys.argv[2::2], sys.argv[3::2])):
    assert cli.main(["run", "shock_tube", "--set", f"n_left={n_left}", "--set", f"gamma={gamma}",
                     "--set", "snapshots=1", "--out", f"{sys.argv[1]}/serial{i}", "-q"]) == 0
"""
"""`varsph run` of each (n_left, gamma) given on the command line, one process for all."""


def test_ensemble_equals_serial_runs_bit_for_bit_and_resumes(tmp_path):
    distributed = pytest.importorskip("distributed")
    # Bit-identity holds where the same compiled code runs. A process that compiles the kernels
    # runs them as compiled; a process that loads them from numba's cache runs the cached code,
    # and the two can differ in the last bits (measured: 2.9e-15 in the positions of this tube
    # between a cold and a warm start). So a first run in a process of its own fills the cache,
    # and then the workers (new processes) and the serial runs (one process) all load from it.
    run = [sys.executable, "-m", "varsph", "run", "shock_tube", "--set", "n_left=200",
           "--set", "snapshots=1", "-q", "--out"]
    subprocess.run(run + [str(tmp_path / "warm")], check=True, timeout=600)
    s = spec({"n_left": [200, 240, 280], "gamma": [1.4, 5.0 / 3.0]})
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", silence_logs=40) as cluster, \
            distributed.Client(cluster) as c:
        res = ensemble.run(s, c, out=tmp_path / "ens")
        assert (res.ran, res.skipped, res.failed) == (6, 0, 0)
        again = ensemble.run(s, c, out=tmp_path / "ens")  # the same command: nothing to run
    assert (again.ran, again.skipped) == (0, 6)
    assert [r["digest"] for r in again.rows] == [r["digest"] for r in res.rows]
    assert [r["event"] for r in res.rows] == [f"event_{i:04d}" for i in range(6)]
    assert all(r["status"] == "done" and r["steps"] > 100 and r["momentum_drift"] < 1e-12 for r in res.rows)
    assert len({r["worker"] for r in res.rows}) == 2  # (both workers ran events)
    args = [str(x) for r in res.rows for x in (r["n_left"], repr(r["gamma"]))]
    subprocess.run([sys.executable, "-c", SERIAL, str(tmp_path)] + args, check=True, timeout=600)
    for i, r in enumerate(res.rows):  # what `varsph run` writes for the same configuration
        _same_run(tmp_path / "ens" / r["event"], tmp_path / f"serial{i}")
    assert len(ensemble.read_summary(tmp_path / "ens")) == 6


def test_invalid_sweep_value_fails_that_event_only(client, tmp_path):
    s = spec({"n_left": [200, "many", 5], "gamma": [1.4]})
    res = ensemble.run(s, client, out=tmp_path / "ens")
    status = {r["n_left"]: (r["status"], r["error"]) for r in res.rows}
    assert status[200] == ("done", "")
    assert status["many"][0] == "failed" and "n_left" in status["many"][1]
    assert status[5][0] == "failed" and status[5][1].startswith("ConfigError") and "n_left" in status[5][1]
    assert res.failed == 2 and len(res.rows) == 3
    stored = json.loads((tmp_path / "ens" / "event_0002" / "event.json").read_text())
    assert stored["status"] == "failed" and "n_left" in stored["row"]["error"]


def test_heavy_ion_events_report_their_eccentricities_and_flow(client, tmp_path):
    """Two Glauber events (seeds 1, 2) at b = 8 fm, frozen out at T_sw = 0.25 GeV (tau ~ 4 fm):
    their eccentricities, momentum anisotropy and the pi+ yield and flow of their surfaces."""
    base = {"problem": {"name": "heavy_ion", "dx": 0.5, "b": 8.0, "T_sw": 0.25},
            "run": {"t_end": 6.0}, "output": {"snapshots": 0}}
    res = ensemble.run(spec(base=base, events=2, flow=["pi+"]), client, out=tmp_path / "hi")
    assert [r["seed"] for r in res.rows] == [1, 2]
    assert all(r["status"] == "done" for r in res.rows), res.rows
    assert all(0 < r["eps_2"] < 1 and 0 < r["eps_3"] < 1 and r["npart"] > 2 for r in res.rows)
    assert res.rows[0]["eps_2"] != res.rows[1]["eps_2"]
    assert all(0 < r["eps_p"] < 1 for r in res.rows)
    assert all(r["surface_complete"] and r["pi+_dN_dy"] > 10 and 0 < r["pi+_v2"] < 0.1 for r in res.rows)
    assert (tmp_path / "hi" / "event_0000" / "surface.h5").exists()
    with pytest.raises(ConfigError, match="unknown hadron in ensemble.flow 'pion'"):
        spec(base=base, flow=["pion"])
    with pytest.raises(ConfigError, match="ensemble.flow needs a freeze-out surface"):
        spec(flow=["pi+"])


def test_a_killed_worker_has_its_event_retried(tmp_path):
    distributed = pytest.importorskip("distributed")
    out = tmp_path / "ens"
    killed = []

    def kill_one():  # SIGKILL the worker of the first event seen running
        deadline = time.time() + 300
        while time.time() < deadline and not killed:
            for w in out.glob(".event_*.partial-*/worker.json"):
                try:
                    pid = json.loads(w.read_text())["pid"]
                except (OSError, ValueError):
                    continue
                os.kill(pid, signal.SIGKILL)
                killed.append((w.parent.name, pid))
                return
            time.sleep(0.01)

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", silence_logs=50) as cluster, \
            distributed.Client(cluster) as c:
        watcher = threading.Thread(target=kill_one, daemon=True)
        watcher.start()
        res = ensemble.run(spec({"n_left": [400, 420, 440, 460, 480, 500]}), c, out=out)
        watcher.join(5)
    assert killed
    assert sorted(r["event"] for r in res.rows) == [f"event_{i:04d}" for i in range(6)]
    assert all(r["status"] == "done" for r in res.rows), res.rows
    assert sum(r["attempts"] for r in res.rows) >= 7  # (the killed attempt left its folder behind)
    assert not list(out.glob(".event_*"))


def test_resume_after_interrupting_the_command_reruns_only_the_missing_events(client, tmp_path):
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('[ensemble.sweep]\nn_left = [400, 410, 420, 430, 440, 450, 460, 470]\n'
                   '[problem]\nname = "shock_tube"\n[output]\nsnapshots = 1\n')
    out = tmp_path / "ens"
    proc = subprocess.Popen([sys.executable, "-m", "varsph", "ensemble", str(cfg), "--out", str(out),
                             "--workers", "2", "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.time() + 300
        while len(list(out.glob("event_*/event.json"))) < 2 and time.time() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "run the same command to continue" in err
    done = {p.parent.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.glob("event_*/event.json")}
    assert 2 <= len(done) < 8
    summary = ensemble.read_summary(out)
    assert sorted(r["event"] for r in summary) == sorted(done)
    res = ensemble.run(ensemble.load(cfg), client, out=out)
    assert (res.ran, res.skipped, res.failed) == (8 - len(done), len(done), 0)
    for name, (text, mtime) in done.items():  # the completed events were not run again
        p = out / name / "event.json"
        assert p.read_bytes() == text and p.stat().st_mtime_ns == mtime
    assert [r["event"] for r in ensemble.read_summary(out)] == [f"event_{i:04d}" for i in range(8)]
    assert not list(out.glob(".event_*"))


def test_plot_of_an_ensemble_folder(client, tmp_path):
    res = ensemble.run(spec({"n_left": [200, 300]}), client, out=tmp_path / "ens")
    assert res.failed == 0
    assert cli.main(["plot", str(tmp_path / "ens"), "--x", "n_left", "--observable", "L1_rho", "-q"]) == 0
    assert (tmp_path / "ens" / "ensemble.png").stat().st_size > 1000
    assert cli.main(["plot", str(tmp_path / "ens"), "--observable", "nonsense", "-q"]) == 2


def test_a_folder_of_trento_files_is_one_event_per_file(client, tmp_path):
    from test_ics import _synthetic_event, _write_text

    ics = tmp_path / "events"
    ics.mkdir()
    for i, scale in enumerate((1.0, 1.5)):
        grid, info = _synthetic_event(step=0.5, n=24)
        _write_text(ics / f"{i}.dat", scale * grid, {**info, "mult": scale * info["mult"]})
    (ics / "notes.txt").write_text("not an event")
    doc = {"ensemble": {"ics": "events", "ics_pattern": "*.dat"},
           "problem": {"name": "heavy_ion", "dx": 0.5}, "run": {"t_end": 0.8}, "output": {"snapshots": 0}}
    s = ensemble.from_dict(doc, base_dir=tmp_path)
    assert [p.name for p in s.ics] == ["0.dat", "1.dat"]
    res = ensemble.run(s, client, out=tmp_path / "ens")
    assert [Path(r["trento_file"]).name for r in res.rows] == ["0.dat", "1.dat"]
    assert all(r["status"] == "done" for r in res.rows), res.rows
    assert res.rows[1]["dS_deta"] == pytest.approx(1.5 * res.rows[0]["dS_deta"], rel=1e-12)
    with pytest.raises(ConfigError, match="no file in"):
        ensemble.from_dict({**doc, "ensemble": {"ics": "events", "ics_pattern": "*.hdf"}}, base_dir=tmp_path)
    with pytest.raises(ConfigError, match="no such folder"):
        ensemble.from_dict({**doc, "ensemble": {"ics": "nowhere"}}, base_dir=tmp_path)
