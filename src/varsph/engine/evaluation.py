"""The evaluation of a state, written once for every regime: the formulation hook contract.

A formulation is one discrete Lagrangian (SPEC §3-§6). The engine owns what every formulation
does the same way, and a formulation supplies the physics through hooks, as SWIFT's hydro
flavours do, but chosen at run time (``docs/architecture.md``, "The formulation contract"):

=====================================  ======================================================
the engine (:func:`evaluate`)          the formulation's hook
=====================================  ======================================================
checks the state                       :meth:`Formulation.check` (named errors)
                                       :meth:`Formulation.weights`: ``x``, ``z`` (SPEC §5, §6.1)
H solve and kernel sums (SPEC §3.2)    (settings: kernel, ``eta``, tolerance, fixed ``H``)
                                       :meth:`Formulation.end_density`: thermodynamics (NR) or
                                       primitive recovery (SR), returns the force table
sorted frame, lists, the gather pass   :meth:`Formulation.run_force`: the compiled pass of
                                       the formulation's pair term
scatters the sums back                 :meth:`Formulation.end_force`: rates from the sums;
                                       sources and connection terms
=====================================  ======================================================

Beside :func:`evaluate`, a formulation provides its time-step limits (``signal_speed``,
``timestep``) and its conserved totals (``totals``) with the budget they must satisfy.

The time ``t`` is passed explicitly to every hook, so that a formulation whose Lagrangian
depends on time (Milne coordinates, ``SPEC_MILNE.md`` §2) needs no engine of its own.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np

from ..errors import ConfigError
from ..state import State
from .geometry import Domain
from .kernels import H_OVER_HDA, Kernel
from .loops import put_table, scatter_rows
from .memory import release_free_memory
from .neighbours import NeighbourLists
from .phases import phase
from .smoothing import Smoothing, check_settings, fixed_smoothing, resum, solve_smoothing_length
from .threads import threads_for


def default_eta(kernel: Kernel) -> float:
    """``eta_H = 2.4`` for M4, scaled by ``H / h_DA`` for other kernels (equal resolution,
    SPEC §3.2)."""
    d = kernel.dimension
    return 2.4 * float(H_OVER_HDA[kernel.id, d - 1] / H_OVER_HDA[0, d - 1])


@dataclass
class ForceTable:
    """What :meth:`Formulation.end_density` hands the engine for the force pass.

    ``columns`` are ``(first column, values)`` pairs in particle order (``(N,)``, or
    ``(N, m)`` for a vector, which takes 3 columns: those beyond ``m`` are set to zero, as the
    positions are zero beyond the dimension); the table has ``width`` columns, of which only
    those listed are written (``opt`` says which the pass reads). ``outputs`` is the number of
    sums per particle the pass writes, ``par`` its float parameters.
    """

    opt: int
    width: int
    columns: list[tuple[int, np.ndarray]]
    outputs: int
    par: np.ndarray = field(default_factory=lambda: np.zeros(1))


class Formulation:
    """Base of the formulations: the smoothing settings every one has, and the hooks
    :func:`evaluate` calls (a formulation overrides each).

    Parameters
    ----------
    kernel:
        Kernel name (``"M4"``, ``"M6"``, ``"WC2"``, ``"WC4"``, ``"WC6"``).
    dimension:
        1, 2 or 3 (the dimension the kernel sees).
    eta:
        Smoothing-length parameter ``eta_H`` (SPEC §3.2); ``None`` picks :func:`default_eta`.
    h_tolerance:
        Relative tolerance of the H solve.
    fixed_h:
        Keep ``H`` fixed (no solve; ``Omega = 1``, ``psi = 0``).
    """

    regime: ClassVar[str] = ""
    """The regime's name in snapshots (``to_dict()["regime"]``), by which
    :func:`formulation_from_dict` finds the class again."""

    momentum_name: ClassVar[str] = "momenta"
    """What the state's ``momenta`` are, in messages (``"velocity"``, ``"S"``)."""

    _classes: ClassVar[dict[str, type[Formulation]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Record a class that names its own regime (a subclass that inherits one, e.g. a
        variant in a test, does not replace the regime's class)."""
        super().__init_subclass__(**kwargs)
        if cls.__dict__.get("regime"):
            Formulation._classes[cls.regime] = cls

    def __init__(self, kernel: str, dimension: int, eta: float | None, h_tolerance: float,
                 fixed_h: bool) -> None:
        self.kernel = Kernel(kernel, dimension)
        self.dimension = self.kernel.dimension
        self.eta, self.h_tolerance = check_settings(
            self.kernel, default_eta(self.kernel) if eta is None else eta, h_tolerance)
        self.fixed_h = bool(fixed_h)

    def smooth(self, domain: Domain, positions: np.ndarray, x: np.ndarray, z: np.ndarray,
               H: np.ndarray, near: Smoothing | None = None) -> Smoothing:
        """Solve (or, with ``fixed_h``, keep) the smoothing lengths ``H`` (``(N,)``, the
        starting guess or the fixed values) for the weights ``x``, ``z`` (``(N,)``) at the
        ``(N, d)`` positions and return the grad-h sums (SPEC §3.2); on the lists of
        ``near``, the smoothing of nearby positions, where they serve."""
        if self.fixed_h:
            return fixed_smoothing(domain, positions, x, z, H, self.kernel.id)
        return solve_smoothing_length(domain, positions, x, z, H, self.kernel.id, self.eta,
                                      tol=self.h_tolerance, near=near)

    # ------------------------------------------------------------------ hooks of a run
    # (what :class:`~varsph.simulation.Simulation` asks of its formulation; each formulation
    # implements them)
    thermal_name: str = "thermal variable"
    """The state's thermal variable, in messages."""

    def validate(self, domain: Domain, state: State) -> None:
        """Raise :class:`~varsph.errors.StateError` naming the first bad particle of a state
        a run starts from (:meth:`State.validate` with the formulation's rules and names)."""
        raise NotImplementedError

    def integrator(self) -> Any:
        """A new instance of the integrator a run of this formulation uses by default."""
        raise NotImplementedError

    def timestep(self, domain: Domain, state: State, rates: Any, courant: float) -> float:
        """The largest stable step from the rates a step starts from (SPEC §8)."""
        raise NotImplementedError

    def diagnostics(self, domain: Domain, state: State, rates: Any, matches: frozenset[str],
                    exact: Any) -> dict[str, Any]:
        """The conserved totals (the layout of :func:`varsph.diagnostics.totals`) of the
        state; ``rates`` are those carried by the integrator, evaluated at the fields named by
        ``matches`` (:meth:`~varsph.integrators.Integrator.matches`), ``exact()`` gives the
        state's own."""
        raise NotImplementedError

    def internal_energy_of(self, domain: Domain, state: State, rates: Any,
                           matches: frozenset[str], exact: Any) -> np.ndarray:
        """Specific internal energy of each particle, ``(N,)`` (arguments as for
        :meth:`diagnostics`)."""
        raise NotImplementedError

    def snapshot_fields(self, state: State, rates: Any) -> dict[str, np.ndarray]:
        """Per-particle arrays a snapshot stores (``PartType0``), by GADGET/SWIFT name."""
        raise NotImplementedError

    def energy_gradient(self, state: State, rates: Any) -> tuple[np.ndarray | None,
                                                                  np.ndarray | None]:
        """``(de/dmomenta (N, d), de/dthermal (N,))``: how the energy per unit amount ``e`` of
        each particle depends on its momenta and its thermal variable at fixed positions
        (``None`` where it does not), at the state ``rates`` were evaluated at: what the
        energy a held particle absorbs is measured with (:attr:`State.boundary_energy`)."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """The settings, with ``"regime"``: :meth:`from_dict` rebuilds the formulation."""
        raise NotImplementedError

    @classmethod
    def from_dict(cls, settings: dict[str, Any], dimension: int) -> Formulation:
        """The formulation :meth:`to_dict` describes, in ``dimension`` dimensions."""
        raise NotImplementedError

    # ------------------------------------------------------------------ hooks of an evaluation
    def check(self, state: State) -> State:
        """The state as the hooks read it (checked: named errors for bad input), possibly a
        new :class:`State` with converted arrays; the given one is not changed."""
        return state

    def weights(self, domain: Domain, state: State, t: float, x: np.ndarray | None
                ) -> tuple[np.ndarray, np.ndarray, Smoothing | None]:
        """``(x, z, pre)``: the volume and constraint weights (``(N,)``) of the state, ``x``
        the frozen weights if given; ``pre`` a smoothing pass made to find them (same
        ``H``, other ``x``: the engine re-sums it), or ``None``."""
        raise NotImplementedError

    def end_density(self, domain: Domain, state: State, x: np.ndarray, z: np.ndarray,
                    sm: Smoothing, t: float, guess: np.ndarray | None) -> tuple[Any, ForceTable]:
        """After the kernel sums: the formulation's densities (its own object: the
        thermodynamics, or the recovered primitives) and the table of the force pass.
        ``guess`` is what an integrator carries between iterates (SR: the last ``U``)."""
        raise NotImplementedError

    def run_force(self, lists: NeighbourLists, props: np.ndarray, par: np.ndarray,
                  out: np.ndarray, opt: int) -> None:
        """Run the compiled gather pass of the formulation's pair term over ``lists``
        (sorted frame) with the table ``props``, writing the sums to ``out``."""
        raise NotImplementedError

    def end_force(self, state: State, x: np.ndarray, z: np.ndarray, sm: Smoothing,
                  density: Any, sums: np.ndarray, t: float) -> Any:
        """The rates from the pass's sums (``(N, outputs)``, particle order): the equations of
        motion, with the formulation's source and connection terms."""
        raise NotImplementedError


def formulation_from_dict(settings: dict[str, Any], dimension: int) -> Formulation:
    """The formulation that ``settings`` (a formulation's ``to_dict()``, as snapshots store
    it) describe; ``"regime"`` names its class (``"newtonian"`` when absent)."""
    regime = settings.get("regime", "newtonian")
    try:
        cls = Formulation._classes[regime]
    except KeyError:
        raise ConfigError(f"unknown regime {regime!r} in the stored formulation "
                          f"(known: {', '.join(sorted(Formulation._classes))})") from None
    return cls.from_dict(settings, dimension)


def require_cartesian(form: Formulation, domain: Domain) -> None:
    """Raise :class:`~varsph.errors.ConfigError` unless ``domain`` is Cartesian (a plain
    :class:`Domain`: its own frame at every time), for a formulation whose equations of
    motion have no metric terms."""
    if type(domain) is not Domain:
        raise ConfigError(f"the {form.regime} formulation runs in Cartesian geometry (a plain "
                          f"Domain); got {domain!r}")


def in_frame(domain: Domain, state: State, t: float) -> tuple[Domain, State]:
    """The geometry's Cartesian frame in proper lengths at time ``t`` (:meth:`Domain.frame`)
    and the state with its positions in it, where the neighbour search, the H solve and the
    passes work. A plain :class:`Domain` is its own frame: then both come back unchanged."""
    frame = domain.frame(t)
    if frame is domain:
        return domain, state
    return frame, replace(state, positions=domain.to_frame(state.positions, t))


def density_pass(form: Formulation, domain: Domain, state: State, t: float, *,
                 x: np.ndarray | None = None, smoothing: Smoothing | None = None,
                 near: Smoothing | None = None
                 ) -> tuple[State, np.ndarray, np.ndarray, Smoothing]:
    """The first half of :func:`evaluate`: ``(checked state, x, z, smoothing)``, the state
    and the smoothing in the geometry's frame (:func:`in_frame`).

    ``x`` freezes the volume weights; ``smoothing`` reuses a smoothing pass made for the same
    positions and weights; ``near`` (the smoothing of nearby positions) lends its neighbour
    lists to the H solve (:func:`~varsph.engine.smoothing.solve_smoothing_length`).
    """
    domain, state = in_frame(domain, state, t)
    state = form.check(state)
    x, z, pre = form.weights(domain, state, t, x)
    if smoothing is not None:
        return state, x, z, smoothing
    if pre is not None:  # (the same H: it depends on z only; y and psi for the new x)
        return state, x, z, resum(pre, x, z, form.kernel.id, form.dimension, fixed=form.fixed_h)
    release_free_memory(state.n)  # (peak memory: before the H solve's lists)
    return state, x, z, form.smooth(domain, state.positions, x, z, state.smoothing_length, near)


def evaluate(form: Formulation, domain: Domain, state: State, t: float = 0.0, *,
             x: np.ndarray | None = None, smoothing: Smoothing | None = None,
             guess: np.ndarray | None = None, near: Smoothing | None = None) -> Any:
    """The rates of ``form`` for ``state`` at time ``t``: the one evaluation of every regime.

    Weights and H solve (:func:`density_pass`; ``x``, ``smoothing``, ``near`` as there), the
    formulation's end of density, the force pass over the smoothing's neighbour lists in the
    sorted frame, the sums scattered back to particle order, and the formulation's end of
    force, which returns its rates. ``guess`` goes to :meth:`Formulation.end_density`.

    The passes work in the geometry's frame at ``t`` (:func:`in_frame`: proper lengths; a
    plain :class:`Domain` is its own), and the hooks see the state and ``domain`` there; a
    formulation of a metric geometry turns the frame's gradients into its coordinates' and
    divides its densities by ``domain``'s :meth:`~Domain.density_factor` (Cartesian: 1).
    """
    with threads_for(state.n):
        state, x, z, sm = density_pass(form, domain, state, t, x=x, smoothing=smoothing,
                                       near=near)
        frame = domain.frame(t)
        density, table = form.end_density(frame, state, x, z, sm, t, guess)
        return force_pass(form, frame, state, x, z, sm, density, table, t)


def force_pass(form: Formulation, domain: Domain, state: State, x: np.ndarray, z: np.ndarray,
               sm: Smoothing, density: Any, table: ForceTable, t: float) -> Any:
    """The second half of :func:`evaluate`: the table in the sorted frame, the gather pass,
    the sums back in particle order, and :meth:`Formulation.end_force`."""
    n = state.n
    lists = sm.frame_lists(domain, state.positions)
    release_free_memory(n)  # (peak memory: before the table)
    props = np.empty((n, table.width))  # (the sorted frame: slot s is particle order[s])
    columns = table.columns
    for k, values in columns:
        if values.ndim == 2 and values.shape[1] < 3:  # (a vector: zero beyond its dimension)
            props[:, k + values.shape[1]:k + 3] = 0.0
    put_table(props, columns, sm.order)
    table.columns = []  # (peak memory: the table holds them now)
    del columns
    out_s = np.empty((n, table.outputs))  # (every row is written)
    with phase("force"):
        form.run_force(lists, props, table.par, out_s, table.opt)
    del props  # (peak memory: the rates are built without the table)
    sums = scatter_rows(out_s, sm.order)
    del out_s
    return form.end_force(state, x, z, sm, density, sums, t)

