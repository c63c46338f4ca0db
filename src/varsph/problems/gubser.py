"""Ideal Gubser flow (SPEC_MILNE §8.2, §9, §10 M6; VALIDATION.md H2): the boost-invariant,
radially expanding conformal flow with an exact solution, in 2+1-D Milne coordinates.

Particles sit at the cell centres of a square grid of spacing ``dx`` [fm] inside the disk
``r <= R`` [fm] in open space, at proper time ``tau0`` [fm], with the exact velocity of
:func:`varsph.exact.gubser_ideal` (``q`` [1/fm], ``T_hat0``) and the entropy per unit rapidity
of their cell, ``nu = s(tau0, r) gamma tau0 dx**2`` ("cell" initial condition, §8.2); the
momenta ``S = gamma T v`` take ``T`` from the SPH density.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..engine.geometry import milne
from ..errors import ConfigError
from ..exact import gubser_ideal
from ..physics.eos import ConformalGas
from ..simulation import Simulation
from ._base import Problem, check_common
from .bjorken import MILNE_COMMON, T_SW, milne_simulation

PARAMETERS: dict[str, tuple[Any, str]] = {
    "q": (1.0, "Gubser's inverse length q [1/fm]"),
    "T_hat0": (1.2, "dimensionless temperature T_hat at rho = 0"),
    "dx": (0.1, "initial particle spacing [fm]"),
    "tau0": (1.0, "initial proper time [fm]"),
    "t_end": (2.0, "final proper time tau [fm]"),
    "R": (3.0, "radius of the initial disk [fm]"),
    "lattice": ("square", "initial placement: square (cell centres of a square grid, SPEC_MILNE "
                          "8.2) or rings (concentric rings of spacing dx, about dx apart along "
                          "each ring: the radial flow keeps them rings)"),
    **MILNE_COMMON,
    **T_SW,
}


def disk_cells(dx: float, R: float) -> np.ndarray:
    """``(N, 2)`` centres of the square grid of spacing ``dx`` (cells symmetric about the
    origin) that lie inside the disk ``r <= R``."""
    m = int(np.ceil(R / dx))
    c = (np.arange(-m, m) + 0.5) * dx
    X, Y = np.meshgrid(c, c, indexing="ij")
    pos = np.stack([X.ravel(), Y.ravel()], axis=1)
    return np.ascontiguousarray(pos[np.hypot(pos[:, 0], pos[:, 1]) <= R])


def disk_rings(dx: float, R: float) -> tuple[np.ndarray, np.ndarray]:
    """``(positions (N, 2), areas (N,))``: one particle at the centre (area ``pi (dx/2)**2``)
    and rings ``k = 1, 2, ...`` of radius ``k dx <= R`` with ``round(2 pi k)`` particles each,
    each holding its share of the annulus ``(k -+ 1/2) dx`` (rings turned by the golden angle
    from one another)."""
    pos, area = [np.zeros((1, 2))], [np.array([np.pi * (0.5 * dx) ** 2])]
    for k in range(1, int(np.floor(R / dx + 1e-9)) + 1):
        m = int(round(2.0 * np.pi * k))
        phi = 2.0 * np.pi * (np.arange(m) / m + k * 0.3819660112501051)
        r = k * dx
        pos.append(np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1))
        area.append(np.full(m, 2.0 * np.pi * r * dx / m))
    return np.ascontiguousarray(np.concatenate(pos)), np.concatenate(area)


def build(p: dict[str, Any]) -> Simulation:
    check_common(p, positive=("q", "T_hat0", "dx", "tau0", "R"))
    if p["eos"] != "conformal":
        raise ConfigError(f"Gubser flow is a solution for the conformal EOS; got eos={p['eos']!r}")
    if p["t_end"] <= p["tau0"]:
        raise ConfigError(f"t_end (the final tau) must be > tau0 = {p['tau0']!r}, got {p['t_end']!r}")
    if p["R"] < 4.0 * p["dx"]:
        raise ConfigError(f"R must hold a few particles: R >= 4 dx, got R={p['R']!r}, dx={p['dx']!r}")
    if p["lattice"] == "square":
        pos = disk_cells(p["dx"], p["R"])
        area = np.full(pos.shape[0], p["dx"] ** 2)
    elif p["lattice"] == "rings":
        pos, area = disk_rings(p["dx"], p["R"])
    else:
        raise ConfigError(f"lattice must be 'square' or 'rings', got {p['lattice']!r}")
    r = np.hypot(pos[:, 0], pos[:, 1])
    T, v_r = gubser_ideal(p["tau0"], r, p["q"], p["T_hat0"])
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(r[:, None] > 0.0, pos / r[:, None], 0.0)
    v = v_r[:, None] * unit
    gamma = 1.0 / np.sqrt(1.0 - v_r**2)
    nu = ConformalGas().entropy_density(T) * gamma * p["tau0"] * area  # SPEC_MILNE §8.2
    return milne_simulation(p, milne(2), pos, v, nu, p["tau0"])


def errors_against_exact(sim: Simulation) -> dict[str, float]:
    """At the run's current ``tau``, against :func:`varsph.exact.gubser_ideal` at each
    particle's position (the measures of SPEC_MILNE §9-§10 M6): ``T_core`` = max
    ``|T/T_exact - 1|`` at ``r <= 1`` fm and ``T_core_mean`` its signed mean, ``T_ring`` the
    max on ``r = 2 +- 0.1`` fm, ``u_ring`` the max ``|u^r - u^r_exact|`` there."""
    p = sim.parameters
    r_, s = sim.rates(), sim.state
    rr = np.hypot(s.positions[:, 0], s.positions[:, 1])
    T_ex, v_ex = gubser_ideal(s.time, rr, p["q"], p["T_hat0"])
    err = r_.w / T_ex - 1.0
    u_r = r_.lorentz * np.sum(r_.v * s.positions, axis=1) / np.maximum(rr, 1e-300)
    du = np.abs(u_r - v_ex / np.sqrt(1.0 - v_ex**2))
    core, ring = rr <= 1.0, np.abs(rr - 2.0) <= 0.1
    return {"T_core": float(np.abs(err[core]).max()), "T_core_mean": float(err[core].mean()),
            "T_ring": float(np.abs(err[ring]).max()), "u_ring": float(du[ring].max())}


def axis_ids(sim: Simulation) -> np.ndarray:
    """Ids of the particles of the two lattice rows nearest ``y = 0`` now (at the start: the
    rows ``y = +-dx/2``); the radial flow keeps them near the axis."""
    keep = np.abs(sim.state.positions[:, 1]) < 0.75 * sim.parameters["dx"]
    return np.sort(sim.ids[keep])


def profile_on_x_axis(sim: Simulation, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray]:
    """``(x [fm], T [1/fm], u^x)`` of the particles ``ids`` (:func:`axis_ids`), sorted by
    ``x``."""
    r_, s = sim.rates(), sim.state
    keep = np.isin(sim.ids, ids)
    o = np.argsort(s.positions[keep, 0])
    return (s.positions[keep, 0][o], r_.w[keep][o],
            (r_.lorentz[:, None] * r_.v)[keep, 0][o])


PROBLEM = Problem(
    name="gubser",
    description="ideal Gubser flow: radial boost-invariant expansion with an exact solution (M6)",
    parameters=PARAMETERS,
    builder=build,
)
