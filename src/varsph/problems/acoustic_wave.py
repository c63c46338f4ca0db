"""Acoustic wave (VALIDATION N0, SPEC §9 T10): a small-amplitude standing sound wave.

A periodic box of length 1 (one wavelength) along x, on a lattice of ``n`` particles per
wavelength; in 2-D/3-D the box has ``layers`` lattice rows across. The density perturbation is
``delta rho / rho0 = amplitude * cos(2 pi x)`` with zero velocity, imposed by displacing the
particles; the gas is isentropic. The wave oscillates with period ``1 / c_s``,
``c_s = sqrt(gamma P0 / rho0)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ConfigError
from ..simulation import Simulation
from . import lattice
from ._base import Problem, dissipation_from

PARAMETERS: dict[str, tuple[Any, str]] = {
    "dimension": (1, "1, 2 or 3"),
    "n": (200, "particles per wavelength along x"),
    "layers": (8, "lattice rows across the box (2-D and 3-D); even for the hexagonal lattice"),
    "lattice": ("hexagonal",
                "2-D/3-D lattice: cubic, or hexagonal (2-D triangular, 3-D hexagonal close-packed)"),
    "amplitude": (1e-4, "relative density amplitude"),
    "rho0": (1.0, "background density"),
    "P0": (0.6, "background pressure"),
    "gamma": (5.0 / 3.0, "adiabatic index"),
    "viscosity": (False, "artificial viscosity and conductivity (SPEC §7)"),
    "t_end": (1.0, "end time"),
}


def _lattice(p: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Unperturbed particle positions and box lengths."""
    d, n, layers, kind = p["dimension"], p["n"], p["layers"], p["lattice"]
    dx = 1.0 / n
    if kind not in ("cubic", "hexagonal"):
        raise ConfigError(f"lattice must be 'cubic' or 'hexagonal', got {kind!r}")
    if d == 1 or kind == "cubic":
        box = np.array([1.0] + [layers * dx] * (d - 1))
        return lattice.cubic([n] + [layers] * (d - 1), np.zeros(d), box), box
    if layers % 2:
        raise ConfigError(f"layers must be even for the hexagonal lattice, got {layers}")
    dy = lattice.hexagonal_rows(dx)
    plane = lattice.hexagonal(n, layers, [0.0, 0.0], [1.0, layers * dy])
    if d == 2:
        return plane, np.array([1.0, layers * dy])
    # 3-D hexagonal close packing: triangular planes stacked ABAB with spacing sqrt(2/3) dx.
    dz = dx * np.sqrt(2.0 / 3.0)
    planes = []
    for kz in range(layers):
        shift_x, shift_y = (0.5 * dx, dy / 3.0) if kz % 2 else (0.0, 0.0)
        planes.append(np.column_stack([np.mod(plane[:, 0] + shift_x, 1.0), plane[:, 1] + shift_y,
                                       np.full(len(plane), (kz + 0.5) * dz)]))
    return np.concatenate(planes), np.array([1.0, layers * dy, layers * dz])


def build(p: dict[str, Any]) -> Simulation:
    d = p["dimension"]
    if d not in (1, 2, 3):
        raise ConfigError(f"dimension must be 1, 2 or 3, got {d}")
    if p["n"] < 16:
        raise ConfigError(f"n must be >= 16 particles per wavelength, got {p['n']}")
    if d > 1 and p["layers"] < 6:
        raise ConfigError(f"layers must be >= 6 so that H < half the box, got {p['layers']}")
    for k in ("rho0", "P0"):
        if not p[k] > 0:
            raise ConfigError(f"{k} must be positive, got {p[k]}")
    if not 0 <= p["amplitude"] < 0.1:
        raise ConfigError(f"amplitude must be in [0, 0.1), got {p['amplitude']}")
    x0, box = _lattice(p)
    k = 2.0 * np.pi
    A, rho0, P0, g = p["amplitude"], p["rho0"], p["P0"], p["gamma"]
    pos = x0.copy()
    pos[:, 0] = np.mod(x0[:, 0] - A / k * np.sin(k * x0[:, 0]), 1.0)
    rho = rho0 * (1.0 + A * np.cos(k * x0[:, 0]))
    u = P0 * (rho / rho0) ** g / ((g - 1.0) * rho)
    m = np.full(len(pos), rho0 * np.prod(box) / len(pos))
    sim = Simulation.from_arrays(pos, np.zeros_like(pos), m, u, dimension=d, box=box, periodic=True,
                                 kernel=p["kernel"], reference=p["reference"], gamma=g,
                                 eta=p["eta"], courant=p["courant"],
                                 dissipation=dissipation_from(p))
    sim.reference_positions = x0  # unperturbed lattice by particle id, for mode projections
    return sim


def mode_amplitude(sim: Simulation) -> float:
    """Projection ``(2/N) sum_a xi_a sin(k x0_a)`` of the x displacement onto the wave mode."""
    x0 = sim.reference_positions[sim.ids]  # (by id: the particles' order may have changed)
    xi = sim.domain.displacement(sim.state.positions, x0)[:, 0]
    return float(2.0 * np.mean(xi * np.sin(2.0 * np.pi * x0[:, 0])))


def measure_sound_speed(sim: Simulation, t_end: float | None = None) -> tuple[float, float]:
    """Run ``sim`` to ``t_end`` (default: its ``t_end`` parameter) and fit the wave's frequency.

    Returns ``(c_measured, c_s)`` where ``c_measured = omega / k`` from a least-squares fit of
    ``a cos(omega t + phi)`` to the mode amplitude, and ``c_s = sqrt(gamma P0 / rho0)``.
    """
    p = sim.parameters
    c_s = float(np.sqrt(sim.formulation.gamma * p.get("P0", 0.6) / p.get("rho0", 1.0)))
    return fit_wave_speed(sim, p.get("t_end", 1.0) if t_end is None else t_end, c_s), c_s


def fit_wave_speed(sim: Simulation, t_end: float, c_guess: float) -> float:
    """Run ``sim`` (any regime; it needs ``sim.reference_positions``) to ``t_end``, recording the
    mode amplitude every step, and return ``omega / k`` of a least-squares fit of
    ``a cos(omega t + phi)`` started from the frequency of ``c_guess``."""
    from scipy.optimize import curve_fit  # (imported when used: scipy is heavy)
    times = [sim.state.time]
    amps = [mode_amplitude(sim)]

    def record(s: Simulation) -> None:
        times.append(s.state.time)
        amps.append(mode_amplitude(s))

    sim.run(t_end, snapshots=0, diagnostics_every=10**9, callback=record)
    k = 2.0 * np.pi
    t = np.asarray(times)
    a = np.asarray(amps)

    def model(t, amp, omega, phi):
        return amp * np.cos(omega * t + phi)

    popt, _ = curve_fit(model, t, a, p0=[a[0], k * c_guess, 0.0])
    return float(abs(popt[1]) / k)


PROBLEM = Problem(
    name="acoustic_wave",
    description="small-amplitude standing sound wave in a periodic box (1/2/3-D), period 1/c_s",
    parameters=PARAMETERS,
    builder=build,
)
