"""Square in pressure equilibrium (VALIDATION N5; Saitoh & Makino 2013; Hopkins 2013).

A 2-D contact discontinuity: the periodic box ``[0, 1]^2`` holds a square ``[0.25, 0.75]^2`` of
density ``rho_inside`` (default 4) in gas of density ``rho_outside`` (default 1), all at pressure
``P0``, at rest or advected with the uniform velocity ``(velocity, velocity_y)``. The exact
solution keeps the square unchanged; any motion relative to the advection velocity and any
departure of the pressure from ``P0`` is a numerical error ("pressure blip", "surface tension").

Particles have equal masses. The outside gas is a cubic lattice of ``n`` points per unit length
with the square cut out; the square holds its own cubic lattice with spacing reduced by
``sqrt(rho_inside / rho_outside)`` (2 for the defaults, which makes the masses equal exactly).
``n`` must be a multiple of 4 so that the square's edges fall between lattice rows. With
``lattice = "glass"`` both lattices are periodic glasses (:mod:`varsph.ics.glass`): the outer
one with the square cut out, the inner one filling the square; the contact is not re-relaxed
(a relaxation with the mass weight's force would build that weight's error at the contact,
which this test measures, into the initial state). The mass is
``m = M / N`` with ``M`` the integral of the density, so the total mass is exact.

Each particle gets the internal energy of its region, ``u = P0 / ((gamma-1) rho_region)``, for
every reference weight (the entropy-evolving ones convert it to ``A`` at the initial SPH density,
as :meth:`Simulation.from_arrays` does), so all weights start from the same particles and the
same thermal energy. The SPH pressure equals ``P0`` wherever the kernel does not straddle the
contact (to 2.5e-4 at ``n = 32``); at the contact the mass- and number-weighted estimates show
the blip (0.56 at ``n = 32``) that the pressure-entropy (0.11) and pressure-energy (0.094)
weights reduce.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ConfigError
from ..ics.glass import glass
from ..simulation import Simulation
from . import lattice
from ._base import Problem, check_common, dissipation_from

PARAMETERS: dict[str, tuple[Any, str]] = {
    "n": (64, "particles per unit length outside the square (a multiple of 4, >= 16)"),
    "rho_inside": (4.0, "density inside the square [0.25, 0.75]^2"),
    "rho_outside": (1.0, "density outside the square"),
    "P0": (2.5, "pressure everywhere"),
    "gamma": (5.0 / 3.0, "adiabatic index"),
    "velocity": (0.0, "uniform advection velocity along x"),
    "velocity_y": (0.0, "uniform advection velocity along y"),
    "viscosity": (False, "artificial viscosity and conductivity (SPEC §7); off for a contact test"),
    "t_end": (1.0, "end time (with advection the square returns after 1 / velocity)"),
    "lattice": ("cubic", "cubic, or glass (a periodic glass outside with the square cut out and "
                         "one of the square's spacing inside, varsph.ics.glass)"),
}

LATTICES = ("cubic", "glass")
"""The arrangements of ``lattice``."""

LOWER, UPPER = 0.25, 0.75
"""The square's edges (both axes)."""


def check_parameters(p: dict[str, Any]) -> None:
    """Raise :class:`ConfigError` naming the first invalid parameter."""
    check_common(p, positive=("rho_inside", "rho_outside", "P0"), finite=("velocity", "velocity_y"))
    if p["n"] < 16:
        raise ConfigError(f"n must be >= 16 particles per unit length for the kernel, got {p['n']}")
    if p["lattice"] not in LATTICES:
        raise ConfigError(f"lattice must be one of {', '.join(LATTICES)}, got {p['lattice']!r}")
    if p["n"] % 4:
        raise ConfigError(f"n must be a multiple of 4 (the square's edges lie between lattice rows), "
                          f"got {p['n']}")


def inside(positions: np.ndarray) -> np.ndarray:
    """Mask of the positions inside the square."""
    return np.all((positions >= LOWER) & (positions < UPPER), axis=1)


def build(p: dict[str, Any]) -> Simulation:
    check_parameters(p)
    n = p["n"]
    ratio = np.sqrt(p["rho_inside"] / p["rho_outside"])
    k = max(1, int(round((UPPER - LOWER) * n * ratio)))
    if p["lattice"] == "glass":
        outer = glass(2, n, 1.0, p["kernel"], p["eta"])
        inner = glass(2, k, UPPER - LOWER, p["kernel"], p["eta"]) + LOWER
    else:
        outer = lattice.cubic([n, n], [0.0, 0.0], [1.0, 1.0])
        inner = lattice.cubic([k, k], [LOWER, LOWER], [UPPER, UPPER])
    outer = outer[~inside(outer)]
    pos = np.concatenate([outer, inner])
    area_in = (UPPER - LOWER) ** 2
    total = p["rho_outside"] * (1.0 - area_in) + p["rho_inside"] * area_in
    m = np.full(len(pos), total / len(pos))
    rho = np.concatenate([np.full(len(outer), p["rho_outside"]), np.full(len(inner), p["rho_inside"])])
    g, P0 = p["gamma"], p["P0"]
    u = P0 / ((g - 1.0) * rho)
    vel = np.zeros_like(pos)
    vel[:, 0] = p["velocity"]
    vel[:, 1] = p["velocity_y"]
    sim = Simulation.from_arrays(pos, vel, m, u, dimension=2, box=[1.0, 1.0], periodic=True,
                                 kernel=p["kernel"], reference=p["reference"], gamma=g, eta=p["eta"],
                                 courant=p["courant"], dissipation=dissipation_from(p))
    sim.initial_density = rho  # region density by particle id (sim.initial_density[sim.ids])
    return sim


def _speed(sim: Simulation) -> np.ndarray:
    """``|v - v_advect|`` of each particle over the outside sound speed."""
    p = sim.parameters
    c_out = np.sqrt(sim.formulation.gamma * p.get("P0", 2.5) / p.get("rho_outside", 1.0))
    v_adv = np.array([p.get("velocity", 0.0), p.get("velocity_y", 0.0)])
    return np.sqrt(np.sum((sim.state.momenta - v_adv) ** 2, axis=1)) / c_out


def blip(sim: Simulation) -> dict[str, float]:
    """Spurious motion and pressure error of the current state.

    Returns ``speed_max``, ``speed_rms`` (``|v - v_advect|`` over the outside sound speed
    ``sqrt(gamma P0 / rho_outside)``) and ``pressure_max``, ``pressure_rms`` (``|P / P0 - 1|``).
    """
    P0 = sim.parameters.get("P0", 2.5)
    speed = _speed(sim)
    dp = np.abs(sim.rates().pressure / P0 - 1.0)
    return {"speed_max": float(speed.max()), "speed_rms": float(np.sqrt(np.mean(speed**2))),
            "pressure_max": float(dp.max()), "pressure_rms": float(np.sqrt(np.mean(dp**2)))}


def run_and_measure(sim: Simulation, t_end: float | None = None) -> dict[str, float]:
    """Run ``sim`` to ``t_end`` (default: its ``t_end`` parameter) and measure the errors.

    Returns :func:`blip` at ``t_end`` plus ``speed_max_run`` (the largest ``speed_max`` over all
    steps, the initial state included).
    """
    t_end = sim.parameters.get("t_end", 1.0) if t_end is None else t_end
    worst = {"speed_max_run": float(_speed(sim).max())}

    def record(s: Simulation) -> None:
        worst["speed_max_run"] = max(worst["speed_max_run"], float(_speed(s).max()))

    sim.run(t_end, snapshots=0, diagnostics_every=10**9, callback=record)
    return {**blip(sim), **worst}


PROBLEM = Problem(
    name="square",
    description="2-D square of dense gas in pressure equilibrium (contact test), static or advected",
    parameters=PARAMETERS,
    builder=build,
)
