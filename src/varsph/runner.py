"""One configured run: build the simulation a :class:`~varsph.config.RunConfig` describes and run
it with its run-control settings.

``varsph run`` and every event of an ensemble (:mod:`varsph.ensemble`) go through these two
functions, so an event run inside an ensemble is the run ``varsph run`` makes of the same
configuration (bit for bit with the same number of compiled-loop threads).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

from . import problems
from .config import RunConfig, parse_duration
from .freezeout import SURFACE_NAME, Surface, SwitchingSurface
from .simulation import Simulation


def build(cfg: RunConfig) -> Simulation:
    """The simulation of ``cfg``: the problem built with its parameters and ``integrator.dt``."""
    sim = problems.get(cfg.problem).build(**cfg.params)
    if cfg.get("integrator", "dt") is not None:
        sim.dt = cfg.get("integrator", "dt")
    return sim


def execute(sim: Simulation, cfg: RunConfig, out: Path, *, times: Sequence[float] | None,
            progress: str = "off", recorded_dir: str | Path | None = None,
            handle_signals: bool = False) -> Surface | None:
    """Run ``sim`` to ``cfg``'s ``t_end``, writing snapshots, ``diagnostics.csv`` and ``run.log``
    to ``out``.

    ``times`` are the absolute snapshot times (``None``: continue the schedule of a restart);
    ``progress`` is the display mode (``run.progress`` when given as ``None``); ``recorded_dir``
    is the output folder stored in the snapshots' configuration (default ``out``: an ensemble
    writes an event into a temporary folder and records the folder it is renamed to).
    ``run.checkpoint_every`` sets the wall-clock time between restart points ``checkpoint.h5``;
    ``handle_signals`` stops the run on SIGTERM or SIGINT after the current step, with a
    restart point, raising :class:`~varsph.errors.RunInterrupted` (``varsph run``; see
    :meth:`Simulation.run`). A problem with ``T_sw > 0`` (``gubser``, ``heavy_ion``) records the
    freeze-out surface (:func:`switching_surface`) and writes it to ``out/surface.h5``; the
    :class:`~varsph.freezeout.Surface` is returned (``None`` without one).
    """
    sim.run_config = cfg.to_dict()
    sim.run_config["output"]["dir"] = str(out if recorded_dir is None else recorded_dir)
    mon = cfg.settings["monitor"]
    run = cfg.settings["run"]
    every = parse_duration("run.checkpoint_every", run.get("checkpoint_every", 0))
    recorder = switching_surface(sim, cfg)
    sim.run(cfg.params["t_end"], output=out, snapshots=cfg.params["snapshots"], times=times,
            diagnostics_every=run["diagnostics_every"], max_steps=run["max_steps"] or None,
            monitor=mon, progress=progress, log_every=run["log_every"],
            checkpoint_every=every, handle_signals=handle_signals, callback=recorder)
    surface = None
    if recorder is not None:
        surface = recorder.surface()
        surface.write(out / SURFACE_NAME)
        if not surface.complete:
            warnings.warn(f"{recorder.remaining} particles are still above T_sw = "
                          f"{recorder.T_sw_GeV:g} GeV at t_end = {sim.state.time:g} fm: "
                          f"{out / SURFACE_NAME} holds the part of the surface recorded so far "
                          "(raise t_end to complete it)", stacklevel=2)
    return surface


def switching_surface(sim: Simulation, cfg: RunConfig) -> SwitchingSurface | None:
    """The freeze-out recorder of a run whose problem has ``T_sw > 0`` [GeV] (``gubser``,
    ``heavy_ion``), attached at the run's start; ``None`` without one. A restarted run
    (``step > 0``) records none, with a warning: the surface needs every step from ``tau0``."""
    T_sw = float(cfg.params.get("T_sw") or 0.0)
    if T_sw <= 0.0:
        return None
    if sim.state.step > 0:
        warnings.warn(f"T_sw = {T_sw:g} GeV: a restarted run records no freeze-out surface (it is "
                      "recorded from the first step); run from the start to get surface.h5",
                      stacklevel=3)
        return None
    return SwitchingSurface(T_sw).attach(sim)
