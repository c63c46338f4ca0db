"""A heavy-ion collision (SPEC_MILNE §8.1): one event's transverse entropy density, from the
built-in Monte Carlo Glauber model (:func:`varsph.ics.glauber.glauber_event`) or a TRENTo file
(:func:`varsph.ics.trento.read_trento`), evolved by ideal boost-invariant hydrodynamics in
2+1-D Milne coordinates from ``tau0`` to ``t_end`` [fm].

Each cell of the event's grid above ``threshold`` times its maximum becomes one particle at
rest with the entropy per unit rapidity of the cell, ``nu = tau0 s dx**2``. The event's
participant number, impact parameter and eccentricities ``eps_2``, ``eps_3`` (entropy-weighted,
about the centre, :func:`varsph.ics.grid.eccentricities`) are in ``Simulation.notes``, printed
by ``varsph run`` and stored in snapshots.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..engine.geometry import milne
from ..errors import ConfigError
from ..formulations.milne import HBARC
from ..ics.glauber import NORM_DEFAULT, glauber_event
from ..ics.grid import EntropyGrid, eccentricities
from ..ics.trento import read_trento
from ..simulation import Simulation
from ._base import Problem, check_common
from .bjorken import MILNE_COMMON, T_SW, milne_eos, milne_simulation

PARAMETERS: dict[str, tuple[Any, str]] = {
    "nucleus": ("Pb", "colliding nuclei: Pb (Pb-208) or Au (Au-197)"),
    "sqrt_s": (5020.0, "nucleon-nucleon centre-of-mass energy [GeV] (sets sigma_NN)"),
    "b": (7.0, "impact parameter [fm]"),
    "seed": (1, "random seed of the Glauber event"),
    "trento_file": ("", "TRENTo event file (text or HDF5) to read instead of the Glauber model"),
    "trento_event": (0, "event number in an HDF5 TRENTo file"),
    "trento_grid": ("entropy", "what the TRENTo grid holds: entropy (tau0 s [1/fm^2]) or energy "
                               "(tau0 eps [GeV/fm^2])"),
    "dx": (0.2, "grid step = initial particle spacing [fm] (a TRENTo file's must match)"),
    "tau0": (0.6, "initial proper time [fm]"),
    "t_end": (6.0, "final proper time tau [fm]"),
    **MILNE_COMMON,
    **T_SW,
    "eos": ("hotqcd", "equation of state: hotqcd (HotQCD 2014 joined to the PDG hadron gas, "
                      "tabulated) or conformal (eps = 3P = f T^4)"),
    "norm": (None, "entropy normalisation: Glauber entropy per unit rapidity per nucleon "
                   f"(default {NORM_DEFAULT:g}); factor on a TRENTo grid (default 1)"),
    "deposition": ("trento", "Glauber entropy: trento (norm sqrt(T_A T_B)) or participants "
                             "(norm (T_A + T_B) / 2)"),
    "nucleon_width": (0.5, "Gaussian nucleon width w [fm] of the Glauber deposition"),
    "threshold": (1e-2, "cells below this fraction of the maximum make no particle (the dilute "
                        "edge expands into vacuum at gamma >> 1 and sets the time step: 1e-4 "
                        "takes 3x the steps)"),
}


def event_grid(p: dict[str, Any]) -> EntropyGrid:
    """The event's grid of reduced thickness ``tau0 s`` [1/fm**2] the parameters ask for."""
    if p["trento_file"]:
        grid = read_trento(p["trento_file"], event=p["trento_event"], step=p["dx"])
        norm = 1.0 if p["norm"] is None else p["norm"]
        if p["trento_grid"] == "energy":  # tau0 eps [GeV/fm^2] -> tau0 s through the EOS
            eos = milne_eos(p)
            eps = norm * grid.values / p["tau0"] / HBARC  # [1/fm^4]
            s = np.zeros_like(eps)
            hot = eps > 0.0
            s[hot] = eos.entropy_of_energy_density(eps[hot])
            return EntropyGrid(s * p["tau0"], grid.step, grid.info)
        if p["trento_grid"] != "entropy":
            raise ConfigError(f"trento_grid must be 'entropy' or 'energy', got {p['trento_grid']!r}")
        return EntropyGrid(norm * grid.values, grid.step, grid.info)
    return glauber_event(p["nucleus"], p["sqrt_s"], p["b"], p["seed"], step=p["dx"],
                         nucleon_width=p["nucleon_width"], deposition=p["deposition"],
                         norm=NORM_DEFAULT if p["norm"] is None else p["norm"])


def build(p: dict[str, Any]) -> Simulation:
    check_common(p, positive=("sqrt_s", "dx", "tau0", "nucleon_width"), finite=("b",))
    if p["t_end"] <= p["tau0"]:
        raise ConfigError(f"t_end (the final tau) must be > tau0 = {p['tau0']!r}, got {p['t_end']!r}")
    if p["norm"] is not None and not (np.isfinite(p["norm"]) and p["norm"] > 0.0):
        raise ConfigError(f"norm must be finite and > 0, got {p['norm']!r}")
    grid = event_grid(p)
    pos, nu = grid.particles(p["threshold"])
    if pos.shape[0] < 16:
        raise ConfigError(f"the event makes only {pos.shape[0]} particles; lower threshold or dx")
    sim = milne_simulation(p, milne(2), pos, np.zeros_like(pos), nu, p["tau0"])
    ecc = eccentricities(pos, nu)
    T = sim.rates().w
    sim.notes = {key: grid.info[key] for key in ("source", "b", "npart", "ncoll", "sigma_nn", "mult")
                 if key in grid.info}
    sim.notes.update({"eps_2": ecc[2][0], "eps_3": ecc[3][0], "Phi_2": ecc[2][1],
                      "Phi_3": ecc[3][1], "dS_deta": float(nu.sum()),
                      "T_max_GeV": float(HBARC * T.max())})
    return sim


def momentum_anisotropy(sim: Simulation) -> float:
    """The momentum anisotropy ``eps_p = <T^xx - T^yy> / <T^xx + T^yy>`` of the transverse
    plane at the run's ``tau``, with ``T^ij = (eps + P) u^i u^j + P delta^ij`` and ``<f> =
    sum_a V_a f_a`` over the particles' coordinate areas ``V_a = nu_a / sigma*_a``."""
    r = sim.rates()
    u = r.lorentz[:, None] * r.v
    eps_P = r.n * r.w  # (eps + P = T s at mu_B = 0)
    Txx = eps_P * u[:, 0] ** 2 + r.P
    Tyy = eps_P * u[:, 1] ** 2 + r.P
    V = sim.state.amounts / (sim.state.time * r.N)  # (sigma* = tau N)
    return float(np.sum(V * (Txx - Tyy)) / np.sum(V * (Txx + Tyy)))


def observables(sim: Simulation) -> dict[str, float]:
    """The event's initial participant number, eccentricities ``eps_2``, ``eps_3`` and entropy
    per unit rapidity (from ``sim.notes``, fixed at the start), and the momentum anisotropy
    ``eps_p`` (:func:`momentum_anisotropy`) and hottest temperature [GeV] at the run's ``tau``."""
    out = {k: float(sim.notes[k]) for k in ("npart", "eps_2", "eps_3", "dS_deta") if k in sim.notes}
    out["eps_p"] = momentum_anisotropy(sim)
    out["T_max_GeV_final"] = float(HBARC * np.max(sim.rates().w))
    return out


def run_until_cooler_than(sim: Simulation, T_GeV: float, tau_max: float = 30.0) -> int:
    """Step ``sim`` until its hottest particle is below ``T_GeV`` [GeV] (or ``tau_max`` [fm]);
    returns the steps taken."""
    steps = 0
    while HBARC * float(np.max(sim.rates().w)) >= T_GeV and sim.state.time < tau_max:
        sim.step()
        steps += 1
    return steps


PROBLEM = Problem(
    name="heavy_ion",
    description="a heavy-ion collision (Glauber or TRENTo event), ideal 2+1-D Milne hydrodynamics",
    parameters=PARAMETERS,
    builder=build,
    observables=observables,
)
