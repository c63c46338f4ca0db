"""Conserved totals and their drift log (``diagnostics.csv``)."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError, ConservationError


def totals(positions: np.ndarray, velocities: np.ndarray, masses: np.ndarray,
           internal_energy: np.ndarray) -> dict[str, np.ndarray | float]:
    """Total mass, momentum, angular momentum (2-D: z component; 3-D: vector) and energies.

    Also returns the magnitude sums ``sum |p|`` and ``sum |r| |p|`` used to normalise drifts
    (SPEC §9: relative tolerances are given against the sums of magnitudes; ``sum |r x p|``
    would vanish for a radial flow, whose angular momentum is zero particle by particle).
    """
    d = positions.shape[1]
    p = masses[:, None] * velocities
    out: dict[str, np.ndarray | float] = {
        "mass": float(masses.sum()),
        "momentum": p.sum(axis=0),
        "momentum_scale": float(np.sqrt((p * p).sum(axis=1)).sum()),
        "kinetic": float(0.5 * np.sum(masses * np.sum(velocities**2, axis=1))),
        "internal": float(np.sum(masses * internal_energy)),
    }
    out["total"] = out["kinetic"] + out["internal"]
    if d == 2:
        L = positions[:, 0] * p[:, 1] - positions[:, 1] * p[:, 0]
        out["angular_momentum"] = np.array([L.sum()])
    elif d == 3:
        out["angular_momentum"] = np.cross(positions, p).sum(axis=0)
    if d >= 2:
        r_abs = np.sqrt((positions * positions).sum(axis=1))
        out["angular_momentum_scale"] = float(np.sum(r_abs * np.sqrt((p * p).sum(axis=1))))
    return out


class DiagnosticsLog:
    """Accumulates totals and writes them, with drifts against the first record, to CSV.

    Columns: ``step, time, dt, mass, p_x.., L.. (2-D/3-D), E_kin, E_int, E_tot, momentum_drift,
    angular_momentum_drift, energy_drift``. Drifts are ``|X - X0| / scale`` with the magnitude
    sum of the first record as the momentum's scale, the larger of the first and this
    record's for the angular momentum (as the monitor's; a flow from rest has none at first),
    and ``|E - E0| / |E0|`` for the energy.
    """

    def __init__(self, dimension: int) -> None:
        self.dimension = dimension
        self.rows: list[dict[str, float]] = []
        self._ref: dict | None = None

    def record(self, step: int, time: float, dt: float, t: dict) -> dict[str, float]:
        """Add a record from :func:`totals` output ``t`` and return the row."""
        if self._ref is None:
            self._ref = t
        ref = self._ref
        row: dict[str, float] = {"step": step, "time": time, "dt": dt, "mass": t["mass"]}
        for k, c in zip("xyz", t["momentum"], strict=False):
            row[f"p_{k}"] = float(c)
        if "angular_momentum" in t:
            names = ["L_z"] if self.dimension == 2 else ["L_x", "L_y", "L_z"]
            for k, c in zip(names, t["angular_momentum"], strict=True):
                row[k] = float(c)
        row["E_kin"], row["E_int"], row["E_tot"] = t["kinetic"], t["internal"], t["total"]
        row["momentum_drift"] = drift(t["momentum"], ref["momentum"], ref["momentum_scale"])
        if "angular_momentum" in t:
            row["angular_momentum_drift"] = drift(
                t["angular_momentum"], ref["angular_momentum"],
                max(ref["angular_momentum_scale"], t["angular_momentum_scale"]))
        row["energy_drift"] = abs(t["total"] - ref["total"]) / max(abs(ref["total"]), 1e-300)
        self.rows.append(row)
        return row

    @property
    def reference(self) -> dict | None:
        """The totals every drift is measured against (the first record), or ``None``."""
        return self._ref

    def reference_json(self) -> dict[str, Any] | None:
        """:attr:`reference` as plain lists and floats (exact: floats round-trip through JSON)."""
        if self._ref is None:
            return None
        return {k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else float(v))
                for k, v in self._ref.items()}

    def restore(self, reference: dict[str, Any] | None, rows: list[dict[str, float]] | None = None) -> None:
        """Continue a log (restart): the reference totals and the rows recorded so far."""
        self._ref = None if reference is None else {
            k: (np.asarray(v, dtype=np.float64) if isinstance(v, list) else float(v))
            for k, v in reference.items()}
        self.rows = list(rows or [])

    @staticmethod
    def read(path: str | Path) -> list[dict[str, float]]:
        """Rows of a ``diagnostics.csv`` written by :meth:`write` (``step`` as int)."""
        with open(path, newline="") as f:
            return [{k: (int(v) if k == "step" else float(v)) for k, v in row.items()}
                    for row in csv.DictReader(f)]

    def max_drift(self, key: str) -> float:
        """Largest value of a drift column over the log."""
        return max((r[key] for r in self.rows), default=0.0)

    def write(self, path: str | Path) -> None:
        """Write the log to ``path`` (CSV), replacing it atomically."""
        if not self.rows:
            return
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(self.rows[0].keys()))
            w.writeheader()
            for r in self.rows:
                w.writerow({k: repr(v) if isinstance(v, float) else v for k, v in r.items()})
        tmp.replace(path)


def drift(value: np.ndarray, ref: np.ndarray, scale: float) -> float:
    """``|value - ref| / scale`` (Euclidean norm; 0 when the scale vanishes and nothing moved)."""
    diff = float(np.linalg.norm(np.asarray(value) - np.asarray(ref)))
    if scale <= 0.0:
        return diff
    return diff / scale


@dataclass
class Monitor:
    """Run-time conservation monitor (checked by :meth:`varsph.Simulation.run`).

    Every ``every`` steps the totals are compared with those at the start of the run; a drift
    above its threshold stops the run with :class:`~varsph.errors.ConservationError`.

    * momentum: ``|P - P0| / max(sum|p|_0, sum|p|, sqrt(2 M |E|))`` (the last term gives a scale
      when the gas starts at rest);
    * angular momentum (only when no axis is periodic, since a periodic box does not conserve
      it): ``|L - L0| / max(sum|r x p|_0, sum|r x p|)``;
    * energy: ``|E - E0| / |E0|``.

    The variational equations conserve all three to rounding; the thresholds leave room for the
    time-integration error of the energy (second order) with dissipation on.
    """

    every: int = 10
    momentum: float = 1e-8
    angular_momentum: float = 1e-8
    energy: float = 1e-2

    def __post_init__(self) -> None:
        if isinstance(self.every, bool) or not isinstance(self.every, (int, np.integer)) or self.every < 1:
            raise ConfigError(f"monitor.every must be an integer >= 1, got {self.every!r}")
        for name in ("momentum", "angular_momentum", "energy"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ConfigError(f"monitor.{name} must be a positive number, got {v!r}")

    @classmethod
    def from_settings(cls, value: Monitor | dict[str, Any] | bool | None) -> Monitor | None:
        """``True``: defaults; ``False``/``None``: off; a dict of fields (``enabled`` allowed)."""
        if value is None or value is False:
            return None
        if value is True:
            return cls()
        if isinstance(value, Monitor):
            return value
        if isinstance(value, dict):
            kw = dict(value)
            if not kw.pop("enabled", True):
                return None
            try:
                return cls(**kw)
            except TypeError as e:
                raise ConfigError(f"bad monitor settings: {e}") from None
        raise ConfigError(f"monitor must be true, false or a table of settings, got {value!r}")

    def drifts(self, ref: dict, now: dict, periodic: bool) -> dict[str, float]:
        """The monitored drifts of totals ``now`` against ``ref`` (both from :func:`totals`)."""
        p_scale = max(ref["momentum_scale"], now["momentum_scale"],
                      math.sqrt(2.0 * now["mass"] * abs(now["total"])))
        out = {"momentum": drift(now["momentum"], ref["momentum"], p_scale),
               "energy": abs(now["total"] - ref["total"]) / max(abs(ref["total"]), 1e-300)}
        if "angular_momentum" in now and not periodic:
            L_scale = max(ref["angular_momentum_scale"], now["angular_momentum_scale"])
            out["angular_momentum"] = drift(now["angular_momentum"], ref["angular_momentum"], L_scale)
        return out

    def check(self, ref: dict, now: dict, periodic: bool, time: float, step: int,
              hint: str = "") -> None:
        """Raise :class:`ConservationError` if a drift exceeds its threshold (``hint``: what
        the run may want to know about why, appended to the message)."""
        for name, value in self.drifts(ref, now, periodic).items():
            limit = getattr(self, name)
            if not value <= limit:  # also catches NaN
                raise ConservationError(
                    f"{name.replace('_', ' ')} drift {value:.3e} exceeds monitor.{name}={limit:.1e} "
                    f"at t={time:.6g} (step {step}){hint}; the run was stopped. Raise the "
                    "threshold or set monitor.enabled=false to run on"
                )
