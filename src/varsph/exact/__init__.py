"""Exact and reference solutions for the validation problems (VALIDATION.md N1-N3, R1-R3).

* :func:`riemann_star`, :func:`riemann_solution`: the exact Riemann solver for the 1-D ideal gas
  (Sod's tube and every other wave pattern, vacuum included);
* :func:`sr_riemann_star`, :func:`sr_riemann_solution`: the exact special-relativistic Riemann
  solver for a Gamma-law gas with transverse velocities (Marti-Mueller problems, VALIDATION.md R1-R3);
* :func:`sedov_xi0`, :func:`sedov_shock_radius`, :func:`sedov_solution`: the Sedov-Taylor blast
  for any adiabatic index in planar, cylindrical and spherical geometry;
* :func:`gresho_velocity`, :func:`gresho_pressure`, :func:`gresho_solution`: the steady
  Gresho-Chan vortex;
* :func:`bjorken_temperature`, :func:`gubser_ideal`, :func:`gubser_rho`: boost-invariant ideal
  flows in Milne coordinates (SPEC_MILNE §7.4, §9);
* :func:`gubser_freezeout`, :func:`gubser_freezeout_edge`, :func:`gubser_freezeout_surface`: the
  isotherm ``tau_f(r)`` of ideal Gubser flow, its normal and its rings (SPEC_MILNE §8.4).

Only numpy and scipy are used; invalid input raises :class:`varsph.errors.ConfigError`.
"""

from __future__ import annotations

from .gresho import gresho_pressure, gresho_solution, gresho_velocity
from .milne import (
    bjorken_temperature,
    gubser_freezeout,
    gubser_freezeout_edge,
    gubser_freezeout_surface,
    gubser_ideal,
    gubser_rho,
)
from .riemann import riemann_solution, riemann_star
from .sedov import sedov_shock_radius, sedov_solution, sedov_xi0
from .sr_riemann import sr_riemann_solution, sr_riemann_star

__all__ = [
    "bjorken_temperature",
    "gubser_freezeout",
    "gubser_freezeout_edge",
    "gubser_freezeout_surface",
    "gubser_ideal",
    "gubser_rho",
    "gresho_pressure",
    "gresho_solution",
    "gresho_velocity",
    "riemann_solution",
    "riemann_star",
    "sedov_shock_radius",
    "sedov_solution",
    "sedov_xi0",
    "sr_riemann_solution",
    "sr_riemann_star",
]
