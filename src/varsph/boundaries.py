"""Open boundaries: zones of held particles that keep a far-field state.

A *held* particle (:attr:`varsph.state.State.held_velocity`) moves at a fixed velocity and keeps
its momenta and thermal state: no rate acts on it, but it acts on its neighbours as any
particle does. A zone of them at each end of a tube, at least two support radii deep, is a
far-field state as the fluid sees it: the fluid next to the zone has full kernel support of
particles in that state, so a uniform flow passes the zone's edge unchanged, and the tube is
the infinite-tube Riemann problem until a wave reaches a zone (where it is reflected, as by a
rigid piston moving at the zone's velocity).

:class:`OpenBoundary` says where the fluid is: the held particles that enter the interval
``[lower, upper)`` along ``axis`` become fluid (inflow), and fluid particles that leave it stay
fluid (outflow: the zone beyond them moves away with the flow). The zone on an inflow side
must therefore also be as long as the inflow speed times the run time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ConfigError
from .state import State


@dataclass(frozen=True)
class OpenBoundary:
    """The fluid's interval ``[lower, upper)`` along ``axis`` (length units): held particles
    inside it are released (module docstring)."""

    axis: int = 0
    lower: float = 0.0
    upper: float = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.axis, bool) or self.axis not in (0, 1, 2):
            raise ConfigError(f"boundary axis must be 0, 1 or 2, got {self.axis!r}")
        if not (math.isfinite(self.lower) and math.isfinite(self.upper)
                and self.lower < self.upper):
            raise ConfigError(f"boundary interval must be finite with lower < upper, got "
                              f"[{self.lower!r}, {self.upper!r})")

    def release(self, state: State) -> int:
        """Make the held particles inside the interval fluid particles (their
        ``held_velocity`` rows NaN); returns how many were released."""
        held = state.held()
        if held is None:
            return 0
        x = state.positions[:, self.axis]
        inside = held & (x >= self.lower) & (x < self.upper)
        k = int(np.count_nonzero(inside))
        if k:
            hv = np.array(state.held_velocity, copy=True)  # (the state's arrays are replaced)
            hv[inside] = np.nan
            state.held_velocity = hv
        return k

    def to_dict(self) -> dict[str, Any]:
        """Plain description (snapshots)."""
        return {"kind": "open", "axis": self.axis, "lower": self.lower, "upper": self.upper}

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> OpenBoundary | None:
        """The boundary :meth:`to_dict` describes (``None`` stays ``None``)."""
        if d is None:
            return None
        if d.get("kind") != "open":
            raise ConfigError(f"unknown boundary kind {d.get('kind')!r} (known: open)")
        return cls(int(d["axis"]), float(d["lower"]), float(d["upper"]))
