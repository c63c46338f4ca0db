"""`varsph bench` runs at small N and writes JSON records of the documented schema (no timings
are asserted: tests never time anything)."""

from __future__ import annotations

import json

import pytest

from varsph.bench import PHASES, run_bench
from varsph.cli import main


@pytest.mark.parametrize("mode", ["full", "equal"])
def test_bench_json_schema(tmp_path, mode):
    path = tmp_path / "bench.json"
    records = run_bench([300], [1], repeats=2, json_path=path, mode=mode, quiet=True)
    data = json.loads(path.read_text())
    assert data == json.loads(json.dumps(records))
    assert len(data) == 1
    r = data[0]
    for key, kind in [("n", int), ("threads", int), ("particle_updates_per_s", float),
                      ("pairs_per_s", float), ("peak_rss_bytes", int), ("step_median_s", float),
                      ("step_min_s", float), ("pairs", int)]:
        assert isinstance(r[key], kind), key
    assert r["n"] == 343 and r["threads"] == 1 and r["mode"] == mode
    assert r["pairs"] > 0 and r["peak_rss_bytes"] > 0
    assert len(r["step_times_s"]) == 2
    assert set(r["phases"]) == set(PHASES)
    assert all(v >= 0.0 for v in r["phases"].values())
    assert set(r["versions"]) >= {"python", "numpy", "numba", "varsph"}
    assert r["steal_fraction"] is None or 0.0 <= r["steal_fraction"] <= 1.0


def test_steal_fraction_from_cpu_ticks(tmp_path):
    """The stolen share of the CPU time between two readings of ``/proc/stat``'s ``cpu`` line
    (the eighth number), and ``None`` where there is no reading or no tick passed."""
    from varsph import bench

    stat = tmp_path / "stat"
    stat.write_text("cpu  100 0 50 800 10 0 5 35 0 0\ncpu0 50 0 25 400 5 0 2 18 0 0\n")
    before = bench._cpu_jiffies(stat)
    assert before == (35, 1000)
    stat.write_text("cpu  160 0 70 900 10 0 5 55 0 0\n")
    after = bench._cpu_jiffies(stat)
    assert after == (55, 1200)
    assert bench._steal_fraction(before, after) == pytest.approx(20 / 200, rel=1e-15)
    assert bench._steal_fraction(before, before) is None
    assert bench._steal_fraction(None, after) is None
    stat.write_text("intr 1 2 3\n")
    assert bench._cpu_jiffies(stat) is None
    assert bench._cpu_jiffies(tmp_path / "missing") is None


def test_bench_cli(tmp_path, capsys):
    path = tmp_path / "b.json"
    assert main(["bench", "--n", "300", "--threads", "1", "--repeats", "1", "--no-start-times",
                 "--json", str(path)]) == 0
    assert "updates/s" in capsys.readouterr().out
    assert json.loads(path.read_text())[0]["n"] == 343


def test_sr_bench_cli_reports_the_leapfrog_iterations(tmp_path, capsys):
    """`varsph bench --regime sr` writes one record per case with the SR and Newtonian step
    medians, their ratio, and the work per step: the generalised leapfrog's kick and drift
    iterations (at least one each; a force pass per kick iteration and the closing kick, a
    density evaluation for each of those, each drift iteration and the drift's first velocity),
    and for Heun's method two density evaluations and two force passes (the first stage's rates
    are those the last step ended with)."""
    path = tmp_path / "sr.json"
    assert main(["bench", "--regime", "sr", "--n", "256", "--dimension", "2", "--threads", "1",
                 "--repeats", "1", "--case", "baryon-ideal", "--case", "entropy-dissipative",
                 "--json", str(path)]) == 0
    assert "ratio" in capsys.readouterr().out
    ideal, diss = json.loads(path.read_text())
    assert ideal["n"] == diss["n"] == 256 and ideal["dimension"] == 2
    assert ideal["integrator"] == "sr_leapfrog" and diss["integrator"] == "sr_heun"
    assert ideal["kick_iterations"] >= 1 and ideal["drift_iterations"] >= 1
    assert ideal["force_passes_per_step"] == ideal["kick_iterations"] + 1
    assert ideal["density_evaluations_per_step"] == ideal["kick_iterations"] + ideal["drift_iterations"] + 2
    assert diss["kick_iterations"] is None
    assert diss["density_evaluations_per_step"] == diss["force_passes_per_step"] == 2
    for r in (ideal, diss):
        assert r["step_median_s"] > 0.0 and r["newtonian_step_median_s"] > 0.0
        assert r["sr_over_newtonian"] == r["step_median_s"] / r["newtonian_step_median_s"]
