"""Glass quality (issue 29, item 2; docs/initial_conditions.md): density error, force,
iterations and wall time of glasses, a gas evolved at rest on them, and 3-D Sod on glasses
against the cubic lattice.

Usage::

    python benchmarks/glass_quality.py [--glasses 2:32:M4 3:16:M6 ...] [--sod] [--json FILE]

Each glass ``D:N:KERNEL`` is relaxed afresh (a temporary cache folder; the relaxation time is
measured) with the default objective (``pressure``: the isothermal equilibrium), and then a
gas with one ``u`` (``gamma = 5/3``, ``c_s = 1``, unit box) evolves at rest on it for 5
sound-crossing times; ``v/c`` is the largest ``v_rms / c_s`` of 10 samples. A glass that does
not converge (M4 in 3-D: pairs) is reported as such. ``--sod`` runs the 3-D Sod slab
(``n_left = 40``, ``layers = 8``, ``t = 0.2``) on M6 glasses and on the cubic lattice (M6, M4)
and prints the post-shock plateau against the exact 0.26557 and the L1 errors.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time

import numpy as np

import varsph
from varsph.errors import ConvergenceError
from varsph.ics import glass as gl
from varsph.simulation import Simulation

GLASSES = ["2:32:M4", "2:32:M6", "3:16:M6", "3:16:M4"]


def at_rest(positions: np.ndarray, d: int, kernel: str, crossings: float = 5.0) -> float:
    """Largest ``v_rms / c_s`` of a gas at rest on the glass over ``crossings`` crossing times."""
    g = 5.0 / 3.0
    sim = Simulation.from_arrays(positions, np.zeros_like(positions), 1.0 / len(positions),
                                 1.0 / (g * (g - 1.0)), dimension=d, box=[1.0] * d,
                                 periodic=True, gamma=g, kernel=kernel)
    worst = 0.0
    for k in range(1, 11):
        sim.run(crossings * k / 10, snapshots=0, diagnostics_every=10**9)
        worst = max(worst, float(np.sqrt(np.mean(np.sum(sim.state.momenta**2, axis=1)))))
    return worst


def measure_glass(spec: str) -> dict:
    d, n, kernel = spec.split(":")
    d, n = int(d), int(n)
    g = gl.make_glass(d, n, kernel=kernel)
    row = {"glass": spec, "N": n**d, **g.report()}
    row["v_over_c"] = at_rest(g.positions, d, kernel) if g.converged else float("nan")
    return row


def sod(lattice: str, kernel: str) -> dict:
    t0 = time.perf_counter()
    prob = varsph.problems.get("shock_tube")
    try:
        sim = prob.build(dimension=3, n_left=40, layers=8, lattice=lattice, kernel=kernel)
    except ConvergenceError as e:
        return {"lattice": lattice, "kernel": kernel, "error": str(e)}
    built = time.perf_counter() - t0
    sim.run(0.2, snapshots=0, diagnostics_every=10**9)
    obs = prob.observe(sim)
    return {"lattice": lattice, "kernel": kernel, "N": sim.state.n, "build_s": built,
            "run_s": time.perf_counter() - t0 - built,
            "plateau": obs["plateau_density"], "exact": obs["plateau_density_exact"],
            "plateau_error": obs["plateau_density"] / obs["plateau_density_exact"] - 1.0,
            "L1_rho": obs["L1_rho"], "L1_v": obs["L1_v"], "L1_P": obs["L1_P"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--glasses", nargs="*", default=GLASSES, metavar="D:N:KERNEL")
    ap.add_argument("--sod", action="store_true", help="also the 3-D Sod comparison")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args()
    out = {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
           "glasses": [], "sod": []}
    with tempfile.TemporaryDirectory() as cache:
        os.environ["VARSPH_CACHE"] = cache
        print(f"{'glass':>9} {'N':>6} {'rms':>9} {'max':>9} {'mean':>10} {'a_rms':>8} "
              f"{'pairs':>5} {'iter':>5} {'s':>6} {'v/c':>9}")
        for spec in args.glasses:
            r = measure_glass(spec)
            out["glasses"].append(r)
            print(f"{spec:>9} {r['N']:6d} {r['rms_error']:9.2e} {r['max_error']:9.2e} "
                  f"{r['mean_error']:+10.2e} {r['acceleration_rms']:8.1e} {r['pairs']:5d} "
                  f"{r['iterations']:5d} {r['seconds']:6.1f} {r['v_over_c']:9.2e}"
                  + ("" if r["converged"] else f"  not converged ({r['stopped']})"), flush=True)
        if args.sod:
            for lattice, kernel in (("glass", "M6"), ("cubic", "M6"), ("cubic", "M4")):
                r = sod(lattice, kernel)
                out["sod"].append(r)
                if "error" in r:
                    print(f"sod {lattice} {kernel}: {r['error']}")
                    continue
                print(f"sod 3-D {lattice:5} {kernel}: N={r['N']} plateau {r['plateau']:.5f} "
                      f"({r['plateau_error']:+.2%} of {r['exact']:.5f}), L1 rho {r['L1_rho']:.2e}"
                      f" v {r['L1_v']:.2e} P {r['L1_P']:.2e}; build {r['build_s']:.0f} s, run "
                      f"{r['run_s']:.0f} s", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
