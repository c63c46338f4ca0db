"""The :class:`Problem` container and parameter handling shared by all problems."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError, unknown_name
from ..physics.dissipation import Dissipation, switch_value

if TYPE_CHECKING:  # pragma: no cover
    from ..simulation import Simulation

COMMON: dict[str, tuple[Any, str]] = {
    "kernel": ("M4", "kernel: M4, M6, WC2, WC4, WC6"),
    "reference": ("mass", "volume weight: mass, number, entropy, energy"),
    "eta": (None, "smoothing-length parameter eta_H (H^d n = eta^d z); default: 2.4 for M4, "
                  "scaled to equal resolution for other kernels"),
    "courant": (0.3, "CFL number of the time step"),
    "snapshots": (5, "number of snapshots after the initial one"),
    "alpha_min": (0.1, "viscosity switch: lower bound of alpha"),
    "alpha_max": (1.0, "viscosity switch: upper bound of alpha"),
    "switch": (True, "viscosity switch: true (Morris-Monaghan), false (alpha = alpha_max) or "
                     "cullen_dehnen (Cullen & Dehnen 2010, Newtonian; docs/dissipation.md)"),
    "alpha_u": (1.0, "artificial conductivity parameter (0: off)"),
}
"""Parameters every problem accepts: name -> (default, description). ``switch`` also takes
``"cullen_dehnen"`` (:data:`varsph.physics.dissipation.SWITCHES`; read by
:func:`~varsph.physics.dissipation.switch_value`)."""

_COERCE: dict[str, Callable[[Any], Any]] = {"switch": switch_value}
"""Parameters read by their own function instead of by their default's type: ``switch`` is
``true``/``false`` or the name of a switch."""


def check_common(p: dict[str, Any], positive: tuple[str, ...] = (),
                 finite: tuple[str, ...] = ()) -> None:
    """Raise :class:`ConfigError` naming the first bad parameter: the ``positive`` names must be
    finite and > 0, the ``finite`` ones finite; ``gamma`` (if present) > 1; ``t_end`` (if set) > 0."""
    import math

    for k in positive:
        if not (math.isfinite(p[k]) and p[k] > 0):
            raise ConfigError(f"{k} must be positive and finite, got {p[k]!r}")
    for k in finite:
        if not math.isfinite(p[k]):
            raise ConfigError(f"{k} must be finite, got {p[k]!r}")
    if "gamma" in p and not (math.isfinite(p["gamma"]) and p["gamma"] > 1):
        raise ConfigError(f"gamma must be > 1, got {p['gamma']!r}")
    if p.get("t_end") is not None and not (math.isfinite(p["t_end"]) and p["t_end"] > 0):
        raise ConfigError(f"t_end must be positive, got {p['t_end']!r}")


def dissipation_from(p: dict[str, Any]) -> Dissipation | None:
    """The :class:`Dissipation` a parameter dict asks for (``viscosity`` false: ``None``)."""
    if not p.get("viscosity", False):
        return None
    return Dissipation(alpha_min=p["alpha_min"], alpha_max=p["alpha_max"], switch=p["switch"],
                       alpha_u=p["alpha_u"])


def coerce(name: str, value: Any, default: Any) -> Any:
    """Convert ``value`` to the type of ``default`` (or by the parameter's own reader,
    ``_COERCE``) or raise :class:`ConfigError`."""
    if name.rpartition(".")[2] in _COERCE:
        return _COERCE[name.rpartition(".")[2]](value)
    kind = type(default)
    if default is None:  # optional number ("auto"/None keeps the default)
        if value is None or (isinstance(value, str) and value.strip().lower() in ("auto", "none")):
            return None
        kind = float
    if kind is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.strip().lower() in ("true", "yes", "1", "on"):
            return True
        if isinstance(value, str) and value.strip().lower() in ("false", "no", "0", "off"):
            return False
        raise ConfigError(f"parameter {name!r} must be true or false, got {value!r}")
    if kind is int:
        if isinstance(value, bool):
            raise ConfigError(f"parameter {name!r} must be an integer, got {value!r}")
        try:
            f = float(value)
        except (TypeError, ValueError, OverflowError):
            raise ConfigError(f"parameter {name!r} must be an integer, got {value!r}") from None
        if not f.is_integer():
            raise ConfigError(f"parameter {name!r} must be an integer, got {value!r}")
        return int(f)
    if kind is float:
        if isinstance(value, bool):
            raise ConfigError(f"parameter {name!r} must be a number, got {value!r}")
        try:
            return float(value)
        except (TypeError, ValueError, OverflowError):
            raise ConfigError(f"parameter {name!r} must be a number, got {value!r}") from None
    if not isinstance(value, str):
        raise ConfigError(f"parameter {name!r} must be a string, got {value!r}")
    return value


@dataclass
class Problem:
    """A named test problem.

    Attributes
    ----------
    name, description:
        Identifier and one-line description (``varsph list``).
    parameters:
        ``name -> (default, description)`` of the problem's own parameters, including ``t_end``.
    builder:
        ``builder(params) -> Simulation`` with a complete, validated parameter dict.
    t_end_rule:
        Optional ``rule(params) -> t_end`` used when ``t_end`` is left at ``None``.
    exact_1d:
        Optional ``exact_1d(params, x, t) -> {"density": .., "velocity": .., "pressure": ..}``:
        the exact solution along x of a 1-D problem, overlaid on the plots.
    observables:
        Optional ``observables(sim) -> {name: float}``: the numbers a finished run of this problem
        is summarised by (one column each in an ensemble's summary table, :mod:`varsph.ensemble`).
    """

    name: str
    description: str
    parameters: dict[str, tuple[Any, str]]
    builder: Callable[[dict[str, Any]], Simulation] = field(repr=False)
    t_end_rule: Callable[[dict[str, Any]], float] | None = field(default=None, repr=False)
    exact_1d: Callable[..., dict[str, Any]] | None = field(default=None, repr=False)
    observables: Callable[[Simulation], dict[str, float]] | None = field(default=None, repr=False)

    @property
    def defaults(self) -> dict[str, Any]:
        """All parameters (problem and common) with their default values."""
        out = {k: v[0] for k, v in self.parameters.items()}
        for k, v in COMMON.items():
            out.setdefault(k, v[0])
        return out

    def resolve(self, **params: Any) -> dict[str, Any]:
        """Defaults updated by ``params``, with names checked and values coerced."""
        defaults = self.defaults
        out = dict(defaults)
        for k, v in params.items():
            if k not in defaults:
                raise unknown_name(f"parameter of problem {self.name!r}", k, defaults)
            out[k] = coerce(k, v, defaults[k])
        if out.get("t_end", 0.0) is None and self.t_end_rule is not None:
            out["t_end"] = float(self.t_end_rule(out))
        return out

    def observe(self, sim: Simulation) -> dict[str, float]:
        """The problem's observables of ``sim`` (empty when the problem defines none)."""
        if self.observables is None:
            return {}
        return {str(k): float(v) for k, v in self.observables(sim).items()}

    def build(self, **params: Any) -> Simulation:
        """Build the simulation with ``params`` overriding the defaults."""
        p = self.resolve(**params)
        sim = self.builder(p)
        sim.parameters = {"problem": self.name, **p}
        return sim
