"""varsph.engine.phases: the engine's marked phases are timed only inside a recording, and each
adds to every recording open."""

from __future__ import annotations

import time

import numpy as np

from varsph.engine import phases
from varsph.engine.geometry import Domain
from varsph.engine.neighbours import NeighbourLists


@phases.timed("work")
def _work(seconds: float) -> int:
    time.sleep(seconds)
    return 7


def test_marked_phases_add_to_the_open_recordings_only():
    assert _work(0.0) == 7  # (nothing open: no record anywhere)
    outer: dict[str, float] = {}
    inner: dict[str, float] = {}
    with phases.recording(outer):
        assert _work(0.02) == 7
        with phases.recording(inner), phases.phase("block"):
            time.sleep(0.01)
    assert set(outer) == {"work", "block"} and set(inner) == {"block"}
    assert outer["work"] >= 0.02 and inner["block"] >= 0.01
    assert outer["block"] == inner["block"]
    with phases.phase("block"):  # (closed again: nothing added)
        pass
    assert outer["block"] == inner["block"]


def test_the_engine_marks_its_list_search():
    pos = np.random.default_rng(0).random((200, 2))
    acc: dict[str, float] = {}
    with phases.recording(acc):
        NeighbourLists.build(Domain(2, box=[1.0, 1.0], periodic=True), pos, np.full(200, 0.1))
    assert acc["neighbours"] > 0.0
