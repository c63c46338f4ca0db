"""Kernel and neighbour choice by dimension (issue 29, item 4): the table the defaults are to be
chosen from.

For each kernel (M4, M6, Wendland C2/C4/C6) at its default ``eta`` (equal resolution to M4 at
2.4, ``varsph.engine.evaluation.default_eta``) and at a larger ``eta`` (more neighbours, the
cure for the pairing instability of the Wendland kernels' literature), it prints:

* 1-D: Sod (``shock_tube``, ``n_left = 400``, open ends, t = 0.2) L1(rho) and L1(v), and the
  acoustic wave (``n = 64``, a quarter period) L1(v)/A;
* 2-D: Gresho (``n = 32``, no viscosity, t = 1) L1(v_phi) (volume-weighted) and its
  neighbour count;
* the wall time of each run (one process, the threads numba is given).

Usage::

    python benchmarks/kernel_choice.py [--dims 1 2] [--kernels M4 M6 WC2 WC4 WC6]
                                       [--eta-scale 1.0 1.25] [--gresho-n 32] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numba
import numpy as np

import varsph
from varsph.engine.evaluation import default_eta
from varsph.engine.kernels import Kernel
from varsph.problems.gresho import l1_vphi
from varsph.problems.shock_tube import l1_errors
from varsph.validate import acoustic_wave_l1


def _run(name: str, t_end: float | None = None, **params):
    t0 = time.perf_counter()
    sim = varsph.problems.get(name).build(**params)
    sim.run(sim.parameters["t_end"] if t_end is None else t_end, snapshots=0,
            diagnostics_every=50)
    return sim, time.perf_counter() - t0


def one_d(kernel: str, eta: float) -> dict:
    sod, t_sod = _run("shock_tube", n_left=400, kernel=kernel, eta=eta)
    e = l1_errors(sod)
    wave, t_wave = _run("acoustic_wave", t_end=0.25, n=64, kernel=kernel, eta=eta)
    return {"Sod L1(rho)": e["rho"], "Sod L1(v)": e["v"], "Sod s": t_sod,
            "wave L1(v)/A": acoustic_wave_l1(wave)["L1(v)/A"], "wave s": t_wave}


def two_d(kernel: str, eta: float, n: int) -> dict:
    sim, t = _run("gresho", n=n, kernel=kernel, eta=eta)
    lists = sim.rates().smoothing
    nn = float(np.mean(np.diff(lists.frame_lists(sim.domain, sim.state.positions).off)))
    return {"Gresho L1(v_phi)": l1_vphi(sim), "neighbours": nn, "Gresho s": t}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dims", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--kernels", nargs="+", default=["M4", "M6", "WC2", "WC4", "WC6"])
    ap.add_argument("--eta-scale", type=float, nargs="+", default=[1.0, 1.25])
    ap.add_argument("--gresho-n", type=int, default=32)
    ap.add_argument("--json")
    a = ap.parse_args()
    print(f"varsph {varsph.__version__}, numba {numba.__version__}, numpy {np.__version__}, "
          f"Python {platform.python_version()}, {platform.machine()}, "
          f"{numba.config.NUMBA_NUM_THREADS} threads")
    rows = []
    for d in a.dims:
        for k in a.kernels:
            for s in a.eta_scale:
                eta = s * default_eta(Kernel(k, d))
                try:
                    res = one_d(k, eta) if d == 1 else two_d(k, eta, a.gresho_n)
                except varsph.errors.VarsphError as e:
                    res = {"error": str(e)[:60]}
                row = {"d": d, "kernel": k, "eta": round(eta, 4), **res}
                rows.append(row)
                print("  ".join(f"{key}={val:.4g}" if isinstance(val, float) else f"{key}={val}"
                                for key, val in row.items()), flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
