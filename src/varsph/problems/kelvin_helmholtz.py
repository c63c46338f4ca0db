"""Kelvin-Helmholtz instability (VALIDATION N4): the McNally, Lyra & Passy (2012) set-up.

The periodic box ``[0, 1]^2`` holds a band ``0.25 < y < 0.75`` of density ``rho2`` (default 2)
moving at ``U2`` (default -0.5) in gas of density ``rho1`` (1) moving at ``U1`` (+0.5), at uniform
pressure ``P0`` (2.5), ``gamma = 5/3``. Both interfaces are smoothed over ``L = 0.025`` with the
four exponential pieces of McNally et al. (their eqs. 1-2), e.g. for ``0 <= y < 1/4``
``rho = rho1 - rho_m exp((y - 1/4) / L)``, ``v_x = U1 - U_m exp((y - 1/4) / L)`` with
``rho_m = (rho1 - rho2) / 2`` and ``U_m = (U1 - U2) / 2``. The seed mode is
``v_y = amplitude sin(4 pi x)`` (``amplitude = 0.01``). The mode amplitude (McNally et al.
eqs. 6-9, :func:`mode_amplitude`) grows on the time scale
``tau_KH = (rho1 + rho2) lambda / (sqrt(rho1 rho2) |U1 - U2|) = 1.06`` with ``lambda = 1/2``.

Particles (equal masses). Two lattices from :mod:`.lattice` (``lattice``: cubic, or hexagonal
i.e. triangular; or two glasses, :mod:`varsph.ics.glass`, moved the same way particle by
particle): ``n`` points per unit length
in the light gas (rows filling ``[0, 0.25)`` and ``[0.75, 1)``) and ``n sqrt(rho2 / rho1)`` in
the band, so that the stepped density is ``rho1`` / ``rho2``. The rows are then moved in ``y``
by the inverse cumulative mass of the smoothed profile: a row holding ``c_j`` particles after
``C_j`` particles in the rows below it is put where the smoothed profile has enclosed the mass
``m (C_j + c_j / 2)``. The number density then follows the smoothed density (rather than a step
with only the velocity smoothed), which keeps the initial pressure smooth for every reference
weight; the price is a lattice stretched in ``y`` by up to a factor 1.5 within ``~2 L`` of the
interfaces. The mass ``m = M / N`` with ``M = (rho1 + rho2) / 2`` the exact integral of the
smoothed density, so the total mass is exact. Each particle has ``v_x`` and
``u = P0 / ((gamma - 1) rho)`` of the smoothed profiles at its position.

What to expect. The seed is not the eigenmode: for ``t < 0.5`` the shear dephases it on the two
sides of each interface and ``M`` falls (to ~0.005) before the growing mode takes over. Measured
with the M4 kernel and default viscosity: at ``n = 64`` the growing mode is soon lost in particle
noise (``M(2)`` = 0.020 mass, 0.0097 energy; McNally et al. also find poor SPH growth); at
``n = 128`` it grows steadily from ``M`` = 0.006 at ``t = 0.45`` to ``M(2)`` = 0.028 (mass) and
0.030 (energy), an e-folding time of 1.3-1.4 (mass) and 1.0-1.1 (energy) over ``1 < t < 2``.
A seed of 0.1 rolls up into billows by ``t = 1`` at ``n = 64``.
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
    "n": (64, "particles per unit length in the light gas (>= 16)"),
    "rho1": (1.0, "density outside the band (y < 0.25 or y > 0.75)"),
    "rho2": (2.0, "density of the band 0.25 < y < 0.75"),
    "U1": (0.5, "x velocity outside the band"),
    "U2": (-0.5, "x velocity of the band"),
    "lattice": ("cubic", "particle lattice: cubic, hexagonal (triangular), or glass (one per "
                         "density, varsph.ics.glass)"),
    "L": (0.025, "smoothing length of the interface profiles"),
    "amplitude": (0.01, "amplitude of the seed v_y = amplitude sin(4 pi x)"),
    "P0": (2.5, "uniform pressure"),
    "gamma": (5.0 / 3.0, "adiabatic index"),
    "viscosity": (True, "artificial viscosity and conductivity (SPEC §7)"),
    "t_end": (2.0, "end time"),
}

WAVENUMBER = 4.0 * np.pi
"""``k = 2 pi / lambda`` of the seed mode (``lambda = 1/2``)."""


def check_parameters(p: dict[str, Any]) -> None:
    """Raise :class:`ConfigError` naming the first invalid parameter."""
    check_common(p, positive=("rho1", "rho2", "P0"), finite=("U1", "U2", "amplitude"))
    if not (np.isfinite(p["L"]) and 0 < p["L"] <= 0.1):
        raise ConfigError(f"L must be in (0, 0.1] (the interfaces are 0.5 apart), got {p['L']!r}")
    if p["n"] < 16:
        raise ConfigError(f"n must be >= 16 particles per unit length for the kernel, got {p['n']}")


def _pieces(y: np.ndarray, outer: float, inner: float, L: float) -> np.ndarray:
    """McNally et al. eq. 1-2 profile with values ``outer`` (y < 1/4, y > 3/4) and ``inner``."""
    y = np.asarray(y, dtype=np.float64)
    mid = 0.5 * (outer - inner)
    return np.select(
        [y < 0.25, y < 0.5, y < 0.75],
        [outer - mid * np.exp((y - 0.25) / L), inner + mid * np.exp((0.25 - y) / L),
         inner + mid * np.exp((y - 0.75) / L)],
        outer - mid * np.exp((0.75 - y) / L),
    )


def density_profile(y: np.ndarray, rho1: float = 1.0, rho2: float = 2.0, L: float = 0.025) -> np.ndarray:
    """Smoothed density ``rho(y)`` for ``0 <= y < 1``."""
    return _pieces(y, rho1, rho2, L)


def velocity_profile(y: np.ndarray, U1: float = 0.5, U2: float = -0.5, L: float = 0.025) -> np.ndarray:
    """Smoothed shear velocity ``v_x(y)`` for ``0 <= y < 1``."""
    return _pieces(y, U1, U2, L)


def enclosed_mass(y: np.ndarray, rho1: float = 1.0, rho2: float = 2.0, L: float = 0.025) -> np.ndarray:
    """``M(y) = int_0^y rho dy'`` of :func:`density_profile` (exact); ``M(1) = (rho1 + rho2) / 2``."""
    y = np.asarray(y, dtype=np.float64)
    rm = 0.5 * (rho1 - rho2)
    E = np.exp(-0.25 / L)
    m1 = 0.25 * rho1 - rm * L * (1.0 - E)
    m2 = m1 + 0.25 * rho2 + rm * L * (1.0 - E)
    m3 = m2 + 0.25 * rho2 + rm * L * (1.0 - E)
    return np.select(
        [y < 0.25, y < 0.5, y < 0.75],
        [rho1 * y - rm * L * (np.exp((y - 0.25) / L) - E),
         m1 + rho2 * (y - 0.25) - rm * L * (np.exp((0.25 - y) / L) - 1.0),
         m2 + rho2 * (y - 0.5) + rm * L * (np.exp((y - 0.75) / L) - E)],
        m3 + rho1 * (y - 0.75) + rm * L * (np.exp((0.75 - y) / L) - 1.0),
    )


def _invert_mass(mu: np.ndarray, rho1: float, rho2: float, L: float) -> np.ndarray:
    """``y`` with ``enclosed_mass(y) = mu`` (bisection to round-off; ``M`` is increasing)."""
    lo = np.zeros_like(mu)
    hi = np.ones_like(mu)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        below = enclosed_mass(mid, rho1, rho2, L) < mu
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return 0.5 * (lo + hi)


def initial_positions(p: dict[str, Any]) -> np.ndarray:
    """Particle positions: the two lattices, rows moved to follow the smoothed density."""
    n, rho1, rho2, L = p["n"], p["rho1"], p["rho2"], p["L"]
    n_band = max(1, int(round(n * np.sqrt(rho2 / rho1))))
    if p["lattice"] == "cubic":
        k_light = max(1, int(round(n / 4)))
        k_band = max(1, int(round(0.5 * n * n * rho2 / rho1 / n_band)))  # ~ square cells
        make = lattice.cubic
    elif p["lattice"] == "hexagonal":
        rows = lattice.hexagonal_rows(1.0)  # row spacing / point spacing
        k_light = max(2, 2 * int(round(0.25 * n / rows / 2)))
        k_band = max(2, 2 * int(round(0.5 * n * n * rho2 / rho1 / rows / n_band / 2)))

        def make(counts, lower, upper):
            return lattice.hexagonal(counts[0], counts[1], lower, upper)
    elif p["lattice"] == "glass":
        return _glass_positions(p, n_band)
    else:
        raise ConfigError(f"lattice must be 'cubic', 'hexagonal' or 'glass', got {p['lattice']!r}")
    pos = np.concatenate([
        make([n, k_light], [0.0, 0.0], [1.0, 0.25]),
        make([n_band, k_band], [0.0, 0.25], [1.0, 0.75]),
        make([n, k_light], [0.0, 0.75], [1.0, 1.0]),
    ])
    rows, row_of, counts = np.unique(pos[:, 1], return_inverse=True, return_counts=True)
    before = np.concatenate([[0], np.cumsum(counts)[:-1]])
    m = 0.5 * (rho1 + rho2) / len(pos)
    y_rows = _invert_mass(m * (before + 0.5 * counts), rho1, rho2, L)
    pos[:, 1] = y_rows[row_of]
    return pos


def _glass_positions(p: dict[str, Any], n_band: int) -> np.ndarray:
    """Particle positions on two glasses (:mod:`varsph.ics.glass`): ``n x n/2`` particles in the
    light gas (a periodic glass of ``[0, 1) x [0.5)`` put on ``[0.75, 1.25)`` mod 1) and
    ``n_band x n_band/2`` in the band, each moved in ``y`` by the inverse cumulative mass of the
    smoothed profile (its stepped mass coordinate ``mu(y)`` mapped onto
    :func:`enclosed_mass`), as the lattices' rows are."""
    n, rho1, rho2, L = p["n"], p["rho1"], p["rho2"], p["L"]
    light = glass(2, [n, max(1, int(round(n / 2)))], [1.0, 0.5], p["kernel"], p["eta"])
    band = glass(2, [n_band, max(1, int(round(n_band / 2)))], [1.0, 0.5], p["kernel"], p["eta"])
    light[:, 1] = np.mod(light[:, 1] + 0.75, 1.0)
    band[:, 1] += 0.25
    pos = np.concatenate([light, band])
    m = 0.5 * (rho1 + rho2) / len(pos)
    r1, r2 = m * len(light) / 0.5, m * len(band) / 0.5  # (the stepped densities of the glasses)
    y = pos[:, 1]
    mu = np.select([y < 0.25, y < 0.75], [r1 * y, r1 * 0.25 + r2 * (y - 0.25)],
                   r1 * 0.25 + r2 * 0.5 + r1 * (y - 0.75))
    pos[:, 1] = np.minimum(_invert_mass(mu, rho1, rho2, L), np.nextafter(1.0, 0.0))
    return pos


def build(p: dict[str, Any]) -> Simulation:
    check_parameters(p)
    rho1, rho2, L = p["rho1"], p["rho2"], p["L"]
    pos = initial_positions(p)
    y = pos[:, 1]
    rho = density_profile(y, rho1, rho2, L)
    vel = np.column_stack([velocity_profile(y, p["U1"], p["U2"], L),
                           p["amplitude"] * np.sin(WAVENUMBER * pos[:, 0])])
    g = p["gamma"]
    u = p["P0"] / ((g - 1.0) * rho)
    m = np.full(len(pos), 0.5 * (rho1 + rho2) / len(pos))
    return Simulation.from_arrays(pos, vel, m, u, dimension=2, box=[1.0, 1.0], periodic=True,
                                  kernel=p["kernel"], reference=p["reference"], gamma=g,
                                  eta=p["eta"], courant=p["courant"], dissipation=dissipation_from(p))


def mode_amplitude(sim: Simulation) -> float:
    """McNally et al. (2012) eqs. 6-9: amplitude of the ``sin/cos(4 pi x)`` mode of ``v_y``.

    With ``w_a = exp(-4 pi |y_a - 1/4|)`` for ``y_a < 1/2`` and ``exp(-4 pi |(1 - y_a) - 1/4|)``
    otherwise and the particle volume ``V_a = m_a / rho_a``: ``s = sum v_y V w sin(4 pi x)``,
    ``c = sum v_y V w cos(4 pi x)``, ``d = sum V w`` and ``M = 2 sqrt((s/d)^2 + (c/d)^2)``.
    """
    r = sim.rates()
    pos = sim.state.positions
    x, y = pos[:, 0], pos[:, 1]
    vy = sim.state.momenta[:, 1]
    V = sim.state.amounts / r.density
    w = V * np.where(y < 0.5, np.exp(-WAVENUMBER * np.abs(y - 0.25)),
                     np.exp(-WAVENUMBER * np.abs((1.0 - y) - 0.25)))
    d = np.sum(w)
    s = np.sum(vy * w * np.sin(WAVENUMBER * x))
    c = np.sum(vy * w * np.cos(WAVENUMBER * x))
    return float(2.0 * np.hypot(s / d, c / d))


def growth_curve(sim: Simulation, t_end: float | None = None,
                 samples: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Run ``sim`` to ``t_end`` (default: its ``t_end`` parameter) recording the mode amplitude.

    The amplitude is recorded at the start and after the first step past each of ``samples``
    evenly spaced times (each record costs an evaluation, so not after every step).
    Returns ``(times, amplitudes)``.
    """
    t_end = sim.parameters.get("t_end", 2.0) if t_end is None else float(t_end)
    if int(samples) < 1:
        raise ConfigError(f"samples must be >= 1, got {samples!r}")
    t0 = sim.state.time
    due = list(np.linspace(t0, t_end, int(samples) + 1)[1:])
    times = [t0]
    amps = [mode_amplitude(sim)]

    def record(s: Simulation) -> None:
        if due and s.state.time >= due[0] - 1e-12 * max(1.0, abs(t_end)):
            while due and s.state.time >= due[0] - 1e-12 * max(1.0, abs(t_end)):
                due.pop(0)
            times.append(s.state.time)
            amps.append(mode_amplitude(s))

    sim.run(t_end, snapshots=0, diagnostics_every=10**9, callback=record)
    if times[-1] < sim.state.time:
        times.append(sim.state.time)
        amps.append(mode_amplitude(sim))
    return np.asarray(times), np.asarray(amps)


def growth_time(times: np.ndarray, amplitudes: np.ndarray, t_min: float = 0.0,
                t_max: float | None = None) -> float:
    """e-folding time ``1 / (d ln M / dt)`` of a least-squares line through ``ln M`` on ``[t_min, t_max]``."""
    t = np.asarray(times)
    a = np.asarray(amplitudes)
    sel = (t >= t_min) & (t <= (t[-1] if t_max is None else t_max)) & (a > 0)
    if sel.sum() < 2:
        raise ConfigError(f"growth_time needs at least two samples in [{t_min}, {t_max}]")
    slope = np.polyfit(t[sel], np.log(a[sel]), 1)[0]
    return float(1.0 / slope) if slope != 0 else float("inf")


def timescale(p: dict[str, Any]) -> float:
    """``tau_KH = (rho1 + rho2) lambda / (sqrt(rho1 rho2) |U1 - U2|)`` with ``lambda = 1/2``."""
    return float((p["rho1"] + p["rho2"]) * 0.5 / (np.sqrt(p["rho1"] * p["rho2"]) * abs(p["U1"] - p["U2"])))


PROBLEM = Problem(
    name="kelvin_helmholtz",
    description="2-D Kelvin-Helmholtz instability, McNally et al. (2012) smoothed set-up",
    parameters=PARAMETERS,
    builder=build,
)
