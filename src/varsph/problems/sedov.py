"""Sedov-Taylor point blast (VALIDATION N2) in 2-D and 3-D.

A uniform lattice (or glass, :mod:`varsph.ics.glass`) of equal-mass particles in the periodic
box ``[-1/2, 1/2)^d`` with density ``rho0`` and a cold ambient pressure ``P0``; the energy ``E``
is deposited in the particles inside one kernel support around the centre, weighted by the
kernel. The shock radius follows
``R_s = xi0 (E t^2 / rho0)^(1/(d+2))`` with ``xi0`` from the similarity equations
(:func:`varsph.exact.sedov_xi0`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..engine.evaluation import default_eta
from ..engine.kernels import Kernel
from ..errors import ConfigError
from ..exact import sedov_xi0
from ..ics.glass import glass
from ..simulation import Simulation
from . import lattice
from ._base import Problem, check_common, dissipation_from

PARAMETERS: dict[str, tuple[Any, str]] = {
    "dimension": (3, "2 or 3"),
    "n": (40, "particles per unit length (n^d particles)"),
    "E": (1.0, "blast energy"),
    "rho0": (1.0, "ambient density"),
    "P0": (1e-6, "ambient pressure"),
    "gamma": (5.0 / 3.0, "adiabatic index"),
    "lattice": ("cubic", "initial lattice: cubic, hexagonal (2-D), or glass (varsph.ics.glass; "
                         "use kernel M6 or a Wendland kernel in 3-D)"),
    "t_end": (None, "end time (default: when the similarity shock radius is 0.3)"),
    "viscosity": (True, "artificial viscosity and conductivity (SPEC §7)"),
    "courant": (0.15, "CFL number (the blast starts with a jump of u by ~1e9: with 0.3 the first "
                      "steps alone give |dE|/E = 2.6e-3, with 0.15 6.7e-4)"),
}


def default_t_end(p: dict[str, Any], radius: float = 0.3) -> float:
    """Time at which the similarity solution's shock reaches ``radius``."""
    d = p["dimension"]
    xi0 = sedov_xi0(p["gamma"], d)
    return float((radius / xi0) ** ((d + 2) / 2.0) * np.sqrt(p["rho0"] / p["E"]))


def build(p: dict[str, Any]) -> Simulation:
    d, n = p["dimension"], p["n"]
    if d not in (2, 3):
        raise ConfigError(f"dimension must be 2 or 3 for sedov, got {d}")
    if n < 16:
        raise ConfigError(f"n must be >= 16 particles per unit length, got {n}")
    check_common(p, positive=("E", "rho0", "P0"))
    lo, hi = np.full(d, -0.5), np.full(d, 0.5)
    if p["lattice"] == "glass":
        pos = glass(d, n, hi - lo, p["kernel"], p["eta"]) + lo
    else:
        pos = lattice.uniform(n, lo, hi, kind=p["lattice"])
    N = len(pos)
    m = p["rho0"] / N
    g = p["gamma"]
    u = np.full(N, p["P0"] / ((g - 1.0) * p["rho0"]))
    # deposit E in the central kernel: u_a += E W(r_a, H0) / (m sum_b W(r_b, H0))
    kern = Kernel(p["kernel"], d)
    eta = default_eta(kern) if p["eta"] is None else p["eta"]
    H0 = eta / n
    w = kern.W(np.sqrt((pos**2).sum(axis=1)), H0)
    u += p["E"] * w / (m * w.sum())
    return Simulation.from_arrays(pos, np.zeros_like(pos), m, u, dimension=d, box=np.stack([lo, hi]),
                                  periodic=True, kernel=p["kernel"], reference=p["reference"], gamma=g,
                                  eta=p["eta"], courant=p["courant"], dissipation=dissipation_from(p))


def shock_radius(sim: Simulation, nbins: int | None = None) -> dict[str, float]:
    """Shock radius estimates from the radially binned density.

    Returns ``peak`` (radius of the density maximum) and ``front`` (radius outside the peak where
    the density has fallen half way from the peak to the ambient value), both in length units.
    """
    r = np.sqrt((sim.state.positions**2).sum(axis=1))
    rho = sim.rates().density
    p = sim.parameters
    n = p.get("n", 40)
    nbins = nbins or int(n)
    edges = np.linspace(0.0, 0.5, nbins + 1)
    idx = np.clip(np.digitize(r, edges) - 1, 0, nbins - 1)
    cnt = np.bincount(idx, minlength=nbins)
    prof = np.bincount(idx, weights=rho, minlength=nbins) / np.maximum(cnt, 1)
    mid = 0.5 * (edges[1:] + edges[:-1])
    k = int(np.argmax(prof))
    half = 0.5 * (prof[k] + p.get("rho0", 1.0))
    out = np.flatnonzero(prof[k:] < half)
    if out.size:
        j = k + out[0]  # interpolate between bins j-1 and j
        f = (prof[j - 1] - half) / (prof[j - 1] - prof[j])
        front = mid[j - 1] + f * (mid[j] - mid[j - 1])
    else:
        front = float("nan")
    return {"peak": float(mid[k]), "front": float(front), "peak_density": float(prof[k])}


PROBLEM = Problem(
    name="sedov",
    description="Sedov-Taylor point blast in a periodic box (2/3-D), similarity solution",
    parameters=PARAMETERS,
    builder=build,
    t_end_rule=default_t_end,
)
