"""Gresho-Chan vortex (VALIDATION N3): a steady, pressure-supported vortex in 2-D.

``rho = 1``; ``v_phi = 5 r`` (r < 0.2), ``2 - 5 r`` (0.2 <= r < 0.4), 0 beyond; the pressure
balances the centrifugal force (:func:`varsph.exact.gresho_pressure`). Periodic ``[0, 1)^2`` with
the vortex at the centre; the exact solution is the initial state at all times.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ConfigError
from ..exact import gresho_pressure, gresho_velocity
from ..ics.glass import glass
from ..simulation import Simulation
from . import lattice
from ._base import Problem, check_common, dissipation_from

PARAMETERS: dict[str, tuple[Any, str]] = {
    "n": (64, "particles per unit length"),
    "gamma": (5.0 / 3.0, "adiabatic index"),
    "lattice": ("hexagonal", "initial lattice: hexagonal, cubic, or glass (varsph.ics.glass)"),
    "t_end": (1.0, "end time"),
    "viscosity": (False, "artificial viscosity and conductivity (SPEC §7)"),
}


def build(p: dict[str, Any]) -> Simulation:
    n = p["n"]
    if n < 16:
        raise ConfigError(f"n must be >= 16 particles per unit length, got {n}")
    check_common(p)
    if p["lattice"] == "glass":
        pos = glass(2, n, 1.0, p["kernel"], p["eta"])
    else:
        pos = lattice.uniform(n, [0.0, 0.0], [1.0, 1.0], kind=p["lattice"])
    N = len(pos)
    dxy = pos - 0.5
    r = np.sqrt((dxy**2).sum(axis=1))
    vphi = gresho_velocity(r)
    with np.errstate(invalid="ignore", divide="ignore"):
        ex = np.where(r > 0, -dxy[:, 1] / r, 0.0)
        ey = np.where(r > 0, dxy[:, 0] / r, 0.0)
    vel = np.column_stack([vphi * ex, vphi * ey])
    u = gresho_pressure(r) / (p["gamma"] - 1.0)
    return Simulation.from_arrays(pos, vel, 1.0 / N, u, dimension=2, box=[1.0, 1.0], periodic=True,
                                  kernel=p["kernel"], reference=p["reference"], gamma=p["gamma"],
                                  eta=p["eta"], courant=p["courant"], dissipation=dissipation_from(p))


def azimuthal_velocity(sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
    """Radius from the vortex centre and azimuthal velocity of every particle."""
    d = sim.domain.displacement(sim.state.positions, np.array([0.5, 0.5]))
    r = np.sqrt((d**2).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        vphi = np.where(r > 0, (d[:, 0] * sim.state.momenta[:, 1]
                                - d[:, 1] * sim.state.momenta[:, 0]) / r, 0.0)
    return r, vphi


def l1_vphi(sim: Simulation) -> float:
    """``L1(v_phi) = sum V |v_phi - v_exact| / sum V`` over all particles (VALIDATION.md)."""
    r, vphi = azimuthal_velocity(sim)
    V = sim.state.amounts / sim.rates().density
    return float(np.sum(V * np.abs(vphi - gresho_velocity(r))) / np.sum(V))


PROBLEM = Problem(
    name="gresho",
    description="Gresho-Chan vortex (2-D), a steady pressure-supported vortex",
    parameters=PARAMETERS,
    builder=build,
)
