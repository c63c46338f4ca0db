"""``varsph validate --publish`` (issue "accuracy", item 5): the accuracy tables, every weight,
and the bounds they show at the two smallest resolutions (the full tables, three resolutions,
are docs/accuracy.md).

Measured (2-core AMD EPYC, M4): Sod L1(rho) at n_left = 200: 7.31e-3 (mass, number), 6.86e-3
(entropy), 7.76e-3 (energy), order over 200/400 0.87-0.89 (over 200/400/800: 0.79-0.83);
acoustic wave L1(v)/A at n = 32: 7.9e-3 (energy weight 1.15e-2), order 1.96-1.97.
"""

from __future__ import annotations

import pytest

from varsph.cli import main
from varsph.validate import STUDIES, publish


def _tables(text: str) -> list[dict[tuple[str, str], dict[str, str]]]:
    """The Markdown tables of the report, in order: their rows by (weight, n), as strings,
    keyed by column."""
    tables: list[dict[tuple[str, str], dict[str, str]]] = []
    keys: list[str] = []
    for line in text.splitlines():
        if not line.startswith("|"):
            keys = []
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        if not keys:
            keys = cells
            tables.append({})
        elif not set(cells[0]) <= set("-"):
            row = dict(zip(keys, cells, strict=True))
            tables[-1][(row["weight"], row["n"])] = row
    return tables


@pytest.fixture(scope="module")
def published(tmp_path_factory):
    out = tmp_path_factory.mktemp("docs")
    path = publish(out, ["shock_tube", "acoustic_wave"], quick=True)
    return out, path.read_text()


def test_publish_writes_one_table_per_problem_with_every_weight(published):
    out, text = published
    assert text.startswith("# Accuracy")
    assert text.count("**L1 errors at 2 resolutions and the fitted orders**") == 2
    for name in ("shock_tube", "acoustic_wave"):
        assert (out / "accuracy" / f"{name}_convergence.png").stat().st_size > 1000
        assert f"(accuracy/{name}_convergence.png)" in text
    sod, wave = _tables(text)
    for w in ("mass", "number", "entropy", "energy"):
        assert {(w, "200"), (w, "400"), (w, "order")} <= set(sod)
        assert {(w, "32"), (w, "64"), (w, "order")} <= set(wave)


@pytest.mark.parametrize("weight", ["mass", "number", "entropy", "energy"])
def test_published_bounds_at_the_smallest_resolutions(published, weight):
    """Sod at n_left = 200 and its order over 200/400; the acoustic wave at n = 32 and its
    order over 32/64 (measured values in the module docstring)."""
    sod, wave = _tables(published[1])
    row = sod[(weight, "200")]
    assert float(row["L1(rho)"]) <= 8.5e-3 and float(row["L1(P)"]) <= 9.0e-3
    assert float(row["momentum drift"]) < 1e-13
    assert float(sod[(weight, "order")]["L1(rho)"]) >= 0.75
    assert float(sod[(weight, "order")]["L1(v)"]) >= 0.9
    assert float(wave[(weight, "32")]["L1(v)/A"]) <= 1.3e-2
    assert float(wave[(weight, "order")]["L1(v)/A"]) >= 1.9


def test_publish_command_and_unknown_problem(capsys):
    assert set(STUDIES) >= {"shock_tube", "acoustic_wave", "gresho", "sr_shock_tube", "toro_123",
                            "sr_bulk_motion"}
    assert main(["validate", "--publish", "nosuch", "--out", "/tmp/varsph-never"]) == 2
    assert "unknown problem to publish 'nosuch'" in capsys.readouterr().err
