"""Test problems: each builds the initial particles and returns a ready :class:`Simulation`.

``get(name)`` returns a :class:`Problem`; ``available()`` lists them. Every problem parameter can
be set with ``Problem.build(**params)`` or ``varsph run NAME --set key=value``.
"""

from __future__ import annotations

from ..errors import unknown_name
from ._base import COMMON, Problem
from .acoustic_wave import PROBLEM as _acoustic_wave
from .bjorken import PROBLEM as _bjorken
from .gresho import PROBLEM as _gresho
from .gubser import PROBLEM as _gubser
from .heavy_ion import PROBLEM as _heavy_ion
from .kelvin_helmholtz import PROBLEM as _kelvin_helmholtz
from .random_blob import PROBLEM as _random_blob
from .sedov import PROBLEM as _sedov
from .shock_tube import PROBLEM as _shock_tube
from .square import PROBLEM as _square
from .sr_acoustic_wave import PROBLEM as _sr_acoustic_wave
from .sr_shock_tube import PROBLEM as _sr_shock_tube
from .sr_shock_tube import WALL_PROBLEM as _sr_wall_shock

_REGISTRY: dict[str, Problem] = {
    p.name: p for p in (
        _shock_tube, _sedov, _gresho, _kelvin_helmholtz, _square, _acoustic_wave, _random_blob,
        _sr_shock_tube, _sr_wall_shock, _sr_acoustic_wave, _bjorken, _gubser,
        _heavy_ion)
}

DEFAULT = "shock_tube"
"""The problem ``varsph run`` runs when none is named."""


def available() -> dict[str, Problem]:
    """All problems by name."""
    return dict(_REGISTRY)


def get(name: str) -> Problem:
    """The problem called ``name``; raises :class:`~varsph.errors.ConfigError` if unknown."""
    if name not in _REGISTRY:
        raise unknown_name("problem", name, _REGISTRY)
    return _REGISTRY[name]


__all__ = ["COMMON", "DEFAULT", "Problem", "available", "get"]
