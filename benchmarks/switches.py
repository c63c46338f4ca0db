"""Viscosity switches compared (issue 29 item 3): Morris-Monaghan (``switch = true``, the
default) against Cullen & Dehnen (2010) (``switch = "cullen_dehnen"``), on the three problems
whose numbers the issue names:

* ``kh``: Kelvin-Helmholtz (McNally et al. 2012 profile, ``kelvin_helmholtz``), the e-folding
  time of the mode amplitude from a least-squares line through ``ln M`` on ``1 <= t <= 2``
  (linear theory for this profile: 0.353, docs/dissipation.md), and ``M(2) / M(1)``;
* ``gresho``: Gresho-Chan vortex at ``t = 1`` with viscosity on: ``L1(v_phi)`` per particle over
  ``0.02 < r < 0.6`` and the volume-weighted one of :func:`varsph.problems.gresho.l1_vphi`;
* ``sod``: Sod (``shock_tube``, t = 0.2), ``L1(rho)`` of :func:`~varsph.problems.shock_tube.l1_errors`.

Each row also gives the largest ``|sum m v| / sum m |v|`` drift is not measured here (the tests
do); the wall time is one thread's. Usage::

    NUMBA_NUM_THREADS=1 python benchmarks/switches.py sod gresho kh --n-kh 64 128 \\
        --n-gresho 24 32 48 --n-sod 200 400 800 [--switch true cullen_dehnen] [--alpha-min 0.1]

Prints one table (markdown) with the versions of varsph, numba and numpy.
"""

from __future__ import annotations

import argparse
import platform
import time

import numba
import numpy as np

import varsph
from varsph.exact import gresho_velocity
from varsph.problems.gresho import azimuthal_velocity, l1_vphi
from varsph.problems.kelvin_helmholtz import growth_curve, growth_time
from varsph.problems.shock_tube import l1_errors

LINEAR_EFOLD = 0.353
"""Linear-theory e-folding time of the McNally et al. (2012) profile at k = 4 pi (VALIDATION.md)."""


def _diss(switch: str, alpha_min: float) -> dict:
    return {"switch": switch, "alpha_min": alpha_min}


def run_sod(switch: str, n_left: int, alpha_min: float) -> dict:
    sim = varsph.problems.get("shock_tube").build(n_left=n_left, **_diss(switch, alpha_min))
    sim.run(sim.parameters["t_end"], snapshots=0, diagnostics_every=10**9)
    err = l1_errors(sim)
    return {"problem": "sod", "n": n_left, "L1(rho)": err["rho"], "L1(v)": err["v"],
            "alpha max": float(sim.state.alpha.max())}


def run_gresho(switch: str, n: int, alpha_min: float) -> dict:
    sim = varsph.problems.get("gresho").build(n=n, viscosity=True, **_diss(switch, alpha_min))
    sim.run(1.0, snapshots=0, diagnostics_every=10**9)
    r, v = azimuthal_velocity(sim)
    sel = (r > 0.02) & (r < 0.6)
    return {"problem": "gresho", "n": n,
            "L1(v_phi) 0.02<r<0.6": float(np.mean(np.abs(v[sel] - gresho_velocity(r[sel])))),
            "L1(v_phi) V-weighted": l1_vphi(sim), "alpha max": float(sim.state.alpha.max()),
            "alpha mean": float(sim.state.alpha.mean())}


def run_kh(switch: str, n: int, alpha_min: float, t_end: float = 2.0) -> dict:
    sim = varsph.problems.get("kelvin_helmholtz").build(n=n, **_diss(switch, alpha_min))
    t, a = growth_curve(sim, t_end, samples=40)
    i1 = int(np.argmin(np.abs(t - 1.0)))
    return {"problem": "kh", "n": n, "e-fold 1<t<2": growth_time(t, a, 1.0, 2.0),
            "e-fold 0.5<t<1.5": growth_time(t, a, 0.5, 1.5), "M(1)": float(a[i1]),
            "M(2)": float(a[-1]), "M(2)/M(1)": float(a[-1] / a[i1]),
            "alpha mean": float(sim.state.alpha.mean())}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("problems", nargs="*", default=["sod", "gresho", "kh"])
    ap.add_argument("--switch", nargs="+", default=["true", "cullen_dehnen"])
    ap.add_argument("--alpha-min", type=float, default=0.1)
    ap.add_argument("--n-sod", type=int, nargs="+", default=[200, 400, 800])
    ap.add_argument("--n-gresho", type=int, nargs="+", default=[24, 32, 48])
    ap.add_argument("--n-kh", type=int, nargs="+", default=[64])
    args = ap.parse_args(argv)
    runs = {"sod": (run_sod, args.n_sod), "gresho": (run_gresho, args.n_gresho),
            "kh": (run_kh, args.n_kh)}
    print(f"varsph {varsph.__version__}, numba {numba.__version__}, numpy {np.__version__}, "
          f"python {platform.python_version()}, {numba.config.NUMBA_NUM_THREADS} thread(s); "
          f"alpha_min = {args.alpha_min}; KH linear e-folding time {LINEAR_EFOLD}")
    for name in args.problems:
        fn, ns = runs[name]
        for sw in args.switch:
            for n in ns:
                t0 = time.perf_counter()
                row = fn(sw, n, args.alpha_min)
                row = {"switch": sw, **row, "wall s": time.perf_counter() - t0}
                print("| " + " | ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                                        for k, v in row.items()) + " |", flush=True)


if __name__ == "__main__":
    main()
