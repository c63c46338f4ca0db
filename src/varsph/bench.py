"""Throughput of a full Newtonian step (``varsph bench``; benchmarks, never tests), and of a
special-relativistic step against the Newtonian one (``varsph bench --regime sr``,
:func:`bench_sr_steps`).

A 3-D periodic box on a perturbed cubic lattice (about 57 neighbours with M4 and eta = 2.4), ideal
gas at rest with small random velocities, artificial viscosity and conductivity with the switch.
Each record times ``repeats`` steps after a warm-up step: smoothing-length solve with the pair
search, density/EOS, force with dissipation, time step and integrator update. The thread counts
of one size run on one box and take turns step by step, so that their ratio is measured under
the same machine load. ``peak_rss_bytes`` is the process's peak so far (sizes run in the
order given; give the largest last, or alone).

Mode ``"equal"`` is the equal-work comparison with other codes (``benchmarks/pysph_compare.py``):
fixed ``H``, one neighbour search (cell grid), one density pass and one force pass (ideal gas with Monaghan
viscosity, no conduction, no switch) per evaluation, fixed time step.

Per-phase times come from the phases the engine marks (:mod:`varsph.engine.phases`: ``neighbours``:
spatial sort, pair search and neighbour lists; ``smoothing``: the kernel sums of the H solve and
the density; ``force``: the force pass; ``timestep``: the signal-speed pass), recorded while the
timed steps run; ``other`` is the rest of the step (EOS, integrator, numpy work). ``pairs`` counts the
pairs within ``max(H_a, H_b)`` (each once; the gather passes visit each from both sides).

``steal_fraction`` is the share of the machine's CPU time (all CPUs, idle included, as ``top``'s
``st``) that a virtual machine's host took for other work while the steps of that size ran
(Linux ``/proc/stat``; ``None`` where it cannot be read). Where it is more than a few percent,
the host's load, not the code, sets the ratio between thread counts.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from ._version import __version__
from .engine.evaluation import evaluate
from .engine.memory import manage_process_heap
from .engine.phases import recording
from .engine.threads import set_threads
from .integrators import SRHeun
from .problems import lattice
from .simulation import Simulation

PHASES = ("neighbours", "smoothing", "force", "timestep", "other")
"""Phase names of a record's ``phases`` (seconds per step, medians over the timed steps)."""


def _cpu_jiffies(stat: str | os.PathLike[str] = "/proc/stat") -> tuple[int, int] | None:
    """``(steal, total)`` CPU time of all CPUs so far, in clock ticks (Linux ``/proc/stat``:
    user, nice, system, idle, iowait, irq, softirq, steal), or ``None``; ``stat``: the file
    read (a copy of ``/proc/stat``, or another machine's)."""
    try:
        with open(stat) as f:
            fields = f.readline().split()
        ticks = [int(v) for v in fields[1:9]]
    except (OSError, ValueError):
        return None
    if fields[:1] != ["cpu"] or len(ticks) < 8:
        return None
    return ticks[7], sum(ticks)


def _steal_fraction(before: tuple[int, int] | None, after: tuple[int, int] | None) -> float | None:
    """The share of CPU time stolen between two :func:`_cpu_jiffies` readings (``None`` if
    either is missing or no tick passed)."""
    if before is None or after is None or after[1] <= before[1]:
        return None
    return max(0, after[0] - before[0]) / (after[1] - before[1])


def _peak_rss_bytes() -> int:
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024  # Linux: KiB


def make_box(n: int, seed: int = 0, shuffle: bool = False) -> tuple[np.ndarray, np.ndarray, int]:
    """Positions and velocities of the benchmark box: ``side**3 ~ n`` particles in ``[0, 1)^3``.

    ``shuffle`` randomises the particle order (as after a long run without re-sorting).
    """
    side = max(4, int(round(n ** (1.0 / 3.0))))
    N = side**3
    rng = np.random.default_rng(seed)
    pos = lattice.cubic([side] * 3, np.zeros(3), np.ones(3))
    pos = np.mod(pos + rng.uniform(-0.1, 0.1, pos.shape) / side, 1.0)
    vel = rng.normal(0.0, 0.01, pos.shape)
    if shuffle:
        perm = rng.permutation(N)
        pos, vel = pos[perm], vel[perm]
    return np.ascontiguousarray(pos), np.ascontiguousarray(vel), N


def _versions() -> dict[str, str]:
    import numba

    return {"varsph": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__}


def bench_step(n: int, threads: int, repeats: int = 5, seed: int = 0, mode: str = "full",
               shuffle: bool = False) -> dict[str, Any]:
    """Time ``repeats`` steps (``mode="full"``) or evaluations (``"equal"``) of an ``n``-particle box."""
    return bench_steps(n, [threads], repeats, seed, mode, shuffle)[0]


def bench_steps(n: int, threads: list[int], repeats: int = 5, seed: int = 0, mode: str = "full",
                shuffle: bool = False) -> list[dict[str, Any]]:
    """One record per thread count in ``threads``, all timed on one ``n``-particle box.

    The thread counts take turns step by step (round robin), so a slow phase of a shared machine
    hits them alike and their ratio is measured on equal terms. Each count gets a warm-up step
    first. Steps at different thread counts differ only at rounding level.
    """
    if mode not in ("full", "equal"):
        raise ValueError(f"mode must be 'full' or 'equal', got {mode!r}")
    threads = list(dict.fromkeys(int(t) for t in threads))  # (each count once, in order)
    if not threads or min(threads) < 1:
        raise ValueError(f"threads must be a non-empty list of positive counts, got {threads!r}")
    repeats = max(1, int(repeats))
    manage_process_heap()  # (as `varsph run` does: a benchmark's process is varsph's own)
    pos, vel, N = make_box(n, seed, shuffle)
    t0 = time.perf_counter()
    set_threads(threads[0])
    if mode == "full":
        sim = Simulation.from_arrays(pos, vel, 1.0 / N, 1.5, dimension=3, box=np.ones(3),
                                     periodic=True, dissipation=True)
        work = sim.step
    else:
        H = np.full(N, 2.4 / round(N ** (1.0 / 3.0)))
        sim = Simulation.from_arrays(pos, vel, 1.0 / N, 1.5, dimension=3, box=np.ones(3),
                                     periodic=True, fixed_h=True, smoothing_length=H,
                                     dissipation={"switch": False, "alpha_u": 0.0}, dt=1e-4)

        sim.sort_particles()  # (in cell order, as a run's first step puts them)

        def work():
            evaluate(sim.formulation, sim.domain, sim.state, sim.state.time)
    del pos, vel
    setup = {}  # (the first count: set-up and first step; the others: their first step)
    for t in threads:
        set_threads(t)
        work()  # warm-up (and compilation on a first start)
        setup[t] = time.perf_counter() - t0
        t0 = time.perf_counter()
    times: dict[int, list[float]] = {t: [] for t in threads}
    phases: dict[int, list[dict[str, float]]] = {t: [] for t in threads}
    cpu0 = _cpu_jiffies()
    for _ in range(repeats):
        for t in threads:
            set_threads(t)
            acc: dict[str, float] = {}
            with recording(acc):
                start = time.perf_counter()
                work()
                dt = time.perf_counter() - start
            times[t].append(dt)
            acc["other"] = max(0.0, dt - sum(acc.values()))
            phases[t].append(acc)
    steal = _steal_fraction(cpu0, _cpu_jiffies())
    rss = _peak_rss_bytes()
    pairs = sim.integrator.step_rates(sim.formulation, sim.domain, sim.state).smoothing.n_pairs
    records = []
    for t in threads:
        med = float(np.median(times[t]))
        records.append({
            "n": N,
            "threads": t,
            "mode": mode,
            "shuffled": bool(shuffle),
            "repeats": repeats,
            "interleaved_with": [u for u in threads if u != t],
            "step_median_s": med,
            "step_min_s": float(np.min(times[t])),
            "step_times_s": [float(x) for x in times[t]],
            "particle_updates_per_s": N / med,
            "particle_updates_per_s_best": N / float(np.min(times[t])),
            "pairs_per_s": pairs / med,
            "pairs": pairs,
            "neighbours_per_particle": 2.0 * pairs / N,
            "peak_rss_bytes": rss,
            "peak_rss_bytes_per_particle": rss / N,
            "setup_and_first_step_s": setup[t],
            "steal_fraction": steal,
            "phases": {p: float(np.median([ph.get(p, 0.0) for ph in phases[t]])) for p in PHASES},
            "versions": _versions(),
        })
    return records


SR_CASES = ("baryon-ideal", "entropy-ideal", "baryon-dissipative", "entropy-dissipative",
            "baryon-ideal-heun", "entropy-ideal-heun")
"""Cases of :func:`bench_sr_steps`: the base (``baryon``: Gamma-law gas, ``K = 1``; ``entropy``:
the conformal gas) and the flow (``ideal``: generalised leapfrog; ``dissipative``: SR
viscosity and conduction with the switch, Heun's method; ``ideal-heun``: ideal flow with the
explicit Heun's method instead of the generalised leapfrog)."""


def make_sr_box(n: int, dimension: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, int]:
    """Positions and three-velocities of the SR benchmark box: ``side**d ~ n`` particles on a
    perturbed lattice in the periodic ``[0, 1)^d``, velocities ``N(0, 0.05)`` per axis [c]."""
    side = max(4, int(round(n ** (1.0 / dimension))))
    rng = np.random.default_rng(seed)
    pos = lattice.cubic([side] * dimension, np.zeros(dimension), np.ones(dimension))
    pos = np.mod(pos + rng.uniform(-0.1, 0.1, pos.shape) / side, 1.0)
    vel = rng.normal(0.0, 0.05, pos.shape)
    return np.ascontiguousarray(pos), np.ascontiguousarray(vel), pos.shape[0]


def bench_sr_steps(n: int, dimension: int = 2, case: str = "baryon-ideal", threads: int = 1,
                   repeats: int = 5, seed: int = 0) -> dict[str, Any]:
    """Time ``repeats`` special-relativistic steps (after a warm-up step) of a ``dimension``-D
    periodic box of ``n`` particles (:func:`make_sr_box`, equal ``nu``, M4), and a Newtonian
    step (ideal gas, no dissipation) of the same particles, taking turns step by step.

    The record gives both medians and their ratio, and per SR step the density evaluations
    (H solve or reused smoothing, with the primitive recovery) and force passes, and for the
    generalised leapfrog the iterations of its kick and drift fixed points (medians).
    """
    if case not in SR_CASES:
        raise ValueError(f"case must be one of {SR_CASES}, got {case!r}")
    base, flow, *explicit = case.split("-")
    manage_process_heap()
    set_threads(int(threads))
    pos, vel, N = make_sr_box(n, dimension, seed)
    box = np.ones(dimension)
    sr = Simulation.from_primitives(pos, vel, np.full(N, 1.0 / N), dimension=dimension,
                                    K=np.ones(N) if base == "baryon" else None,
                                    box=box, periodic=True, base=base,
                                    dissipation=flow == "dissipative",
                                    integrator=SRHeun() if explicit else None)
    newt = Simulation.from_arrays(pos, vel, 1.0 / N, 1.5, dimension=dimension, box=box,
                                  periodic=True)
    form = sr.formulation
    sr.step()  # (warm-up, compilation on a first start)
    newt.step()
    t_sr, t_nw, evals, forces, kick, drift = [], [], [], [], [], []
    for _ in range(max(1, int(repeats))):
        e0, f0 = form.density_evaluations, form.force_passes
        t = time.perf_counter()
        sr.step()
        t_sr.append(time.perf_counter() - t)
        evals.append(form.density_evaluations - e0)
        forces.append(form.force_passes - f0)
        its = getattr(sr.integrator, "iterations", None)
        if its is not None:
            kick.append(its[0])
            drift.append(its[1])
        t = time.perf_counter()
        newt.step()
        t_nw.append(time.perf_counter() - t)
    med, med_n = float(np.median(t_sr)), float(np.median(t_nw))
    return {
        "regime": "sr", "case": case, "dimension": dimension, "n": N, "threads": int(threads),
        "repeats": len(t_sr), "integrator": sr.integrator.name,
        "step_median_s": med, "step_times_s": t_sr, "particle_updates_per_s": N / med,
        "newtonian_step_median_s": med_n, "sr_over_newtonian": med / med_n,
        "density_evaluations_per_step": float(np.median(evals)),
        "force_passes_per_step": float(np.median(forces)),
        "kick_iterations": float(np.median(kick)) if kick else None,
        "drift_iterations": float(np.median(drift)) if drift else None,
        "versions": _versions(),
    }


def run_sr_bench(sizes: list[int], dimensions: list[int], cases: list[str], threads: list[int],
                 repeats: int = 5, json_path: str | Path | None = None,
                 quiet: bool = False) -> list[dict[str, Any]]:
    """:func:`bench_sr_steps` for every size, dimension, case and thread count; prints a table
    and optionally writes the records as JSON."""
    say = (lambda *a, **k: None) if quiet else print
    say(f"{'N':>8} {'d':>1} {'case':>19} {'thr':>3} {'SR [s]':>8} {'Newt [s]':>8} {'ratio':>6} "
        f"{'updates/s':>10} {'evals':>5} {'forces':>6} {'kick':>4} {'drift':>5}")
    records = []
    for n in sizes:
        for d in dimensions:
            for case in cases:
                for t in threads:
                    r = bench_sr_steps(n, d, case, t, repeats)
                    records.append(r)
                    k = "-" if r["kick_iterations"] is None else f"{r['kick_iterations']:.0f}"
                    dr = "-" if r["drift_iterations"] is None else f"{r['drift_iterations']:.0f}"
                    say(f"{r['n']:>8} {d:>1} {case:>19} {t:>3} {r['step_median_s']:>8.4f} "
                        f"{r['newtonian_step_median_s']:>8.4f} {r['sr_over_newtonian']:>6.2f} "
                        f"{r['particle_updates_per_s']:>10.3e} "
                        f"{r['density_evaluations_per_step']:>5.0f} "
                        f"{r['force_passes_per_step']:>6.0f} {k:>4} {dr:>5}", flush=True)
    v = _versions()
    say(f"python {v['python']}, numpy {v['numpy']}, numba {v['numba']}, varsph {v['varsph']}; "
        "regime sr (ratio: SR step over the Newtonian step of the same particles)")
    if json_path is not None:
        Path(json_path).write_text(json.dumps(records, indent=2))
    return records


_START_SCRIPT = """
import time, sys
t0 = time.perf_counter()
import numpy as np
from varsph.bench import make_box
from varsph import Simulation
pos, vel, N = make_box(4096)
sim = Simulation.from_arrays(pos, vel, 1.0 / N, 1.5, dimension=3, box=np.ones(3), periodic=True,
                             dissipation=True)
sim.step()
print(time.perf_counter() - t0)
"""


def start_times(cache_dir: str | Path | None = None) -> dict[str, float]:
    """Seconds from interpreter start to the end of the first step of a small box, in a fresh
    numba cache (``first_start_s``: everything compiles) and again (``second_start_s``: cached).
    """
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir or tmp))
        src = str(Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
        out = {}
        for key in ("first_start_s", "second_start_s"):
            t = time.perf_counter()
            res = subprocess.run([sys.executable, "-c", _START_SCRIPT], env=env, capture_output=True,
                                 text=True, check=True)
            out[key] = time.perf_counter() - t
            out[key.removesuffix("_s") + "_step_s"] = float(res.stdout.strip().splitlines()[-1])
        return out


def run_bench(sizes: list[int], threads: list[int], repeats: int = 5,
              json_path: str | Path | None = None, mode: str = "full", shuffle: bool = False,
              compile_times: bool = False, quiet: bool = False) -> list[dict[str, Any]]:
    """Benchmark every ``(n, threads)`` pair, print a table, optionally write JSON records.

    With ``compile_times`` each record also carries ``start_times`` (see :func:`start_times`).
    """
    records = []
    starts = start_times() if compile_times else None
    say = (lambda *a, **k: None) if quiet else print
    say(f"{'N':>9} {'thr':>3} {'med [s]':>8} {'min [s]':>8} {'updates/s':>10} {'pairs/s':>10} "
        f"{'B/part':>7} {'steal':>5}  " + " ".join(f"{p:>9}" for p in PHASES))
    for n in sizes:
        for r in bench_steps(n, threads, repeats=repeats, mode=mode, shuffle=shuffle):
            t = r["threads"]
            if starts is not None:
                r["start_times"] = starts
            records.append(r)
            ph = " ".join(f"{r['phases'][p]:>9.4f}" for p in PHASES)
            st = "-" if r["steal_fraction"] is None else f"{100 * r['steal_fraction']:.0f}%"
            say(f"{r['n']:>9} {t:>3} {r['step_median_s']:>8.4f} {r['step_min_s']:>8.4f} "
                f"{r['particle_updates_per_s']:>10.3e} {r['pairs_per_s']:>10.3e} "
                f"{r['peak_rss_bytes_per_particle']:>7.0f} {st:>5}  {ph}", flush=True)
    if starts is not None:
        say(f"start to first step: first start {starts['first_start_s']:.1f} s (compiling), "
            f"second start {starts['second_start_s']:.1f} s (cached)")
    v = _versions()
    say(f"python {v['python']}, numpy {v['numpy']}, numba {v['numba']}, varsph {v['varsph']}; "
        f"mode {mode}{', shuffled order' if shuffle else ''}")
    if json_path is not None:
        Path(json_path).write_text(json.dumps(records, indent=2))
    return records
