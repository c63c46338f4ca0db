"""Ensembles of runs on Dask: many events, parameter sweeps and folders of initial conditions.

An ensemble file is a run configuration (the sections of ``varsph run FILE``, or ``base`` naming
such a file) plus an ``[ensemble]`` table that says what varies::

    [ensemble]
    events = 4             # events per design point: event j gets seed = seed + j
    samples = 8            # Latin-hypercube points of the ranges below
    [ensemble.sweep]
    n_left = [100, 200]    # a list: every value (the design is the product of the lists)
    gamma = {min = 1.3, max = 1.7}   # a range: sampled by the Latin hypercube
    [problem]
    name = "shock_tube"

:func:`load` reads it into an :class:`EnsembleSpec`, :func:`expand` lists its events (each a
resolved configuration with a digest), and :func:`run` runs them on a ``dask.distributed``
cluster: a ``LocalCluster`` of single-threaded worker processes by default, or a running
scheduler. Each event writes the usual run output (snapshots, ``diagnostics.csv``, ``run.log``)
into a temporary folder renamed to ``event_NNNN`` when it ends, with ``event.json`` holding its
status, the digest of its configuration and its summary row; ``summary.csv`` and ``summary.h5``
hold one row per event. Running the same ensemble again skips the events already complete.
Dask (``pip install 'varsph[ensemble]'``) is needed only by :func:`run`. Guide:
``docs/ensembles.md``.
"""

from __future__ import annotations

import csv
import difflib
import hashlib
import importlib.util
import itertools
import json
import math
import os
import shutil
import socket
import sys
import time
import traceback
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numba
import numpy as np

from . import config, problems, runner
from ._version import __version__
from .engine.threads import set_threads
from .errors import ConfigError, VarsphError, unknown_name
from .io import atomic_path, jsonable
from .physics.cooper_frye import HADRONS
from .plotting import plot_state
from .problems._base import coerce

ENSEMBLE_KEYS: dict[str, tuple[Any, str]] = {
    "base": ("", "run configuration file the events start from (relative to the ensemble file); "
                 "empty: the run sections of the ensemble file itself"),
    "events": (1, "events per design point; event j of a point gets the seed `seed + j` "
                  "(problems with a `seed` parameter)"),
    "seed": (None, "seed of event 0 (default: the base configuration's `seed`)"),
    "samples": (0, "number of Latin-hypercube points drawn from the ranges of [ensemble.sweep]"),
    "design_seed": (1, "seed of the Latin hypercube"),
    "ics": ("", "folder of initial-condition files: one event per file (with every design point)"),
    "ics_parameter": ("trento_file", "the problem parameter each file of `ics` is given to"),
    "ics_pattern": ("*", "which files of `ics` to take (a glob pattern)"),
    "threads": (1, "compiled-loop threads of each event (the default cluster has one "
                   "single-threaded worker per core)"),
    "plots": (False, "also draw final.png in every event folder, as `varsph run` does"),
    "out": ("", "output folder (default: runs/ENSEMBLE_FILE_STEM); --out overrides it"),
    "flow": ([], "hadrons (pi+, K+, p) whose dN/dy, <pT>, v2 and v3 of the event's freeze-out "
                 "surface (problems with T_sw > 0) go into the summary, v_n relative to the "
                 "event's participant planes"),
    "sweep": ({}, "table of what varies: KEY = [values] or KEY = {min = .., max = ..}"),
}
"""The keys of the ``[ensemble]`` table: name -> (default, description)."""

SUMMARY_FIRST = ("event", "status", "error", "point", "seed")
"""The first columns of the summary table; the swept keys, the run columns
(:data:`RUN_COLUMNS`), the problem's observables, ``worker`` and ``digest`` follow."""

RUN_COLUMNS = ("attempts", "wall_s", "steps", "time", "momentum_drift", "angular_momentum_drift",
               "energy_drift")

_DRIFTS = ("momentum_drift", "angular_momentum_drift", "energy_drift")
_EVENT_FILE = "event.json"
_ENSEMBLE_FILE = "ensemble.json"


@dataclass
class EnsembleSpec:
    """A parsed ensemble: the base run configuration and what varies.

    ``base`` holds the run configuration's sections (as :func:`varsph.config.resolve` takes
    them); ``lists`` the swept values (key -> values, the design is their product); ``ranges``
    key -> ``(min, max)`` sampled by a Latin hypercube of ``samples`` points; ``ics`` the
    initial-condition files (one event each, given to the parameter ``ics_parameter``).
    """

    base: dict[str, dict[str, Any]]
    events: int = 1
    seed: int | None = None
    lists: dict[str, list[Any]] = field(default_factory=dict)
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    samples: int = 0
    design_seed: int = 1
    ics: list[Path] = field(default_factory=list)
    ics_parameter: str = "trento_file"
    threads: int = 1
    plots: bool = False
    flow: list[str] = field(default_factory=list)
    out: Path | None = None
    source: str = "<dict>"


@dataclass
class Event:
    """One run of an ensemble.

    ``values`` are the parameters that vary (swept keys, ``seed``, the initial-condition file);
    ``config`` the resolved configuration sections (``None`` when ``values`` are invalid, with
    the reason in ``error``); ``digest`` the hash of the configuration and thread count that
    marks the event complete.
    """

    index: int
    name: str
    point: int
    values: dict[str, Any]
    config: dict[str, dict[str, Any]] | None
    digest: str
    error: str = ""


@dataclass
class EnsembleResult:
    """What :func:`run` did: the summary ``rows`` (one per event, in event order), the folder,
    how many events ran now, were already complete, and failed (now or before)."""

    out: Path
    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    failed: int
    wall_s: float


# ------------------------------------------------------------------------------ the spec
def load(path: str | Path) -> EnsembleSpec:
    """Read an ensemble file; see the module docstring. Raises :class:`ConfigError`."""
    path = Path(path)
    return from_dict(config.read_toml(path), base_dir=path.parent, source=str(path))


def from_dict(doc: Mapping[str, Any], base_dir: str | Path = ".", source: str = "<dict>") -> EnsembleSpec:
    """An :class:`EnsembleSpec` from a parsed ensemble file (relative paths from ``base_dir``)."""
    doc = dict(doc)
    if "ensemble" not in doc or not isinstance(doc["ensemble"], Mapping):
        raise ConfigError(f"{source}: an ensemble file needs an [ensemble] table")
    table = dict(doc.pop("ensemble"))
    for k in table:
        if k not in ENSEMBLE_KEYS:
            raise unknown_name("key in [ensemble]", k, ENSEMBLE_KEYS)
    base_dir = Path(base_dir)
    base: dict[str, dict[str, Any]] = {}
    if table.get("base"):
        base_path = base_dir / str(table["base"])
        base = config.read_toml(base_path)
    for s, t in doc.items():  # the file's own sections override the base file's keys
        if not isinstance(t, Mapping):
            raise ConfigError(f"[{s}] must be a table of key = value pairs, got {t!r}")
        base.setdefault(s, {}).update(t)
    base_cfg = config.resolve(base)  # (a bad base configuration is an error of the whole ensemble)
    get = {k: coerce(f"ensemble.{k}", table[k], d) if k in table and k not in ("sweep", "flow") else d
           for k, (d, _) in ENSEMBLE_KEYS.items()}
    spec = EnsembleSpec(base=base, events=get["events"], seed=None if get["seed"] is None else
                        int(coerce("ensemble.seed", get["seed"], 0)),
                        samples=get["samples"], design_seed=get["design_seed"],
                        ics_parameter=get["ics_parameter"], threads=get["threads"],
                        plots=get["plots"], out=Path(get["out"]) if get["out"] else None,
                        source=source)
    flow = table.get("flow", [])
    if not isinstance(flow, list) or not all(isinstance(h, str) for h in flow):
        raise ConfigError(f"ensemble.flow must be a list of hadron names, got {flow!r}")
    for h in flow:
        if h not in HADRONS:
            raise unknown_name("hadron in ensemble.flow", h, HADRONS)
    if flow and not (base_cfg.params.get("T_sw") or "T_sw" in table.get("sweep", {})):
        raise ConfigError(f"ensemble.flow needs a freeze-out surface: problem {base_cfg.problem!r} "
                          "has no T_sw > 0 (gubser and heavy_ion have)")
    spec.flow = list(dict.fromkeys(flow))
    if spec.events < 1:
        raise ConfigError(f"ensemble.events must be >= 1, got {spec.events}")
    if spec.threads < 1:
        raise ConfigError(f"ensemble.threads must be >= 1, got {spec.threads}")
    if spec.samples < 0:
        raise ConfigError(f"ensemble.samples must be >= 0, got {spec.samples}")
    sweep = table.get("sweep", {})
    if not isinstance(sweep, Mapping):
        raise ConfigError(f"ensemble.sweep must be a table, got {sweep!r}")
    known = _known_keys(base_cfg)
    for key, v in sweep.items():
        _check_key(key, known, base_cfg.problem)
        if isinstance(v, Mapping):
            if set(v) != {"min", "max"}:
                raise ConfigError(f"ensemble.sweep.{key}: a range is {{min = .., max = ..}}, got {dict(v)!r}")
            lo, hi = (float(coerce(f"ensemble.sweep.{key}.{b}", v[b], 0.0)) for b in ("min", "max"))
            if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
                raise ConfigError(f"ensemble.sweep.{key}: empty range [{lo}, {hi}] (max must be > min)")
            spec.ranges[key] = (lo, hi)
        elif isinstance(v, list):
            if not v:
                raise ConfigError(f"ensemble.sweep.{key}: empty list of values")
            spec.lists[key] = list(v)
        else:
            raise ConfigError(f"ensemble.sweep.{key} must be a list of values or a range "
                              f"{{min = .., max = ..}}, got {v!r}")
    if spec.ranges and spec.samples < 1:
        raise ConfigError("the ranges of [ensemble.sweep] need ensemble.samples >= 1 "
                          "(the number of Latin-hypercube points)")
    if spec.samples and not spec.ranges:
        raise ConfigError("ensemble.samples is set but [ensemble.sweep] has no range {min, max}")
    has_seed = "seed" in base_cfg.params
    if spec.events > 1 and not has_seed:
        raise ConfigError(f"ensemble.events = {spec.events} needs a problem with a seed parameter; "
                          f"{base_cfg.problem!r} has none (its events would all be the same run): "
                          "sweep a parameter instead")
    if "seed" in sweep and (spec.events > 1 or spec.seed is not None):
        raise ConfigError("seed is swept in [ensemble.sweep]: leave ensemble.events at 1 and "
                          "ensemble.seed unset")
    if has_seed and spec.seed is None and "seed" not in sweep:
        spec.seed = int(base_cfg.params["seed"])
    if get["ics"]:
        folder = base_dir / str(get["ics"])
        if not folder.is_dir():
            raise ConfigError(f"ensemble.ics: no such folder {folder}")
        _check_key(spec.ics_parameter, known, base_cfg.problem)
        spec.ics = sorted(p.resolve() for p in folder.glob(str(get["ics_pattern"])) if p.is_file())
        if not spec.ics:
            raise ConfigError(f"ensemble.ics: no file in {folder} matches {get['ics_pattern']!r}")
    return spec


def _known_keys(cfg: config.RunConfig) -> dict[str, list[str]]:
    """key as written (``section.key`` and unique bare keys) -> sections it lives in."""
    owners: dict[str, list[str]] = {}
    for s, table in cfg.to_dict().items():
        for k in table:
            if s == "problem" and k == "name":
                continue
            owners.setdefault(k, []).append(s)
            owners[f"{s}.{k}"] = [s]
    return owners


def _check_key(key: str, known: dict[str, list[str]], problem: str) -> None:
    if key not in known:
        close = difflib.get_close_matches(key, list(known), n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"unknown sweep key {key!r} for problem {problem!r}.{hint} "
                          f"`varsph config {problem}` lists every key")
    if len(known[key]) > 1:
        raise ConfigError(f"sweep key {key!r} is ambiguous; use one of "
                          + ", ".join(f"{s}.{key}" for s in known[key]))


def latin_hypercube(n: int, d: int, seed: int) -> np.ndarray:
    """``n`` points of a ``d``-dimensional Latin hypercube in ``[0, 1)^d``, shape ``(n, d)``:
    along every axis each of the ``n`` strata ``[i/n, (i+1)/n)`` holds one point (uniform in it)."""
    rng = np.random.default_rng(seed)
    out = np.empty((n, d))
    for j in range(d):
        out[:, j] = (rng.permutation(n) + rng.random(n)) / n
    return out


def design_points(spec: EnsembleSpec) -> list[dict[str, Any]]:
    """The design: the product of the swept lists times the Latin-hypercube points of the ranges
    (``key -> value`` per point; one empty point when nothing is swept). A range of an integer
    parameter is rounded to the nearest integer."""
    grid = [dict(zip(spec.lists, combo, strict=True)) for combo in itertools.product(*spec.lists.values())]
    if not spec.ranges:
        return grid
    base_cfg = config.resolve(spec.base)
    u = latin_hypercube(spec.samples, len(spec.ranges), spec.design_seed)
    cube = []
    for row in u:
        point = {}
        for (key, (lo, hi)), x in zip(spec.ranges.items(), row, strict=True):
            v = lo + (hi - lo) * float(x)
            bare = key.split(".", 1)[-1]
            if isinstance(base_cfg.params.get(bare), int) and not isinstance(base_cfg.params.get(bare), bool):
                v = int(round(v))
            point[key] = v
        cube.append(point)
    return [{**g, **c} for g in grid for c in cube]


def _digest(cfg: Mapping[str, Any], threads: int, flow: Sequence[str] = ()) -> str:
    """Hash of a resolved configuration (without its output folder), the thread count and
    the hadrons of the flow columns (an event is complete when its row has them)."""
    doc = {s: dict(t) for s, t in cfg.items()}
    doc.get("output", {}).pop("dir", None)
    extra = {"flow": list(flow)} if flow else {}
    text = json.dumps({"config": doc, "threads": int(threads), **extra}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def expand(spec: EnsembleSpec, out: str | Path | None = None) -> list[Event]:
    """The events of ``spec`` in order: design points outside, then the initial-condition files,
    then the seeds. An event whose values the configuration rejects carries the error (it is
    recorded as failed) instead of a configuration; output folders are ``out/event_NNNN``."""
    points = design_points(spec)
    files: list[Path | None] = list(spec.ics) or [None]
    n = len(points) * len(files) * spec.events
    width = max(4, len(str(n - 1)))
    root = Path(out) if out is not None else Path(".")
    events = []
    index = 0
    for p, point in enumerate(points):
        for f in files:
            for j in range(spec.events):
                values = dict(point)
                if f is not None:
                    values[spec.ics_parameter] = str(f)
                if spec.seed is not None:
                    values["seed"] = spec.seed + j
                name = f"event_{index:0{width}d}"
                try:
                    cfg = config.resolve(spec.base, values).to_dict()
                    cfg["output"]["dir"] = str(root / name)
                    events.append(Event(index, name, p, values, cfg, _digest(cfg, spec.threads, spec.flow)))
                except ConfigError as e:
                    bad = _digest({"values": {k: str(v) for k, v in values.items()}}, spec.threads)
                    events.append(Event(index, name, p, values, None, bad, error=f"ConfigError: {e}"))
                index += 1
    return events


# ------------------------------------------------------------------------------ one event
def _publish(partial: Path, final: Path) -> None:
    """Make ``partial`` the folder ``final`` (replacing an older one) with a rename."""
    old = None
    if final.exists():
        old = final.with_name(f".{final.name}.old-{uuid.uuid4().hex[:8]}")
        os.replace(final, old)
    os.replace(partial, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _write_json(path: Path, doc: Any) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1, default=jsonable)


def run_event(name: str, cfg_doc: dict[str, dict[str, Any]], digest: str, root: str | Path,
              values: dict[str, Any] | None = None, threads: int = 1, plots: bool = False,
              flow: Sequence[str] = ()) -> dict[str, Any]:
    """Run one event into ``root/name`` and return its summary row (never raises for a failed
    run: the row's ``status`` is ``"failed"`` and ``error`` names the error).

    This is the task each Dask worker runs. The run goes through :mod:`varsph.runner`, as
    ``varsph run`` does, into a temporary folder ``root/.name.partial-XXXX`` that is renamed to
    ``root/name`` when the run ends (done or failed), with ``event.json`` (status, digest, row).
    Temporary folders of earlier attempts (a worker that died) are removed and counted in the
    row's ``attempts``. ``threads`` is the number of compiled-loop threads used; ``flow`` the
    hadrons whose ``NAME_dN_dy``, ``NAME_mean_pT``, ``NAME_v2``, ``NAME_v3`` of the freeze-out
    surface are added (:meth:`varsph.freezeout.Surface.flow`, relative to the participant
    planes ``Phi_2``, ``Phi_3`` of ``sim.notes``), with ``surface_complete``.
    """
    root = Path(root)
    final = root / name
    stale = sorted(root.glob(f".{name}.partial-*"))
    for s in stale:
        shutil.rmtree(s, ignore_errors=True)
    partial = root / f".{name}.partial-{uuid.uuid4().hex[:8]}"
    partial.mkdir(parents=True)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    _write_json(partial / "worker.json", {"worker": worker, "pid": os.getpid(), "start": time.time()})
    row: dict[str, Any] = {"event": name, "status": "failed", "error": "", **(values or {}),
                           "attempts": len(stale) + 1, "worker": worker, "digest": digest}
    t0 = time.perf_counter()
    trace = ""
    try:
        # (the thread count is per calling thread; at most numba's pool size)
        set_threads(min(int(threads), int(numba.config.NUMBA_NUM_THREADS)))
        cfg = config.resolve(cfg_doc)
        sim = runner.build(cfg)
        surface = runner.execute(sim, cfg, partial, times=cfg.snapshot_times(sim.state.time),
                                 progress="off", recorded_dir=final)
        if plots:
            plot_state(sim, partial / "final.png")
        row.update(status="done", steps=sim.state.step, time=sim.state.time)
        row.update({k: sim.log.max_drift(k) for k in _DRIFTS if k in sim.log.rows[-1]})
        row.update(problems.get(cfg.problem).observe(sim))
        if flow:
            if surface is None:
                raise ConfigError("ensemble.flow: this event records no freeze-out surface (T_sw = 0)")
            planes = {n: float(sim.notes.get(f"Phi_{n}", 0.0)) for n in (2, 3)}
            row["surface_complete"] = bool(surface.complete)
            for h in flow:
                f = surface.flow(HADRONS[h], planes)
                row.update({f"{h}_dN_dy": f["dN/dy"], f"{h}_mean_pT": f["mean_pT"],
                            f"{h}_v2": f["v2"], f"{h}_v3": f["v3"]})
    except Exception as e:  # noqa: BLE001 - a failed event is recorded, never stops the others
        row["error"] = f"{type(e).__name__}: {e}"
        if not isinstance(e, VarsphError):
            row["error"] += " (unexpected error: its traceback is in event.json)"
            trace = traceback.format_exc()
    row["wall_s"] = time.perf_counter() - t0
    (partial / "worker.json").unlink(missing_ok=True)
    doc = {"status": row["status"], "digest": digest, "row": row, "version": __version__, "retry": False}
    if trace:
        doc["traceback"] = trace
    _write_json(partial / _EVENT_FILE, doc)
    _publish(partial, final)
    return row


def _record_failure(root: Path, ev: Event, error: str, retry: bool) -> dict[str, Any]:
    """Write ``event.json`` of an event that did not run (invalid values, lost workers)."""
    row = {"event": ev.name, "status": "failed", "error": error, **ev.values, "attempts": 0,
           "digest": ev.digest}
    partial = root / f".{ev.name}.partial-{uuid.uuid4().hex[:8]}"
    partial.mkdir(parents=True)
    _write_json(partial / _EVENT_FILE, {"status": "failed", "digest": ev.digest, "row": row,
                                        "version": __version__, "retry": retry})
    _publish(partial, root / ev.name)
    return row


def _finished(root: Path, ev: Event, retry_failed: bool) -> dict[str, Any] | None:
    """The stored row of ``ev`` when its folder holds a result of the same configuration."""
    path = root / ev.name / _EVENT_FILE
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if doc.get("digest") != ev.digest:
        return None
    if doc.get("status") != "done" and (retry_failed or doc.get("retry")):
        return None
    return dict(doc["row"])


# ------------------------------------------------------------------------------ the summary
def _columns(rows: Sequence[Mapping[str, Any]], events: Sequence[Event]) -> list[str]:
    varying = list(dict.fromkeys(k for ev in events for k in ev.values))
    first = [c for c in SUMMARY_FIRST if c != "seed" or "seed" in varying]
    cols = first + [k for k in varying if k not in first] + list(RUN_COLUMNS)
    extra = [k for r in rows for k in r if k not in cols and k not in ("worker", "digest")]
    return cols + list(dict.fromkeys(extra)) + ["worker", "digest"]


def write_summary(out: str | Path, rows: Sequence[Mapping[str, Any]],
                  events: Sequence[Event]) -> tuple[Path, Path]:
    """Write ``summary.csv`` and ``summary.h5`` (group ``summary``, one dataset per column) in
    ``out``, each atomically; returns their paths."""
    out = Path(out)
    cols = _columns(rows, events)
    csv_path, h5_path = out / "summary.csv", out / "summary.h5"
    with atomic_path(csv_path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in cols})
    with atomic_path(h5_path) as tmp, h5py.File(tmp, "w") as f:
        g = f.create_group("summary")
        g.attrs["varsph_version"] = __version__
        g.attrs["columns"] = cols
        for c in cols:
            vals = [r.get(c) for r in rows]
            present = [v for v in vals if v is not None and v != ""]
            if present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
                kind = np.int64 if all(isinstance(v, int) for v in present) and len(present) == len(vals) \
                    else np.float64
                g.create_dataset(c, data=np.array([np.nan if v is None or v == "" else v for v in vals],
                                                  dtype=kind))
            else:
                g.create_dataset(c, data=["" if v is None else str(v) for v in vals],
                                 dtype=h5py.string_dtype())
    return csv_path, h5_path


def read_summary(path: str | Path) -> list[dict[str, Any]]:
    """The rows of ``summary.csv`` (a file, or an ensemble folder), numbers as floats."""
    path = Path(path)
    if path.is_dir():
        path = path / "summary.csv"
    if not path.exists():
        raise ConfigError(f"no ensemble summary at {path}")
    rows = []
    with open(path, newline="", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            rows.append({k: _number(v) for k, v in r.items()})
    return rows


def _number(text: str) -> Any:
    try:
        return float(text)
    except ValueError:
        return text


# ------------------------------------------------------------------------------ running
def _connect(address: str, timeout: float) -> Any:
    from distributed import Client

    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as e:
        raise ConfigError(f"cannot reach the Dask scheduler at {address!r} within {timeout:g} s "
                          f"({type(e).__name__}: {e}); check --scheduler / DASK_SCHEDULER_ADDRESS") from None


def _prepare(out: Path, events: Sequence[Event], spec: EnsembleSpec, resume: bool) -> None:
    """Create or check the ensemble folder; refuse a folder of another ensemble without ``resume``."""
    digest = hashlib.sha256(json.dumps([(e.name, e.digest) for e in events]).encode()).hexdigest()
    meta = out / _ENSEMBLE_FILE
    if meta.exists():
        try:
            old = json.loads(meta.read_text(encoding="utf-8"))
        except ValueError:
            old = {}
        if old.get("digest") != digest and not resume:
            raise ConfigError(f"{out} holds another ensemble (from {old.get('source', '?')}, "
                              f"{old.get('events', '?')} events); pass --resume to continue it with this "
                              "configuration (events whose configuration changed run again), or "
                              "choose another --out")
    elif out.exists() and any(out.iterdir()):
        raise ConfigError(f"{out} is not empty and holds no ensemble ({_ENSEMBLE_FILE}); "
                          "choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    _write_json(meta, {"digest": digest, "source": spec.source, "events": len(events),
                       "version": __version__, "written": time.strftime("%Y-%m-%dT%H:%M:%S")})


class _Display:
    """Progress of an ensemble: a tqdm bar on a terminal, one line per event otherwise."""

    def __init__(self, total: int, mode: str, echo: Callable[[str], None]) -> None:
        self.total, self.echo = total, echo
        self.done = self.failed = 0
        self.mode = ("bar" if sys.stderr.isatty() else "lines") if mode == "auto" else mode
        self._bar = None
        if self.mode == "bar" and total:
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit="event", file=sys.stderr, dynamic_ncols=True)

    def update(self, row: Mapping[str, Any] | None, running: int) -> None:
        if row is not None:
            if row["status"] == "done":
                self.done += 1
            else:
                self.failed += 1
        if self._bar is not None:
            self._bar.set_postfix_str(f"done={self.done} failed={self.failed} running={running}",
                                      refresh=False)
            if row is not None:
                self._bar.update(1)  # (tqdm's rate and ETA follow the completions)
            else:
                self._bar.refresh()
        elif self.mode == "lines" and row is not None:
            what = f"done in {row.get('wall_s', 0.0):.1f} s" if row["status"] == "done" else \
                f"failed: {row['error']}"
            self.echo(f"{row['event']} {what} ({self.done + self.failed}/{self.total}, "
                      f"{self.failed} failed, {running} running)")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def run(spec: EnsembleSpec | str | Path, client: Any = None, *, out: str | Path | None = None,
        workers: int | None = None, scheduler: str | None = None, resume: bool = False,
        retry_failed: bool = False, progress: str = "off", connect_timeout: float = 10.0,
        echo: Callable[[str], None] | None = None) -> EnsembleResult:
    """Run an ensemble on Dask and write its summary.

    Parameters
    ----------
    spec:
        An :class:`EnsembleSpec` or the path of an ensemble file.
    client:
        A ``distributed.Client`` to run on; when ``None``, one is made: connected to ``scheduler``
        (or ``$DASK_SCHEDULER_ADDRESS``) when given, else to a new ``LocalCluster`` of ``workers``
        (default: the number of cores) single-threaded worker processes, closed at the end.
    out:
        The ensemble folder (default ``spec.out``, else ``runs/ENSEMBLE_FILE_STEM``).
    resume:
        Continue in a folder that holds an ensemble of a different configuration (without it,
        such a folder is refused; the same configuration always continues).
    retry_failed:
        Run the events recorded as failed again (events failed because their worker died more
        than ``distributed.scheduler.allowed-failures`` times run again anyway).
    progress:
        ``"off"``, ``"bar"`` (tqdm), ``"lines"`` (a line per event through ``echo``) or ``"auto"``.
    connect_timeout:
        Seconds to wait for the scheduler at ``scheduler`` before a :class:`ConfigError`.
    echo:
        Where messages go (the dashboard address, progress lines); default: nothing.

    Completed events (their ``event.json`` holds the digest of the same configuration) are not
    run again. A worker that dies during an event has the event retried on another worker.
    """
    if not isinstance(spec, EnsembleSpec):
        path = Path(spec)
        spec = load(path)
        default_out = Path("runs") / path.stem
    else:
        default_out = Path("runs") / "ensemble"
    root = Path(out) if out is not None else (spec.out or default_out)
    say = echo or (lambda _msg: None)
    t_start = time.perf_counter()
    events = expand(spec, root)
    _prepare(root, events, spec, resume)
    rows: dict[str, dict[str, Any]] = {}
    todo = []
    for ev in events:
        stored = _finished(root, ev, retry_failed)
        if stored is not None:
            rows[ev.name] = stored
        elif ev.config is None:
            rows[ev.name] = _record_failure(root, ev, ev.error, retry=False)
        else:
            todo.append(ev)
    skipped = len(events) - len(todo)
    say(f"ensemble {spec.source}: {len(events)} events, {skipped} complete or invalid, "
        f"{len(todo)} to run; output {root}")
    ran = 0
    if todo:
        if importlib.util.find_spec("distributed") is None:
            raise ConfigError("varsph ensemble needs Dask: pip install 'varsph[ensemble]'")
        try:
            ran = _run_on_dask(root, todo, spec, rows, client, workers, scheduler, progress,
                               connect_timeout, say, events)
        finally:  # (also when interrupted: the summary of the events done so far, including
            # those that ended on a worker while the results were on their way)
            for ev in events:
                stored = None if ev.name in rows else _finished(root, ev, retry_failed=False)
                if stored is not None:
                    rows[ev.name] = stored
            ordered = [_with_point(rows[ev.name], ev) for ev in events if ev.name in rows]
            write_summary(root, ordered, events)
    ordered = [_with_point(rows[ev.name], ev) for ev in events if ev.name in rows]
    write_summary(root, ordered, events)
    failed = sum(r["status"] != "done" for r in ordered)
    return EnsembleResult(root, ordered, ran, skipped, failed, time.perf_counter() - t_start)


def _with_point(row: dict[str, Any], ev: Event) -> dict[str, Any]:
    return {**row, "point": ev.point}


def _run_on_dask(root: Path, todo: list[Event], spec: EnsembleSpec, rows: dict[str, dict[str, Any]],
                 client: Any, workers: int | None, scheduler: str | None, progress: str,
                 timeout: float, say: Callable[[str], None], events: Sequence[Event]) -> int:
    import distributed

    own = []
    if client is None:
        address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS")
        if address and workers:
            raise ConfigError(f"--workers sets the size of a LocalCluster; the scheduler at {address!r} "
                              "has the workers its cluster started")
        if address:
            client = _connect(address, timeout)
        else:
            n = int(workers or os.cpu_count() or 1)
            if n < 1:
                raise ConfigError(f"--workers must be >= 1, got {n}")
            dash = ":8787" if importlib.util.find_spec("bokeh") else None
            cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                               dashboard_address=dash, silence_logs=40)
            own.append(cluster)
            client = distributed.Client(cluster)
        own.insert(0, client)
    link = getattr(client, "dashboard_link", None)
    n_workers = len(client.scheduler_info().get("workers", {}))
    say(f"Dask: {n_workers} workers at {client.scheduler.address}; dashboard: "
        + (link if link and importlib.util.find_spec("bokeh") else "off (pip install bokeh)"))
    display = _Display(len(todo), progress, say)
    futures = {}
    for ev in todo:
        f = client.submit(run_event, ev.name, ev.config, ev.digest, str(root.resolve()), ev.values,
                          spec.threads, spec.plots, spec.flow,
                          key=f"varsph-{ev.name}-{uuid.uuid4().hex[:12]}",
                          pure=False)
        futures[f] = ev
    pending = set(futures)
    last_write = time.perf_counter()
    ran = 0
    try:
        while pending:
            try:
                done, pending = distributed.wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            keys = {f.key for f in pending}
            try:  # (tasks sent to the workers, at most one per worker thread: the running ones)
                slots = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
                running = min(slots, sum(1 for ks in client.processing().values() for k in ks if k in keys))
            except Exception:  # noqa: BLE001 - the count is for display only
                running = 0
            for f in done:
                ev = futures[f]
                if f.status == "finished":
                    row = f.result()
                else:  # the task itself failed: its worker died too often, or it was lost
                    err = f.exception()
                    row = _record_failure(root, ev, f"{type(err).__name__}: {err}", retry=True)
                rows[ev.name] = row
                ran += 1
                display.update(row, running)
            if not done:
                display.update(None, running)
            if time.perf_counter() - last_write > 10.0:
                write_summary(root, [_with_point(rows[e.name], e) for e in events if e.name in rows],
                              events)
                last_write = time.perf_counter()
    except BaseException:
        for f in pending:
            f.cancel()
        raise
    finally:
        display.close()
        for thing in own:
            thing.close()
    return ran
