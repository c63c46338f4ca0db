"""A set on which the cell-ordered pair search misses pairs (found by hypothesis on 2026-12-13).

It fails on this branch and must pass before the branch is merged: mixed periodic/open axes."""

from pathlib import Path

import numpy as np

from varsph.engine.geometry import Domain
from varsph.engine.neighbours import brute_force_pairs, find_pairs


def test_missing_pairs_example():
    data = np.load(Path(__file__).parent / "data" / "pairs_missing_example.npz")
    d = data["x"].shape[1]
    upper = np.where(data["periodic"], data["upper"], data["lower"] + 1.0)
    domain = Domain(d, box=np.stack([data["lower"], upper]), periodic=data["periodic"])
    pi, pj = find_pairs(domain, data["x"], data["R"])
    assert set(zip(pi.tolist(), pj.tolist(), strict=True)) == brute_force_pairs(domain, data["x"], data["R"])
