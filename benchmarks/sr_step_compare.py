"""The SR ideal-flow step against the Newtonian step of the same particles, for any varsph
version since 0.1.0 (it uses only the public constructors): the box of `varsph bench --regime sr`
(perturbed lattice in the periodic unit box, velocities N(0, 0.05) per axis, equal nu, M4), one
thread, taking turns step by step after a warm-up step; prints the medians [s].

Usage (compare two checkouts on one machine, back to back)::

    PYTHONPATH=<checkout>/src python benchmarks/sr_step_compare.py N DIMENSION BASE REPEATS

with BASE ``baryon`` (Gamma-law gas, K = 1) or ``entropy`` (conformal gas).
"""

import sys
import time

import numpy as np

import varsph
from varsph.problems import lattice
from varsph.simulation import Simulation

try:  # (one Simulation for every regime and the engine/ package since 0.2; 0.1 for comparisons)
    from varsph.engine.threads import set_threads
    _SR = Simulation
except ImportError:
    from varsph.relativistic_simulation import RelativisticSimulation as _SR
    from varsph.threads import set_threads


def main(n: int, d: int, base: str, repeats: int) -> None:
    set_threads(1)
    side = max(4, int(round(n ** (1.0 / d))))
    rng = np.random.default_rng(0)
    pos = lattice.cubic([side] * d, np.zeros(d), np.ones(d))
    pos = np.mod(pos + rng.uniform(-0.1, 0.1, pos.shape) / side, 1.0)
    vel = rng.normal(0.0, 0.05, pos.shape)
    N = pos.shape[0]
    sr = _SR.from_primitives(
        pos, vel, np.full(N, 1.0 / N), dimension=d, K=np.ones(N) if base == "baryon" else None,
        box=np.ones(d), periodic=True, base=base)
    newt = Simulation.from_arrays(pos, vel, 1.0 / N, 1.5, dimension=d, box=np.ones(d),
                                  periodic=True)
    sr.step()
    newt.step()
    ts, tn = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        sr.step()
        ts.append(time.perf_counter() - t)
        t = time.perf_counter()
        newt.step()
        tn.append(time.perf_counter() - t)
    s, w = float(np.median(ts)), float(np.median(tn))
    where = varsph.__file__.split("/src/")[0]
    print(f"{where} varsph {varsph.__version__} N={N} d={d} {base}: SR {s:.4f} s, Newtonian "
          f"{w:.4f} s, SR/Newtonian {s / w:.2f}, iterations (kick, drift) "
          f"{getattr(sr.integrator, 'iterations', None)}", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], int(sys.argv[4]))
