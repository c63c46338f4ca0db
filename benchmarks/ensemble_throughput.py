"""Ensemble throughput on a Dask LocalCluster: events per hour on 1 and 2 workers, the speed-up,
and the scheduling overhead per event (issue 28; docs/ensembles.md).

Usage::

    python benchmarks/ensemble_throughput.py [--events N] [--workers 1 2] [--json FILE]

Two small events: the 1-D Sod tube at n_left = 200 (450 particles, 300 steps) and a 2-D Sedov
blast of 141^2 = 19 881 particles to t = 0.01 (~230 steps). For every worker count a fresh
LocalCluster (single-threaded worker processes, as `varsph ensemble` makes) first runs one
warm-up event per worker (imports and the numba cache load, once per process, not per event),
then the timed ensemble of N events, each a distinct run (the sweep varies a parameter).

Columns: ``events/h`` = N / wall time of the timed ensemble; ``event s`` = mean wall time of an
event inside its worker; ``overhead s`` = (workers x wall - sum of event times) / N, the time per
event a worker is not running an event (scheduling, result transfer, idle tail at the end);
``speed-up`` = events/h against one worker.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import dask
import distributed
import numba
import numpy as np

import varsph
from varsph import ensemble

CASES = {
    "sod-1d-200": ({"problem": {"name": "shock_tube", "n_left": 200}, "output": {"snapshots": 1}},
                   "n_left", lambda i: 200 + i),
    "sedov-2d-141": ({"problem": {"name": "sedov", "dimension": 2, "n": 141},
                      "run": {"t_end": 0.01}, "output": {"snapshots": 1}},
                     "courant", lambda i: 0.3 - 0.001 * i),
}


def spec_of(case: str, n: int, offset: int) -> ensemble.EnsembleSpec:
    base, key, value = CASES[case]
    doc = {**base, "ensemble": {"sweep": {key: [value(offset + i) for i in range(n)]}}}
    return ensemble.from_dict(doc, source=case)


def measure(case: str, workers: int, n_events: int, root: Path) -> dict:
    with distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", silence_logs=40) as cluster, \
            distributed.Client(cluster) as client:
        t = time.perf_counter()
        ensemble.run(spec_of(case, workers, 1000), client, out=root / f"warm-{case}-{workers}")
        warm = time.perf_counter() - t
        t = time.perf_counter()
        res = ensemble.run(spec_of(case, n_events, 0), client, out=root / f"{case}-{workers}")
        wall = time.perf_counter() - t
    assert res.failed == 0, res.rows
    events = np.array([r["wall_s"] for r in res.rows])
    return {"case": case, "workers": workers, "events": n_events, "wall_s": wall, "warmup_s": warm,
            "events_per_hour": 3600.0 * n_events / wall, "event_s": float(events.mean()),
            "overhead_s": (workers * wall - float(events.sum())) / n_events,
            "steps": int(np.mean([r["steps"] for r in res.rows]))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--events", type=int, default=12, help="events per timed ensemble")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--case", action="append", choices=list(CASES))
    ap.add_argument("--json", help="write the records to this file")
    args = ap.parse_args()
    print(f"varsph {varsph.__version__}, dask {dask.__version__}, distributed {distributed.__version__}, "
          f"numba {numba.__version__}, numpy {np.__version__}, Python {platform.python_version()}, "
          f"{platform.machine()}")
    records = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in args.case or list(CASES):
            for w in args.workers:
                records.append(measure(case, w, args.events, Path(tmp)))
    print(f"{'case':<14} {'workers':>7} {'events':>6} {'steps':>6} {'wall s':>8} {'events/h':>9} "
          f"{'event s':>8} {'overhead s':>10} {'speed-up':>8}")
    for r in records:
        one = next((q for q in records if q["case"] == r["case"] and q["workers"] == 1), None)
        speed = r["events_per_hour"] / one["events_per_hour"] if one else float("nan")
        r["speed_up"] = speed
        print(f"{r['case']:<14} {r['workers']:>7} {r['events']:>6} {r['steps']:>6} {r['wall_s']:>8.2f} "
              f"{r['events_per_hour']:>9.0f} {r['event_s']:>8.3f} {r['overhead_s']:>10.3f} {speed:>8.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(records, indent=1))


if __name__ == "__main__":
    main()
