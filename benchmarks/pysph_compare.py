"""Equal-work throughput of varsph against PySPH, timed in one process run.

Both codes evaluate the same particle set (``varsph.bench.make_box``: a 3-D periodic unit box on a
perturbed cubic lattice, ~57 neighbours) with the same work per evaluation: one neighbour search,
one summation-density pass, the ideal-gas EOS, one momentum + energy pass with Monaghan
viscosity (alpha = 1, beta = 0), fixed smoothing lengths, M4 (cubic spline) kernel. varsph's
side is ``fixed_h=True`` with dissipation ``switch=False, alpha_u=0`` (no conduction); PySPH's is
``SummationDensity``, ``IdealGasEOS``, ``Monaghan92Accelerations`` through ``SPHEvaluator``
(linked-list NNPS, periodic ``DomainManager``). PySPH's ``h`` is half varsph's support radius
``H`` (cubic spline support ``2 h``), so the neighbour sets are the same.

PySPH is optional and never a dependency of varsph. It is not on PyPI as a wheel; a recipe that
builds it (about 10 minutes on 2 cores) in its own virtual environment, beside numba for varsph::

    python -m venv /tmp/pysph-venv
    /tmp/pysph-venv/bin/pip install numpy cython mako setuptools wheel pytools beaker cyarray compyle
    /tmp/pysph-venv/bin/pip install --no-build-isolation pysph==1.0b2
    /tmp/pysph-venv/bin/pip install numba scipy h5py tqdm      # varsph's own dependencies
    PYTHONPATH=src /tmp/pysph-venv/bin/python benchmarks/pysph_compare.py --n 10000 100000

Without PySPH the script times varsph alone and says so. Threads: PySPH runs serially unless
built with OpenMP and asked for it; compare at ``--threads 1`` (the default). The two codes take
turns, one evaluation each, so that both see the same phases of the machine's speed; the table
gives the ratio of the medians and the range of the per-turn ratios, and the JSON each turn's
times. The first ``--warmup`` turns (default 3) are not timed: in a process shared with PySPH,
varsph's heap grows over its first evaluations (at 1e5 on the development VM: 4213, 1332 and
644 page faults with 88, 72 and 20 ms of system time in the first three, 1 by the sixth),
which made those turns' ratios 2.7-3.8 against ~6 after them.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def varsph_case(pos, vel, N, H, threads):
    """varsph's evaluation of the case, warmed up (compiled or loaded from the cache):
    ``(run, ids)``, ``run()`` runs one and returns its rates, whose row ``k`` is the particle
    ``ids[k]`` of the set given."""
    from varsph import Simulation
    from varsph.engine.threads import set_threads

    set_threads(threads)
    sim = Simulation.from_arrays(pos, vel, 1.0 / N, 1.5, dimension=3, box=np.ones(3), periodic=True,
                                 fixed_h=True, smoothing_length=H, gamma=5.0 / 3.0,
                                 dissipation={"switch": False, "alpha_u": 0.0, "alpha_min": 1.0,
                                              "alpha_max": 1.0}, dt=1e-4)
    # compile / load the cache, and put the particles in cell order as a run's first step
    # does (Simulation.keep_cell_order)
    sim.sort_particles()
    return sim._evaluate, sim.ids


def pysph_case(pos, vel, N, H):
    """PySPH's evaluation of the case, warmed up: ``(run, particle array)``; ``run()`` does the
    neighbour search (as varsph's evaluation does it) and the three groups of equations."""
    from pysph.base.kernels import CubicSpline
    from pysph.base.nnps import DomainManager
    from pysph.base.utils import get_particle_array
    from pysph.sph.basic_equations import SummationDensity
    from pysph.sph.equation import Group
    from pysph.sph.gas_dynamics.basic import IdealGasEOS, Monaghan92Accelerations
    from pysph.tools.sph_evaluator import SPHEvaluator

    pa = get_particle_array(name="fluid", x=pos[:, 0].copy(), y=pos[:, 1].copy(), z=pos[:, 2].copy(),
                            u=vel[:, 0].copy(), v=vel[:, 1].copy(), w=vel[:, 2].copy(),
                            m=np.full(N, 1.0 / N), h=0.5 * H, rho=np.ones(N), e=np.full(N, 1.5),
                            additional_props=["e", "cs", "ae"])
    eqs = [Group(equations=[SummationDensity(dest="fluid", sources=["fluid"])]),
           Group(equations=[IdealGasEOS(dest="fluid", sources=None, gamma=5.0 / 3.0)]),
           Group(equations=[Monaghan92Accelerations(dest="fluid", sources=["fluid"], alpha=1.0,
                                                    beta=0.0)])]
    dm = DomainManager(xmin=0.0, xmax=1.0, ymin=0.0, ymax=1.0, zmin=0.0, zmax=1.0,
                       periodic_in_x=True, periodic_in_y=True, periodic_in_z=True)
    ev = SPHEvaluator([pa], eqs, dim=3, kernel=CubicSpline(dim=3), domain_manager=dm)

    def run():
        ev.update()
        ev.evaluate()

    run()
    return run, pa


def _timed(f):
    t = time.perf_counter()
    out = f()
    return time.perf_counter() - t, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--repeats", type=int, default=5, help="timed turns")
    ap.add_argument("--warmup", type=int, default=3, help="untimed turns before them")
    ap.add_argument("--threads", type=int, default=1, help="varsph threads (PySPH runs serially)")
    ap.add_argument("--json", help="write the records here")
    args = ap.parse_args(argv)
    from varsph.bench import make_box
    from varsph.engine.memory import manage_process_heap

    manage_process_heap()  # (process-wide allocator settings, as in `varsph bench`)

    try:
        import pysph  # noqa: F401

        have_pysph = True
    except ImportError:
        have_pysph = False
        print("PySPH is not installed: timing varsph only (see this script's docstring)")
    records = []
    print(f"{'N':>8} {'varsph [s]':>10} {'upd/s':>9} {'PySPH [s]':>10} {'upd/s':>9} {'ratio':>6}"
          f" {'per turn':>11} {'nb varsph':>9} {'rho rel diff':>12}")
    for n in args.n:
        pos, vel, N = make_box(n)
        H = np.full(N, 2.4 / round(N ** (1.0 / 3.0)))
        run_v, ids = varsph_case(pos, vel, N, H, args.threads)
        run_p, pa = pysph_case(pos, vel, N, H) if have_pysph else (None, None)
        # the two codes take turns, so that both see the same phases of the machine's speed
        tv, tp = [], []
        for turn in range(max(0, args.warmup) + args.repeats):
            t, rates = _timed(run_v)
            tp_turn = _timed(run_p)[0] if have_pysph else None
            if turn >= args.warmup:
                tv.append(t)
                if have_pysph:
                    tp.append(tp_turn)
        rec = {"n": N, "threads": args.threads, "varsph_s": float(np.median(tv)),
               "varsph_min_s": float(np.min(tv)), "varsph_updates_per_s": N / float(np.median(tv)),
               "warmup_turns": max(0, args.warmup), "varsph_turns_s": tv,
               "neighbours_per_particle": 2.0 * rates.smoothing.n_pairs / N}
        line = (f"{N:>8} {rec['varsph_s']:>10.4f} {rec['varsph_updates_per_s']:>9.2e}")
        if have_pysph:
            rec.update(pysph_s=float(np.median(tp)), pysph_min_s=float(np.min(tp)),
                       pysph_updates_per_s=N / float(np.median(tp)), pysph_turns_s=tp)
            rec["ratio"] = rec["varsph_updates_per_s"] / rec["pysph_updates_per_s"]
            pairs = np.array(tp) / np.array(tv)
            rec["ratio_per_turn"] = pairs.tolist()
            # same density (summation density with the same kernel and neighbours)
            rec["density_max_rel_diff"] = float(np.max(np.abs(pa.rho[ids] / rates.density - 1.0)))
            line += (f" {rec['pysph_s']:>10.4f} {rec['pysph_updates_per_s']:>9.2e} {rec['ratio']:>6.2f}"
                     f" {pairs.min():>5.2f}-{pairs.max():<5.2f}"
                     f" {rec['neighbours_per_particle']:>9.1f} {rec['density_max_rel_diff']:>12.2e}")
        print(line, flush=True)
        records.append(rec)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(records, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
