"""The freeze-out check of SPEC_MILNE §8.4 / §10 M11 (issue 27; docs/heavy_ion.md, "Freeze-out
surface"): ideal Gubser flow (q = 1/fm, T_hat0 = 1.2, tau0 = 1 fm, R = 3 fm, h = dx/4) run to
complete freeze-out at T_sw = 0.15 GeV, the surface interpolated (SPEC_MILNE §8.3) and one step
late, against the analytic isotherm tau_f(r): signed mean and max of tau* - tau_f(r*), the pi+
spectrum ratio over pT = 0.25-3 GeV, the entropy identity, the normal's direction, wall time.

Usage::

    python benchmarks/freezeout_gubser.py [DX ...] [--reference base|number]

default: dx = 0.2 0.1 0.05 with both weights (base = the reference implementation's scheme,
number = the problems' default).
"""

import sys
import time

from varsph.freezeout import SwitchingSurface, compare_with_gubser, freeze_out
from varsph.problems import get


def main(dxs: list[float], references: list[str]) -> None:
    print("| weights | dx (h) | N | tau* - tau_f mean / max [fm] | one step late | "
          "pi+ ratio - 1, pT 0.25-3 GeV | one step late | identity | normal | wall [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for ref in references:
        for dx in dxs:
            sim = get("gubser").build(dx=dx, reference=ref)
            sim.dt = dx / 4.0
            t = time.perf_counter()
            interp, late = freeze_out(sim, SwitchingSurface(0.150),
                                      SwitchingSurface(0.150, late=True))
            wall = time.perf_counter() - t
            c, cl = compare_with_gubser(interp), compare_with_gubser(late)
            print(f"| {ref} | {dx:g} ({dx / 4:g}) | {sim.state.n} | "
                  f"{c['tau_mean']:+.2e} / {c['tau_max']:.2e} | "
                  f"{cl['tau_mean']:+.2e} / {cl['tau_max']:.2e} | "
                  f"{c['ratio_min']:+.2e} ... {c['ratio_max']:+.2e} | "
                  f"{cl['ratio_min']:+.2e} ... {cl['ratio_max']:+.2e} | "
                  f"{max(c['entropy'], cl['entropy']):.1e} | {c['normal_median']:.2e} | "
                  f"{wall:.1f} |", flush=True)


if __name__ == "__main__":
    args = sys.argv[1:]
    refs = ["base", "number"]
    if "--reference" in args:
        i = args.index("--reference")
        refs = [args[i + 1]]
        del args[i:i + 2]
    main([float(a) for a in args] or [0.2, 0.1, 0.05], refs)
