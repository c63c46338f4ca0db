"""Bjorken flow (SPEC_MILNE §9, §10 M4; VALIDATION.md H1): boost-invariant longitudinal expansion
of a uniform fluid at rest in the transverse plane, in 2+1-D Milne coordinates.

A periodic ``n x n`` lattice of side ``L`` [fm] at proper time ``tau0`` [fm], temperature
``T0`` [GeV], conformal EOS. Each particle carries the entropy per unit rapidity
``nu = s(T0) tau0 dx**2`` of its cell. The exact solution is ``T = T0 (tau0 / tau)**(1/3)``
(:func:`varsph.exact.bjorken_temperature`); on the lattice every particle follows it to
rounding, apart from the constant lattice-sum offset of ``sigma*`` (``SPEC_MILNE`` §9).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..engine.geometry import milne
from ..errors import ConfigError
from ..formulations.milne import HBARC, MilneFormulation
from ..physics.eos import ConformalGas
from ..physics.qcd_eos import JOIN_WINDOW, TabulatedEOS, qcd_eos
from ..simulation import Simulation, estimate_smoothing_length
from ..state import State
from ._base import Problem, check_common
from .lattice import cubic

EOS_NAMES = ("conformal", "hotqcd")
"""The equations of state the heavy-ion problems take by name (``eos``)."""

MILNE_COMMON: dict[str, tuple[Any, str]] = {
    "eos": ("conformal", "equation of state: conformal (eps = 3P = f T^4, f = 13.8997) or "
                         "hotqcd (HotQCD 2014 joined to the PDG hadron gas, tabulated)"),
    "eos_T_A": (JOIN_WINDOW[0], "hotqcd: lower end of the join window [GeV] of the hadron gas "
                                "and the lattice EOS (SPEC_MILNE §5.3; `varsph eos --window`)"),
    "eos_T_B": (JOIN_WINDOW[1], "hotqcd: upper end of the join window [GeV]"),
    "reference": ("number", "volume weight: number (x = z = 1: sigma* = nu sum W, the "
                            "particle number density smoothed; Gubser core errors 0.77x, ring "
                            "errors 0.3x those of base) or base (x = z = nu, SPEC_MILNE §2)"),
}
"""Parameters shared by the Milne problems."""

T_SW: dict[str, tuple[Any, str]] = {
    "T_sw": (0.150, "switching temperature [GeV]: record the freeze-out surface T = T_sw and "
                    "write it as surface.h5 (SPEC_MILNE §8.3; 0: none)"),
}
"""The switching-temperature parameter of the problems with a freeze-out (``gubser``,
``heavy_ion``); :mod:`varsph.runner` records the surface when it is > 0."""

PARAMETERS: dict[str, tuple[Any, str]] = {
    "T0": (0.4, "initial temperature [GeV]"),
    "tau0": (0.6, "initial proper time [fm]"),
    "t_end": (10.0, "final proper time tau [fm]"),
    **MILNE_COMMON,
    "n": (20, "particles per side of the periodic lattice"),
    "L": (2.0, "side of the periodic transverse box [fm]"),
}


def milne_eos(p: dict[str, Any]) -> ConformalGas | TabulatedEOS:
    """The EOS named by ``p["eos"]`` (:data:`EOS_NAMES`)."""
    if p["eos"] not in EOS_NAMES:
        raise ConfigError(f"eos must be one of {list(EOS_NAMES)}, got {p['eos']!r}")
    if p["eos"] == "conformal":
        return ConformalGas()
    window = (p.get("eos_T_A", JOIN_WINDOW[0]), p.get("eos_T_B", JOIN_WINDOW[1]))
    try:
        return qcd_eos(p["eos"], window=window)
    except ConfigError as e:
        raise ConfigError(f"eos_T_A = {window[0]!r}, eos_T_B = {window[1]!r}: {e}") from None


def milne_formulation(p: dict[str, Any]) -> MilneFormulation:
    """The :class:`MilneFormulation` a Milne problem's parameters ask for (named errors)."""
    return MilneFormulation(kernel=p["kernel"], eos=milne_eos(p), eta=p["eta"],
                            reference=p["reference"])


def milne_simulation(p: dict[str, Any], domain, pos: np.ndarray, v: np.ndarray, nu: np.ndarray,
                     tau0: float) -> Simulation:
    """A Milne simulation at ``tau0`` from transverse positions and velocities ``(N, 2)`` and the
    entropies per unit rapidity ``nu`` ``(N,)``: ``S = gamma T v`` with ``T`` of the SPH
    density (SPEC_MILNE §8.2)."""
    if "T_sw" in p and not (math.isfinite(p["T_sw"]) and p["T_sw"] >= 0.0):
        raise ConfigError(f"T_sw must be finite and >= 0 [GeV] (0: no freeze-out surface), got {p['T_sw']!r}")
    form = milne_formulation(p)
    H0 = estimate_smoothing_length(domain, pos, form.eta)
    S, _, H = form.initial_conditions(domain, pos, v, nu, None, H0, t=tau0)
    state = State(positions=pos, momenta=S, amounts=nu, thermal=None, smoothing_length=H,
                  time=tau0)
    sim = Simulation(domain, form, state, courant=p["courant"])
    eos = form.eos
    if isinstance(eos, TabulatedEOS):  # (the hottest particle must lie inside the table)
        T = sim.rates().w
        top = eos.info.get("table_T_range", [0.06, 0.95])[1]
        i = int(np.argmax(T))
        if HBARC * T[i] > top:
            raise ConfigError(f"particle {i}: initial temperature {HBARC * T[i]:.4g} GeV is "
                              f"above the {eos.name} EOS table (T <= {top} GeV); lower the "
                              "initial temperature or normalisation")
    return sim


def build(p: dict[str, Any]) -> Simulation:
    check_common(p, positive=("T0", "tau0", "L"))
    if p["t_end"] <= p["tau0"]:
        raise ConfigError(f"t_end (the final tau) must be > tau0 = {p['tau0']!r}, got {p['t_end']!r}")
    if p["n"] < 4:
        raise ConfigError(f"n must be >= 4, got {p['n']}")
    n, L = p["n"], p["L"]
    dx = L / n
    pos = cubic((n, n), (0.0, 0.0), (L, L))
    T0 = p["T0"] / HBARC  # [1/fm]
    s0 = float(milne_eos(p).entropy_density(np.array(T0)))
    nu = np.full(pos.shape[0], s0 * p["tau0"] * dx * dx)
    domain = milne(2, box=[L, L], periodic=True)
    return milne_simulation(p, domain, pos, np.zeros_like(pos), nu, p["tau0"])


def cooling_ratio(sim: Simulation, T0: np.ndarray) -> np.ndarray:
    """``T_a(tau) / (T_a(tau0) (tau0 / tau)**(1/3)) - 1`` per particle (SPEC_MILNE §10 M4),
    with ``T0`` ``(N,)`` the particles' temperatures at ``tau0`` by particle id
    (:func:`temperatures_by_id`)."""
    return sim.rates().w / (T0[sim.ids] * np.cbrt(sim.parameters["tau0"] / sim.state.time)) - 1.0


def temperatures_by_id(sim: Simulation) -> np.ndarray:
    """``(N,)`` the particles' temperatures [1/fm] now, indexed by particle id."""
    out = np.empty(sim.state.n)
    out[sim.ids] = sim.rates().w
    return out


PROBLEM = Problem(
    name="bjorken",
    description="Bjorken flow: uniform boost-invariant expansion, 2+1-D Milne coordinates (M4)",
    parameters=PARAMETERS,
    builder=build,
)
