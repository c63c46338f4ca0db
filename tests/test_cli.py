"""The command-line interface: listing, running, and clean error messages with exit status 2."""

from __future__ import annotations

import subprocess
import sys

import pytest

from varsph.cli import main


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("shock_tube", "sedov", "gresho", "acoustic_wave", "random_blob"):
        assert name in out
    assert "shock_tube" in [line.split()[0] for line in out.splitlines() if "(default)" in line]


def test_run_default_problem_writes_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--set", "n_left=200", "--set", "t_end=0.02", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"diagnostics.csv", "final.png", "snapshot_0000.h5", "snapshot_0005.h5"} <= names
    assert "shock_tube" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, message",
    [
        (["run", "nosuch"], "unknown problem 'nosuch'"),
        (["run", "--set", "kernel=M7"], "unknown kernel 'M7'"),
        (["run", "--set", "reference=foo"], "unknown reference 'foo'"),
        (["run", "--set", "nn=3"], "unknown --set key 'nn'"),
        (["run", "--set", "n_left=abc"], "'n_left' must be an integer"),
        (["run", "--set", "rho_left=-1"], "rho_left must be positive"),
        (["run", "--set", "gamma=1.0"], "gamma must be > 1"),
        (["run", "--set", "t_end=0"], "t_end must be positive"),
        (["run", "--set", "n_left=10"], "n_left must be >= 20"),
        (["run", "--set", "novalue"], "--set expects key=value"),
        (["run", "random_blob", "--set", "dimension=1"], "dimension must be 2 or 3"),
    ],
)
def test_errors_are_one_line_without_traceback(tmp_path, args, message):
    proc = subprocess.run([sys.executable, "-m", "varsph", *args, "--out", str(tmp_path / "x")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr


def test_validate_writes_report_with_convergence_order(tmp_path):
    out = tmp_path / "val"
    assert main(["validate", "acoustic_wave", "--quick", "--out", str(out), "-q"]) == 0
    text = (out / "report.md").read_text()
    assert "acoustic_wave" in text and "| order |" in text
    assert (out / "acoustic_wave_convergence.png").stat().st_size > 0
    # the fitted L1(v) order of the smooth wave (VALIDATION N0 asks >= 1.9)
    order_row = [line for line in text.splitlines() if line.startswith("| order |")][0]
    assert float(order_row.split("|")[2]) >= 1.9


def test_validate_unknown_problem(capsys):
    assert main(["validate", "nosuch", "--out", "/tmp/varsph-never"]) == 2
    assert "unknown problem to validate 'nosuch'" in capsys.readouterr().err


@pytest.mark.parametrize("start_times", [
    False,
    # (timing the start-ups compiles every pass of a step again, in a fresh numba cache, in a
    # subprocess: 1-3 minutes on 2 cores, cached or not)
    pytest.param(True, marks=pytest.mark.slow),
])
def test_bench_writes_valid_json(tmp_path, capsys, start_times):
    import json

    path = tmp_path / "bench.json"
    assert main(["bench", "--n", "512", "--threads", "1", "--repeats", "2", "--json", str(path),
                 *([] if start_times else ["--no-start-times"])]) == 0
    records = json.loads(path.read_text())
    assert len(records) == 1
    rec = records[0]
    for key in ("n", "threads", "particle_updates_per_s", "pairs_per_s", "peak_rss_bytes", "phases"):
        assert key in rec
    assert rec["n"] == 512 and rec["threads"] == 1 and rec["particle_updates_per_s"] > 0
    assert ("start_times" in rec) == start_times
    if start_times:
        st = rec["start_times"]
        assert {"first_start_s", "second_start_s"} <= set(st)
        assert all(v > 0.0 for v in st.values())
    out = capsys.readouterr().out
    assert "updates/s" in out
    assert ("start to first step" in out) == start_times


def test_glass_command(tmp_path, monkeypatch, capsys):
    """`varsph glass` relaxes (into a private cache), prints the quality and writes positions;
    M4 in 3-D is refused with the pairing reason."""
    import numpy as np

    monkeypatch.setenv("VARSPH_CACHE", str(tmp_path / "cache"))
    assert main(["glass", "2", "12", "--kernel", "M6", "--out", str(tmp_path / "g.npy")]) == 0
    pos = np.load(tmp_path / "g.npy")
    assert pos.shape == (144, 2) and np.all((pos >= 0) & (pos < 1))
    assert "wrote" in capsys.readouterr().out
    assert main(["glass", "3", "8", "-q"]) == 2
    assert "pair" in capsys.readouterr().err
