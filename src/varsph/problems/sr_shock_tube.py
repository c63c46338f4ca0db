"""Special-relativistic shock tube (VALIDATION R1, R2; SPEC §6): any two Gamma-law states, default
Marti & Mueller (1994) problem 1, and the wall shock (R3) as the collision of two cold streams.

Units ``c = 1``. Particles carry equal amounts ``nu`` of baryons (rest mass) and sit on lattices
whose spacing gives each side its lab-frame density ``N = W rho`` (``W`` the Lorentz factor). The
tube ``[0, 1]`` has open ends by default: zones of held particles in the far-field states
(:mod:`varsph.problems._tube`, :mod:`varsph.boundaries`), so a tube with bulk motion is the
infinite-tube Riemann problem (Rezzolla, Zanotti & Pons 2003); ``boundary = "mirrored"`` makes
it periodic by appending its mirror image on ``[1, 2]`` (``x -> 2 - x``, ``v_x -> -v_x``),
which is equivalent to reflecting walls at ``x = 0`` and ``x = 1`` (the wall shock's set-up). A
transverse velocity ``v_t`` (along y) needs ``dimension = 2``: the tube is then a slab,
periodic across.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..boundaries import OpenBoundary
from ..errors import ConfigError
from ..exact import sr_riemann_solution, sr_riemann_star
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

SR_COMMON: dict[str, tuple[Any, str]] = {
    "reference": ("base", "volume weight: base (x = nu), entropy_weighted (x = nu K^(1/Gamma)), "
                          "energy (x = nu e, experimental)"),
    "gamma": (5.0 / 3.0, "adiabatic index Gamma, in (1, 2]"),
    "viscosity": (True, "SR artificial viscosity and conductivity (SPEC §7; energy form, Heun)"),
    "dual_energy": (1e-3, "dual-energy threshold eta (with viscosity, Gamma-law): energy-form "
                          "recovery where e - sqrt(1 + S^2) >= eta (e - 1), entropy form (K "
                          "carried) elsewhere; 0 = energy form everywhere"),
}
"""Parameters shared by the SR problems (they replace the Newtonian meanings of the same names)."""

PARAMETERS: dict[str, tuple[Any, str]] = {
    "rho_left": (10.0, "rest-frame density left of the interface"),
    "vx_left": (0.0, "normal velocity left [c]"),
    "vt_left": (0.0, "transverse velocity left [c] (needs dimension = 2)"),
    "P_left": (13.33, "pressure left"),
    "rho_right": (1.0, "rest-frame density right"),
    "vx_right": (0.0, "normal velocity right [c]"),
    "vt_right": (0.0, "transverse velocity right [c] (needs dimension = 2)"),
    "P_right": (1e-6, "pressure right"),
    **SR_COMMON,
    "x0": (0.5, "interface position in the tube [0, 1]"),
    "t_end": (0.4, "end time"),
    "boundary": BOUNDARY_PARAMETER,
    "n_left": (1000, "particles along x in the left state [0, x0)"),
    "dimension": (1, "1 (tube) or 2 (slab periodic across; carries the transverse velocity)"),
    "layers": (8, "2-D: lattice rows across the slab on the low-density side"),
}


def dual_energy_from(p: dict[str, Any], base: str = "baryon") -> float | None:
    """The ``dual_energy`` threshold for ``from_primitives``: ``p["dual_energy"]`` where the run has
    an energy form of the Gamma-law gas (viscosity on, baryon base), else ``None`` (not used)."""
    if not p.get("viscosity", False) or base != "baryon":
        return None
    eta = p["dual_energy"]
    if not (math.isfinite(eta) and 0.0 <= eta < 1.0):
        raise ConfigError(f"dual_energy must be in [0, 1), got {eta!r}")
    return eta


def _check_speeds(p: dict[str, Any], sides: tuple[str, ...] = ("left", "right")) -> None:
    for side in sides:
        vx, vt = p.get(f"vx_{side}", 0.0), p.get(f"vt_{side}", 0.0)
        if not (math.isfinite(vx) and math.isfinite(vt) and vx * vx + vt * vt < 1.0):
            raise ConfigError(f"vx_{side}, vt_{side} = {vx!r}, {vt!r}: the speed must be < 1 (c = 1)")
    g = p["gamma"]
    if not (1.0 < g <= 2.0):
        raise ConfigError(f"gamma must be in (1, 2] for the SR Gamma-law gas, got {g!r}")


def tube(p: dict[str, Any], left: tuple[float, float, float, float],
         right: tuple[float, float, float, float], n_left: int, x0: float,
         boundary: str = "mirrored"):
    """Build the SR tube for states ``(rho, vx, vt, P)`` with ``boundary`` ends (``open``:
    zones of held particles ``t_end`` deep for inflow, ``mirrored``: the periodic box
    ``[0, 2)``).

    Returns the :class:`~varsph.simulation.Simulation`.
    """
    d = p["dimension"]
    if d not in (1, 2):
        raise ConfigError(f"dimension must be 1 or 2 for an SR tube, got {d}")
    if d == 1 and (left[2] != 0.0 or right[2] != 0.0):
        raise ConfigError("a transverse velocity (vt_left, vt_right) needs dimension = 2")
    min_n = 20 if d == 1 else 10
    if n_left < min_n:
        raise ConfigError(f"n_left must be >= {min_n}, got {n_left}")

    def lab_density(state):
        rho, vx, vt, _ = state
        return rho / math.sqrt(1.0 - vx * vx - vt * vt)

    NL, NR = lab_density(left), lab_density(right)
    dxl = x0 / n_left
    if d == 1:
        nu = NL * dxl
        dxr = nu / NR
        if (1.0 - x0) / dxr < min_n:
            raise ConfigError(f"n_left={n_left} leaves fewer than {min_n} particles on the right side")
        spacing = {"left": (dxl, np.zeros((1, 0))), "right": (dxr, np.zeros((1, 0)))}
        width = np.zeros(0)
        vol = {"left": dxl, "right": dxr}
    else:
        if p["layers"] < 6:
            raise ConfigError(f"layers must be >= 6 so that H < half the slab, got {p['layers']}")
        dxr_nominal = dxl * math.sqrt(NL / NR)
        w = p["layers"] * max(dxr_nominal, dxl)
        width = np.array([w])

        def rows(step: float) -> tuple[np.ndarray, float]:
            k = max(1, int(round(w / step)))
            return ((np.arange(k) + 0.5) * w / k)[:, None], w / k

        cl, dyl = rows(dxl)
        cr, dyr = rows(dxr_nominal)
        nu = NL * dxl * dyl
        spacing = {"left": (dxl, cl), "right": (nu / (NR * dyr), cr)}
        vol = {"left": dxl * dyl, "right": nu / NR}
    H = {side: support_radius(p, d, v) for side, v in vol.items()}
    zones = (zone_width(H["left"], left[1], p["t_end"]),
             zone_width(H["right"], -right[1], p["t_end"]))
    segs = segments(x0, spacing["left"][0], spacing["right"][0], boundary, zones)
    g = p["gamma"]
    states = {"left": left, "right": right}
    pos, vel, K, held = [], [], [], []
    for seg in segs:
        rho, vx, vt, P = states[seg.side]
        mirrored = seg.mirrored
        cs = spacing[seg.side][1]
        xs = lattice(seg)
        n = xs.size * cs.shape[0]
        block = np.empty((n, d))
        block[:, 0] = np.repeat(xs, cs.shape[0])
        if d > 1:
            block[:, 1:] = np.tile(cs, (xs.size, 1))
        pos.append(block)
        vb = np.zeros((n, d))
        vb[:, 0] = -vx if mirrored else vx
        if d > 1:
            vb[:, 1] = vt
        vel.append(vb)
        K.append(np.full(n, P / rho**g))  # P = K n^Gamma (SPEC §6.1)
        held.append(np.full(n, seg.held))
    box, periodic = tube_box(boundary, width)
    vel = np.concatenate(vel)
    sim = Simulation.from_primitives(
        np.concatenate(pos), vel, nu, dimension=d, K=np.concatenate(K), box=box,
        periodic=periodic, kernel=p["kernel"], base="baryon", reference=p["reference"], gamma=g,
        eta=p["eta"], courant=p["courant"], dissipation=dissipation_from(p),
        dual_energy=dual_energy_from(p))
    held = np.concatenate(held)
    if held.any():
        sim.hold(held, vel, OpenBoundary(0, 0.0, 1.0))
    return sim


def states(p: dict[str, Any]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    return ((p["rho_left"], p["vx_left"], p["vt_left"], p["P_left"]),
            (p["rho_right"], p["vx_right"], p["vt_right"], p["P_right"]))


def build(p: dict[str, Any]):
    check_common(p, positive=("rho_left", "rho_right"), finite=("vx_left", "vx_right", "vt_left",
                                                                  "vt_right"))
    for k in ("P_left", "P_right"):
        if not (math.isfinite(p[k]) and p[k] >= 0.0):
            raise ConfigError(f"{k} must be finite and >= 0, got {p[k]!r}")
    _check_speeds(p)
    if not 0.05 <= p["x0"] <= 0.95:
        raise ConfigError(f"x0 must be in [0.05, 0.95], got {p['x0']!r}")
    boundary = check_boundary(p)
    left, right = states(p)
    sim = tube(p, left, right, p["n_left"], p["x0"], boundary)
    warn_if_reached(tube_validity(p), p["t_end"], boundary, "sr_shock_tube")
    return sim


def _sample(x: np.ndarray, t: float, left: tuple, right: tuple, x0: float, gamma: float
            ) -> dict[str, np.ndarray]:
    """The exact SR solution of states ``(rho, vx, vt, P)`` with ``speed`` the largest
    ``|lambda_+-|`` along x: ``lambda = (v_x (1 - c^2) +- c sqrt((1 - v^2)(1 - v_x^2 - v_t^2
    c^2))) / (1 - v^2 c^2)`` with ``c^2 = Gamma P / (rho h)``."""
    sol = sr_riemann_solution(x, t, *left, *right, gamma, x0=x0)
    rho, P = sol["density"], sol["pressure"]
    vx, vt = sol["velocity"], sol["transverse_velocity"]
    with np.errstate(divide="ignore", invalid="ignore"):
        h = 1.0 + gamma / (gamma - 1.0) * np.where(rho > 0.0, P / np.where(rho > 0, rho, 1.0), 0.0)
        c2 = np.where(rho > 0.0, gamma * P / (np.where(rho > 0, rho, 1.0) * h), 0.0)
    v2 = vx * vx + vt * vt
    root = np.sqrt(np.maximum(c2 * (1.0 - v2) * (1.0 - vx * vx - vt * vt * c2), 0.0))
    den = 1.0 - v2 * c2
    speed = np.maximum(np.abs(vx * (1.0 - c2) + root), np.abs(vx * (1.0 - c2) - root)) / den
    return {"density": rho, "velocity": vx, "pressure": P, "speed": speed,
            "specific_internal_energy": sol["specific_internal_energy"]}


def tube_validity(p: dict[str, Any]) -> Validity:
    """Where the exact infinite-tube solution holds in this tube (:mod:`varsph.problems._tube`;
    every wave is slower than light)."""
    left, right = states(p)
    return valid_interval(lambda x, t, a, b, x0: _sample(x, t, a, b, x0, p["gamma"]), left,
                          right, p["x0"], p["boundary"], 1.0,
                          lambda st: (st[0], -st[1], st[2], st[3]))


def exact_tube(p: dict[str, Any], x: np.ndarray, t: float) -> dict[str, np.ndarray]:
    """The exact solution at the positions ``x`` of the tube's particles (the mirrored tube's
    image ``[1, 2)`` folded back, its velocities reversed), NaN where it does not hold at ``t``
    (:func:`tube_validity`): what ``final.png`` draws."""
    left, right = states(p)
    mirrored = p["boundary"] == "mirrored"
    xm = np.where(x < 1.0, x, 2.0 - x) if mirrored else np.asarray(x, dtype=np.float64)
    sol = sr_riemann_solution(xm, t, *left, *right, p["gamma"], x0=p["x0"])
    v = sol["velocity"]
    out = {"density": sol["density"], "velocity": np.where(x < 1.0, v, -v) if mirrored else v,
           "pressure": sol["pressure"], "internal_energy": sol["specific_internal_energy"]}
    return mask_outside(out, xm, tube_validity(p).interval(t))



def l1_errors(sim, sel: np.ndarray | None = None) -> dict[str, float]:
    """L1 errors of rest-frame density, velocity and pressure on the tube ``[0, 1]`` (or over
    the particles of the ``(N,)`` bool mask ``sel``): ``L1(q) = sum V_a |q_a - q_exact(x_a)| /
    sum V_a`` with ``V_a = nu_a / N_a`` (VALIDATION R1)."""
    r = sim.rates()
    x = sim.state.positions[:, 0]
    if sel is None:
        sel = (x >= 0.0) & (x < 1.0)
    p = sim.parameters
    left, right = states(p)
    sol = sr_riemann_solution(x[sel], sim.state.time, *left, *right, p["gamma"], x0=p["x0"])
    V = sim.state.amounts[sel] / r.N[sel]
    out = {}
    for name, num, ex in (("rho", r.n[sel], sol["density"]), ("v", r.v[sel, 0], sol["velocity"]),
                          ("P", r.P[sel], sol["pressure"])):
        out[name] = float(np.sum(V * np.abs(num - ex)) / np.sum(V))
    return out


def shell_peak(sim) -> float:
    """Largest rest-frame density between the contact and the shock of the tube (the shell)."""
    r = sim.rates()
    x = sim.state.positions[:, 0]
    sel = (x > sim.parameters["x0"]) & (x < 1.0)
    return float(np.max(r.n[sel]))


PROBLEM = Problem(
    name="sr_shock_tube",
    description="special-relativistic Riemann problem (default Marti-Muller 1), 1-D tube or 2-D slab",
    parameters=PARAMETERS,
    builder=build,
    exact_1d=exact_tube,
)


# ----------------------------------------------------------------------------- wall shock (R3)
WALL_PARAMETERS: dict[str, tuple[Any, str]] = {
    "W0": (10.0, "Lorentz factor of the inflow (>= 1.0001)"),
    "rho0": (1.0, "rest-frame density of the inflow"),
    "P_over_rho": (1e-6, "pressure / density of the cold inflow"),
    **SR_COMMON,
    "alpha_u": (0.0, "artificial conductivity parameter; 0 by default: the wall shock has no "
                     "contact to smooth, and in a cold inflow with W0 >~ 100 the explicit "
                     "conduction heats the gas ahead of the shock faster than light"),
    "switch": (False, "evolve alpha with the switch; false keeps alpha = alpha_max (the inflow is "
                      "supersonic everywhere, so the shock forms in the first step)"),
    "n": (400, "particles in the unit tube before the collision"),
    "t_end": (0.5, "end time"),
    "dimension": (1, "1 (tube)"),
    "layers": (8, "unused in 1-D"),
}


def _wall_states(p: dict[str, Any]):
    W0 = p["W0"]
    v0 = math.sqrt((W0 - 1.0) * (W0 + 1.0)) / W0
    P = p["P_over_rho"] * p["rho0"]
    return (p["rho0"], v0, 0.0, P), (p["rho0"], -v0, 0.0, P)


def build_wall(p: dict[str, Any]):
    check_common(p, positive=("rho0", "P_over_rho"))
    if not (math.isfinite(p["W0"]) and p["W0"] >= 1.0001):
        raise ConfigError(f"W0 must be >= 1.0001, got {p['W0']!r}")
    if p["dimension"] != 1:
        raise ConfigError("sr_wall_shock runs in 1-D (dimension = 1)")
    g = p["gamma"]
    if not (1.0 < g <= 2.0):
        raise ConfigError(f"gamma must be in (1, 2] for the SR Gamma-law gas, got {g!r}")
    inflow, _ = _wall_states(p)
    # the tube [0, 1) moving right hits the wall at x = 1; its mirror image [1, 2) moves left
    return tube(p, inflow, inflow, p["n"] // 2, 0.5, "mirrored")


def wall_jump(p: dict[str, Any]) -> dict[str, float]:
    """Post-shock state of the wall shock from the exact SR Riemann solution (gas at rest):
    rest-frame density, specific internal energy ``W0 - 1`` (cold inflow) and the shock speed."""
    left, right = _wall_states(p)
    st = sr_riemann_star(*left, *right, p["gamma"])
    return {"density": st["rho_star_l"], "internal_energy": st["eps_star_l"],
            "shock_speed": st["shock_speed_r"]}


def wall_exact(p: dict[str, Any], x: np.ndarray, t: float) -> dict[str, np.ndarray]:
    """Exact profile on the periodic box ``[0, 2)``: the streams collide at ``x = 1`` (the wall
    shock) and separate at ``x = 0 = 2`` (a vacuum opens there)."""
    left, right = _wall_states(p)
    g = p["gamma"]
    near = (x >= 0.5) & (x < 1.5)
    collide = sr_riemann_solution(x, t, *left, *right, g, x0=1.0)
    xs = np.where(x < 0.5, x + 2.0, x)
    separate = sr_riemann_solution(xs, t, *right, *left, g, x0=2.0)
    keys = {"density": "density", "velocity": "velocity", "pressure": "pressure",
            "internal_energy": "specific_internal_energy"}
    return {k: np.where(near, collide[v], separate[v]) for k, v in keys.items()}


def measure_wall(sim) -> dict[str, float]:
    """Mean rest-frame density and specific internal energy of the shocked gas next to the wall at
    ``x = 1`` (particles within half the shocked region), relative to the jump conditions."""
    r = sim.rates()
    p = sim.parameters
    jump = wall_jump(p)
    x = sim.state.positions[:, 0]
    half = 0.5 * abs(jump["shock_speed"]) * sim.state.time
    sel = np.abs(x - 1.0) < half
    u = sim.snapshot_fields()["InternalEnergy"]
    rho, eps = float(np.mean(r.n[sel])), float(np.mean(u[sel]))
    return {"density": rho, "density_exact": jump["density"], "density_error": rho / jump["density"] - 1,
            "internal_energy": eps, "internal_energy_exact": jump["internal_energy"],
            "internal_energy_error": eps / jump["internal_energy"] - 1, "particles": int(sel.sum())}


WALL_PROBLEM = Problem(
    name="sr_wall_shock",
    description="cold relativistic gas with Lorentz factor W0 hitting a wall (two colliding streams)",
    parameters=WALL_PARAMETERS,
    builder=build_wall,
    exact_1d=wall_exact,
)
