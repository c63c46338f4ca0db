"""HDF5 snapshots in the GADGET/SWIFT layout (DESIGN §4), written atomically, and ``load``.

Layout: group ``Header`` (attributes ``Time``, ``Dimension``, ``BoxSize``, ``NumPart_ThisFile``,
``NumPart_Total``, ``MassTable``, ``Flag_*``...), group ``PartType0`` (``Coordinates`` and
``Velocities`` as ``(N, 3)`` with unused axes zero, ``Masses``, ``Density``, ``InternalEnergy``,
``Pressure``, ``SmoothingLength``, ``ParticleIDs``, ``Entropy``, ``VolumeWeight``) and group
``Parameters`` (the full configuration as JSON in attribute ``config`` and the varsph version).
A snapshot is written to a temporary file in the same folder and renamed, so a killed run never
leaves a truncated snapshot behind.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import ConfigError, StateError

if TYPE_CHECKING:  # pragma: no cover
    from .simulation import Simulation


def _pad3(a: np.ndarray) -> np.ndarray:
    out = np.zeros((a.shape[0], 3))
    out[:, : a.shape[1]] = a
    return out


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; when the block ends without an error the
    file is synced to disk and renamed to ``path`` (readers see the old file or the whole new
    one, never a part), otherwise it is removed."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        yield tmp
        with open(tmp, "rb+") as fh:  # on disk before the rename makes it visible
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_snapshot(path: str | Path, sim: Simulation, restart: dict[str, Any] | None = None) -> Path:
    """Write the current state of ``sim`` to ``path`` atomically and return the path.

    Refuses (with :class:`StateError`) to write non-finite particle data. ``restart`` (written by
    :meth:`Simulation.run`) adds group ``Restart``: the smoothing lengths the H solve starts from,
    ``alpha``, the snapshot schedule and the diagnostics reference, which with the particle
    data determine the continuation exactly (:func:`read_restart`).
    """
    import h5py  # (imported when used)
    path = Path(path)
    s = sim.state
    d = sim.domain.dimension
    fields = {k: (_pad3(v) if v.ndim == 2 else v) for k, v in sim.snapshot_fields().items()}
    for name, arr in fields.items():
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.flatnonzero(bad.reshape(arr.shape[0], -1).any(axis=1))[0])
            raise StateError(f"refusing to write snapshot {path}: particle {i} has non-finite {name}")
    box = np.zeros(3)
    span = sim.domain.upper - sim.domain.lower
    box[:d] = np.where(np.isfinite(span), span, 0.0)
    n = sim.state_size
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        h = f.create_group("Header")
        h.attrs["Time"] = float(s.time)
        h.attrs["Step"] = int(s.step)
        h.attrs["Dimension"] = d
        # GADGET readers (yt's among them) take BoxSize as one number: the side of a cube
        # [0, BoxSize]^3; the per-axis lengths are in BoxLength.
        h.attrs["BoxSize"] = float(box.max())
        h.attrs["BoxLength"] = box
        h.attrs["BoxLower"] = np.where(np.isfinite(sim.domain.lower), sim.domain.lower, 0.0)
        h.attrs["Periodic"] = sim.domain.periodic.astype(np.int8)
        h.attrs["NumPart_ThisFile"] = np.array([n, 0, 0, 0, 0, 0], dtype=np.int64)
        h.attrs["NumPart_Total"] = np.array([n, 0, 0, 0, 0, 0], dtype=np.uint64)
        h.attrs["NumPart_Total_HighWord"] = np.zeros(6, dtype=np.uint64)
        h.attrs["MassTable"] = np.zeros(6)
        h.attrs["NumFilesPerSnapshot"] = 1
        h.attrs["Redshift"] = 0.0
        h.attrs["Flag_Entropy_ICs"] = 0
        h.attrs["Flag_DoublePrecision"] = 1
        for flag in ("Flag_Sfr", "Flag_Cooling", "Flag_StellarAge", "Flag_Metals", "Flag_Feedback"):
            h.attrs[flag] = 0
        h.attrs["Omega0"] = 0.0  # not cosmological
        h.attrs["OmegaLambda"] = 0.0
        h.attrs["HubbleParam"] = 1.0
        h.attrs["Code"] = np.bytes_(b"varsph")  # yt decodes it as bytes
        g = f.create_group("PartType0")
        for name, arr in fields.items():
            g.create_dataset(name, data=np.asarray(arr, dtype=np.float64))
        g.create_dataset("ParticleIDs", data=sim.ids.astype(np.int64))
        p = f.create_group("Parameters")
        cfg = sim.config()
        p.attrs["config"] = json.dumps(cfg, default=jsonable)
        p.attrs["varsph_version"] = cfg["varsph_version"]
        if restart is not None:
            rg = f.create_group("Restart")
            for name, arr in sim.restart_arrays(restart["smoothing_length"]).items():
                if arr is not None:
                    rg.create_dataset(name, data=np.asarray(arr))
            rg.attrs["run"] = json.dumps(restart.get("run", {}), default=jsonable)
            rg.attrs["log_reference"] = json.dumps(restart.get("log_reference"), default=jsonable)
    return path


def read_restart(path: str | Path) -> dict[str, Any]:
    """The stored state and run information of a snapshot written by :meth:`Simulation.run`.

    Returns ``{"config", "time", "step", "dimension", "fields", "restart", "run",
    "log_reference"}`` (``fields``: ``PartType0`` arrays trimmed to the dimension; ``restart``:
    the ``Restart`` arrays). Raises :class:`StateError` when the file is not a varsph restart
    point (no ``Restart`` group) and :class:`ConfigError` when it cannot be read.
    """
    import h5py  # (imported when used)

    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as e:
        raise ConfigError(f"cannot read snapshot {path}: {e}") from None
    with f:
        if "Restart" not in f:
            raise StateError(f"{path} has no Restart group: it was not written by Simulation.run")
        h = f["Header"].attrs
        d = int(h["Dimension"])
        fields = {}
        for name, ds in f["PartType0"].items():
            a = ds[...]
            fields[name] = np.ascontiguousarray(a[:, :d]) if a.ndim == 2 and a.shape[1] == 3 else a
        rg = f["Restart"]
        return {"config": json.loads(f["Parameters"].attrs["config"]), "time": float(h["Time"]),
                "step": int(h["Step"]), "dimension": d, "fields": fields,
                "restart": {name: ds[...] for name, ds in rg.items()},
                "run": json.loads(rg.attrs["run"]), "log_reference": json.loads(rg.attrs["log_reference"])}


def jsonable(o: Any) -> Any:
    """``json.dumps(..., default=jsonable)``: numpy scalars and arrays as Python numbers and
    lists, anything else as its ``str``."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)


@dataclass
class Snapshot:
    """Arrays and metadata of one snapshot (vectors trimmed to the problem's dimension)."""

    path: Path
    time: float
    step: int
    dimension: int
    box: np.ndarray
    periodic: np.ndarray
    fields: dict[str, np.ndarray] = field(repr=False)
    config: dict[str, Any] = field(repr=False)

    def __getattr__(self, name: str) -> np.ndarray:
        aliases = {
            "positions": "Coordinates",
            "velocities": "Velocities",
            "masses": "Masses",
            "density": "Density",
            "internal_energy": "InternalEnergy",
            "pressure": "Pressure",
            "smoothing_length": "SmoothingLength",
            "ids": "ParticleIDs",
            "entropy": "Entropy",
            "sound_speed": "SoundSpeed",
        }
        key = aliases.get(name, name)
        fields = self.__dict__.get("fields", {})
        if key in fields:
            return fields[key]
        raise AttributeError(name)


def load(path: str | Path) -> Snapshot:
    """Read a snapshot written by varsph. Vectors are returned as ``(N, d)``."""
    import h5py  # (imported when used)
    path = Path(path)
    with h5py.File(path, "r") as f:
        h = f["Header"].attrs
        d = int(h["Dimension"])
        fields = {}
        for name, ds in f["PartType0"].items():
            a = ds[...]
            if a.ndim == 2 and a.shape[1] == 3:
                a = np.ascontiguousarray(a[:, :d])
            fields[name] = a
        cfg = json.loads(f["Parameters"].attrs["config"])
        return Snapshot(path=path, time=float(h["Time"]), step=int(h["Step"]), dimension=d,
                        box=np.array(h["BoxLength"])[:d], periodic=np.array(h["Periodic"], bool),
                        fields=fields, config=cfg)
