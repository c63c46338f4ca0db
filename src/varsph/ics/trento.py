"""Reader of TRENTo event files (SPEC_MILNE §8.1): text (one file per event) and HDF5
(datasets ``event_N``), as the upstream code writes them.

The grid has ``n`` cells per axis centred at ``(i + 1/2) step - n step / 2``, indexed
``[iy, ix]``. Upstream writes no grid step, but its ``mult`` is ``step**2 sum(grid)``, so
the step is inferred as ``sqrt(mult / sum(grid))`` and checked against the one the user
gives (an attribute ``dxy`` or ``xy_step``, which some forks write, is used when present). The
grid is the reduced thickness ``tau0 s`` [1/fm**2] (``grid = "entropy"``) or, for runs that
deposit energy, ``tau0 eps`` [GeV/fm**2] (``grid = "energy"``: converted with the EOS where
the particles are made).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from .grid import EntropyGrid

_TEXT_KEYS = ("b", "npart", "mult", "e2", "e3", "e4", "e5")


def _parse_header(lines: list[str]) -> dict[str, Any]:
    info: dict[str, Any] = {}
    for line in lines:
        body = line.lstrip("#").strip()
        if "=" in body:
            key, _, value = body.partition("=")
            key = key.strip()
            try:
                info[key] = float(value)
            except ValueError:
                info[key] = value.strip()
    return info


def _inferred_step(values: np.ndarray, info: dict[str, Any], step: float | None,
                   where: str) -> float:
    for key in ("dxy", "xy_step"):
        if key in info:
            stored = float(info[key])
            if step is not None and abs(stored - step) > 1e-9 * step:
                raise ConfigError(f"{where}: its grid step {key} = {stored} differs from the "
                                  f"given step {step}")
            return stored
    if "mult" not in info:
        if step is None:
            raise ConfigError(f"{where}: no 'mult' to infer the grid step from; give the step")
        return float(step)
    total = float(values.sum())
    if not total > 0.0:
        raise ConfigError(f"{where}: the grid is empty")
    try:
        mult = float(info["mult"])
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: its mult {info['mult']!r} is not a number") from None
    inferred = float(np.sqrt(mult / total))
    if step is not None and abs(inferred - step) > 1e-6 * step:
        raise ConfigError(f"{where}: the grid step inferred from mult, {inferred:.9g} fm, "
                          f"differs from the given step {step} fm (TRENTo's --grid-step)")
    # (the given step where they agree: the inferred one carries the file's rounding)
    return inferred if step is None else float(step)


def read_trento(path: str | Path, event: int = 0, step: float | None = None) -> EntropyGrid:
    """The grid of one TRENTo event: a text file (``event`` ignored) or event ``event`` of an
    HDF5 file (dataset ``event_<event>``). ``step`` [fm]: the grid step TRENTo ran with, checked
    against the inferred one (``None``: inferred). ``info`` holds the header's ``b``, ``npart``,
    ``mult``, ``e2``-``e5`` and ``source``, ``path``."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"TRENTo file {path} does not exist")
    with open(path, "rb") as fh:
        magic = fh.read(8)
    if magic == b"\x89HDF\r\n\x1a\n":
        import h5py  # (imported when used)

        with h5py.File(path, "r") as f:
            name = f"event_{int(event)}"
            if name not in f:
                names = sorted(k for k in f if k.startswith("event_"))
                raise ConfigError(f"{path} has no dataset {name!r} (it has {len(names)} events: "
                                  f"{', '.join(names[:5])}{' ...' if len(names) > 5 else ''})")
            ds = f[name]
            values = np.array(ds[...], dtype=np.float64)
            info = {k: (v.item() if hasattr(v, "item") else v) for k, v in ds.attrs.items()}
        where = f"{path}:{name}"
    else:
        text = path.read_text()
        lines = text.splitlines()
        header = [ln for ln in lines if ln.startswith("#")]
        try:
            values = np.loadtxt([ln for ln in lines if ln.strip() and not ln.startswith("#")],
                                ndmin=2)
        except ValueError as e:
            raise ConfigError(f"{path}: not a TRENTo text grid ({e})") from None
        info = _parse_header(header)
        where = str(path)
    if values.ndim != 2 or values.shape[0] != values.shape[1]:
        raise ConfigError(f"{where}: a TRENTo grid is square, got shape {values.shape}")
    d = _inferred_step(values, info, step, where)
    info = {k: info[k] for k in info}
    info.update({"source": "trento", "path": str(path)})
    return EntropyGrid(values, d, info)
