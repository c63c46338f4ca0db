"""Shock tube (VALIDATION N1; SPEC §9 T13): any two ideal-gas states, default Sod.

Equal-mass particles on lattices whose spacing gives each side its density. The tube ``[0, 1]``
has open ends by default (``boundary = "open"``, :mod:`varsph.problems._tube`): a zone of held
particles (:mod:`varsph.boundaries`) on each side keeps its far-field state, so that any
velocities (Toro's 123 problem, a state in bulk motion) give the infinite-tube Riemann problem
until a wave reaches an end; the problem warns when ``t_end`` lets one, and ``final.png`` draws
the exact solution only where it holds. ``boundary = "mirrored"`` makes the tube periodic by
appending its mirror image on ``[1, 2]`` (``x -> 2 - x``, ``v -> -v``), which is equivalent to
reflecting walls at ``x = 0`` and ``x = 1`` and leaves no free boundaries (a state moving along
the tube then starts a wave at a wall at ``t = 0``). Sod at ``n_left = 400`` gives the same
``L1`` errors both ways (to 1e-7: its waves stay inside the tube until ``t = 0.285``), with half
the particles open.

In 2-D/3-D the tube is a slab, periodic across, with a lattice in the transverse directions,
or (``lattice = "glass"``) two glasses: each state fills its periodic stretch of the box (the left
one ``[2 - x0, 2) + [0, x0)``, the right one ``[x0, 2 - x0)``) with a periodic glass
(:mod:`varsph.ics.glass`) whose spacing gives its density, so that the spacings have the ratio
``(rho_left / rho_right)^(1/d)`` (the left one tiled from blocks about a slab width long; the
mass is the left state's over its count, the right one has as many particles as that mass and
its density ask for). The open tube continues each glass (periodic) through its held zone. The
mirrored glass set-up is periodic but not mirror-symmetric: the two Riemann
problems are alike, not mirror images (the waves reach ``x = 0`` and ``x = 1`` after ``t = 0.2``
for the default states). ``relax_contacts > 0`` relaxes the two glasses together at equal
pressure (:func:`varsph.ics.glass.relax`, an isothermal gas with ``P`` equal on both sides);
off by default, as the mass weight's equilibrium at a contact spreads it out and compresses
both states, by 0.9 % after 300 steps at ``n_left = 40`` (docs/initial_conditions.md).

3-D on M6 glasses (``n_left = 40``, ``layers = 8``, ``t = 0.2``): the post-shock plateau within
1.3 % of the exact value and ``L1(rho) = 1.1e-2``; on the cubic lattice -9.2 % and ``3.4e-2``
(M6), -6.9 % and ``2.9e-2`` (M4) (``benchmarks/glass_quality.py --sod``). M4 cannot be used on
a 3-D glass at the default ``eta``: it pairs the particles (:mod:`varsph.ics.glass`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..boundaries import OpenBoundary
from ..engine.geometry import Domain
from ..errors import ConfigError
from ..exact import riemann_solution, riemann_star
from ..ics.glass import glass, relax, tile
from ..simulation import Simulation
from ._base import Problem, check_common, dissipation_from
from ._tube import (
    BOUNDARY_PARAMETER,
    Validity,
    check_boundary,
    lattice,
    mask_outside,
    segments,
    support_radius,
    tube_box,
    valid_interval,
    warn_if_reached,
    zone_width,
)

PARAMETERS: dict[str, tuple[Any, str]] = {
    "rho_left": (1.0, "density left of the interface"),
    "v_left": (0.0, "velocity (x) left of the interface"),
    "P_left": (1.0, "pressure left of the interface"),
    "rho_right": (0.125, "density right of the interface"),
    "v_right": (0.0, "velocity (x) right of the interface"),
    "P_right": (0.1, "pressure right of the interface"),
    "gamma": (1.4, "adiabatic index"),
    "x0": (0.5, "interface position in the tube [0, 1]"),
    "t_end": (0.2, "end time"),
    "boundary": BOUNDARY_PARAMETER,
    "n_left": (400, "particles along x in the left state [0, x0)"),
    "dimension": (1, "1 (tube) or 2/3 (slab periodic across)"),
    "layers": (8, "2-D/3-D: lattice rows across the slab on the low-density side"),
    "lattice": ("cubic", "2-D/3-D: cubic, or glass (a periodic glass per state, spacing ratio "
                         "(rho_left/rho_right)^(1/d), varsph.ics.glass; use kernel M6 or a "
                         "Wendland kernel in 3-D)"),
    "relax_contacts": (0, "glass: steps at most of a relaxation of the two glasses together at "
                          "equal pressure (0: none; it compresses the states by ~1 %: see "
                          "docs/initial_conditions.md)"),
    "viscosity": (True, "artificial viscosity and conductivity (SPEC §7)"),
}


def check_states(p: dict[str, Any]) -> None:
    """Raise :class:`ConfigError` naming the first unphysical parameter."""
    check_common(p, positive=("rho_left", "rho_right", "P_left", "P_right"),
                 finite=("v_left", "v_right"))
    if not 0.05 <= p["x0"] <= 0.95:
        raise ConfigError(f"x0 must be in [0.05, 0.95], got {p['x0']!r}")


_MAX_POINTS = 10**7
"""The most lattice points along a segment of the tube, in a cross-section and in all (a
larger count, from an extreme density ratio, is refused before the particles are made)."""


def _points(count: float, where: str) -> int:
    """``count`` rounded (at least 1), or :class:`ConfigError` above :data:`_MAX_POINTS`."""
    if not count <= _MAX_POINTS:
        raise ConfigError(f"the densities ask for {count:.4g} particles {where}, more than "
                          f"{_MAX_POINTS:g}: use a smaller density ratio or n_left")
    return max(1, int(round(count)))


LATTICES = ("cubic", "glass")
"""The arrangements of the slab (``lattice``)."""


def build(p: dict[str, Any]) -> Simulation:
    check_states(p)
    d = p["dimension"]
    if d not in (1, 2, 3):
        raise ConfigError(f"dimension must be 1, 2 or 3, got {d}")
    if p["lattice"] not in LATTICES:
        raise ConfigError(f"lattice must be one of {', '.join(LATTICES)}, got {p['lattice']!r}")
    check_boundary(p)
    if p["lattice"] == "glass":
        return _build_glass(p)
    x0, nl = p["x0"], p["n_left"]
    rl, rr = p["rho_left"], p["rho_right"]
    min_n = 20 if d == 1 else 10
    dxl = x0 / nl if nl > 0 else np.inf
    if nl < min_n:
        raise ConfigError(f"n_left must be >= {min_n}, got {nl}")
    # equal masses: m = rho dx^d per side, transverse spacing shared by the lattice
    if d == 1:
        m = rl * dxl
        width = np.zeros(0)
        dxr = m / rr
        if (1.0 - x0) / dxr < min_n:
            raise ConfigError(f"n_left={nl} leaves fewer than {min_n} particles on the right side")
        left_x, right_x = dxl, dxr
        cross_l = cross_r = np.zeros((1, 0))
        area_l = area_r = 1.0
    else:
        if p["layers"] < 6:
            raise ConfigError(f"layers must be >= 6 so that H < half the slab, got {p['layers']}")
        dxr_nominal = dxl * (rl / rr) ** (1.0 / d)
        w = p["layers"] * max(dxr_nominal, dxl)
        width = np.full(d - 1, w)

        def cross_section(spacing: float) -> tuple[np.ndarray, float]:
            k = _points(w / spacing, "across the slab")
            _points(float(k) ** (d - 1), "in a cross-section of the slab")
            axes = [(np.arange(k) + 0.5) * w / k] * (d - 1)
            g = np.meshgrid(*axes, indexing="ij")
            return np.stack([a.ravel() for a in g], axis=1), (w / k) ** (d - 1)

        cross_l, area_l = cross_section(dxl)
        cross_r, area_r = cross_section(dxr_nominal)
        m = rl * dxl * area_l
        left_x, right_x = dxl, m / (rr * area_r)
    _points((1.0 - x0) / right_x, "along x in the right state")
    zones = (zone_width(support_radius(p, d, left_x * area_l), p["v_left"], p["t_end"]),
             zone_width(support_radius(p, d, right_x * area_r), -p["v_right"], p["t_end"]))
    segs = segments(x0, left_x, right_x, p["boundary"], zones)
    lattices = [lattice(seg) for seg in segs]
    cross = {"left": cross_l, "right": cross_r}
    _points(sum(xs.size * cross[seg.side].shape[0] for xs, seg in zip(lattices, segs, strict=True)),
            "in all")
    state = {"left": (p["v_left"], rl, p["P_left"]), "right": (p["v_right"], rr, p["P_right"])}
    pos, vel, u, held = [], [], [], []
    g = p["gamma"]
    for xs, seg in zip(lattices, segs, strict=True):
        cs = cross[seg.side]
        v, rho, P = state[seg.side]
        n = xs.size * cs.shape[0]
        block = np.empty((n, d))
        block[:, 0] = np.repeat(xs, cs.shape[0])
        if d > 1:
            block[:, 1:] = np.tile(cs, (xs.size, 1))
        pos.append(block)
        vb = np.zeros((n, d))
        vb[:, 0] = -v if seg.mirrored else v
        vel.append(vb)
        u.append(np.full(n, P / ((g - 1.0) * rho)))
        held.append(np.full(n, seg.held))
    return _simulation(p, np.concatenate(pos), np.concatenate(vel), m, np.concatenate(u),
                       np.concatenate(held), width)


def _simulation(p: dict[str, Any], pos: np.ndarray, vel: np.ndarray, m: float, u: np.ndarray,
                held: np.ndarray, width: np.ndarray) -> Simulation:
    """The tube's simulation: the mirrored tube in the periodic box ``[0, 2)`` (periodic
    across), or the open one with its x axis open and its zones held
    (:class:`~varsph.boundaries.OpenBoundary` of the tube ``[0, 1)``)."""
    d = pos.shape[1]
    # (the layout is valid: say now whether a wave reaches an end before t_end)
    warn_if_reached(tube_validity(p), p["t_end"], p["boundary"], "shock_tube", stacklevel=5)
    box, periodic = tube_box(p["boundary"], width)
    sim = Simulation.from_arrays(pos, vel, m, u, dimension=d, box=box, periodic=periodic,
                                 kernel=p["kernel"], reference=p["reference"], gamma=p["gamma"],
                                 eta=p["eta"], courant=p["courant"],
                                 dissipation=dissipation_from(p))
    if held.any():
        sim.hold(held, vel, OpenBoundary(0, 0.0, 1.0))
    return sim


def _build_glass(p: dict[str, Any]) -> Simulation:
    """The slab on two glasses (``lattice = "glass"``, module docstring): ``(N, d)`` equal-mass
    particles, each state in its periodic stretch of the box."""
    d, x0, nl = p["dimension"], p["x0"], p["n_left"]
    rl, rr, g = p["rho_left"], p["rho_right"], p["gamma"]
    if d == 1:
        raise ConfigError("lattice = 'glass' needs dimension 2 or 3 (a 1-D tube is a lattice)")
    if nl < 10:
        raise ConfigError(f"n_left must be >= 10, got {nl}")
    if p["layers"] < 6:
        raise ConfigError(f"layers must be >= 6 so that H < half the slab, got {p['layers']}")
    if p["relax_contacts"] < 0:
        raise ConfigError(f"relax_contacts must be >= 0, got {p['relax_contacts']}")
    dxl = x0 / nl
    dxr = dxl * (rl / rr) ** (1.0 / d)
    w = p["layers"] * max(dxl, dxr)
    _points((2.0 * x0 / dxl) * (w / dxl) ** (d - 1), "in the left state")
    _points((2.0 * (1.0 - x0) / dxr) * (w / dxr) ** (d - 1), "in the right state")
    k_l = max(1, int(round(w / dxl)))
    # the left state: copies along x of one glass block about w long (a
    # periodic glass tiles); the mass from its count, so that its density is exact
    reps_l = max(1, int(round(2.0 * x0 / w)))
    len_l = 2.0 * x0 / reps_l
    n_l = max(1, int(round(len_l / dxl)))
    block_l = _glass_block([n_l, *[k_l] * (d - 1)], [len_l, *[w] * (d - 1)], p)
    left = tile(block_l, [len_l, *[w] * (d - 1)], [reps_l, *[1] * (d - 1)])
    m = rl * 2.0 * x0 * w ** (d - 1) / len(left)
    # the other state: one glass of as many particles as the mass and its density ask for (a
    # glass takes any number: counts [N, 1, 1])
    n_r = max(1, int(round(rr * 2.0 * (1.0 - x0) * w ** (d - 1) / m)))
    right = _glass_block([n_r, *[1] * (d - 1)], [2.0 * (1.0 - x0), *[w] * (d - 1)], p)
    left[:, 0] -= x0
    right[:, 0] += x0
    box = np.array([2.0, *[w] * (d - 1)])
    mirrored = p["boundary"] == "mirrored"
    if mirrored or p["relax_contacts"] > 0:
        left[left[:, 0] < 0.0, 0] += 2.0  # ([-x0, x0) -> [2 - x0, 2) + [0, x0))
        left[left[:, 0] >= 2.0, 0] = np.nextafter(2.0, 0.0)
    if p["relax_contacts"] > 0:  # (isothermal, equal pressure: P = T rho, T = 1 on the left)
        T = np.concatenate([np.ones(len(left)), np.full(len(right), rl / rr)])
        both = _relax_contacts(np.concatenate([left, right]), box, m, T, p)
        left, right = both[:len(left)], both[len(left):]
        if not mirrored:
            left[left[:, 0] >= 1.0, 0] -= 2.0  # (back to [-x0, x0))
    if mirrored:
        held = np.zeros(len(left) + len(right), dtype=bool)
    else:  # the open tube: each glass continued past its end (periodic) and cut to its zone
        W_l = zone_width(support_radius(p, d, dxl**d), p["v_left"], p["t_end"])
        W_r = zone_width(support_radius(p, d, dxr**d), -p["v_right"], p["t_end"])
        left = _continue(left, 2.0 * x0, -W_l, x0)
        right = _continue(right, 2.0 * (1.0 - x0), x0, 1.0 + W_r)
        x = np.concatenate([left[:, 0], right[:, 0]])
        held = (x < 0.0) | (x >= 1.0)
    pos = np.concatenate([left, right])
    is_left = np.arange(len(pos)) < len(left)
    rho = np.where(is_left, rl, rr)
    # (the mirror image moves the other way)
    sign = np.where(pos[:, 0] < 1.0, 1.0, -1.0) if mirrored else 1.0
    vel = np.zeros_like(pos)
    vel[:, 0] = sign * np.where(is_left, p["v_left"], p["v_right"])
    P = np.where(is_left, p["P_left"], p["P_right"])
    u = P / ((g - 1.0) * rho)
    return _simulation(p, pos, vel, m, u, held, np.full(d - 1, w))


def _continue(block: np.ndarray, period: float, lo: float, hi: float) -> np.ndarray:
    """The periodic glass ``block`` (period ``period`` along x) repeated along x and cut to
    ``[lo, hi)``."""
    x = block[:, 0]
    k_lo = math.floor((lo - x.max()) / period)
    k_hi = math.ceil((hi - x.min()) / period)
    parts = []
    for k in range(k_lo, k_hi + 1):
        shifted = block.copy()
        shifted[:, 0] += k * period
        parts.append(shifted[(shifted[:, 0] >= lo) & (shifted[:, 0] < hi)])
    return np.concatenate(parts)


def _glass_block(counts: list[int], lengths: list[float], p: dict[str, Any]) -> np.ndarray:
    """A glass of ``prod(counts)`` particles in the box ``[0, lengths)`` for the problem's
    kernel and ``eta`` (cached)."""
    return glass(len(counts), counts, lengths, p["kernel"], p["eta"])


def _relax_contacts(pos: np.ndarray, box: np.ndarray, m: float, T: np.ndarray,
                    p: dict[str, Any]) -> np.ndarray:
    """The two glasses relaxed together (:func:`varsph.ics.glass.relax`, isothermal gas of
    ``T`` per particle, ``(N,)``) for at most ``relax_contacts`` steps, until the rms
    acceleration is below ``1e-5 c^2 / dx`` of the left state."""
    d = pos.shape[1]
    domain = Domain(d, box=box, periodic=True)
    limit = 1e-5 * p["n_left"] / p["x0"]  # (c^2 = T = 1 on the left)

    def done(it: int, positions: np.ndarray, r: Any) -> bool:
        a = r.acceleration
        return bool(np.sqrt(np.mean(np.einsum("ij,ij->i", a, a))) <= limit)

    return relax(domain, pos, np.full(len(pos), m), temperature=T, kernel=p["kernel"],
                 eta=p["eta"], max_iterations=p["relax_contacts"], done=done).positions


def exact_profiles(p: dict[str, Any], x: np.ndarray, t: float) -> tuple[np.ndarray, ...]:
    """Exact ``(rho, v, P)`` of the infinite tube at positions ``x`` and time ``t``."""
    return riemann_solution(x, t, p["rho_left"], p["v_left"], p["P_left"], p["rho_right"],
                            p["v_right"], p["P_right"], p["gamma"], x0=p["x0"])


def _sample(x: np.ndarray, t: float, left: tuple, right: tuple, x0: float, gamma: float
            ) -> dict[str, np.ndarray]:
    """The exact solution of states ``(rho, v, P)`` with ``speed = |v| + c``."""
    rho, v, P = riemann_solution(x, t, *left, *right, gamma, x0=x0)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(rho > 0.0, np.sqrt(gamma * P / np.where(rho > 0.0, rho, 1.0)), 0.0)
    return {"density": rho, "velocity": v, "pressure": P, "speed": np.abs(v) + c}


def tube_validity(p: dict[str, Any]) -> Validity:
    """Where the exact infinite-tube solution holds in this tube (:mod:`varsph.problems._tube`)."""
    g = p["gamma"]
    left = (p["rho_left"], p["v_left"], p["P_left"])
    right = (p["rho_right"], p["v_right"], p["P_right"])
    # the fastest wave: a shock into either state or a rarefaction into vacuum
    reach = 4.0 * max(abs(st[1]) + math.sqrt(g * st[2] / st[0]) * max(1.0, 2.0 / (g - 1.0))
                      for st in (left, right))
    return valid_interval(lambda x, t, a, b, x0: _sample(x, t, a, b, x0, g), left, right,
                          p["x0"], p["boundary"], reach, lambda st: (st[0], -st[1], st[2]))


def exact_tube(p: dict[str, Any], x: np.ndarray, t: float) -> dict[str, np.ndarray]:
    """The exact solution at the positions ``x`` of the tube's particles (the mirrored tube's
    image ``[1, 2)`` folded back, its velocities reversed), NaN where it does not hold at ``t``
    (:func:`tube_validity`): what ``final.png`` draws."""
    mirrored = p["boundary"] == "mirrored"
    xm = np.where(x < 1.0, x, 2.0 - x) if mirrored else np.asarray(x, dtype=np.float64)
    rho, v, P = exact_profiles(p, xm, t)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(rho > 0, P / ((p["gamma"] - 1.0) * rho), np.nan)
    out = {"density": rho, "velocity": np.where(x < 1.0, v, -v) if mirrored else v,
           "pressure": P, "internal_energy": u}
    return mask_outside(out, xm, tube_validity(p).interval(t))


def in_tube(sim: Simulation) -> np.ndarray:
    """``(N,)`` bool: the particles in the tube ``[0, 1)`` (not its mirror image, not past an
    open end)."""
    x = sim.state.positions[:, 0]
    return (x >= 0.0) & (x < 1.0)


def l1_errors(sim: Simulation) -> dict[str, float]:
    """L1 errors of density, velocity and pressure on the tube ``[0, 1]`` (VALIDATION.md).

    ``L1(q) = sum V_a |q_a - q_exact(x_a)| / sum V_a`` with ``V_a = m_a / rho_a``.
    """
    r = sim.rates()
    x = sim.state.positions[:, 0]
    sel = in_tube(sim)
    rho, v, P = exact_profiles(sim.parameters, x[sel], sim.state.time)
    V = sim.state.amounts[sel] / r.density[sel]
    out = {}
    for name, num, ex in (("rho", r.density[sel], rho), ("v", sim.state.momenta[sel, 0], v),
                          ("P", r.pressure[sel], P)):
        out[name] = float(np.sum(V * np.abs(num - ex)) / np.sum(V))
    return out


def observables(sim: Simulation) -> dict[str, float]:
    """The right star state's plateau: the mean density over the middle half of the region
    between the contact and the right wave (the Sod post-shock plateau, exact 0.26557 for the
    default states), its exact value, and the L1 errors of :func:`l1_errors`.

    The plateau density is ``sum V_a rho_a / sum V_a`` over the particles in that interval
    (``nan`` when it holds none, e.g. at very early times)."""
    p, t = sim.parameters, sim.state.time
    star = riemann_star(p["rho_left"], p["v_left"], p["P_left"], p["rho_right"], p["v_right"],
                        p["P_right"], p["gamma"])
    right = star["shock_speed_right"] if star["right_wave"] == "shock" else star["tail_speed_right"]
    a, b = p["x0"] + star["v_star"] * t, p["x0"] + right * t
    lo, hi = a + 0.25 * (b - a), b - 0.25 * (b - a)
    r = sim.rates()
    x = sim.state.positions[:, 0]
    sel = (x > lo) & (x < hi)
    V = sim.state.amounts[sel] / r.density[sel]
    plateau = float(np.sum(V * r.density[sel]) / np.sum(V)) if sel.any() else math.nan
    l1 = l1_errors(sim)
    return {"plateau_density": plateau, "plateau_density_exact": float(star["rho_star_right"]),
            "L1_rho": l1["rho"], "L1_v": l1["v"], "L1_P": l1["P"]}


PROBLEM = Problem(
    name="shock_tube",
    description="Riemann problem for any two ideal-gas states (default Sod), 1-D tube or 3-D slab",
    parameters=PARAMETERS,
    builder=build,
    exact_1d=exact_tube,
    observables=observables,
)
