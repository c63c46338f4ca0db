"""Special-relativistic acoustic wave (VALIDATION R4; SPEC §9 T11): a small-amplitude standing
sound wave whose sound speed is relativistic.

A periodic box of length 1 (one wavelength) in 1-D, ``n`` equal particles displaced by
``xi = -(A / k) sin(k x)`` from a uniform lattice, at rest. The Gamma-law gas (``base =
"baryon"``) has rest-frame density ``rho0`` and pressure ``P0``; the wave travels at
``c_s^2 = Gamma P0 / (rho0 w)`` with ``w = 1 + Gamma u`` (SPEC §6.1): 0.690066 for the defaults.
The conformal gas (``base = "entropy"``, temperature ``T0``) has ``c_s^2 = 1/3``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..physics.eos import ConformalGas
from ..simulation import Simulation
from ._base import Problem, check_common, dissipation_from
from .acoustic_wave import fit_wave_speed
from .sr_shock_tube import SR_COMMON, dual_energy_from

PARAMETERS: dict[str, tuple[Any, str]] = {
    "base": ("baryon", "base quantity: baryon (Gamma-law gas) or entropy (conformal gas, mu = 0)"),
    "n": (200, "particles per wavelength"),
    "amplitude": (1e-4, "relative density amplitude"),
    "rho0": (1.0, "background rest-frame density (baryon base)"),
    "P0": (1.0, "background pressure (baryon base)"),
    "T0": (1.0, "background temperature (entropy base)"),
    **SR_COMMON,
    "viscosity": (False, "SR artificial viscosity and conductivity (SPEC §7)"),
    "t_end": (1.5, "end time (about one period for the defaults)"),
}


def sound_speed(p: dict[str, Any]) -> float:
    """Exact relativistic sound speed of the background state (SPEC §6.1)."""
    if p["base"] == "entropy":
        return 1.0 / math.sqrt(3.0)
    g = p["gamma"]
    u = p["P0"] / ((g - 1.0) * p["rho0"])
    return math.sqrt(g * (g - 1.0) * u / (1.0 + g * u))


def build(p: dict[str, Any]):
    check_common(p, positive=("rho0", "P0", "T0", "amplitude"))
    if p["base"] not in ("baryon", "entropy"):
        raise ConfigError(f"base must be 'baryon' or 'entropy', got {p['base']!r}")
    if p["n"] < 16:
        raise ConfigError(f"n must be >= 16, got {p['n']}")
    if p["amplitude"] >= 0.1:
        raise ConfigError(f"amplitude must be small (< 0.1), got {p['amplitude']!r}")
    n = p["n"]
    dx = 1.0 / n
    x0 = ((np.arange(n) + 0.5) * dx)[:, None]
    k = 2.0 * np.pi
    pos = np.mod(x0 - p["amplitude"] / k * np.sin(k * x0), 1.0)
    if p["base"] == "baryon":
        nu, K = p["rho0"] * dx, np.full(n, p["P0"] / p["rho0"] ** p["gamma"])
    else:
        nu, K = ConformalGas().entropy_density(p["T0"]) * dx, None
    sim = Simulation.from_primitives(
        pos, np.zeros((n, 1)), np.full(n, nu), dimension=1, K=K, box=[1.0], periodic=True,
        kernel=p["kernel"], base=p["base"], reference=p["reference"], gamma=p["gamma"],
        eta=p["eta"], courant=p["courant"], dissipation=dissipation_from(p),
        dual_energy=dual_energy_from(p, p["base"]))
    sim.reference_positions = x0  # (by particle id)
    return sim


def measure_sound_speed(sim, t_end: float | None = None) -> tuple[float, float]:
    """Run ``sim`` and return ``(c_measured, c_s)`` (see :func:`acoustic_wave.fit_wave_speed`)."""
    p = sim.parameters
    c_s = sound_speed(p)
    return fit_wave_speed(sim, p["t_end"] if t_end is None else t_end, c_s), c_s


PROBLEM = Problem(
    name="sr_acoustic_wave",
    description="small-amplitude standing sound wave with a relativistic sound speed (1-D), T11",
    parameters=PARAMETERS,
    builder=build,
)
