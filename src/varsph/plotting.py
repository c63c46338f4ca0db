"""Figures: 1-D profiles with the exact solution, 2-D maps and 3-D slices by SPH interpolation,
and the conservation history of a run (``varsph plot``).

Maps interpolate a field ``f`` to grid points ``r`` with the normalised SPH sum
``f(r) = sum_b V_b f_b W(|r - r_b|, H_b) / sum_b V_b W(|r - r_b|, H_b)`` (``V_b = m_b / rho_b``),
which reproduces a constant field exactly; a 3-D slice evaluates the same sum on a plane.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numba as nb
import numpy as np

from . import problems
from .diagnostics import DiagnosticsLog
from .engine.kernels import kernel_all, kernel_id
from .errors import ConfigError, unknown_name
from .freezeout import Surface
from .io import Snapshot, load
from .physics.cooper_frye import HADRONS
from .physics.eos import HBARC, ConformalGas
from .physics.qcd_eos import JOIN_WINDOW, hadron_gas, hotqcd, qcd_eos

if TYPE_CHECKING:  # pragma: no cover
    from .simulation import Simulation

FIELD_ALIASES = {
    "density": "Density", "pressure": "Pressure", "internal_energy": "InternalEnergy",
    "smoothing_length": "SmoothingLength", "entropy": "Entropy", "sound_speed": "SoundSpeed",
    "mass": "Masses", "volume_weight": "VolumeWeight", "lorentz_factor": "LorentzFactor",
    "lab_density": "LabDensity", "temperature": "Temperature",
}
"""Field names ``varsph plot --field`` accepts, besides ``velocity``, ``velocity_x/y/z``, ``speed``."""


@dataclass
class _Frame:
    """What a figure needs, from a live simulation or a snapshot."""

    dimension: int
    time: float
    positions: np.ndarray
    velocities: np.ndarray
    fields: dict[str, np.ndarray]
    lower: np.ndarray
    upper: np.ndarray
    periodic: np.ndarray
    kernel: str
    parameters: dict[str, Any]

    def field(self, name: str) -> np.ndarray:
        d = self.dimension
        if name in ("velocity", "velocity_x") and (d == 1 or name == "velocity_x"):
            return self.velocities[:, 0]
        if name in ("velocity", "speed"):
            return np.sqrt(np.sum(self.velocities**2, axis=1))
        if name in ("velocity_y", "velocity_z"):
            k = "xyz".index(name[-1])
            if k >= d:
                raise ConfigError(f"field {name!r} needs a {k + 1}-D run, this one is {d}-D")
            return self.velocities[:, k]
        key = FIELD_ALIASES.get(name, name)
        if key not in self.fields:
            known = sorted([*FIELD_ALIASES, "velocity", "speed", "velocity_x", "velocity_y", "velocity_z"])
            raise unknown_name("field", name, known)
        return self.fields[key]


def _frame_from_sim(sim: Simulation) -> _Frame:
    fields = sim.snapshot_fields()
    dom = sim.domain
    return _Frame(dom.dimension, sim.state.time, fields["Coordinates"], fields["Velocities"], fields,
                  dom.lower, dom.upper, dom.periodic, sim.formulation.kernel.name, dict(sim.parameters))


def _frame_from_snapshot(snap: Snapshot) -> _Frame:
    dom = snap.config.get("domain", {})
    d = snap.dimension
    lower = np.array(dom.get("lower", np.zeros(d)), dtype=float)
    upper = np.array(dom.get("upper", snap.box), dtype=float)
    kernel = snap.config.get("formulation", {}).get("kernel", "M4")
    return _Frame(d, snap.time, snap.fields["Coordinates"], snap.fields["Velocities"], snap.fields,
                  lower, upper, np.asarray(snap.periodic, bool)[:d], kernel,
                  dict(snap.config.get("parameters") or {}))


@nb.njit(cache=True)
def _scatter_to_grid(pos, H, vol, f, x0, dx, nx, ny, z0, periodic, length, kid, d):
    """Normalised SPH sum of ``f`` on an ``(ny, nx)`` grid of cell centres (plane ``z = z0`` in 3-D)."""
    num = np.zeros((ny, nx))
    den = np.zeros((ny, nx))
    for b in range(pos.shape[0]):
        Hb = H[b]
        dz = 0.0
        if d == 3:
            dz = pos[b, 2] - z0
            if periodic[2]:
                dz -= length[2] * np.rint(dz / length[2])
            if abs(dz) >= Hb:
                continue
        lo = np.empty(2, dtype=np.int64)
        hi = np.empty(2, dtype=np.int64)
        n = (nx, ny)
        for k in range(min(d, 2)):
            lo[k] = int(np.floor((pos[b, k] - Hb - x0[k]) / dx[k] - 0.5))
            hi[k] = int(np.ceil((pos[b, k] + Hb - x0[k]) / dx[k] - 0.5))
            if not periodic[k]:
                lo[k] = max(lo[k], 0)
                hi[k] = min(hi[k], n[k] - 1)
        if d == 1:
            lo[1] = 0
            hi[1] = 0
        for iy in range(lo[1], hi[1] + 1):
            jy = iy % ny
            ry = 0.0
            if d >= 2:
                ry = x0[1] + (iy + 0.5) * dx[1] - pos[b, 1]
            for ix in range(lo[0], hi[0] + 1):
                jx = ix % nx
                rx = x0[0] + (ix + 0.5) * dx[0] - pos[b, 0]
                r = np.sqrt(rx * rx + ry * ry + dz * dz)
                if r >= Hb:
                    continue
                w = kernel_all(r, Hb, kid, d)[0]
                num[jy, jx] += vol[b] * f[b] * w
                den[jy, jx] += vol[b] * w
    out = np.full((ny, nx), np.nan)
    for iy in range(ny):
        for ix in range(nx):
            if den[iy, ix] > 0.0:
                out[iy, ix] = num[iy, ix] / den[iy, ix]
    return out


def interpolate_map(frame: _Frame, values: np.ndarray, resolution: int = 200,
                    z: float | None = None) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """SPH interpolation of ``values (N,)`` to a grid over x-y (3-D: the plane at height ``z``,
    default the middle of the box or of the particles). Returns ``(grid (ny, nx), extent)``."""
    d = frame.dimension
    if d < 2:
        raise ConfigError("maps need a 2-D or 3-D run")
    pos = np.ascontiguousarray(frame.positions, dtype=np.float64)
    lo = np.where(np.isfinite(frame.lower) & frame.periodic, frame.lower, pos.min(axis=0))
    hi = np.where(np.isfinite(frame.upper) & frame.periodic, frame.upper, pos.max(axis=0))
    span = np.maximum(hi - lo, 1e-300)
    res = int(resolution)
    if res < 8:
        raise ConfigError(f"grid resolution must be >= 8, got {resolution!r}")
    scale = res / max(span[0], span[1])
    nx, ny = max(8, int(round(span[0] * scale))), max(8, int(round(span[1] * scale)))
    dx = np.array([span[0] / nx, span[1] / ny])
    z0 = 0.0
    if d == 3:
        z0 = 0.5 * (lo[2] + hi[2]) if z is None else float(z)
    length = np.where(frame.periodic, span, 1.0)
    H = np.ascontiguousarray(frame.fields["SmoothingLength"], dtype=np.float64)
    vol = np.ascontiguousarray(frame.fields["Masses"] / frame.fields["Density"], dtype=np.float64)
    grid = _scatter_to_grid(pos, H, vol, np.ascontiguousarray(values, dtype=np.float64), lo[:2].copy(),
                            dx, nx, ny, z0, frame.periodic.astype(np.bool_), length,
                            kernel_id(frame.kernel), d)
    return grid, (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))


def _exact_1d(frame: _Frame, x: np.ndarray) -> dict[str, np.ndarray] | None:
    """The problem's exact 1-D solution at ``x``, if it has one."""
    name = frame.parameters.get("problem")
    if name not in problems.available() or frame.dimension != 1:
        return None
    rule = problems.get(name).exact_1d
    if rule is None:
        return None
    params = problems.get(name).resolve(**{k: v for k, v in frame.parameters.items() if k != "problem"})
    return rule(params, x, frame.time)


def _plot_frame(frame: _Frame, path: str | Path, fields: list[str] | None, title: str | None,
                resolution: int = 200, z: float | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = frame.dimension
    title = title or f"{frame.parameters.get('problem', 'varsph')}  t = {frame.time:.4g}"
    if d == 1:
        fields = fields or ["density", "velocity", "pressure", "internal_energy"]
        ncol = 2 if len(fields) > 1 else 1
        nrow = (len(fields) + ncol - 1) // ncol
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.5 * ncol, 3 * nrow), sharex=True, squeeze=False)
        x = frame.positions[:, 0]
        order = np.argsort(x)
        exact = _exact_1d(frame, x[order])
        held = frame.fields.get("Held")
        held = None if held is None else np.asarray(held)[order] > 0.5
        for ax, name in zip(axes.ravel(), fields, strict=False):
            val = frame.field(name)[order]
            if held is None:
                ax.plot(x[order], val, ".", ms=2, label="varsph")
            else:  # (the open ends' held particles, which keep the far-field states, in grey)
                ax.plot(x[order][~held], val[~held], ".", ms=2, label="varsph")
                ax.plot(x[order][held], val[held], ".", ms=2, color="0.6",
                        label="held (open ends)")
            if exact is not None and name in exact:
                ax.plot(x[order], exact[name], "k-", lw=0.8, label="exact")
            ax.set_ylabel(name.replace("_", " "))
        for ax in axes.ravel()[len(fields):]:
            ax.set_visible(False)
        if exact is not None:
            axes[0, 0].legend(fontsize=8)
        for ax in axes[-1]:
            ax.set_xlabel("x")
    else:
        # (Milne runs, whose snapshots carry EntropyDensity, map the temperature [GeV])
        fields = fields or (["temperature"] if "EntropyDensity" in frame.fields else ["density"])
        fig, axes = plt.subplots(1, len(fields), figsize=(6.2 * len(fields), 5.4), squeeze=False)
        for ax, name in zip(axes[0], fields, strict=True):
            grid, extent = interpolate_map(frame, frame.field(name), resolution, z)
            im = ax.imshow(grid, origin="lower", extent=extent, cmap="viridis", interpolation="nearest")
            fig.colorbar(im, ax=ax, label=name.replace("_", " "), shrink=0.85)
            ax.set_xlabel("x")
            ax.set_ylabel("y")
            if d == 3:
                ax.set_title("slice z = " + (f"{z:.4g}" if z is not None else "mid-plane"), fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_state(sim: Simulation, path: str | Path, title: str | None = None,
               fields: list[str] | None = None) -> Path:
    """Write a PNG of the current state: profiles (1-D, with the exact solution) or density maps."""
    return _plot_frame(_frame_from_sim(sim), path, fields, title)


def plot_snapshot(snapshot: str | Path | Snapshot, path: str | Path | None = None,
                  fields: list[str] | None = None, resolution: int = 200,
                  z: float | None = None) -> Path:
    """Write a PNG of a snapshot (default: next to it, ``.png``); see :func:`plot_state`.

    ``fields``: names from :data:`FIELD_ALIASES`, ``velocity``, ``speed`` or ``velocity_x/y/z``.
    ``resolution``: grid points along the longer side of a map; ``z``: height of a 3-D slice.
    """
    snap = snapshot if isinstance(snapshot, Snapshot) else load(snapshot)
    out = Path(path) if path is not None else snap.path.with_suffix(".png")
    return _plot_frame(_frame_from_snapshot(snap), out, fields, None, resolution, z)


def plot_diagnostics(run_dir: str | Path, path: str | Path | None = None) -> Path:
    """Conservation history of a run: drifts of momentum, angular momentum, energy against time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    csv_path = run_dir / "diagnostics.csv" if run_dir.is_dir() else run_dir
    if not csv_path.exists():
        raise ConfigError(f"no diagnostics.csv in {run_dir}")
    rows = DiagnosticsLog.read(csv_path)
    if not rows:
        raise ConfigError(f"{csv_path} has no records")
    t = np.array([r["time"] for r in rows])
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for key in ("momentum_drift", "angular_momentum_drift", "energy_drift"):
        if key in rows[0]:
            y = np.array([r[key] for r in rows])
            ax.semilogy(t, np.maximum(y, 1e-300), label=key.replace("_", " "))
    ax.set_ylim(bottom=max(1e-18, ax.get_ylim()[0]))
    ax.set_xlabel("t")
    ax.set_ylabel("relative drift")
    ax.legend()
    ax.set_title(f"conservation: {csv_path.parent.name}")
    fig.tight_layout()
    out = Path(path) if path is not None else csv_path.parent / "diagnostics.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_ensemble(rows: Sequence[dict[str, Any]], path: str | Path, observable: str | None = None,
                  x: str | None = None, title: str = "ensemble") -> tuple[Path, str]:
    """A histogram of ``observable`` over the events ``rows`` that are done (the summary rows of
    :func:`varsph.ensemble.read_summary`), or its scatter against the column ``x`` (a swept
    parameter, the seed, ...). ``observable`` defaults to the first column after the run
    columns (the problem's first observable), else ``wall_s``. Returns the image and the column."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [r for r in rows if r.get("status") == "done"]
    if not done:
        raise ConfigError("the ensemble has no completed event to plot")
    numeric = [k for k in done[0] if all(isinstance(r.get(k), float) and np.isfinite(r[k]) for r in done)]
    if observable is None:
        after = list(done[0])
        start = after.index("energy_drift") + 1 if "energy_drift" in after else 0
        candidates = [k for k in after[start:] if k in numeric]
        observable = candidates[0] if candidates else "wall_s"
    for name in (observable, x):
        if name is not None and name not in numeric:
            raise unknown_name("numeric summary column", name, numeric)
    y = np.array([r[observable] for r in done])
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    if x is None:
        ax.hist(y, bins=max(5, min(50, int(np.sqrt(len(y))) + 1)))
        ax.set_xlabel(observable)
        ax.set_ylabel("events")
    else:
        ax.plot([r[x] for r in done], y, "o", ms=4)
        ax.set_xlabel(x)
        ax.set_ylabel(observable)
    failed = len(rows) - len(done)
    ax.set_title(f"{title}: {len(done)} events" + (f" ({failed} not done)" if failed else ""))
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out, observable


def plot_surface(surface: Surface, path: str | Path) -> Path:
    """The freeze-out surface of a run (``surface.h5``): the crossing time ``tau*`` against the
    distance ``r*`` from the centre, and the direction of the normal as the angle
    ``atan2(dSigma_r, dSigma_tau)`` (0: a ``tau = const`` element; beyond +-45 degrees:
    spacelike), one dot per element (the ``tau0`` face in grey)."""
    plt = _pyplot()
    r = np.hypot(surface.x, surface.y)
    cross = surface.crossing
    with np.errstate(divide="ignore", invalid="ignore"):
        radial = np.where(r > 0, (surface.dSigma[:, 1] * surface.x + surface.dSigma[:, 2] * surface.y)
                          / r, 0.0)
    angle = np.degrees(np.arctan2(radial, surface.dSigma[:, 0]))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    axes[0].plot(r[~cross], surface.tau[~cross], ".", ms=2, color="0.6", label="tau0 face")
    axes[0].plot(r[cross], surface.tau[cross], ".", ms=2, label="T = T_sw")
    axes[0].set_xlabel("r* [fm]")
    axes[0].set_ylabel("tau* [fm]")
    axes[0].legend(fontsize=8)
    axes[1].plot(r[cross], angle[cross], ".", ms=2)
    for level in (-45.0, 0.0, 45.0):
        axes[1].axhline(level, color="k", lw=0.5, ls="-" if level == 0.0 else ":")
    axes[1].set_xlabel("r* [fm]")
    axes[1].set_ylabel("normal: atan2(dSigma_r, dSigma_tau) [deg]")
    fig.suptitle(f"freeze-out surface, T_sw = {surface.T_sw_GeV:g} GeV: {surface.n} elements"
                 + ("" if surface.complete else " (incomplete)"))
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_spectra(surface: Surface, path: str | Path, planes: dict[int, float] | None = None
                 ) -> tuple[Path, dict[str, dict[str, float]]]:
    """pT spectra ``dN/(dy p_T dp_T)`` of pi+, K+ and p and their ``v_2(p_T)``, ``v_3(p_T)``
    relative to ``planes`` (``n -> Psi_n`` [rad]; default 0) from a freeze-out surface, smooth
    Cooper-Frye with quantum statistics (:meth:`varsph.freezeout.Surface.flow`). Returns the
    image and, per species, ``dN/dy``, ``mean_pT`` [GeV], ``v2``, ``v3``."""
    plt = _pyplot()
    planes = {2: 0.0, 3: 0.0} if planes is None else planes
    pT = np.linspace(0.02, 3.0, 60)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    table = {}
    for hadron in HADRONS.values():
        f = surface.flow(hadron, planes, pT=pT)
        table[hadron.name] = {k: f[k] for k in ("dN/dy", "mean_pT", "v2", "v3") if k in f}
        line = axes[0].semilogy(pT, f["spectrum"], label=hadron.name)[0]
        for n, style in ((2, "-"), (3, "--")):
            if f"v{n}(pT)" in f:
                axes[1].plot(pT, f[f"v{n}(pT)"], style, color=line.get_color(), label=f"{hadron.name} v{n}")
    axes[0].set_xlabel("p_T [GeV]")
    axes[0].set_ylabel("dN/(dy p_T dp_T) [GeV^-2]")
    axes[0].legend(fontsize=8)
    axes[1].axhline(0.0, color="k", lw=0.5)
    axes[1].set_xlabel("p_T [GeV]")
    axes[1].set_ylabel("v_n (p_T)")
    axes[1].legend(fontsize=7, ncol=2)
    fig.suptitle(f"smooth Cooper-Frye at T_sw = {surface.T_sw_GeV:g} GeV (quantum statistics, "
                 "no decays)")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out, table


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _named_eos(name: str, window: tuple[float, float]):
    if name == "conformal":
        return ConformalGas()
    return qcd_eos(name, window=window)


def eos_table(name: str, T: Sequence[float], window: tuple[float, float] = JOIN_WINDOW
              ) -> list[dict[str, float]]:
    """Rows ``{T [GeV], p = P/T**4, e = eps/T**4, s = s/T**3, cs2}`` of the EOS ``name``
    (``"conformal"`` or a :func:`~varsph.physics.qcd_eos.qcd_eos` name) as the runs read it
    (the table, for the QCD EOS)."""
    eos = _named_eos(name, window)
    T = np.asarray(T, dtype=np.float64)
    if np.any(~(T > 0.0)):
        raise ConfigError("temperatures must be > 0")
    Tf = T / HBARC
    s = eos.entropy_density(Tf)
    if isinstance(eos, ConformalGas):
        P, cs2 = eos.pressure(Tf), np.full(T.shape, 1.0 / 3.0)
    else:
        P, cs2 = eos.pressure_of_entropy(s), eos.sound_speed(s) ** 2
    return [{"T": float(t), "p": float(p / tf**4), "e": float((tf * si - p) / tf**4),
             "s": float(si / tf**3), "cs2": float(c)}
            for t, tf, si, p, c in zip(T, Tf, s, P, cs2, strict=True)]


def plot_eos(path: str | Path, name: str = "hotqcd",
             window: tuple[float, float] = JOIN_WINDOW) -> Path:
    """Draw ``P/T**4``, ``eps/T**4``, ``s/T**3`` and ``c_s**2`` of the EOS ``name`` against
    ``T`` [GeV], with the HotQCD 2014 parametrisation and the hadron gas it is joined to."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    T = np.geomspace(0.07, 0.6, 300)
    rows = eos_table(name, T, window)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for key, label in (("p", "P/T^4"), ("e", "e/T^4"), ("s", "s/T^3")):
        axes[0].plot(T, [r[key] for r in rows], label=f"{label} ({name})")
    axes[1].plot(T, [r["cs2"] for r in rows], label=f"c_s^2 ({name})")
    if name != "conformal":
        hot = T >= 0.13
        lat = hotqcd(T[hot])
        had = hadron_gas(T[T <= 0.2])
        for key in ("p", "e", "s"):
            axes[0].plot(T[hot], lat[key], "k:", lw=0.8)
            axes[0].plot(T[T <= 0.2], had[key], "k--", lw=0.8)
        axes[1].plot(T[hot], lat["cs2"], "k:", lw=0.8, label="HotQCD 2014")
        axes[1].plot(T[T <= 0.2], had["cs2"], "k--", lw=0.8, label="hadron gas (PDG)")
        for ax in axes:
            ax.axvspan(*window, color="0.9", zorder=0)
    for ax in axes:
        ax.set_xlabel("T [GeV]")
        ax.legend(fontsize=8)
    axes[1].set_ylim(0.0, 0.36)
    fig.suptitle(f"equation of state: {name}" + (f" (join window {window[0]}-{window[1]} GeV)"
                                                 if name != "conformal" else ""))
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
