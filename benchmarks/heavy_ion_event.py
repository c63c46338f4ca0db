"""One Pb-Pb event to freeze-out temperature: particles, steps, wall time, eccentricity and
final momentum anisotropy (issue 26's benchmark event; docs/heavy_ion.md).

Usage::

    python benchmarks/heavy_ion_event.py [THREADS] [key=value ...]

defaults: Glauber Pb-Pb at sqrt_s = 5020 GeV, b = 8 fm, dx = 0.2 fm, tau0 = 0.6 fm,
eos = hotqcd, ideal, run until the hottest particle is below 0.150 GeV; one thread.
"""

import sys
import time

import varsph
from varsph.engine.threads import set_threads
from varsph.physics.eos import HBARC
from varsph.problems import get
from varsph.problems.heavy_ion import momentum_anisotropy, run_until_cooler_than


def main(threads: int, overrides: dict) -> None:
    set_threads(threads)
    params = {"b": 8.0, "dx": 0.2, "tau0": 0.6, "eos": "hotqcd", "sqrt_s": 5020.0,
              "t_end": 30.0, **overrides}
    sim = get("heavy_ion").build(**params)
    d0 = sim.diagnostics()
    t = time.perf_counter()
    steps = run_until_cooler_than(sim, 0.150)
    wall = time.perf_counter() - t
    d = sim.diagnostics()
    n = sim.notes
    print(f"varsph {varsph.__version__}, {threads} thread(s): {params}")
    print(f"N = {sim.state.n}, npart = {n['npart']}, eps_2 = {n['eps_2']:.4f}, "
          f"eps_3 = {n['eps_3']:.4f}, T_max(tau0) = {n['T_max_GeV']:.3f} GeV")
    print(f"T_max < 0.150 GeV at tau = {sim.state.time:.3f} fm (T_max "
          f"{HBARC * sim.rates().w.max():.4f} GeV): {steps} steps, {wall:.1f} s; "
          f"eps_p = {momentum_anisotropy(sim):.4f}; |K - K0|/K0 = "
          f"{abs(d['total'] - d0['total']) / abs(d0['total']):.1e}")


if __name__ == "__main__":
    args = sys.argv[1:]
    threads = int(args.pop(0)) if args and args[0].isdigit() else 1
    extra = {}
    for a in args:
        k, _, v = a.partition("=")
        extra[k] = v
    main(threads, extra)
