"""Command-line interface: ``varsph list | run | ensemble | glass | config | plot | validate | bench | eos``.

Errors of the :mod:`varsph.errors` kinds are printed as one line, without a traceback, and the
process exits with status 2; a run stopped by SIGTERM or SIGINT exits with 128 + the signal
number (143, 130); ``varsph ensemble`` exits with 1 when some event failed.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

from . import config, ensemble, problems, runner
from ._version import __version__
from .engine.memory import manage_process_heap
from .errors import ConfigError, RunInterrupted, VarsphError
from .freezeout import SURFACE_NAME, Surface
from .ics.glass import OBJECTIVES, STARTS, cached_glass, save
from .io import load
from .simulation import Simulation

# plotting, validate and bench are imported inside the commands that use them (start-up time,
# which every `varsph` start would pay, `varsph list` and `--version` included; measurements:
# docs/engine.md#deferred-imports-of-the-command-line). No cycle makes this necessary: none
# of them imports this module.


def _cmd_list(args: argparse.Namespace) -> int:
    width = max(len(n) for n in problems.available())
    for name, p in problems.available().items():
        mark = " (default)" if name == problems.DEFAULT else ""
        print(f"{name:<{width}}  {p.description}{mark}")
        if args.verbose:
            for k, (v, doc) in {**p.parameters, **problems.COMMON}.items():
                print(f"    {k} = {v!r}: {doc}")
    return 0


def _is_config_file(arg: str | None) -> bool:
    return arg is not None and (arg.endswith(".toml") or Path(arg).is_file())


def _cmd_run(args: argparse.Namespace) -> int:
    from .plotting import plot_state  # (start-up time: see the imports above)

    overrides = config.parse_set(args.set or [])
    if args.restart:
        if args.target is not None:
            raise ConfigError("--restart continues the run stored in the snapshot; name no problem or file")
        sim = Simulation.from_snapshot(args.restart)
        stored = sim.run_config or {"problem": {"name": sim.parameters.get("problem")}}
        cfg = config.resolve(stored, overrides)
        old = config.resolve(stored)
        changed = [k for k in cfg.params
                   if cfg.params[k] != old.params[k] and k not in ("t_end", "snapshots")]
        if changed:
            raise ConfigError("a restart cannot change the physics; changed: " + ", ".join(changed))
        if cfg.get("integrator", "dt") is not None:
            sim.dt = cfg.get("integrator", "dt")
        out = Path(args.out) if args.out else Path(args.restart).parent
        same_schedule = cfg.params["t_end"] == old.params["t_end"] and cfg.settings["output"] == \
            old.settings["output"] and cfg.params["snapshots"] == old.params["snapshots"]
        times = None if same_schedule else cfg.snapshot_times(sim.state.time)
        sim._resume["t_end"] = cfg.params["t_end"] if same_schedule else None
    else:
        path = args.target if _is_config_file(args.target) else None
        cfg = config.load(path, overrides, problem=None if path else args.target)
        sim = runner.build(cfg)
        out = Path(args.out) if args.out else cfg.output_dir
        times = cfg.snapshot_times(sim.state.time)
    t_end = cfg.params["t_end"]
    if not args.quiet:
        print(f"varsph {__version__}: {cfg.problem}, N={sim.state_size}, d={sim.domain.dimension}, "
              f"reference={sim.formulation.reference.name}, kernel={sim.formulation.kernel.name}, "
              f"t={sim.state.time:.4g} -> {t_end}"
              + (f" (restart from {args.restart})" if args.restart else ""))
        if sim.notes:
            print("initial conditions: " + ", ".join(
                f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in sim.notes.items()))
    t0 = time.perf_counter()
    surface = runner.execute(sim, cfg, out, times=times,
                             progress="off" if args.quiet else cfg.settings["run"]["progress"],
                             handle_signals=True)
    png = plot_state(sim, out / "final.png")
    log = sim.log
    if not args.quiet:
        keys = ["momentum_drift", "energy_drift"]
        if "angular_momentum_drift" in log.rows[-1]:
            keys.insert(1, "angular_momentum_drift")
        drifts = ", ".join(f"{k}={log.max_drift(k):.2e}" for k in keys)
        print(f"{sim.state.step} steps to t={sim.state.time:.4g} in {time.perf_counter() - t0:.1f} s; "
              f"max {drifts}")
        print(f"wrote {out}/snapshot_*.h5, {out}/diagnostics.csv, {out}/run.log, {png}")
        if surface is not None:
            print(f"freeze-out surface at T_sw = {surface.T_sw_GeV:g} GeV: {surface.n} elements"
                  + ("" if surface.complete else " (incomplete)") + f", {out}/surface.h5")
    return 0


def _cmd_ensemble(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    spec = ensemble.load(args.config)
    mode = "off" if args.quiet else "auto"
    say = (lambda msg: None) if args.quiet else (lambda msg: print(msg, flush=True))
    previous = signal.signal(signal.SIGTERM, _sigterm_as_interrupt) \
        if threading.current_thread() is threading.main_thread() else None
    try:
        res = ensemble.run(spec, out=args.out or spec.out or Path("runs") / Path(args.config).stem,
                           workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                           retry_failed=args.retry_failed, progress=mode, echo=say)
    except KeyboardInterrupt as e:
        signum = getattr(e, "signum", signal.SIGINT)
        print(f"varsph: ensemble stopped by {signal.Signals(signum).name}; the events done so far "
              "are kept: run the same command to continue", file=sys.stderr)
        return 128 + int(signum)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    if not args.quiet:
        print(f"{len(res.rows)} events: {len(res.rows) - res.failed} done, {res.failed} failed "
              f"({res.ran} run now, {res.skipped} already complete) in {res.wall_s:.1f} s; "
              f"wrote {res.out}/summary.csv, {res.out}/summary.h5")
        for r in res.rows:
            if r["status"] != "done":
                print(f"  {r['event']} failed: {r['error']}")
    return 1 if res.failed else 0


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised as KeyboardInterrupt so that the ensemble stops as on Ctrl-C."""

    signum = signal.SIGTERM


def _sigterm_as_interrupt(signum: int, frame: object) -> None:
    raise _Terminated()


def _cmd_config(args: argparse.Namespace) -> int:
    text = config.default_toml(args.problem)
    if args.output:
        Path(args.output).write_text(text, encoding="utf-8")
        if not args.quiet:
            print(f"wrote {args.output}")
    else:
        print(text, end="")
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from .plotting import plot_diagnostics, plot_snapshot  # (start-up time: see the imports above)

    target = Path(args.target)
    if target.is_dir() and (target / "summary.csv").exists():  # an ensemble folder
        from .plotting import plot_ensemble  # (start-up time: see the imports above)

        png, column = plot_ensemble(ensemble.read_summary(target), args.output or target / "ensemble.png",
                                    args.observable, args.x, title=target.name)
        if not args.quiet:
            print(f"wrote {png} ({column})")
        return 0
    if args.observable or args.x:
        raise ConfigError(f"--observable and --x plot an ensemble folder; {target} holds no summary.csv")
    if args.surface or args.spectra:
        return _plot_freezeout(args, target)
    if args.diagnostics:
        png = plot_diagnostics(target, args.output)
    else:
        if target.is_dir():
            snaps = sorted(target.glob("snapshot_*.h5"))
            if not snaps:
                raise ConfigError(f"no snapshot_*.h5 in {target}")
            target = snaps[-1]
        if not target.exists():
            raise ConfigError(f"no such snapshot: {target}")
        png = plot_snapshot(target, args.output, fields=args.field, resolution=args.resolution, z=args.z)
    if not args.quiet:
        print(f"wrote {png}")
    return 0


def _plot_freezeout(args: argparse.Namespace, target: Path) -> int:
    """``varsph plot RUN --surface / --spectra``: from the run's ``surface.h5``; the flow is
    taken relative to the event's participant planes (``Phi_2``, ``Phi_3`` of its initial
    snapshot), else to the x axis."""
    from .plotting import plot_spectra, plot_surface  # (start-up time: see the imports above)

    folder = target if target.is_dir() else target.parent
    path = folder / SURFACE_NAME
    if not path.exists():
        raise ConfigError(f"no {SURFACE_NAME} in {folder}: run a problem with T_sw > 0 "
                          "(gubser, heavy_ion) to record the freeze-out surface")
    surface = Surface.read(path)
    if args.surface:
        png = plot_surface(surface, args.output if args.output and not args.spectra
                           else folder / "surface.png")
        if not args.quiet:
            print(f"wrote {png}")
    if args.spectra:
        planes = {2: 0.0, 3: 0.0}
        first = folder / "snapshot_0000.h5"
        if first.exists():
            notes = load(first).config.get("notes") or {}
            planes = {n: float(notes.get(f"Phi_{n}", 0.0)) for n in (2, 3)}
        png, table = plot_spectra(surface, args.output if args.output and not args.surface
                                  else folder / "spectra.png", planes)
        if not args.quiet:
            print(f"{'hadron':<6} {'dN/dy':>10} {'<pT> GeV':>9} {'v2':>9} {'v3':>9}  (planes "
                  + ", ".join(f"Psi_{n} = {a:.4f}" for n, a in planes.items()) + ")")
            for name, row in table.items():
                print(f"{name:<6} {row['dN/dy']:10.4g} {row['mean_pT']:9.4f} {row['v2']:9.5f} "
                      f"{row['v3']:9.5f}")
            print(f"wrote {png}")
    return 0


def _cmd_glass(args: argparse.Namespace) -> int:
    n = args.n[0] if len(args.n) == 1 else args.n
    box = args.box[0] if len(args.box) == 1 else args.box
    g = cached_glass(args.dimension, n, box, kernel=args.kernel, eta=args.eta, seed=args.seed,
                     objective=args.objective, tolerance=args.tolerance, start=args.start,
                     max_iterations=args.max_iterations, cache=not args.no_cache)
    if not args.quiet:
        print(g.summary())
    if args.out:
        path = save(args.out, g)
        if not args.quiet:
            print(f"wrote {path}")
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    from .validate import publish, run_validation  # (start-up time: see the imports above)

    say = None if args.quiet else (lambda msg: print(msg, flush=True))
    if args.publish:
        report = publish(args.out or "docs", args.problems, progress=say)
    else:
        mode = "full" if args.full else "quick"
        report = run_validation(args.problems, mode, args.out or "validation", progress=say)
    if not args.quiet:
        print(f"wrote {report}")
    return 0


def _cmd_eos(args: argparse.Namespace) -> int:
    from .plotting import eos_table, plot_eos  # (start-up time: see the imports above)

    rows = eos_table(args.name, args.T, tuple(args.window))
    print(f"{'T [GeV]':>8} {'P/T^4':>10} {'e/T^4':>10} {'s/T^3':>10} {'c_s^2':>9}")
    for r in rows:
        print(f"{r['T']:8.4f} {r['p']:10.6f} {r['e']:10.6f} {r['s']:10.6f} {r['cs2']:9.6f}")
    if args.plot:
        print(f"wrote {plot_eos(args.plot, args.name, tuple(args.window))}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from .bench import SR_CASES, run_bench, run_sr_bench  # (start-up time: see the imports above)

    for n in args.n:
        if n < 64:
            raise ConfigError(f"--n must be >= 64, got {n}")
    for t in args.threads:
        if t < 1:
            raise ConfigError(f"--threads must be >= 1, got {t}")
    if args.regime == "sr":
        for d in args.dimension:
            if d not in (1, 2, 3):
                raise ConfigError(f"--dimension must be 1, 2 or 3, got {d}")
        cases = args.case or list(SR_CASES)
        for c in cases:
            if c not in SR_CASES:
                raise ConfigError(f"--case must be one of {', '.join(SR_CASES)}, got {c!r}")
        run_sr_bench(args.n, args.dimension, cases, args.threads, repeats=args.repeats,
                     json_path=args.json)
        return 0
    run_bench(args.n, args.threads, repeats=args.repeats, json_path=args.json, mode=args.mode,
              shuffle=args.shuffle, compile_times=not args.no_start_times)
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="varsph", description="Variational SPH")
    ap.add_argument("--version", action="version", version=f"varsph {__version__}")
    sub = ap.add_subparsers(dest="command")
    p = sub.add_parser("list", help="list the problems and their one-line descriptions")
    p.add_argument("-v", "--verbose", action="store_true", help="also list every parameter")
    p.set_defaults(func=_cmd_list)
    p = sub.add_parser("run", help="run a problem or a configuration file (default: the default problem)")
    p.add_argument("target", nargs="?", metavar="PROBLEM|FILE.toml",
                   help="problem name (see `varsph list`) or a TOML configuration file")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a key, as section.key or a unique bare key (repeatable)")
    p.add_argument("--out", help="output folder (default output.dir, or runs/PROBLEM)")
    p.add_argument("--restart", metavar="SNAPSHOT", help="continue the run stored in this snapshot")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress display, print nothing on success")
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("ensemble", help="run many events or a parameter sweep on Dask (docs/ensembles.md)")
    p.add_argument("config", metavar="CONFIG.toml", help="ensemble file: a run configuration and an "
                   "[ensemble] table")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler (default "
                   "$DASK_SCHEDULER_ADDRESS, else a LocalCluster)")
    p.add_argument("--workers", type=int, help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--out", help="ensemble folder (default ensemble.out, or runs/CONFIG_STEM)")
    p.add_argument("--resume", action="store_true", help="continue in a folder of an ensemble "
                   "of another configuration (events whose configuration changed run again)")
    p.add_argument("--retry-failed", action="store_true", help="run the events recorded as failed again")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress display, print nothing on success")
    p.set_defaults(func=_cmd_ensemble)
    p = sub.add_parser("glass", help="relax a periodic glass of equal-mass particles (cached on "
                       "disk; docs/initial_conditions.md), print its quality, write its positions")
    p.add_argument("dimension", type=int, help="1, 2 or 3")
    p.add_argument("n", type=int, nargs="+", help="particles per side, or one count per axis")
    p.add_argument("--box", type=float, nargs="+", default=[1.0],
                   help="box side, or one length per axis (default 1)")
    p.add_argument("--kernel", default="M4", help="M4 (default), M6, WC2, WC4, WC6 (3-D: not M4)")
    p.add_argument("--eta", type=float, help="smoothing-length parameter (default: the kernel's)")
    p.add_argument("--seed", type=int, default=1, help="seed of the start positions (default 1)")
    p.add_argument("--objective", choices=OBJECTIVES, default="pressure",
                   help="pressure (default: at rest) or density (smallest density error)")
    p.add_argument("--tolerance", type=float, help="rms force [c^2/s] (pressure, default 1e-5) "
                   "or rms density error (density, default 1e-3) to stop at")
    p.add_argument("--start", choices=STARTS, default="lattice",
                   help="jittered lattice (default) or uniform random start")
    p.add_argument("--max-iterations", type=int, default=20000, help="steps at most (default 20000)")
    p.add_argument("--no-cache", action="store_true", help="neither read nor write the cache")
    p.add_argument("--out", metavar="FILE", help="write the positions: .npy, .npz (with the "
                   "report), .txt or .csv")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=_cmd_glass)
    p = sub.add_parser("config", help="print the commented default configuration file of a problem")
    p.add_argument("problem", nargs="?", help="problem name (default: the default problem)")
    p.add_argument("-o", "--output", help="write to this file instead of standard output")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=_cmd_config)
    p = sub.add_parser("plot", help="plot a snapshot (profiles, maps, slices), a run's diagnostics, "
                       "or an ensemble's observable")
    p.add_argument("target", metavar="SNAPSHOT|RUN_DIR|ENSEMBLE_DIR",
                   help="a snapshot, a run folder (its last snapshot), or an ensemble folder")
    p.add_argument("--observable", help="ensemble: the summary column to draw (default: the "
                   "problem's first observable)")
    p.add_argument("--x", help="ensemble: draw the observable against this column (a swept "
                   "parameter, seed, ...) instead of its histogram")
    p.add_argument("--field", action="append", help="field to draw (repeatable): density, pressure, "
                   "velocity, speed, velocity_x/y/z, internal_energy, entropy, smoothing_length, ...")
    p.add_argument("--diagnostics", action="store_true", help="draw the conservation history of RUN_DIR")
    p.add_argument("--surface", action="store_true", help="draw RUN_DIR's freeze-out surface "
                   "(surface.h5): tau* and the normal's direction against r")
    p.add_argument("--spectra", action="store_true", help="pi+, K+, p spectra and v_2, v_3 from "
                   "RUN_DIR's freeze-out surface (smooth Cooper-Frye), with a table")
    p.add_argument("--resolution", type=int, default=200, help="map grid points along the longer side")
    p.add_argument("--z", type=float, help="3-D: height of the slice (default: the mid-plane)")
    p.add_argument("-o", "--output", help="PNG to write (default: next to the input)")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=_cmd_plot)
    p = sub.add_parser("validate", help="run problems at several resolutions against exact solutions")
    p.add_argument("problems", nargs="*", help="problems to validate (default: all)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="small resolutions, minutes on 2 cores (default)")
    g.add_argument("--full", action="store_true", help="large resolutions, may take hours")
    g.add_argument("--publish", action="store_true",
                   help="the accuracy tables (every weight, three resolutions, fitted orders) "
                        "written to OUT/accuracy.md (default OUT: docs), figures in OUT/accuracy/")
    p.add_argument("--out", default=None,
                   help="output folder for report.md and figures (default: validation; "
                        "with --publish: docs)")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=_cmd_validate)
    p = sub.add_parser("bench", help="time a full 3-D Newtonian step, or SR steps (--regime sr): table, JSON")
    p.add_argument("--n", type=int, nargs="+", default=[10_000, 100_000], help="particle numbers")
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="thread counts")
    p.add_argument("--repeats", type=int, default=5, help="timed steps per record (median, min)")
    p.add_argument("--json", help="write the records to this JSON file")
    p.add_argument("--mode", choices=["full", "equal"], default="full",
                   help="full step (default) or equal-work evaluation (fixed H, 1 density + 1 force pass)")
    p.add_argument("--shuffle", action="store_true", help="randomise the particle order first")
    p.add_argument("--no-start-times", action="store_true",
                   help="skip timing a first (compiling) and second (cached) start in subprocesses")
    p.add_argument("--regime", choices=["newtonian", "sr"], default="newtonian",
                   help="sr: time special-relativistic steps against the Newtonian step of the "
                   "same particles (periodic box; --dimension, --case)")
    p.add_argument("--dimension", type=int, nargs="+", default=[2, 3],
                   help="with --regime sr: dimensions (default 2 3)")
    p.add_argument("--case", action="append",
                   help="with --regime sr: baryon-ideal, entropy-ideal, baryon-dissipative or "
                   "entropy-dissipative (repeatable; default all)")
    p.set_defaults(func=_cmd_bench)
    p = sub.add_parser("eos", help="print the equation of state (what the runs read: the table "
                       "for hotqcd) and plot P/T^4, e/T^4, s/T^3, c_s^2 against T")
    p.add_argument("name", nargs="?", default="hotqcd", help="hotqcd (default) or conformal")
    p.add_argument("--T", type=float, nargs="+",
                   default=[0.08, 0.1, 0.12, 0.14, 0.15, 0.16, 0.18, 0.2, 0.25, 0.3, 0.4, 0.5],
                   help="temperatures [GeV] of the table")
    p.add_argument("--window", type=float, nargs=2, default=[0.165, 0.2], metavar=("T_A", "T_B"),
                   help="hotqcd: the join window [GeV] of hadron gas and lattice")
    p.add_argument("--plot", metavar="FILE", help="also draw the EOS into this image file")
    p.set_defaults(func=_cmd_eos)
    return ap


def _format_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                    line: str | None = None) -> str:
    return f"varsph: warning: {message}\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``varsph`` command; returns the exit status."""
    ap = build_parser()
    args = ap.parse_args(argv)
    if not getattr(args, "func", None):
        ap.print_help()
        return 0
    manage_process_heap()  # (process-wide allocator settings: this process is varsph's own)
    warnings.formatwarning = _format_warning  # (likewise: one line per warning, no source line)
    try:
        return int(args.func(args))
    except RunInterrupted as e:  # (SIGTERM, SIGINT: stopped after a step, with a restart point)
        print(f"varsph: {e}", file=sys.stderr)
        return 128 + e.signum
    except VarsphError as e:
        print(f"varsph: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("varsph: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
