"""3-D Sod along the x axis and along a diagonal, on glasses and on cubic lattices (issue 29,
item 2: "the profile along the x axis and along a diagonal slab agree within 2 %";
docs/initial_conditions.md).

Usage::

    python benchmarks/glass_diagonal.py [--n-left 20] [--kernel M6] [--json FILE]

The axis case is the ``shock_tube`` slab (3-D, ``layers = 8``, M6, ``t = 0.2``). The diagonal
case is the same Riemann problem with its normal along ``(1, 1, 0) / sqrt(2)``: a periodic box
``k B x k B x B`` (``B`` = the slab width, ``k = 8``), the states in bands of
``xi = (x + y) / sqrt(2)`` mod ``P = k B / sqrt(2)`` (left for ``xi < x0`` or
``xi >= P - x0``), filled with copies of the same glass blocks as the slab (or cubic lattices
of the same spacings) cut along the bands. ``P`` = 2.26 for ``n_left = 20``: the shocks of the
two interfaces do not meet before ``t = 0.36``. Both profiles are binned (18 bins on
``[0.05, 0.95]`` of the tube coordinate: ``x`` on the axis, ``xi`` on the diagonal) as the
volume-weighted mean density per bin; the table gives the post-shock plateau of each (the
middle half between contact and shock) against the exact 0.26557, and the difference of the
two profiles: ``max`` and mean of ``|rho_axis / rho_diagonal - 1|`` over the bins farther than
0.1 from the contact and the shock (the rarefaction included).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import varsph
from varsph.exact import riemann_solution, riemann_star
from varsph.ics.glass import glass, tile
from varsph.problems import lattice as lat
from varsph.problems._base import dissipation_from
from varsph.simulation import Simulation

SOD = (1.0, 0.0, 1.0, 0.125, 0.0, 0.1, 1.4)


def profile(coord: np.ndarray, rho: np.ndarray, V: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Volume-weighted mean density per bin of ``coord``."""
    i = np.digitize(coord, edges) - 1
    ok = (i >= 0) & (i < edges.size - 1)
    w = np.bincount(i[ok], weights=V[ok], minlength=edges.size - 1)
    with np.errstate(invalid="ignore", divide="ignore"):  # (an empty bin: nan)
        return np.bincount(i[ok], weights=(V * rho)[ok], minlength=edges.size - 1) / w


def plateau(coord: np.ndarray, rho: np.ndarray, V: np.ndarray, t: float, x0: float) -> float:
    s = riemann_star(*SOD)
    a, b = x0 + s["v_star"] * t, x0 + s["shock_speed_right"] * t
    sel = (coord > a + 0.25 * (b - a)) & (coord < b - 0.25 * (b - a))
    return float(np.sum(V[sel] * rho[sel]) / np.sum(V[sel]))


def diagonal(n_left: int, kernel: str, arrangement: str, k: int = 8):
    """The diagonal set-up: ``(simulation, xi)`` with ``xi(positions)`` the tube coordinate."""
    p = varsph.problems.get("shock_tube").resolve(dimension=3, n_left=n_left, layers=8,
                                                  kernel=kernel)
    x0 = p["x0"]
    dxl = x0 / n_left
    dxr = dxl * 2.0
    B = 8 * dxr  # (the slab width: 16 left spacings, 8 right ones)
    if arrangement == "glass":
        left = tile(glass(3, 16, B, kernel), B, [k, k, 1])
        right = tile(glass(3, 8, B, kernel), B, [k, k, 1])
    else:
        left = lat.cubic([16 * k, 16 * k, 16], [0.0] * 3, [k * B, k * B, B])
        right = lat.cubic([8 * k, 8 * k, 8], [0.0] * 3, [k * B, k * B, B])
    P = k * B / np.sqrt(2.0)

    def xi(pos: np.ndarray) -> np.ndarray:
        return np.mod((pos[:, 0] + pos[:, 1]) / np.sqrt(2.0), P)

    in_left = (xi(left) < x0) | (xi(left) >= P - x0)
    in_right = (xi(right) >= x0) & (xi(right) < P - x0)
    pos = np.concatenate([left[in_left], right[in_right]])
    n_l = int(in_left.sum())
    m = 1.0 * B**3 / 4096
    rho = np.where(np.arange(len(pos)) < n_l, 1.0, 0.125)
    P_ = np.where(np.arange(len(pos)) < n_l, 1.0, 0.1)
    u = P_ / (0.4 * rho)
    sim = Simulation.from_arrays(pos, np.zeros_like(pos), m, u, dimension=3,
                                 box=[k * B, k * B, B], periodic=True, kernel=kernel,
                                 gamma=1.4, courant=p["courant"], dissipation=dissipation_from(p))
    return sim, xi


def run_case(n_left: int, kernel: str, arrangement: str) -> dict:
    t_end = 0.2
    edges = np.linspace(0.05, 0.95, 19)  # (0.05 wide: a lattice layer per bin at n_left = 20)
    mid = 0.5 * (edges[1:] + edges[:-1])
    out = {"arrangement": arrangement, "kernel": kernel, "n_left": n_left}
    profiles = {}
    for case in ("axis", "diagonal"):
        t0 = time.perf_counter()
        if case == "axis":
            sim = varsph.problems.get("shock_tube").build(dimension=3, n_left=n_left, layers=8,
                                                          lattice=arrangement, kernel=kernel)

            def along(pos: np.ndarray) -> np.ndarray:
                return pos[:, 0]
        else:
            sim, along = diagonal(n_left, kernel, arrangement)
        sim.run(t_end, snapshots=0, diagnostics_every=10**9)
        r = sim.rates()
        c = along(sim.state.positions)
        V = sim.state.amounts / r.density
        profiles[case] = profile(c, r.density, V, edges)
        out[f"{case}_N"] = sim.state.n
        out[f"{case}_plateau"] = plateau(c, r.density, V, t_end, 0.5)
        out[f"{case}_seconds"] = time.perf_counter() - t0
    # the bins within 0.1 (about the kernel support of the right state) of the contact and
    # the shock are left out: there the profiles are the smoothed jumps
    star = riemann_star(*SOD)
    fronts = 0.5 + np.array([star["v_star"], star["shock_speed_right"]]) * t_end
    smooth = np.min(np.abs(mid[:, None] - fronts[None, :]), axis=1) > 0.1
    out["profiles"] = {"x": mid.tolist(), "exact": riemann_solution(mid, t_end, *SOD,
                                                                     x0=0.5)[0].tolist(),
                       **{k: v.tolist() for k, v in profiles.items()}}
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.abs(profiles["axis"] / profiles["diagonal"] - 1.0)
    rel = rel[smooth & np.isfinite(rel)]  # (and bins a coarse lattice leaves empty)
    out.update({"plateau_exact": float(star["rho_star_right"]), "profile_diff_max": float(rel.max()),
                "profile_diff_mean": float(rel.mean()), "bins": int(smooth.sum())})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-left", type=int, default=20)
    ap.add_argument("--kernel", default="M6")
    ap.add_argument("--arrangements", nargs="*", default=["glass", "cubic"])
    ap.add_argument("--json")
    args = ap.parse_args()
    rows = []
    for arrangement in args.arrangements:
        r = run_case(args.n_left, args.kernel, arrangement)
        rows.append(r)
        ex = r["plateau_exact"]
        print(f"{arrangement:5} {args.kernel}: plateau axis {r['axis_plateau']:.5f} "
              f"({r['axis_plateau'] / ex - 1:+.2%}), diagonal {r['diagonal_plateau']:.5f} "
              f"({r['diagonal_plateau'] / ex - 1:+.2%}); |axis/diagonal - 1| over "
              f"{r['bins']} bins: max {r['profile_diff_max']:.2%}, mean "
              f"{r['profile_diff_mean']:.2%}; N {r['axis_N']} / {r['diagonal_N']}, "
              f"{r['axis_seconds']:.0f} s / {r['diagonal_seconds']:.0f} s", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
