"""``varsph validate``: runs problems at several resolutions against exact solutions.

For each problem a *validator* runs the problem at three or more resolutions, measures L1 errors
(VALIDATION.md definition), fitted convergence orders and conservation drifts, draws figures, and
returns a :class:`Section` of the Markdown report ``DIR/report.md``.
``quick`` settings finish in minutes on 2 cores; ``full`` ones may take hours.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import problems
from ._version import __version__
from .errors import VarsphError, unknown_name
from .exact import (
    bjorken_temperature,
    gresho_velocity,
    gubser_freezeout,
    gubser_ideal,
    sedov_shock_radius,
    sedov_solution,
)
from .formulations.milne import HBARC
from .freezeout import SwitchingSurface, compare_with_gubser, freeze_out
from .plotting import plot_state
from .problems.acoustic_wave import measure_sound_speed
from .problems.bjorken import cooling_ratio, temperatures_by_id
from .problems.gresho import azimuthal_velocity, l1_vphi
from .problems.gubser import axis_ids, errors_against_exact, profile_on_x_axis
from .problems.kelvin_helmholtz import growth_curve, growth_time
from .problems.sedov import default_t_end, shock_radius
from .problems.shock_tube import exact_profiles, l1_errors
from .problems.square import run_and_measure
from .problems.sr_acoustic_wave import measure_sound_speed as sr_measure_sound_speed
from .problems.sr_shock_tube import exact_tube, measure_wall, shell_peak
from .problems.sr_shock_tube import l1_errors as sr_l1_errors


@dataclass
class Section:
    """One problem's part of the report."""

    title: str
    tables: list[tuple[str, list[dict[str, Any]]]] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    curves: tuple[list[int], dict[str, list[float]]] | None = None
    """A study's resolutions and its error curves by label (:func:`run_study`)."""


def fitted_order(n_eff: list[float], errors: list[float]) -> float:
    """Order ``p`` of ``error ~ n_eff^(-p)`` by least squares in log-log (``n_eff`` per length)."""
    x, y = np.log(np.asarray(n_eff, float)), np.log(np.asarray(errors, float))
    return float(-np.polyfit(x, y, 1)[0])


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _drifts(sim) -> dict[str, float]:
    out = {"momentum drift": sim.log.max_drift("momentum_drift"),
           "energy drift": sim.log.max_drift("energy_drift")}
    # (a periodic box does not conserve angular momentum: its column is not a drift there)
    if sim.log.rows and "angular_momentum_drift" in sim.log.rows[-1] \
            and not sim.domain.periodic.any():
        out["ang. mom. drift"] = sim.log.max_drift("angular_momentum_drift")
    return out


def _save_figure(fig, sec: Section, path: Path) -> None:
    """Lay out ``fig``, write it to ``path`` (110 dpi), close it and list it in ``sec``."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    sec.figures.append(path)


def _convergence_figure(path: Path, title: str, n_eff, series: dict[str, list[float]]) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 4))
    for name, errs in series.items():
        ax.loglog(n_eff, errs, "o-", label=name)
    n = np.asarray(n_eff, float)
    first = next(iter(series.values()))
    for p, ls in ((1, ":"), (2, "--")):
        ax.loglog(n, first[0] * (n / n[0]) ** (-p), "k" + ls, lw=0.8, label=f"order {p}")
    ax.set_xlabel("particles per unit length")
    ax.set_ylabel("L1 error")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------- shock tube
def validate_shock_tube(mode: str, out: Path) -> Section:
    sec = Section("shock_tube (Sod, M4, equal-mass particles, t = 0.2)")
    res = [200, 400, 800] if mode == "quick" else [200, 400, 800, 1600, 3200]
    rows, last = [], None
    for nl in res:
        t0 = time.perf_counter()
        sim = problems.get("shock_tube").build(n_left=nl)
        sim.run(sim.parameters["t_end"], snapshots=0, diagnostics_every=10)
        err = l1_errors(sim)
        x = sim.state.positions[:, 0]
        plateau = sim.rates().density[(x > 0.75) & (x < 0.82)].mean()
        rows.append({"n_left": nl, "L1(rho)": err["rho"], "L1(v)": err["v"], "L1(P)": err["P"],
                     "plateau/0.26557-1": plateau / 0.26557 - 1, **_drifts(sim),
                     "wall s": time.perf_counter() - t0})
        last = sim
    n_eff = [2 * r["n_left"] for r in rows]
    order = {k: fitted_order(n_eff, [r[k] for r in rows]) for k in ("L1(rho)", "L1(v)", "L1(P)")}
    rows.append({"n_left": "order", **order})
    sec.tables.append(("Resolution study (mass weight)", rows))
    wrows = []
    nl = 400 if mode == "full" else 200
    for ref in ("mass", "number", "entropy", "energy"):
        sim = problems.get("shock_tube").build(n_left=nl, reference=ref)
        sim.run(sim.parameters["t_end"], snapshots=0, diagnostics_every=10)
        err = l1_errors(sim)
        wrows.append({"reference": ref, "n_left": nl, "L1(rho)": err["rho"], "L1(v)": err["v"],
                      "L1(P)": err["P"], **_drifts(sim)})
    sec.tables.append(("Reference weights", wrows))
    trows = []
    toro = {"rho_left": 1.0, "v_left": -2.0, "P_left": 0.4, "rho_right": 1.0, "v_right": 2.0,
            "P_right": 0.4, "t_end": 0.15}
    for boundary in ("open", "mirrored"):
        t0 = time.perf_counter()
        with warnings.catch_warnings():  # (the mirrored tube warns of its walls' waves)
            warnings.simplefilter("ignore")
            sim = problems.get("shock_tube").build(n_left=400, boundary=boundary, **toro)
        sim.run(0.15, snapshots=0, diagnostics_every=10)
        err = l1_errors(sim)
        trows.append({"boundary": boundary, "n_left": 400, "N": sim.state_size,
                      "L1(rho)": err["rho"], "L1(v)": err["v"], "L1(P)": err["P"], **_drifts(sim),
                      "wall s": time.perf_counter() - t0})
        if boundary == "open":
            toro_sim = sim
    sec.tables.append(("Toro's 123 problem (rho 1, v -2 / +2, P 0.4, t = 0.15): open ends "
                       "against the mirrored tube, whose walls start shocks at t = 0", trows))
    sec.figures.append(_tube_figure(toro_sim, out / "shock_tube_123.png",
                                    "Toro 123, open ends, n_left = 400, t = 0.15"))
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    r = last.rates()
    x = last.state.positions[:, 0]
    sel = (x >= 0.0) & (x < 1.0)  # (the tube: not its mirror image, nor the held ends)
    xs = np.linspace(0, 1, 2001)
    ex = exact_profiles(last.parameters, xs, last.state.time)
    for ax, name, val, e in zip(axes, ("density", "velocity", "pressure"),
                                (r.density, last.state.momenta[:, 0], r.pressure), ex, strict=True):
        ax.plot(x[sel], val[sel], ".", ms=2, label="varsph")
        ax.plot(xs, e, "k-", lw=0.8, label="exact")
        ax.set_xlabel("x")
        ax.set_ylabel(name)
    axes[0].legend()
    fig.suptitle(f"Sod, n_left = {last.parameters['n_left']}, t = {last.state.time:.3g}")
    _save_figure(fig, sec, out / "shock_tube_profiles.png")
    sec.figures.append(_convergence_figure(out / "shock_tube_convergence.png", "Sod", n_eff,
                                           {k: [r[k] for r in rows[:-1]] for k in order}))
    return sec


# ----------------------------------------------------------------------------- acoustic wave
def validate_acoustic_wave(mode: str, out: Path) -> Section:
    sec = Section("acoustic_wave (1-D, M4, amplitude 1e-4; L1(v) at a quarter period)")
    res = [32, 64, 128] if mode == "quick" else [32, 64, 128, 256, 512]
    rows = []
    for n in res:
        sim = problems.get("acoustic_wave").build(n=n)
        t_q = 0.25
        sim.run(t_q, snapshots=0, diagnostics_every=10)
        x0 = sim.reference_positions[sim.ids, 0]  # (by particle id)
        A, c = sim.parameters["amplitude"], 1.0
        v_ex = A * c * np.sin(2 * np.pi * x0) * np.sin(2 * np.pi * c * t_q)
        V = sim.state.amounts / sim.rates().density
        l1 = float(np.sum(V * np.abs(sim.state.momenta[:, 0] - v_ex)) / np.sum(V))
        cm, cs = measure_sound_speed(problems.get("acoustic_wave").build(n=n))
        rows.append({"n": n, "L1(v)/A": l1 / A, "c/c_s-1": cm / cs - 1, **_drifts(sim)})
    order = fitted_order(res, [r["L1(v)/A"] for r in rows])
    rows.append({"n": "order", "L1(v)/A": order})
    sec.tables.append(("Resolution study", rows))
    sec.figures.append(_convergence_figure(out / "acoustic_wave_convergence.png", "acoustic wave",
                                           res, {"L1(v)/A": [r["L1(v)/A"] for r in rows[:-1]]}))
    return sec


# ----------------------------------------------------------------------------- sedov
def validate_sedov(mode: str, out: Path) -> Section:
    sec = Section("sedov (M4, cubic lattice, E = 1, gamma = 5/3)")
    cases = [(2, 32), (2, 64), (2, 100)] if mode == "quick" else \
        [(2, 64), (2, 100), (2, 200), (3, 24), (3, 32), (3, 40), (3, 64)]
    rows, last = [], {}
    for d, n in cases:
        t0 = time.perf_counter()
        sim = problems.get("sedov").build(dimension=d, n=n)
        t_end = default_t_end(sim.parameters)
        sim.run(t_end, snapshots=0, diagnostics_every=10)
        Rs = sedov_shock_radius(t_end, gamma=sim.formulation.gamma, dimension=d)
        est = shock_radius(sim)
        rows.append({"d": d, "n": n, "N": sim.state.n, "R_front/R_s-1": est["front"] / Rs - 1,
                     "R_peak/R_s-1": est["peak"] / Rs - 1, "peak rho/4": est["peak_density"] / 4.0,
                     **_drifts(sim), "wall s": time.perf_counter() - t0})
        last[d] = sim
    sec.tables.append(("Shock radius and conservation", rows))
    plt = _plt()
    for d, sim in last.items():
        fig, ax = plt.subplots(figsize=(5.5, 4))
        r = np.sqrt((sim.state.positions**2).sum(axis=1))
        ax.plot(r, sim.rates().density, ".", ms=1, alpha=0.4, label="varsph")
        rs = np.linspace(0, 0.5, 1000)
        ax.plot(rs, sedov_solution(rs, sim.state.time, gamma=sim.formulation.gamma, dimension=d)[0],
                "k-", lw=0.8, label="similarity solution")
        ax.set_xlabel("r")
        ax.set_ylabel("density")
        ax.set_title(f"Sedov {d}-D, n = {sim.parameters['n']}, t = {sim.state.time:.3g}")
        ax.legend()
        _save_figure(fig, sec, out / f"sedov_{d}d_profile.png")
    return sec


# ----------------------------------------------------------------------------- gresho
def validate_gresho(mode: str, out: Path) -> Section:
    sec = Section("gresho (M4, hexagonal lattice, no viscosity, t = 1)")
    res = [24, 32, 48] if mode == "quick" else [32, 64, 128, 256]
    rows, last = [], None
    for n in res:
        t0 = time.perf_counter()
        sim = problems.get("gresho").build(n=n)
        sim.run(sim.parameters["t_end"], snapshots=0, diagnostics_every=10)
        rows.append({"n": n, "L1(v_phi)": l1_vphi(sim), **_drifts(sim),
                     "wall s": time.perf_counter() - t0})
        last = sim
    order = fitted_order(res, [r["L1(v_phi)"] for r in rows])
    rows.append({"n": "order", "L1(v_phi)": order})
    sec.tables.append(("Resolution study", rows))
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    r, vphi = azimuthal_velocity(last)
    ax.plot(r, vphi, ".", ms=1, alpha=0.5, label="varsph")
    rs = np.linspace(0, 0.7, 500)
    ax.plot(rs, gresho_velocity(rs), "k-", lw=0.8, label="exact")
    ax.set_xlabel("r")
    ax.set_ylabel("v_phi")
    ax.set_xlim(0, 0.7)
    ax.set_title(f"Gresho, n = {last.parameters['n']}, t = {last.state.time:.3g}")
    ax.legend()
    _save_figure(fig, sec, out / "gresho_profile.png")
    sec.figures.append(_convergence_figure(out / "gresho_convergence.png", "Gresho", res,
                                           {"L1(v_phi)": [r["L1(v_phi)"] for r in rows[:-1]]}))
    return sec


# ----------------------------------------------------------------------------- Kelvin-Helmholtz
def validate_kelvin_helmholtz(mode: str, out: Path) -> Section:
    n, t_end = (32, 1.5) if mode == "quick" else (128, 3.0)
    sec = Section(f"kelvin_helmholtz (McNally et al. 2012, n = {n}, M4, viscosity with switch)")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    rows = []
    for ref in ("mass", "entropy", "energy"):
        t0 = time.perf_counter()
        sim = problems.get("kelvin_helmholtz").build(n=n, reference=ref)
        t, a = growth_curve(sim, t_end, samples=60)
        rows.append({"reference": ref, "M(0)": a[0], f"M({t_end:g})": a[-1],
                     "growth": a[-1] / a[0], "e-fold time (t<1)": growth_time(t, a, 0.2, 1.0),
                     "wall s": time.perf_counter() - t0})
        ax.semilogy(t, a, label=ref)
    ax.set_xlabel("t")
    ax.set_ylabel("mode amplitude")
    ax.set_title(f"Kelvin-Helmholtz growth, n = {n}")
    ax.legend()
    _save_figure(fig, sec, out / "kelvin_helmholtz_growth.png")
    sec.tables.append(("Mode amplitude (linear growth time of the set-up ~1.06)", rows))
    return sec


# ----------------------------------------------------------------------------- square
def validate_square(mode: str, out: Path) -> Section:
    n, t_end = (32, 0.5) if mode == "quick" else (64, 2.0)
    sec = Section(f"square (contact in pressure equilibrium, n = {n}, t = {t_end:g}, static)")
    rows = []
    last = {}
    for ref in ("mass", "number", "entropy", "energy"):
        sim = problems.get("square").build(n=n, reference=ref)
        m = run_and_measure(sim, t_end)
        rows.append({"reference": ref, "max |v|/c (run)": m["speed_max_run"],
                     "rms |v|/c": m["speed_rms"], "max |P/P0-1|": m["pressure_max"],
                     "rms |P/P0-1|": m["pressure_rms"]})
        last[ref] = sim
    sec.tables.append(("Spurious velocity and pressure blip per reference weight", rows))
    plt = _plt()
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.8))
    for ax, (ref, sim) in zip(axes, last.items(), strict=True):
        sc = ax.scatter(sim.state.positions[:, 0], sim.state.positions[:, 1],
                        c=sim.rates().pressure, s=3, cmap="coolwarm")
        fig.colorbar(sc, ax=ax)
        ax.set_aspect("equal")
        ax.set_title(f"{ref}: pressure")
    _save_figure(fig, sec, out / "square_pressure.png")
    return sec


# ----------------------------------------------------------------------------- special relativity
def _profile_figure(path: Path, title: str, x: np.ndarray, values: dict[str, np.ndarray],
                    xs: np.ndarray, exact: dict[str, np.ndarray]) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(1, len(values), figsize=(4.4 * len(values), 3.8))
    for ax, (name, val) in zip(np.atleast_1d(axes), values.items(), strict=True):
        ax.plot(x, val, ".", ms=2, label="varsph")
        ax.plot(xs, exact[name], "k-", lw=0.8, label="exact")
        ax.set_xlabel("x")
        ax.set_ylabel(name)
    np.atleast_1d(axes)[0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _sr_tube_run(**params):
    t0 = time.perf_counter()
    sim = problems.get("sr_shock_tube").build(**params)
    sim.run(sim.parameters["t_end"], snapshots=0, diagnostics_every=10)
    err = sr_l1_errors(sim)
    row = {"n_left": params.get("n_left", 1000), "N": sim.state_size, "L1(rho)": err["rho"],
           "L1(v)": err["v"], "L1(P)": err["P"], "shell peak": shell_peak(sim), **_drifts(sim),
           "steps": sim.state.step, "wall s": time.perf_counter() - t0}
    return sim, row


def _sr_tube_figure(sim, path: Path, title: str) -> Path:
    f = sim.snapshot_fields()
    x = f["Coordinates"][:, 0]
    sel = (x >= 0.0) & (x < 1.0)
    xs = np.linspace(0.0, 1.0, 2001)
    ex = exact_tube(sim.parameters, xs, sim.state.time)
    return _profile_figure(path, title, x[sel],
                           {"density": f["Density"][sel], "velocity": f["Velocities"][sel, 0],
                            "pressure": f["Pressure"][sel]}, xs, ex)


def _tube_figure(sim, path: Path, title: str) -> Path:
    """Density, velocity and pressure of a Newtonian tube against the exact solution where it
    holds (:func:`~varsph.problems.shock_tube.exact_tube`; held particles in grey)."""
    return plot_state(sim, path, title=title, fields=["density", "velocity", "pressure"])


def validate_sr_shock_tube(mode: str, out: Path) -> Section:
    sec = Section("sr_shock_tube (Marti & Mueller 1994 problems 1 and 2, M4, SR viscosity, t = 0.4)")
    res = [250, 500, 1000] if mode == "quick" else [500, 1000, 2000, 4000, 8000]
    rows, last = [], None
    for nl in res:
        last, row = _sr_tube_run(n_left=nl)
        row["shell peak"] = row["shell peak"] / 5.071
        rows.append(row)
    order = {k: fitted_order(res, [r[k] for r in rows]) for k in ("L1(rho)", "L1(v)", "L1(P)")}
    rows.append({"n_left": "order", **order})
    for r in rows:
        if "shell peak" in r:
            r["shell peak/5.071"] = r.pop("shell peak")
    sec.tables.append(("Problem 1 (rho 10 / 1, P 13.33 / 1e-6): resolution study", rows))
    sec.figures.append(_sr_tube_figure(last, out / "sr_shock_tube_mm1.png",
                                       f"Marti-Muller 1, n_left = {last.parameters['n_left']}, t = 0.4"))
    sec.figures.append(_convergence_figure(out / "sr_shock_tube_convergence.png", "Marti-Muller 1", res,
                                           {k: [r[k] for r in rows[:-1]] for k in order}))
    mm2 = {"rho_left": 1.0, "P_left": 1000.0, "rho_right": 1.0, "P_right": 0.01}
    rows2 = []
    # the shell is 37 times denser than the gas around it (in the lab frame) and the global time
    # step follows its smoothing length: MM2 costs far more steps than MM1 at equal n_left
    for nl in ([100] if mode == "quick" else [100, 200, 400, 800]):
        last, row = _sr_tube_run(n_left=nl, **mm2)
        row["shell peak/10.42"] = row.pop("shell peak") / 10.42
        rows2.append(row)
    sec.tables.append(("Problem 2 (P 1000 / 0.01, rho 1 / 1): the thin shell", rows2))
    sec.figures.append(_sr_tube_figure(last, out / "sr_shock_tube_mm2.png",
                                       f"Marti-Muller 2, n_left = {last.parameters['n_left']}, t = 0.4"))
    rzp = {"rho_left": 1.0, "vx_left": 0.5, "P_left": 1.0, "rho_right": 0.125, "P_right": 0.1}
    rows3 = []
    for boundary, nl in (("open", 400), ("open", 800), ("mirrored", 800)):
        with warnings.catch_warnings():  # (the mirrored tube warns of its walls' waves)
            warnings.simplefilter("ignore")
            last, row = _sr_tube_run(n_left=nl, boundary=boundary, **rzp)
        row.pop("shell peak")
        x = last.state.positions[:, 0]
        row["L1(rho) |x-0.5|<=0.4"] = sr_l1_errors(last, np.abs(x - 0.5) <= 0.4)["rho"]
        rows3.append({"boundary": boundary, **row})
        if boundary == "open" and nl == 800:
            rzp_sim = last
    sec.tables.append(("Bulk motion (Rezzolla, Zanotti & Pons 2003: rho 1 / 0.125, P 1 / 0.1, "
                       "vx 0.5 / 0): open ends against the mirrored tube", rows3))
    sec.figures.append(_sr_tube_figure(rzp_sim, out / "sr_shock_tube_rzp.png",
                                       "RZP bulk-motion tube, open ends, n_left = 800, t = 0.4"))
    sec.notes.append("L1(q) = sum V |q - q_exact| / sum V over the tube [0, 1] with V = nu / N; rho is the "
                     "rest-frame density. Exact solution: `varsph.exact.sr_riemann_solution`. "
                     "The tubes have open ends (held zones in the far-field states) unless "
                     "stated.")
    return sec


def validate_sr_wall_shock(mode: str, out: Path) -> Section:
    sec = Section("sr_wall_shock (cold gas, P/rho = 1e-6, hits a wall; jump conditions)")
    W0s = [2.0, 10.0, 30.0, 100.0, 1000.0] if mode == "quick" else [2.0, 10.0, 30.0, 100.0, 150.0, 1e3, 1e4]
    rows = []
    for W0 in W0s:
        t0 = time.perf_counter()
        try:
            sim = problems.get("sr_wall_shock").build(W0=W0)
            sim.run(sim.parameters["t_end"], snapshots=0, diagnostics_every=10)
        except VarsphError as e:
            rows.append({"W0": W0, "result": f"failed: {str(e)[:80]}"})
            continue
        m = measure_wall(sim)
        rows.append({"W0": W0, "rho/rho_exact-1": m["density_error"],
                     "u/u_exact-1": m["internal_energy_error"],
                     "rho_exact": m["density_exact"], "u_exact": m["internal_energy_exact"],
                     **_drifts(sim), "wall s": time.perf_counter() - t0})
    sec.tables.append(("Post-shock state next to the wall", rows))
    return sec


def validate_sr_acoustic_wave(mode: str, out: Path) -> Section:
    sec = Section("sr_acoustic_wave (1-D, M4, amplitude 1e-4, one period): relativistic sound speed")
    rows = []
    for base in ("baryon", "entropy"):
        for n in ([100, 200] if mode == "quick" else [100, 200, 400]):
            sim = problems.get("sr_acoustic_wave").build(n=n, base=base)
            c, c_s = sr_measure_sound_speed(sim)
            rows.append({"base": base, "n": n, "c_s exact": c_s, "c measured": c, "c/c_s-1": c / c_s - 1,
                         **_drifts(sim)})
    sec.tables.append(("Measured wave speed", rows))
    return sec


# ----------------------------------------------------------------------------- Milne
def validate_bjorken(mode: str, out: Path) -> Section:
    sec = Section("bjorken (SPEC_MILNE M4: 2+1-D Milne, periodic lattice, T0 = 0.4 GeV, "
                  "conformal, tau 0.6 -> 10 fm)")
    rows = []
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for n in ([10, 20] if mode == "quick" else [10, 20, 40]):
        t0 = time.perf_counter()
        sim = problems.get("bjorken").build(n=n)
        T0 = temperatures_by_id(sim)
        taus, T_mean, worst = [sim.state.time], [float(T0.mean())], 0.0

        def record(s, taus=taus, T_mean=T_mean):
            taus.append(s.state.time)
            T_mean.append(float(s.rates().w.mean()))

        sim.run(10.0, snapshots=0, callback=record)
        worst = float(np.max(np.abs(cooling_ratio(sim, T0))))
        rows.append({"n": n, "N": sim.state.n, "steps": sim.state.step,
                     "max |T/(T(tau0)(tau0/tau)^(1/3)) - 1|": worst,
                     "offset |T(tau0)/T0 - 1|": float(np.max(np.abs(HBARC * T0 / 0.4 - 1.0))),
                     "T(10 fm) [GeV]": HBARC * T_mean[-1], **_drifts(sim),
                     "wall s": time.perf_counter() - t0})
        ax.plot(taus, HBARC * np.asarray(T_mean), "o", ms=2, label=f"varsph, {n}x{n}")
    tt = np.geomspace(0.6, 10.0, 200)
    ax.plot(tt, bjorken_temperature(0.4, 0.6, tt), "k-", lw=0.8, label="exact")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("tau [fm]")
    ax.set_ylabel("T [GeV]")
    ax.set_title("Bjorken flow: T(tau)")
    ax.legend(fontsize=8)
    _save_figure(fig, sec, out / "bjorken_T_tau.png")
    sec.tables.append(("Lattice against the exact cooling (bounds: 1e-12, 1e-3, 1e-3)", rows))
    return sec


def validate_gubser(mode: str, out: Path) -> Section:
    sec = Section("gubser (SPEC_MILNE M6, M6b: ideal Gubser flow, q = 1/fm, T_hat0 = 1.2, "
                  "R = 3 fm, h = dx/4, tau 1 -> 2 fm)")
    spacings = [0.2, 0.1, 0.05] if mode == "quick" else [0.2, 0.1, 0.05, 0.025]
    rows, profiles = [], {}
    for dx in spacings:
        t0 = time.perf_counter()
        sim = problems.get("gubser").build(dx=dx)
        sim.dt = dx / 4.0
        row: dict[str, Any] = {"dx": dx, "N": sim.state.n}
        on_axis = axis_ids(sim)
        for tau in (1.2, 1.5, 2.0):
            sim.run(tau, snapshots=0)
            e = errors_against_exact(sim)
            if tau > 1.2:
                row[f"T r<=1 tau={tau}"] = e["T_core"]
                row[f"T r=2 tau={tau}"] = e["T_ring"]
                row[f"u^r r=2 tau={tau}"] = e["u_ring"]
            if dx == 0.1 or dx == spacings[-1]:
                profiles[(dx, tau)] = profile_on_x_axis(sim, on_axis)
        row.update(_drifts(sim))
        row["wall s"] = time.perf_counter() - t0
        rows.append(row)
    key = "T r<=1 tau=2.0"
    if len(rows) >= 2:
        a, b = rows[1], rows[2] if len(rows) > 2 else rows[1]
        order = float(np.log2(a[key] / b[key])) if b is not a else float("nan")
        sec.notes.append(f"Order of the r <= 1, tau = 2 fm error between dx = {a['dx']} and "
                         f"{b['dx']}: {order:.2f} (M6b: >= 1.2; reference 1.44).")
    sec.tables.append(("Errors against the exact solution (M6 at dx = 0.1: 1.2e-2 / 3e-2, "
                       "8e-3, 6e-3; M6b at 0.05: 1.2e-2, 3e-3)", rows))
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    xs = np.linspace(-3.5, 3.5, 400)
    for (dx, tau), (x, T, ux) in sorted(profiles.items()):
        T_ex, v_ex = gubser_ideal(tau, np.abs(xs))
        mark = "." if dx == 0.1 else "+"
        axes[0].plot(x, HBARC * T, mark, ms=3, label=f"dx={dx}, tau={tau}")
        axes[1].plot(x, ux, mark, ms=3, label=f"dx={dx}, tau={tau}")
        if dx == 0.1:
            axes[0].plot(xs, HBARC * T_ex, "k-", lw=0.7)
            axes[1].plot(xs, np.sign(xs) * v_ex / np.sqrt(1 - v_ex**2), "k-", lw=0.7)
    axes[0].set_ylabel("T [GeV]")
    axes[1].set_ylabel("u^x")
    for ax in axes:
        ax.set_xlabel("x [fm] (y = 0)")
        ax.set_xlim(-3.2, 3.2)
    axes[0].legend(fontsize=7)
    fig.suptitle("Ideal Gubser flow along y = 0 (lines: exact)")
    _save_figure(fig, sec, out / "gubser_profiles.png")
    return sec


def validate_freezeout(mode: str, out: Path) -> Section:
    sec = Section("freezeout (SPEC_MILNE M11: the switching surface T_sw = 0.150 GeV of ideal Gubser "
                  "flow, q = 1/fm, T_hat0 = 1.2, h = dx/4, against the analytic isotherm)")
    spacings = [0.2, 0.1, 0.05] if mode == "quick" else [0.2, 0.1, 0.05, 0.025]
    rows, curves, dots = [], {}, None
    for dx in spacings:
        t0 = time.perf_counter()
        sim = problems.get("gubser").build(dx=dx)
        sim.dt = dx / 4.0
        interp, late = freeze_out(sim, SwitchingSurface(0.150), SwitchingSurface(0.150, late=True))
        c, cl = compare_with_gubser(interp), compare_with_gubser(late)
        rows.append({"dx": dx, "N": sim.state.n, "elements": int(interp.crossing.sum()),
                     "tau*-tau_f mean [fm]": c["tau_mean"], "max": c["tau_max"],
                     "late: mean": cl["tau_mean"], "late: max": cl["tau_max"],
                     "pi+ ratio-1 min": c["ratio_min"], "max ": c["ratio_max"],
                     "late: min": cl["ratio_min"], "late: max ": cl["ratio_max"],
                     "normal": c["normal_median"], "identity": max(c["entropy"], cl["entropy"]),
                     "wall s": time.perf_counter() - t0})
        curves[dx] = (c["pT"], c["ratio"], cl["ratio"])
        if dx == 0.1:
            cross = interp.select(interp.crossing)
            dots = (np.hypot(cross.x, cross.y), cross.tau, c["r0"])
    sec.tables.append(("Crossing times, pi+ spectrum dN/(dy pT dpT) over pT = 0.25-3 GeV against "
                       "the analytic isotherm's, the normal's direction (median |dSigma_r/dSigma_tau "
                       "- exact|) and the entropy identity |sum s u.dSigma - sum nu| / sum nu, "
                       "interpolated and one step late (M11 at dx = 0.1: |mean| <= 5e-3 fm, "
                       "|ratio - 1| <= 5e-3, identity <= 1e-12)", rows))
    sec.notes.append("The one-step-late surface (what codes that write the state after the crossing "
                     "give) is about one time step h late on average and tilts the spectrum: too "
                     "high at large p_T.")
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    if dots is not None:
        r, tau, r0 = dots
        rs = np.linspace(0.0, r0, 200)
        axes[0].plot(r, tau, ".", ms=2, label="SPH elements, dx = 0.1")
        axes[0].plot(rs, gubser_freezeout(rs, 0.150 / HBARC)[0], "k-", lw=0.8, label="analytic")
        axes[0].set_xlabel("r* [fm]")
        axes[0].set_ylabel("tau* [fm]")
        axes[0].legend(fontsize=8)
    for dx, (pT, ratio, ratio_late) in sorted(curves.items()):
        line = axes[1].plot(pT, ratio - 1.0, "-", label=f"dx={dx}")[0]
        axes[1].plot(pT, ratio_late - 1.0, "--", color=line.get_color(), label=f"dx={dx}, late")
    axes[1].axhline(0.0, color="k", lw=0.5)
    axes[1].set_xlabel("p_T [GeV]")
    axes[1].set_ylabel("pi+ spectrum / analytic - 1")
    axes[1].legend(fontsize=7)
    fig.suptitle("Freeze-out of ideal Gubser flow at T_sw = 0.150 GeV")
    _save_figure(fig, sec, out / "freezeout.png")
    return sec


VALIDATORS: dict[str, Callable[[str, Path], Section]] = {
    "shock_tube": validate_shock_tube,
    "sedov": validate_sedov,
    "gresho": validate_gresho,
    "kelvin_helmholtz": validate_kelvin_helmholtz,
    "square": validate_square,
    "acoustic_wave": validate_acoustic_wave,
    "sr_shock_tube": validate_sr_shock_tube,
    "sr_wall_shock": validate_sr_wall_shock,
    "sr_acoustic_wave": validate_sr_acoustic_wave,
    "bjorken": validate_bjorken,
    "gubser": validate_gubser,
    "freezeout": validate_freezeout,
}


# ----------------------------------------------------------------------------- publish
@dataclass
class Study:
    """A resolution study of one problem for every reference weight (:func:`publish`).

    ``build(weight, n)`` builds the run at resolution ``n``, ``measure(sim)`` gives its errors
    ``{name: L1}``; ``n_eff(n)`` is the particle count per unit length the orders are fitted
    against."""

    title: str
    problem: str
    resolutions: list[int]
    weights: list[str]
    build: Callable[[str, int], Any]
    measure: Callable[[Any], dict[str, float]]
    n_eff: Callable[[int], float] = float
    t_end: Callable[[Any], float] | None = None
    note: str = ""


def _gresho_l1(sim) -> dict[str, float]:
    """Gresho's L1(v_phi): volume-weighted over every particle (``l1_vphi``) and per particle
    over ``0.02 < r < 0.6`` (as SWIFT's convergence scripts measure it)."""
    r, vphi = azimuthal_velocity(sim)
    sel = (r > 0.02) & (r < 0.6)
    return {"L1(v_phi)": l1_vphi(sim),
            "L1(v_phi) 0.02<r<0.6": float(np.mean(np.abs(vphi[sel] - gresho_velocity(r[sel]))))}


def acoustic_wave_l1(sim) -> dict[str, float]:
    """``L1(v) / A`` of the acoustic wave at its run time, by particle id."""
    t = sim.state.time
    x0 = sim.reference_positions[sim.ids, 0]
    A = sim.parameters["amplitude"]
    v_ex = A * np.sin(2 * np.pi * x0) * np.sin(2 * np.pi * t)
    V = sim.state.amounts / sim.rates().density
    return {"L1(v)/A": float(np.sum(V * np.abs(sim.state.momenta[:, 0] - v_ex)) / np.sum(V)) / A}


def _sr_l1(sim) -> dict[str, float]:
    err = sr_l1_errors(sim)
    return {"L1(rho)": err["rho"], "L1(v)": err["v"], "L1(P)": err["P"]}


def _sod_l1(sim) -> dict[str, float]:
    err = l1_errors(sim)
    return {"L1(rho)": err["rho"], "L1(v)": err["v"], "L1(P)": err["P"]}


def _get(name: str, **params):
    return problems.get(name).build(**params)


_TORO_123 = {"rho_left": 1.0, "v_left": -2.0, "P_left": 0.4, "rho_right": 1.0, "v_right": 2.0,
             "P_right": 0.4, "t_end": 0.15}
_RZP = {"rho_left": 1.0, "vx_left": 0.5, "P_left": 1.0, "rho_right": 0.125, "P_right": 0.1}


STUDIES: dict[str, Study] = {
    "shock_tube": Study(
        "shock_tube: Sod (M4, open ends, t = 0.2)", "shock_tube", [200, 400, 800],
        ["mass", "number", "entropy", "energy"],
        lambda w, n: _get("shock_tube", n_left=n, reference=w), _sod_l1,
        n_eff=lambda n: 2.0 * n,
        note="L1 over the tube [0, 1] weighted by V = m / rho; orders against the particles per "
             "unit length of the left state."),
    "acoustic_wave": Study(
        "acoustic_wave (1-D, M4, amplitude 1e-4, a quarter period)", "acoustic_wave",
        [32, 64, 128], ["mass", "number", "entropy", "energy"],
        lambda w, n: _get("acoustic_wave", n=n, reference=w), acoustic_wave_l1,
        t_end=lambda sim: 0.25),
    "gresho": Study(
        "gresho (2-D, M4, hexagonal lattice, no viscosity, t = 1)", "gresho", [24, 32, 48],
        ["mass", "number", "entropy", "energy"],
        lambda w, n: _get("gresho", n=n, reference=w), _gresho_l1),
    "sr_shock_tube": Study(
        "sr_shock_tube: Marti-Muller 1 (M4, SR viscosity, open ends, t = 0.4)", "sr_shock_tube",
        [250, 500, 1000], ["base", "energy"],
        lambda w, n: _get("sr_shock_tube", n_left=n, reference=w), _sr_l1,
        note="The weight entropy_weighted needs ideal flow (the entropy form): it is not run "
             "with viscosity."),
    "toro_123": Study(
        "shock_tube: Toro's 123 problem (rho 1, v -2 / +2, P 0.4, M4, open ends, t = 0.15)",
        "shock_tube", [200, 400, 800], ["mass", "number", "entropy", "energy"],
        lambda w, n: _get("shock_tube", n_left=n, reference=w, **_TORO_123), _sod_l1,
        n_eff=lambda n: 2.0 * n,
        note="Two rarefactions with a near vacuum (rho 0.0219) between them, through the open "
             "ends (the mirrored tube's walls make it a different problem: L1(rho) 0.62 at "
             "n_left = 400)."),
    "sr_bulk_motion": Study(
        "sr_shock_tube with bulk motion (Rezzolla, Zanotti & Pons 2003: rho 1 / 0.125, P 1 / "
        "0.1, vx 0.5 / 0; M4, SR viscosity, open ends, t = 0.4)", "sr_shock_tube",
        [200, 400, 800], ["base", "energy"],
        lambda w, n: _get("sr_shock_tube", n_left=n, reference=w, **_RZP),
        lambda sim: {**_sr_l1(sim), "L1(rho) |x-0.5|<=0.4": sr_l1_errors(
            sim, np.abs(sim.state.positions[:, 0] - 0.5) <= 0.4)["rho"]},
        note="The mirrored tube's wall starts a rarefaction into the moving state at t = 0 "
             "(L1(rho) 0.16 over |x - 0.5| <= 0.4 at n_left = 800)."),
}
"""What ``varsph validate --publish`` measures: one table per problem, every weight, three
resolutions and the fitted orders (issue "accuracy", item 5)."""


def run_study(study: Study, resolutions: list[int] | None = None,
              progress: Callable[[str], None] | None = None) -> Section:
    """Run ``study`` (at ``resolutions``, default its own) and return its section: one row per
    weight and resolution, then one row of fitted orders per weight, and a convergence figure
    (added by :func:`publish`)."""
    res = list(resolutions or study.resolutions)
    sec = Section(study.title)
    rows: list[dict[str, Any]] = []
    curves: dict[str, list[float]] = {}
    for w in study.weights:
        errs: list[dict[str, float]] = []
        for n in res:
            t0 = time.perf_counter()
            sim = study.build(w, n)
            t_end = study.t_end(sim) if study.t_end else sim.parameters["t_end"]
            sim.run(t_end, snapshots=0, diagnostics_every=10)
            e = study.measure(sim)
            errs.append(e)
            rows.append({"weight": w, "n": n, **e, **_drifts(sim),
                         "wall s": time.perf_counter() - t0})
            if progress:
                progress(f"{study.problem} {w} n={n}: " + ", ".join(f"{k} {v:.3e}"
                                                                   for k, v in e.items()))
        if len(res) > 1:
            n_eff = [study.n_eff(n) for n in res]
            rows.append({"weight": w, "n": "order",
                         **{k: fitted_order(n_eff, [e[k] for e in errs]) for k in errs[0]}})
        first = next(iter(errs[0]))
        curves[f"{first}, {w}"] = [e[first] for e in errs]
    sec.tables.append((f"L1 errors at {len(res)} resolutions and the fitted orders", rows))
    if study.note:
        sec.notes.append(study.note)
    sec.curves = (res, curves)
    return sec


def publish(out: str | Path = "docs", names: list[str] | None = None, quick: bool = False,
            progress: Callable[[str], None] | None = None) -> Path:
    """``varsph validate --publish``: the accuracy tables of :data:`STUDIES` (``names``,
    default all; ``quick``: the two smallest resolutions) written to ``out/accuracy.md`` with
    their figures in ``out/accuracy/``; returns the Markdown file's path."""
    import platform

    import numba

    names = list(names) if names else list(STUDIES)
    for n in names:
        if n not in STUDIES:
            raise unknown_name("problem to publish", n, STUDIES)
    out = Path(out)
    figs = out / "accuracy"
    figs.mkdir(parents=True, exist_ok=True)
    sections = []
    for n in names:
        st = STUDIES[n]
        sec = run_study(st, st.resolutions[:2] if quick else None, progress)
        res, curves = sec.curves
        sec.figures.append(_convergence_figure(figs / f"{n}_convergence.png", st.title, res,
                                               curves))
        sections.append(sec)
    path = out / "accuracy.md"
    head = ["# Accuracy", "",
            "L1 errors against the exact solutions at three resolutions and their fitted "
            "orders, for every reference weight. Written by `varsph validate --publish` "
            f"(varsph {__version__}, numba {numba.__version__}, numpy {np.__version__}, "
            f"Python {platform.python_version()}, {platform.machine()}, "
            f"{time.strftime('%Y-%m-%d')}); "
            "the tests assert bounds at the smallest resolutions (tests/test_accuracy.py).", ""]
    write_report(sections, path, "publish", head=head, figure_dir=figs.name)
    return path


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3e}" if (v != 0 and (abs(v) < 1e-2 or abs(v) >= 1e4)) else f"{v:.4g}"
    return str(v)


def write_report(sections: list[Section], path: Path, mode: str, head: list[str] | None = None,
                 figure_dir: str = "") -> Path:
    """Write the Markdown report with one table per section and its figures (``head``: the
    lines it starts with; ``figure_dir``: the figures' folder relative to ``path``)."""
    lines = head or [f"# varsph validation report ({mode})", "", f"varsph {__version__}", ""]
    for sec in sections:
        lines += [f"## {sec.title}", ""]
        for caption, rows in sec.tables:
            keys: list[str] = []
            for r in rows:
                keys += [k for k in r if k not in keys]
            lines += [f"**{caption}**", "", "| " + " | ".join(keys) + " |",
                      "|" + "---|" * len(keys)]
            for r in rows:
                lines.append("| " + " | ".join(_fmt(r.get(k, "")) for k in keys) + " |")
            lines.append("")
        lines += sec.notes + [""] if sec.notes else []
        for fig in sec.figures:
            rel = f"{figure_dir}/{fig.name}" if figure_dir else fig.name
            lines += [f"![{fig.stem}]({rel})", ""]
    path.write_text("\n".join(lines))
    return path


def run_validation(names: list[str] | None, mode: str, out: str | Path,
                   progress: Callable[[str], None] | None = None) -> Path:
    """Run the validators ``names`` (default: all) and write ``out/report.md``; returns its path."""
    names = list(names) if names else list(VALIDATORS)
    for n in names:
        if n not in VALIDATORS:
            raise unknown_name("problem to validate", n, VALIDATORS)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sections = []
    for n in names:
        t0 = time.perf_counter()
        sections.append(VALIDATORS[n](mode, out))
        if progress:
            progress(f"{n}: done in {time.perf_counter() - t0:.0f} s")
        write_report(sections, out / "report.md", mode)
    return out / "report.md"
