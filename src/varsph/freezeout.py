"""The fixed-temperature switching (freeze-out) surface of a 2+1-D Milne run
(``SPEC_MILNE.md`` §8.3-8.4): :class:`SwitchingSurface`, a per-step recorder, and
:class:`Surface`, its result, written as ``surface.h5`` and as the arrays ``frzout.Surface``
takes.

Use::

    from varsph.freezeout import SwitchingSurface
    sim = get("gubser").build(dx=0.1)
    rec = SwitchingSurface(T_sw_GeV=0.150).attach(sim)      # records the tau0 state
    sim.run(2.0, callback=rec)                              # or freeze_out(sim, rec)
    surf = rec.surface()
    surf.write("surface.h5"); surf.entropy_check()         # <= 1e-12

The recorder keeps, per particle (by id), the previous step's ``tau``, position, velocity
``dq/dtau``, temperature and SPH temperature gradient, and for each particle with ``T^n >
T_sw >= T^{n+1}`` records one element interpolated to the crossing (§8.3, the formulas in
:mod:`varsph.physics.switching`), or with ``late=True`` the state at ``tau_{n+1}`` (the "one
step late" surface many codes write; biased, for comparison). Particles at or below ``T_sw``
at the start are elements of the ``tau = tau0`` face (``dSigma_tau = tau nu / sigma*``, flag
:data:`TAU0_FACE`). Each particle contributes once: a particle that heats above ``T_sw`` again
after its element was recorded is counted in :attr:`SwitchingSurface.reheated`, not recorded
again (re-crossing is not treated, SPEC_MILNE §12.6). Positions are interpolated in the
coordinates as they are: for open transverse boundaries (every heavy-ion problem).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ._version import __version__
from .errors import ConfigError, ConvergenceError, StateError
from .exact import gubser_freezeout, gubser_freezeout_edge, gubser_freezeout_surface
from .io import atomic_path, jsonable
from .physics.cooper_frye import PI_PLUS, Hadron, boltzmann_spectrum, harmonics
from .physics.eos import HBARC
from .physics.switching import (
    crossing_fraction,
    hermite_position,
    linear,
    surface_element,
    surface_normal,
    tau_face_element,
    temperature_gradient,
    u_dot,
)
from .simulation import Simulation

CROSSING = 0
"""Flag of an element where a particle crossed ``T_sw`` during the run."""
TAU0_FACE = 1
"""Flag of an element of the ``tau = tau0`` face: a particle at or below ``T_sw`` at the start."""

SURFACE_NAME = "surface.h5"
"""The file name of a run's switching surface."""

_UNITS = {"tau": "fm", "x": "fm", "y": "fm", "dSigma": "fm^3 (covariant, per unit eta, tau "
          "included)", "v": "c", "T": "GeV", "s": "1/fm^3", "nu": "1 (entropy per unit eta)",
          "ids": "1", "flag": "0 crossing, 1 tau0 face", "pi": "GeV/fm^3 (xx, xy, yy)",
          "Pi": "GeV/fm^3"}


@dataclass
class Surface:
    """A switching surface of boost-invariant 2+1-D flow: one element per particle
    (``SPEC_MILNE.md`` §8.3). Arrays have ``M`` rows, one per element.

    ``dSigma`` is covariant ``(dSigma_tau, dSigma_x, dSigma_y)`` per unit space-time
    rapidity, the factor ``tau`` included [fm**3]: ``s u^mu dSigma_mu = nu`` for each element.
    """

    tau: np.ndarray
    """``(M,)`` proper time of the element [fm]."""
    x: np.ndarray
    """``(M,)`` transverse position x [fm]."""
    y: np.ndarray
    """``(M,)`` transverse position y [fm]."""
    dSigma: np.ndarray
    """``(M, 3)`` covariant surface element per unit rapidity [fm**3]."""
    v: np.ndarray
    """``(M, 2)`` flow velocity ``(v^x, v^y) = u^i / u^tau``."""
    T: np.ndarray
    """``(M,)`` temperature [GeV]: ``T_sw`` on crossing elements, the particle's own on the
    ``tau0`` face."""
    s: np.ndarray
    """``(M,)`` rest-frame entropy density at ``T`` [1/fm**3]."""
    nu: np.ndarray
    """``(M,)`` entropy per unit rapidity of the particle."""
    ids: np.ndarray
    """``(M,)`` particle ids (int64)."""
    flag: np.ndarray
    """``(M,)`` :data:`CROSSING` or :data:`TAU0_FACE` (int8)."""
    T_sw_GeV: float
    """The switching temperature [GeV]."""
    late: bool = False
    """Whether the crossing elements are the state one step late (not interpolated)."""
    tau0: float = float("nan")
    """The run's initial proper time [fm] (of the ``tau0`` face)."""
    complete: bool = True
    """Whether every particle was below ``T_sw`` when the surface was taken."""
    pi: np.ndarray | None = None
    """``(M, 3)`` shear stress ``(pi^xx, pi^xy, pi^yy)`` [GeV/fm**3], ``None`` for ideal runs."""
    Pi: np.ndarray | None = None
    """``(M,)`` bulk pressure [GeV/fm**3], ``None`` without bulk viscosity."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Other attributes stored with the file (the run's parameters, counts)."""

    _ARRAYS = ("tau", "x", "y", "dSigma", "v", "T", "s", "nu", "ids", "flag")

    @property
    def n(self) -> int:
        """The number of elements."""
        return int(self.tau.size)

    @property
    def crossing(self) -> np.ndarray:
        """``(M,)`` bool: the elements where a particle crossed ``T_sw`` (not the ``tau0`` face)."""
        return self.flag == CROSSING

    def select(self, mask: np.ndarray) -> Surface:
        """The surface of the elements where ``mask`` ``(M,)`` is set."""
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in self._ARRAYS + ("pi", "Pi"):
            a = kw[name]
            kw[name] = None if a is None else a[mask]
        kw["extra"] = dict(self.extra)
        return Surface(**kw)

    def u_dot_dSigma(self) -> np.ndarray:
        """``(M,)`` ``u^mu dSigma_mu`` [fm**3] (``u = gamma (1, v)``)."""
        return u_dot(self.v, self.dSigma)

    def entropy_check(self) -> float:
        """``|sum s u^mu dSigma_mu - sum nu| / sum nu``: the entropy through the surface against
        the particles' (SPEC_MILNE §8.3; exact to rounding, M11 asks ``<= 1e-12``)."""
        total = float(np.sum(self.nu))
        if total <= 0.0:
            raise StateError("the surface has no elements (sum nu = 0)")
        return abs(float(np.sum(self.s * self.u_dot_dSigma())) - total) / total

    def frzout_arrays(self) -> dict[str, Any]:
        """The arguments of ``frzout.Surface(x, sigma, v, pi=None, Pi=None)`` for a 2-D
        (boost-invariant) surface (SPEC_MILNE §8.4): ``x = (tau, x, y)`` [fm], ``sigma =
        dSigma_mu / tau`` [fm**2] (frzout multiplies 2-D normals by ``tau``), ``v = (v_x,
        v_y)``, and where present ``pi = {'xx', 'xy', 'yy'}`` and ``Pi`` [GeV/fm**3]; every
        array C-contiguous float64 (frzout's ``np.array(..., copy=False)`` under numpy 2)."""
        out: dict[str, Any] = {
            "x": np.ascontiguousarray(np.column_stack([self.tau, self.x, self.y]),
                                      dtype=np.float64),
            "sigma": np.ascontiguousarray(self.dSigma / self.tau[:, None], dtype=np.float64),
            "v": np.ascontiguousarray(self.v, dtype=np.float64),
        }
        if self.pi is not None:
            out["pi"] = {k: np.ascontiguousarray(self.pi[:, i], dtype=np.float64)
                         for i, k in enumerate(("xx", "xy", "yy"))}
        if self.Pi is not None:
            out["Pi"] = np.ascontiguousarray(self.Pi, dtype=np.float64)
        return out

    def spectrum(self, pT: np.ndarray, hadron: Hadron = PI_PLUS) -> np.ndarray:
        """``dN / (dy p_T dp_T)`` [GeV**-2] of the elements, Boltzmann, no ``delta f``
        (:func:`varsph.physics.cooper_frye.boltzmann_spectrum`; ``pT`` [GeV])."""
        return boltzmann_spectrum(pT, self.dSigma, self.v, self.T, hadron)

    def flow(self, hadron: Hadron = PI_PLUS, planes: dict[int, float] | None = None,
             pT: np.ndarray | None = None, statistics: str = "quantum",
             isotherm_only: bool = False) -> dict[str, Any]:
        """Spectra and flow of ``hadron`` from the whole surface (``isotherm_only``: the
        crossing elements alone, without the ``tau0`` face, as :func:`compare_with_gubser`
        compares), smooth Cooper-Frye with the hadron's quantum statistics (or
        ``"boltzmann"``), ideal (no ``delta f``: refused for a surface with shear stress).

        ``planes`` maps ``n`` to the event-plane angle ``Psi_n`` [rad] the ``v_n`` are taken
        relative to (default ``{2: 0, 3: 0}``; the participant planes of an event are
        ``Phi_2``, ``Phi_3`` in ``sim.notes``); ``pT`` the grid [GeV] (default 0.01-4 GeV,
        120 points) for the spectrum and the integrals. Returns ``pT``, ``spectrum``
        ``dN/(dy p_T dp_T)`` [GeV**-2], ``v_n(pT)`` per order (keys ``"v2(pT)"``, ...), and
        the integrated ``dN/dy``, ``mean_pT`` [GeV] and ``v2``, ``v3``, ... (the trapezoidal
        rule over ``pT``).
        """
        if self.pi is not None and np.any(self.pi != 0.0):
            raise ConfigError("the surface carries shear stress: its spectra need the Grad delta f, "
                              "which is not implemented yet (ideal surfaces only)")
        planes = {2: 0.0, 3: 0.0} if planes is None else {int(n): float(a) for n, a in planes.items()}
        grid = np.linspace(0.01, 4.0, 120) if pT is None else np.asarray(pT, dtype=np.float64)
        part = self.select(self.crossing) if isotherm_only else self
        V = harmonics(grid, part.dSigma, part.v, part.T, hadron, (0, *sorted(planes)), statistics)
        V0 = V[0].real
        dN = float(np.trapezoid(grid * V0, grid))
        out: dict[str, Any] = {"pT": grid, "spectrum": V0, "dN/dy": dN,
                               "mean_pT": float(np.trapezoid(grid**2 * V0, grid)) / dN}
        for n, psi in sorted(planes.items()):
            Vn = (V[n] * np.exp(-1j * n * psi)).real
            out[f"v{n}(pT)"] = Vn / V0
            out[f"v{n}"] = float(np.trapezoid(grid * Vn, grid)) / dN
        return out

    def write(self, path: str | Path) -> Path:
        """Write the surface to ``path`` (HDF5, group ``Surface``: one dataset per array,
        attributes ``T_sw_GeV``, ``late``, ``tau0``, ``complete``, ``units`` and ``extra`` as
        JSON, ``varsph_version``), atomically: a temporary file in the same folder, synced, then
        renamed (as the snapshots, :mod:`varsph.io`). Returns the path."""
        import h5py  # (imported when used)
        path = Path(path)
        for name in self._ARRAYS:
            a = getattr(self, name)
            if not np.all(np.isfinite(a)):
                raise StateError(f"refusing to write {path}: non-finite {name}")
        with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
            g = f.create_group("Surface")
            for name in self._ARRAYS + ("pi", "Pi"):
                a = getattr(self, name)
                if a is not None:
                    g.create_dataset(name, data=np.asarray(a))
            g.attrs["T_sw_GeV"] = float(self.T_sw_GeV)
            g.attrs["late"] = int(bool(self.late))
            g.attrs["tau0"] = float(self.tau0)
            g.attrs["complete"] = int(bool(self.complete))
            g.attrs["units"] = json.dumps(_UNITS)
            g.attrs["extra"] = json.dumps(self.extra, default=jsonable)
            g.attrs["varsph_version"] = __version__
        return path

    @classmethod
    def read(cls, path: str | Path) -> Surface:
        """The surface :meth:`write` wrote to ``path``."""
        import h5py  # (imported when used)
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"no surface file {path}")
        with h5py.File(path, "r") as f:
            if "Surface" not in f:
                raise ConfigError(f"{path} holds no group 'Surface' (not a varsph surface.h5)")
            g = f["Surface"]
            kw: dict[str, Any] = {name: (g[name][()] if name in g else None)
                                  for name in cls._ARRAYS + ("pi", "Pi")}
            missing = [name for name in cls._ARRAYS if kw[name] is None]
            if missing:
                raise ConfigError(f"{path}: the surface lacks {', '.join(missing)}")
            return cls(**kw, T_sw_GeV=float(g.attrs["T_sw_GeV"]), late=bool(g.attrs["late"]),
                       tau0=float(g.attrs["tau0"]), complete=bool(g.attrs["complete"]),
                       extra=json.loads(g.attrs["extra"]))


@dataclass
class _Step:
    """What the recorder keeps of one step, rows ordered by particle id."""

    tau: float
    q: np.ndarray
    v: np.ndarray
    T: np.ndarray
    grad_T: np.ndarray
    pi: np.ndarray | None
    Pi: np.ndarray | None


class SwitchingSurface:
    """Per-step recorder of the switching surface ``T = T_sw`` of a 2+1-D Milne run
    (``SPEC_MILNE.md`` §8.3): call :meth:`attach` on the simulation at its start, then
    ``callback=recorder`` in :meth:`Simulation.run <varsph.simulation.Simulation.run>` (or
    call it after each :meth:`~varsph.simulation.Simulation.step`); :meth:`surface` gives the
    :class:`Surface`.

    Parameters
    ----------
    T_sw_GeV:
        The switching temperature [GeV], ``> 0`` (default 0.150).
    late:
        Record the state at ``tau_{n+1}`` (time, position, velocity and gradient of the step
        after the crossing; ``T = T_sw``) instead of interpolating: the "one step late"
        surface, for measuring its bias.

    Viscous runs: where the rates carry ``shear_stress`` ``(N, 3)`` (``pi^xx, pi^xy, pi^yy``)
    and ``bulk_pressure`` ``(N,)`` [GeV/fm**3], they are interpolated linearly in ``f`` like
    ``v`` (``None`` on ideal runs, and on the ``tau0`` face taken as they are).
    """

    def __init__(self, T_sw_GeV: float = 0.150, late: bool = False) -> None:
        try:
            T = float(T_sw_GeV)
        except (TypeError, ValueError):
            raise ConfigError(f"T_sw_GeV must be a number [GeV], got {T_sw_GeV!r}") from None
        if not (np.isfinite(T) and T > 0.0):
            raise ConfigError(f"T_sw_GeV must be finite and > 0 [GeV], got {T_sw_GeV!r}")
        if not isinstance(late, bool):
            raise ConfigError(f"late must be True or False, got {late!r}")
        self.T_sw_GeV = T
        self.T_sw = T / HBARC
        """``T_sw`` [1/fm]."""
        self.late = late
        self.reheated = 0
        """Particles that rose above ``T_sw`` again after their element was recorded."""
        self.s_sw = float("nan")
        self._ids: np.ndarray | None = None
        self._prev: _Step | None = None
        self._frozen: np.ndarray | None = None
        self._kernel_id = 0
        self._tau0 = float("nan")
        self._parts: list[dict[str, np.ndarray | None]] = []

    # ------------------------------------------------------------------ recording
    def attach(self, sim: Simulation) -> SwitchingSurface:
        """Start recording at ``sim``'s current state (the run's ``tau0``): its particles at
        or below ``T_sw`` become elements of the ``tau0`` face. Returns the recorder.

        Raises :class:`~varsph.errors.ConfigError` for a run that is not 2+1-D Milne, and when
        ``T_sw`` is at or above the initial maximum temperature (nothing would freeze out)."""
        form = sim.formulation
        if getattr(form, "regime", None) != "milne" or sim.domain.dimension != 2:
            raise ConfigError("the switching surface is recorded for 2+1-D Milne runs (the "
                              "milne formulation); got the "
                              f"{getattr(form, 'regime', type(form).__name__)} formulation in "
                              f"{sim.domain.dimension}-D")
        self._kernel_id = int(form.kernel.id)
        self.s_sw = float(np.asarray(form.eos.entropy_density(np.array([self.T_sw])))[0])
        order = np.argsort(sim.ids, kind="stable")
        self._ids = np.asarray(sim.ids)[order].copy()
        if np.any(np.diff(self._ids) == 0):
            raise StateError("particle ids are not unique: the surface tracks particles by id")
        step, rates = self._take(sim)
        T_max = float(step.T.max())
        if T_max <= self.T_sw:
            raise ConfigError(f"T_sw_GeV = {self.T_sw_GeV!r} is at or above the initial maximum "
                              f"temperature {HBARC * T_max:.6g} GeV: nothing freezes out")
        self._tau0 = step.tau
        face = step.T <= self.T_sw
        self._frozen = face.copy()
        self._parts = []
        self.reheated = 0
        if face.any():
            o = order[face]
            nu = sim.state.amounts[o]
            self._parts.append({
                "tau": np.full(int(face.sum()), step.tau), "q": step.q[face], "v": step.v[face],
                "dSigma": tau_face_element(nu, rates.N[o]),  # SPEC_MILNE §8.3
                "T": HBARC * step.T[face], "s": np.asarray(rates.n)[o], "nu": nu,
                "ids": self._ids[face], "flag": np.full(int(face.sum()), TAU0_FACE, np.int8),
                "pi": None if step.pi is None else step.pi[face],
                "Pi": None if step.Pi is None else step.Pi[face]})
        self._prev = step
        return self

    def _take(self, sim: Simulation) -> tuple[_Step, Any]:
        """The current step's quantities by id (and the rates, particle order)."""
        order = np.argsort(sim.ids, kind="stable")
        if self._ids is None or not np.array_equal(np.asarray(sim.ids)[order], self._ids):
            raise StateError("the run's particles changed since attach(): the surface tracks "
                             "a fixed set of particles by id")
        r, s = sim.rates(), sim.state
        tau = float(s.time)
        frame = sim.domain.frame(tau)
        grad = temperature_gradient(frame, sim.domain.to_frame(s.positions, tau), r.smoothing,
                                    r.x, r.w, self._kernel_id)  # SPEC_MILNE §8.3
        pi = getattr(r, "shear_stress", None)
        Pi = getattr(r, "bulk_pressure", None)
        step = _Step(tau=tau, q=s.positions[order], v=r.v[order], T=r.w[order],
                     grad_T=grad[order], pi=None if pi is None else np.asarray(pi)[order],
                     Pi=None if Pi is None else np.asarray(Pi)[order])
        return step, r

    def __call__(self, sim: Simulation) -> None:
        """Record the elements of the particles that crossed ``T_sw`` in the step just taken
        (``callback(sim)`` of :meth:`Simulation.run`)."""
        prev, frozen = self._prev, self._frozen
        if prev is None or frozen is None:
            raise ConfigError("call SwitchingSurface.attach(sim) before the run: the recorder "
                              "needs the state at tau0")
        cur, _ = self._take(sim)
        h = cur.tau - prev.tau
        if not h > 0.0:
            raise StateError(f"the recorder was called twice at tau = {cur.tau!r} fm (it is "
                             "called once after each step)")
        T_sw = self.T_sw
        self.reheated += int(np.count_nonzero(frozen & (prev.T <= T_sw) & (cur.T > T_sw)))
        cross = ~frozen & (prev.T > T_sw) & (cur.T <= T_sw)
        if cross.any():
            self._parts.append(self._elements(sim, prev, cur, cross, h))
            frozen |= cross
        self._prev = cur

    def _elements(self, sim: Simulation, a: _Step, b: _Step, cross: np.ndarray, h: float
                  ) -> dict[str, np.ndarray | None]:
        """The elements of the particles ``cross`` (by id) between the steps ``a`` and ``b``
        (SPEC_MILNE §8.3)."""
        k = np.flatnonzero(cross)
        o = np.argsort(sim.ids, kind="stable")[k]
        nu = sim.state.amounts[o]
        Tn, Tn1 = a.T[k], b.T[k]
        if self.late:  # (the state at tau_{n+1})
            f = np.ones(k.size)
            tau = np.full(k.size, b.tau)
            q, v, g = b.q[k], b.v[k], b.grad_T[k]
            dT_dtau = Tn1 * np.log(Tn1 / Tn) / h
        else:
            f = crossing_fraction(Tn, Tn1, self.T_sw)
            tau = a.tau + f * h
            q = hermite_position(a.q[k], a.v[k], b.q[k], b.v[k], f, h)
            v = linear(a.v[k], b.v[k], f)
            g = linear(a.grad_T[k], b.grad_T[k], f)
            dT_dtau = self.T_sw * np.log(Tn1 / Tn) / h  # (Lagrangian)
        n = surface_normal(dT_dtau, v, g)
        pi = None if a.pi is None or b.pi is None else linear(a.pi[k], b.pi[k], f)
        Pi = None if a.Pi is None or b.Pi is None else linear(a.Pi[k], b.Pi[k], f)
        return {"tau": tau, "q": q, "v": v, "dSigma": surface_element(nu, n, v, self.s_sw),
                "T": np.full(k.size, self.T_sw_GeV), "s": np.full(k.size, self.s_sw),
                "nu": nu, "ids": self._ids[k], "flag": np.full(k.size, CROSSING, np.int8),
                "pi": pi, "Pi": Pi}

    # ------------------------------------------------------------------ results
    @property
    def done(self) -> bool:
        """Whether every particle has its element (all are at or below ``T_sw``)."""
        return self._frozen is not None and bool(self._frozen.all())

    @property
    def remaining(self) -> int:
        """Particles still above ``T_sw``."""
        return 0 if self._frozen is None else int(np.count_nonzero(~self._frozen))

    def surface(self) -> Surface:
        """The :class:`Surface` recorded so far (``complete`` says whether every particle is
        in it; a warning names the reheated particles' count, if any)."""
        if self._frozen is None:
            raise ConfigError("nothing recorded: call SwitchingSurface.attach(sim) first")
        if self.reheated:
            warnings.warn(f"{self.reheated} particles rose above T_sw again after crossing it; "
                          "their later crossings are not in the surface", stacklevel=2)
        parts = self._parts
        if not parts:
            empty = np.zeros(0)
            return Surface(tau=empty, x=empty, y=empty, dSigma=np.zeros((0, 3)),
                           v=np.zeros((0, 2)), T=empty, s=empty, nu=empty,
                           ids=np.zeros(0, np.int64), flag=np.zeros(0, np.int8),
                           T_sw_GeV=self.T_sw_GeV, late=self.late, tau0=self._tau0,
                           complete=self.done, extra=self._extra())

        def cat(name: str) -> np.ndarray | None:
            arrs = [p[name] for p in parts]
            if any(a is None for a in arrs):
                return None
            return np.concatenate(arrs)  # type: ignore[arg-type]

        q = cat("q")
        assert q is not None
        return Surface(tau=cat("tau"), x=q[:, 0].copy(), y=q[:, 1].copy(),  # type: ignore[arg-type]
                       dSigma=cat("dSigma"), v=cat("v"), T=cat("T"), s=cat("s"),  # type: ignore[arg-type]
                       nu=cat("nu"), ids=cat("ids"), flag=cat("flag"),  # type: ignore[arg-type]
                       T_sw_GeV=self.T_sw_GeV, late=self.late, tau0=self._tau0,
                       complete=self.done, pi=cat("pi"), Pi=cat("Pi"), extra=self._extra())

    def _extra(self) -> dict[str, Any]:
        return {"reheated": self.reheated, "remaining": self.remaining, "s_sw": self.s_sw}


def freeze_out(sim: Simulation, *recorders: SwitchingSurface, max_steps: int = 100_000
               ) -> list[Surface]:
    """Step ``sim`` until every particle is at or below ``T_sw`` of every recorder (each
    :meth:`~SwitchingSurface.attach`-ed here if it is not yet), calling them after each
    step, and return their surfaces. Without recorders: one at 0.150 GeV. The steps are
    ``sim``'s own (its fixed ``dt`` if set, else the formulation's). Raises
    :class:`~varsph.errors.ConvergenceError` after ``max_steps`` steps."""
    recs = list(recorders) or [SwitchingSurface()]
    for rec in recs:
        if rec._prev is None:
            rec.attach(sim)
    steps = 0
    while not all(rec.done for rec in recs):
        if steps >= int(max_steps):
            left = max(rec.remaining for rec in recs)
            raise ConvergenceError(f"max_steps = {max_steps} steps taken and {left} particles "
                                   f"are still above T_sw at tau = {sim.state.time:.6g} fm")
        sim.step()
        steps += 1
        for rec in recs:
            rec(sim)
    return [rec.surface() for rec in recs]


def compare_with_gubser(surface: Surface, q: float = 1.0, T_hat0: float = 1.2,
                        tau0: float = 1.0, pT: Sequence[float] | np.ndarray | None = None,
                        hadron: Hadron = PI_PLUS) -> dict[str, Any]:
    """The freeze-out check of ``SPEC_MILNE.md`` §8.4 / §10 M11 against the analytic
    isotherm of ideal Gubser flow (:func:`varsph.exact.gubser_freezeout`; the parameters of
    the ``gubser`` problem): over the crossing elements with ``r* <= r0``
    (:func:`~varsph.exact.gubser_freezeout_edge`),

    * ``tau_mean``, ``tau_max``: signed mean and max ``|tau* - tau_f(r*)|`` [fm]
      (``n_compared`` elements, ``n_outside`` beyond ``r0``);
    * ``ratio``: the ``hadron`` spectrum ``dN/(dy p_T dp_T)`` of all crossing elements (the
      whole isotherm, without the ``tau0`` face) over the analytic isotherm's at ``pT`` [GeV]
      (default 0.25-3 GeV, 12 points), and its ``ratio_min``, ``ratio_max`` minus 1;
    * ``entropy``: :meth:`Surface.entropy_check` of the whole surface;
    * ``normal_median``: the median ``|dSigma_r / dSigma_tau - (dSigma_r / dSigma_tau)_exact|``
      of the compared elements (the normal's direction; ``dSigma_r`` the radial component).
    """
    T_sw = surface.T_sw_GeV / HBARC
    r0 = gubser_freezeout_edge(T_sw, q, T_hat0, tau0)
    rr = np.hypot(surface.x, surface.y)
    inside = surface.crossing & (rr <= r0)
    tau_f, normal = gubser_freezeout(rr[inside], T_sw, q, T_hat0, tau0)
    d = surface.tau[inside] - tau_f
    dS = surface.dSigma[inside]
    radial = (dS[:, 1] * surface.x[inside] + dS[:, 2] * surface.y[inside]) / rr[inside] / dS[:, 0]
    p = np.linspace(0.25, 3.0, 12) if pT is None else np.asarray(pT, dtype=np.float64)
    exact = gubser_freezeout_surface(T_sw, q, T_hat0, tau0)
    ref = boltzmann_spectrum(p, exact["dSigma"], exact["v"], surface.T_sw_GeV, hadron)
    sph = surface.select(surface.crossing).spectrum(p, hadron)
    ratio = sph / ref
    return {"tau_mean": float(d.mean()), "tau_max": float(np.abs(d).max()),
            "n_compared": int(inside.sum()),
            "n_outside": int(np.count_nonzero(surface.crossing & (rr > r0))),
            "pT": p, "ratio": ratio, "ratio_min": float(ratio.min() - 1.0),
            "ratio_max": float(ratio.max() - 1.0), "entropy": surface.entropy_check(),
            "normal_median": float(np.median(np.abs(radial - normal[:, 1] / normal[:, 0]))),
            "r0": r0}
