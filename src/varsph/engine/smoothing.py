"""The smoothing-length constraint and the grad-h factors Omega and psi (SPEC §3.2).

Each particle's support radius solves ``H_a**d * n_a(H_a) = eta**d * z_a`` with
``n_a(H) = sum_b z_b W(r_ab, H)``, by Newton's method with a bisection safeguard. The solve works
on a candidate pair list built with a search radius ``R_a >= H_a``; a particle whose root lies
beyond its search radius gets a larger one and the list is rebuilt. Then

``Omega_a = 1 + H_a / (d n_a) sum_b z_b dW/dH``,
``psi_a = H_a / (d n_a Omega_a) sum_b x_b dW/dH``,

and ``y_a = sum_b x_b W(r_ab, H_a)``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cache

import numba as nb
import numpy as np

from ..errors import ConfigError, ConvergenceError, StateError
from . import memory
from .geometry import Domain
from .kernels import NORM, kernel_all, w_qdw
from .loops import FAST, gather_with, put_table, scatter_rows, take_rows, uniform
from .neighbours import NeighbourLists, cell_order
from .phases import timed
from .threads import n_threads

NO_PSI = 8
"""Flag of a force pass's ``opt``: ``psi = 0`` for every particle (fixed H), so its column is
not read."""
EQUAL_H = 16
"""Flag of a force pass's ``opt``: every particle has the same ``H`` (a uniform fixed
smoothing length), so ``F(r, H_b) = F(r, H_a)``: the kernel factor is computed once and the
neighbour's ``H`` columns are not read."""


@dataclass
class Smoothing:
    """Result of a smoothing pass. Arrays have shape ``(N,)`` in the particles' order.

    The passes work in a *sorted frame*: slot ``s`` is particle ``order[s]`` (cell order, so that
    the loops read spatially local memory). ``lists`` holds the neighbour lists of that frame
    (every pair within ``max(H_i, H_j)``, and with ``lists_wider`` also candidates beyond it,
    whose terms in the passes are exact zeros; ``None`` for sums over an explicit pair list).
    The pair list ``si``, ``sj`` (slots, each pair within ``max(H_i, H_j)`` once) is made from
    them on first access for the code that loops over pairs; ``pi``, ``pj`` give the same
    pairs as particle indices.
    """

    H: np.ndarray
    """Support radius [length]."""
    y: np.ndarray
    """Smoothed weight ``y_a = sum_b x_b W(r_ab, H_a)``."""
    n_tilde: np.ndarray
    """Constraint sum ``sum_b z_b W(r_ab, H_a)``."""
    omega: np.ndarray
    """``Omega^z_a`` (1 for fixed H)."""
    psi: np.ndarray
    """``psi_a`` (0 for fixed H)."""
    order: np.ndarray
    """Slot -> particle index of the sorted frame (a permutation)."""
    iterations: int = 0
    """Newton/bisection iterations of the last solve."""
    lists: NeighbourLists | None = field(default=None, repr=False)
    lists_wider: bool = field(default=False, repr=False)
    """Whether ``lists`` also hold candidates beyond ``max(H_i, H_j)`` (the H solve's search
    radius, :data:`_COMPACT_ABOVE`)."""
    slot_pairs: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    """``(si, sj)`` once built (or given)."""
    skin: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    """``(positions, radius)`` (sorted frame) the ``lists`` were built at: they hold every pair
    within ``max(R_s, R_t)`` of those positions, so that an H solve at nearby positions can
    reuse them (:func:`solve_smoothing_length` with ``near``); ``None`` where they may not."""

    @property
    def si(self) -> np.ndarray:
        """First slot of each pair within ``max(H_i, H_j)`` (``si < sj``; built on first access)."""
        return self._slots()[0]

    @property
    def sj(self) -> np.ndarray:
        """Second slot of each pair."""
        return self._slots()[1]

    def _slots(self) -> tuple[np.ndarray, np.ndarray]:
        if self.slot_pairs is None:
            self.slot_pairs = self._exact_lists().pairs()
        return self.slot_pairs

    def _exact_lists(self) -> NeighbourLists:
        """The lists of the pairs within ``max(H_i, H_j)`` (a compacted copy where ``lists``
        hold more)."""
        lists = self.neighbour_lists()
        return lists.within(self.gather(self.H)) if self.lists_wider else lists

    @property
    def n_pairs(self) -> int:
        """The number of pairs within ``max(H_i, H_j)`` (each once)."""
        return self._exact_lists().n_pairs if self.slot_pairs is None else self.slot_pairs[0].size

    def release_lists(self, domain: Domain) -> None:
        """Free the neighbour lists (their memory); :meth:`neighbour_lists` rebuilds them."""
        if self.lists is not None:
            self.__dict__["_released"] = (domain, np.ascontiguousarray(
                self.lists.pos[:, :domain.dimension]))
            self.lists = None
            self.skin = None  # (rebuilt lists hold the pairs within H only)

    def neighbour_lists(self) -> NeighbourLists | None:
        """The neighbour lists (rebuilt after :meth:`release_lists`; ``None`` for sums over an
        explicit pair list)."""
        if self.lists is None and "_released" in self.__dict__:
            domain, pos = self.__dict__.pop("_released")
            self.lists = NeighbourLists.build(domain, pos, self.gather(self.H))
            self.lists_wider = False
        return self.lists

    def pass_flags(self) -> int:
        """The flags ``NO_PSI`` and ``EQUAL_H`` of a force pass's ``opt`` that hold for these
        sums (``psi = 0`` everywhere; one ``H`` for all)."""
        return (NO_PSI if not self.psi.any() else 0) | (EQUAL_H if uniform(self.H) else 0)

    def frame_lists(self, domain: Domain, positions: np.ndarray) -> NeighbourLists:
        """The neighbour lists of the frame for the gather passes: :meth:`neighbour_lists`, or
        lists built for ``positions`` (``(N, d)``, particle order) where there are none."""
        lists = self.neighbour_lists()
        if lists is None:
            self.lists = lists = NeighbourLists.build(domain, self.gather(positions),
                                                      self.gather(self.H))
            self.lists_wider = False
        return lists

    @property
    def pi(self) -> np.ndarray:
        """First particle index of each pair (``pi < pj``; made on first access and kept)."""
        return self._particle_pairs()[0]

    @property
    def pj(self) -> np.ndarray:
        """Second particle index of each pair."""
        return self._particle_pairs()[1]

    def _particle_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        cached = self.__dict__.get("_pairs")
        if cached is None or cached[2] is not self.si:
            a, b = self.order[self.si], self.order[self.sj]
            cached = (np.minimum(a, b).astype(np.int32), np.maximum(a, b).astype(np.int32), self.si)
            self.__dict__["_pairs"] = cached
        return cached[0], cached[1]

    def particle_arrays(self) -> list[np.ndarray]:
        """The arrays in particle order (the frame's lists and pairs are not)."""
        return [self.H, self.y, self.n_tilde, self.omega, self.psi]

    def numbered_as_frame(self) -> None:
        """Say that the particles are now numbered as the frame's slots (their arrays were
        put in the frame's order): :attr:`order` becomes the identity. The frame, its lists
        and slot pairs stay as they are."""
        self.order = np.arange(self.order.size, dtype=self.order.dtype)
        self.__dict__.pop("_pairs", None)  # (particle indices of the old numbering)

    def gather(self, a: np.ndarray) -> np.ndarray:
        """``a`` (particle order, first axis) in the sorted frame."""
        return take_rows(a, self.order)

    def scatter(self, a_sorted: np.ndarray) -> np.ndarray:
        """``a_sorted`` (sorted frame) back in particle order."""
        return scatter_rows(a_sorted, self.order)


_NO_DERIVATIVES = 1
"""Flag of ``opt`` of :func:`_z_term` and :func:`_zx_term`: the sums without their ``dW/dH``
columns."""
_UNIFORM = 2
"""Flag of ``opt`` of :func:`_z_term` and :func:`_zx_term`: every particle has the same
weights (equal masses with the mass reference, for example), so the slot's own weights are
read for its neighbour's: the same values, one column fewer gathered per weight (the sums are
the same bit for bit, the passes faster; measurements: docs/engine.md#uniform-weights-in-the-h-solve)."""


@nb.njit(inline="always")
def _z_term(s, t, dx, dy, dz, r2, props, par, kid, d, opt, acc):
    """SPEC §3.2 sums at ``H_s`` with the weight ``z`` (row 0): ``sum z_t w(q)`` and
    ``sum z_t (d w + q w'(q))`` (``n`` and ``dn/dH`` up to ``C_d / H**d`` and ``-1/H``; the
    second stays zero with the flag ``_NO_DERIVATIVES`` of ``opt``; with ``_UNIFORM``, ``z_t``
    is read as ``z_s``)."""
    q = np.sqrt(r2) * props[s, 2]
    w, g = w_qdw(q, kid, d)
    zt = props[s if opt & _UNIFORM else t, 0]
    if opt & _NO_DERIVATIVES:
        return acc[0] + zt * w, acc[1]
    return acc[0] + zt * w, acc[1] + zt * (d * w + g)


@nb.njit(inline="always")
def _zx_term(s, t, dx, dy, dz, r2, props, par, kid, d, opt, acc):
    """:func:`_z_term` for the weights ``z`` (row 0) and ``x`` (row 1). With the flag
    ``_NO_DERIVATIVES`` of ``opt`` the derivative sums are left out (columns 1 and 3 stay
    zero: fixed H needs none); with ``_UNIFORM`` both weights are read at ``s``."""
    q = np.sqrt(r2) * props[s, 2]
    w, g = w_qdw(q, kid, d)
    u = s if opt & _UNIFORM else t
    zt = props[u, 0]
    xt = props[u, 1]
    if opt & _NO_DERIVATIVES:
        return acc[0] + zt * w, acc[1], acc[2] + xt * w, acc[3]
    g += d * w
    return acc[0] + zt * w, acc[1] + zt * g, acc[2] + xt * w, acc[3] + xt * g


@cache
def _z_pass(kid: int, d: int, opt: int = 0):
    """The compiled :func:`_z_term` pass for kernel ``kid`` in ``d`` dimensions (constants of
    the compiled code, so that the kernel's branches fold and the loop vectorises; ``opt``:
    the flags ``_NO_DERIVATIVES``, no derivative sum, and ``_UNIFORM``, uniform weights)."""
    @nb.njit(cache=True, parallel=True, fastmath=FAST)
    def run(off, nbr, pos, length, inv_length, wrap, props, out, active, nt):
        gather_with(_z_term, (0.0, 0.0), off, nbr, pos, length, inv_length, wrap, props,
                    props[0, :1], kid, d, opt, out, active, nt)
    return run


@cache
def _zx_pass(kid: int, d: int, opt: int = 0):
    """The compiled :func:`_zx_term` pass (see :func:`_z_pass` for ``opt``)."""
    @nb.njit(cache=True, parallel=True, fastmath=FAST)
    def run(off, nbr, pos, length, inv_length, wrap, props, out, active, nt):
        gather_with(_zx_term, (0.0, 0.0, 0.0, 0.0), off, nbr, pos, length, inv_length, wrap,
                    props, props[0, :1], kid, d, opt, out, active, nt)
    return run


@nb.njit(cache=True, parallel=True)
def _finish_sums(out, props, active, C, W0, dW0, d, nw, same):
    """Scale the raw sums of :func:`_z_pass`/:func:`_zx_pass` (rows where ``active`` is set, or
    all rows with ``active`` empty) to ``sum_b w_b W(r_ab, H_a)`` and ``sum_b w_b dW/dH``,
    adding the self term (``W(0, H) = C w(0) / H**d``; columns of ``props``: the weights and
    ``1/H``). With ``same`` (the two weights are one array, summed once by :func:`_z_pass`)
    the second weight's raw sums are the first's."""
    for s in nb.prange(out.shape[0]):
        if active.size and not active[s]:
            continue
        if same:
            out[s, 2] = out[s, 0]
            out[s, 3] = out[s, 1]
        ih = props[s, 2]
        ihd = ih**d
        cw = C * ihd
        for k in range(nw):
            wt = props[s, k]
            out[s, 2 * k] = cw * out[s, 2 * k] + wt * W0 * ihd
            out[s, 2 * k + 1] = -cw * ih * out[s, 2 * k + 1] + wt * dW0 * ihd * ih


@dataclass(frozen=True)
class SumPass:
    """One kernel-sum pass of :func:`list_sums`, as :func:`recording_passes` records it."""

    slots: int
    """Slots summed (all, or those set in ``active``)."""
    weights: int
    """Weight arrays the pass reads: 2 (``x`` and ``z``), or 1 (``z`` alone, or ``x is z``)."""
    derivatives: bool
    """Whether the neighbour sums of the ``dW/dH`` columns were taken."""
    uniform: bool
    """Whether the pass read each slot's own weights for its neighbours' (every weight has one
    value: the flag ``_UNIFORM``)."""


_PASS_LOGS: list[list[SumPass]] = []
"""The lists of the pass recordings open now (:func:`recording_passes`)."""


@contextlib.contextmanager
def recording_passes(log: list[SumPass] | None = None) -> Iterator[list[SumPass]]:
    """Append a :class:`SumPass` to ``log`` (a new list where none is given; the block's
    value) for each pass of :func:`list_sums` run inside the block: the H solve's Newton passes
    and its closing pass, the sums of :func:`resum` and :func:`fixed_smoothing`. What the
    solve costs (passes and slots summed) and which compiled variant each pass took, for
    benchmarks and tests; outside a recording nothing is recorded (one check per pass)."""
    log = [] if log is None else log
    _PASS_LOGS.append(log)
    try:
        yield log
    finally:
        _PASS_LOGS.remove(log)


def _record_pass(n: int, active: np.ndarray | None, nw: int, opt: int) -> None:
    slots = n if active is None else int(np.count_nonzero(active))
    rec = SumPass(slots=slots, weights=nw, derivatives=not (opt & _NO_DERIVATIVES),
                  uniform=bool(opt & _UNIFORM))
    for log in _PASS_LOGS:
        log.append(rec)


def _sorted_weights(x: np.ndarray, z: np.ndarray,
                    order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The weights ``(x, z)`` in the sorted frame ``order``, as float64; one array for both
    when ``x is z`` (so that :func:`list_sums` sums them once)."""
    zs = take_rows(np.asarray(z, dtype=np.float64), order)
    return (zs if x is z else take_rows(np.asarray(x, dtype=np.float64), order)), zs


@timed("smoothing")
def list_sums(lists: NeighbourLists, H: np.ndarray, z: np.ndarray, x: np.ndarray | None,
              kernel_id: int, d: int, active: np.ndarray | None = None,
              out: np.ndarray | None = None, derivatives: bool = True,
              uniform_weights: bool = True) -> np.ndarray:
    """Kernel sums at each slot's own ``H`` over its neighbour list, self term included
    (sorted frame; SPEC §3.2). The lists must hold every particle within ``H`` of a slot.

    Columns: ``sum z W``, ``sum z dW/dH`` and, with ``x``, ``sum x W``, ``sum x dW/dH``. With
    ``active`` (bool) only those slots are computed; the other rows of ``out`` are left.
    ``derivatives=False`` (with ``x``; for fixed H) skips the neighbour sums of the ``dW/dH``
    columns, which then hold the self term only. With ``x is z`` (one array: the mass and
    number references) one pass gives both weights' sums. Where every weight has one value
    (equal masses with the mass reference, say) the pass reads each slot's own weights for its
    neighbours' (the same sums to rounding, faster); ``uniform_weights=False`` gathers them
    anyway (the general pass: to compare the two, or to measure what the uniform one saves).
    A pass run inside :func:`recording_passes` is recorded there.
    """
    nw = 1 if x is None else 2
    n = H.size
    props = np.empty((n, 3))  # (column 1, x, is read only when given)
    put_table(props, [(0, z), (2, 1.0 / H)] + ([] if x is None else [(1, x)]))
    if out is None:
        out = np.zeros((n, 2 * nw)) if active is not None else np.empty((n, 2 * nw))
    act = np.empty(0, dtype=np.bool_) if active is None else active
    same = x is z  # (the mass and number references: one sum serves both weights)
    opt = 0 if derivatives or x is None else _NO_DERIVATIVES
    if uniform_weights and uniform(z) and (x is None or same or uniform(x)):
        opt |= _UNIFORM
    if _PASS_LOGS:
        _record_pass(n, active, 1 if x is None or same else 2, opt)
    run = (_z_pass(int(kernel_id), int(d), opt) if x is None or same
           else _zx_pass(int(kernel_id), int(d), opt))
    run(*lists.arrays(), props, out, act, n_threads())
    W0, _, dW0 = kernel_all(0.0, 1.0, int(kernel_id), int(d))  # the self term at H = 1
    _finish_sums(out, props, act, float(NORM[kernel_id, d - 1]), W0, dW0, int(d), nw, same)
    return out


_COMPACT_ABOVE = memory.TRIM_ABOVE
"""Systems of at least this many particles have the H solve's lists compacted to the pairs
within ``max(H_i, H_j)`` before the passes that follow (the lists' memory sets the peak of a
step there); smaller ones keep the candidates of the search radius, whose terms are exact
zeros: those cost less in the passes than the compaction (measurements:
docs/engine.md#uncompacted-lists-for-small-systems). Those lists also serve the H solves of
nearby positions (:attr:`Smoothing.skin`). :func:`compacting_above` sets it for a block."""


@contextlib.contextmanager
def compacting_above(n_particles: int) -> Iterator[None]:
    """Inside the block, the H solves compact their lists from ``n_particles`` particles on
    instead of :data:`_COMPACT_ABOVE` (restored after it): ``0`` compacts them always, a number
    above the system's size never. To measure where compaction starts to pay, or to compare
    the rates over kept and compacted lists (the same to rounding). Process-wide while it is
    open, like the settings it stands for."""
    global _COMPACT_ABOVE
    old = _COMPACT_ABOVE
    _COMPACT_ABOVE = int(n_particles)
    try:
        yield
    finally:
        _COMPACT_ABOVE = old

_SEARCH = 1.05
"""Search radius of the H solve's candidate lists, in units of the current ``H`` (the guess,
which the integrator predicts from the velocity divergence): a root beyond it costs a rebuild
of the lists (rare: docs/engine.md#search-radius-of-the-h-solve), while every list entry is
paid in each Newton pass and in memory."""


def _max_radius(domain: Domain) -> float:
    """The largest radius allowed by the periodic box (half the shortest periodic length)."""
    if domain.periodic.any():
        return 0.5 * float(domain.length[domain.periodic].min()) * (1.0 - 1e-12)
    return np.inf


def check_settings(kernel, eta: float, h_tolerance: float) -> tuple[float, float]:
    """Validated ``(eta, h_tolerance)`` of the H constraint (SPEC §3.2) for a
    :class:`~varsph.engine.kernels.Kernel`: ``eta**d`` must exceed the self contribution
    ``C_d w(0)`` and ``0 < h_tolerance < 1e-3``; raises :class:`~varsph.errors.ConfigError`."""
    eta_f = float(eta)
    w0 = {0: 0.5, 1: 22.0 / 81.0, 2: 1.0, 3: 1.0, 4: 1.0}[kernel.id]  # w(0)
    if not np.isfinite(eta_f) or eta_f**kernel.dimension <= NORM[kernel.id, kernel.dimension - 1] * w0:
        raise ConfigError(f"eta={eta!r} is too small for kernel {kernel.name} in {kernel.dimension}-D: "
                          "the self contribution alone exceeds the constraint")
    tol = float(h_tolerance)
    if not (0 < tol < 1e-3):
        raise ConfigError(f"h_tolerance must be in (0, 1e-3), got {h_tolerance!r}")
    return eta_f, tol


def constraint_residual(H: np.ndarray, n_tilde: np.ndarray, z: np.ndarray, eta: float,
                        d: int) -> np.ndarray:
    """Relative residual ``|H^d n - eta^d z| / (eta^d z)`` of the constraint (SPEC §9 T6)."""
    target = eta**d * z
    return np.abs(H**d * n_tilde - target) / target


_CLOSED = 1e-14
"""A converged slot whose last Newton correction is below this relative size keeps the ``H``
its sums were taken at (a change at rounding level, and the constraint met to ``d`` times
it): those sums are then its final grad-h sums, and the closing pass skips it."""


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _newton_step(H, sums, target, lo, hi, R, active, stuck, closed, tol, d):
    """One safeguarded Newton step on ``f(H) = H**d n(H) - eta**d z`` (SPEC §3.2) for the
    ``active`` slots (sums of :func:`list_sums`: ``n`` and ``dn/dH``), in place; returns
    whether any slot is still active.

    The bracket ``[lo, hi]`` narrows with the sign of ``f``; a step leaving it (or with
    ``f' <= 0``) is replaced by bisection (doubling while there is no upper bound). A root
    beyond the search radius ``R`` marks the slot ``stuck``. Converged: the residual and the
    Newton step are both below ``tol``; the (quadratically smaller) Newton correction is then
    still applied, which makes the final ``H`` independent of the starting guess to rounding
    (time reversibility), unless it is below ``_CLOSED`` relative (or the step was a
    bisection): then ``H`` stays where the sums were taken, and the slot is marked
    ``closed`` (its sums are the final ones).
    """
    more = 0
    for s in nb.prange(H.size):
        if not active[s]:
            continue
        Ha = H[s]
        Hd = Ha**d
        f = Hd * sums[s, 0] - target[s]
        fp = d * Hd / Ha * sums[s, 0] + Hd * sums[s, 1]
        if f < 0:
            lo[s] = max(lo[s], Ha)
        if f > 0:
            hi[s] = min(hi[s], Ha)
        Hn = Ha - f / fp
        bad = not np.isfinite(Hn) or Hn < lo[s] or Hn > hi[s] or fp <= 0
        if bad:
            Hn = 0.5 * (lo[s] + hi[s]) if np.isfinite(hi[s]) else 2.0 * Ha
        # points beyond the search radius cannot be evaluated with these lists
        st = Hn >= R[s] and f <= 0
        Hn = min(Hn, R[s])
        step = abs(Hn - Ha) / Ha
        conv = step < tol and abs(f) < tol * target[s] and not st
        keep = conv and (bad or step < _CLOSED)
        H[s] = Ha if keep else Hn
        closed[s] = keep
        stuck[s] = st
        active[s] = not (conv or st)
        more += active[s]
    return more > 0


def solve_smoothing_length(
    domain: Domain,
    positions: np.ndarray,
    x: np.ndarray,
    z: np.ndarray,
    H_guess: np.ndarray,
    kernel_id: int,
    eta: float,
    tol: float = 1e-10,
    max_iter: int = 100,
    near: Smoothing | None = None,
) -> Smoothing:
    """Solve the H constraint for every particle and return the grad-h quantities.

    Parameters
    ----------
    domain, positions:
        Domain and ``(N, d)`` positions.
    x, z:
        ``(N,)`` volume weights and constraint weights (SPEC §3.2, §5).
    H_guess:
        ``(N,)`` starting support radii (e.g. those of the previous step).
    kernel_id, eta:
        Kernel id and the constraint parameter ``eta_H``.
    tol:
        Stop when the last Newton step satisfies ``|dH| / H < tol``.
    max_iter:
        Iteration limit per candidate list; exceeding it raises :class:`ConvergenceError`.
    near:
        The smoothing of nearby positions (an implicit integrator's previous iterate): where
        its lists can serve (:attr:`Smoothing.skin`: every root within the radius they were
        built with, less the displacements since), the solve runs on them in its frame,
        without a new search; else (a root beyond) it searches as without ``near``. The
        result is the same to rounding (the sums' order of additions differs).
    """
    d = domain.dimension
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    n = pos.shape[0]
    Rcap = _max_radius(domain)
    H = np.minimum(np.asarray(H_guess, dtype=np.float64).copy(), Rcap)
    if not np.all(np.isfinite(H)) or np.any(H <= 0):
        i = int(np.flatnonzero(~(np.isfinite(H) & (H > 0)))[0])
        raise StateError(f"particle {i}: starting smoothing length must be positive, got {H[i]!r}")
    if near is not None and near.skin is not None and near.lists is not None:
        sm = _solve_near(domain, pos, x, z, H, kernel_id, eta, tol, max_iter, near)
        if sm is not None:
            return sm
    # Work in the sorted frame (cell order; see Smoothing): indices below are slots, reported
    # as particles through `order`.
    # (cells of the search radius: the lists below are then built in this order, fastest)
    cells = cell_order(domain, pos, float(min(_SEARCH * H.max(), Rcap)))
    order = cells.order
    pos = take_rows(pos, order)
    H = take_rows(H, order)
    xs, zs = _sorted_weights(x, z, order)
    target = eta**d * zs
    R = np.minimum(_SEARCH * H, Rcap)
    lo = np.zeros(n)
    hi = np.full(n, np.inf)
    active = np.ones(n, dtype=bool)
    total_iter = 0
    # (all four grad-h sums in each pass: a slot that closes keeps those of its last pass)
    sums = np.zeros((n, 4))
    closed = np.zeros(n, dtype=bool)
    for _rebuild in range(60):
        lists = NeighbourLists.build(domain, pos, R, cells if _rebuild == 0 else None)
        stuck = np.zeros(n, dtype=bool)
        for _it in range(max_iter):
            total_iter += 1
            list_sums(lists, H, zs, xs, kernel_id, d, active=active, out=sums)
            if not _newton_step(H, sums, target, lo, hi, R, active, stuck, closed, tol, d):
                break
        if not stuck.any():
            break
        if np.any(stuck & (R >= Rcap)):
            i = int(np.flatnonzero(stuck & (R >= Rcap))[0])
            raise StateError(
                f"particle {order[i]}: the smoothing length needed (> {R[i]:.6g}) exceeds half the "
                "periodic box; use more particles or a larger box"
            )
        R = np.where(stuck, np.minimum(1.5 * R, Rcap), R)
        hi = np.where(stuck, np.inf, hi)
        active = stuck
    if active.any():
        i = int(np.flatnonzero(active)[0])
        raise ConvergenceError(
            f"smoothing length of particle {order[i]} did not converge after {total_iter} iterations: "
            f"H={H[i]!r}, bracket=[{lo[i]!r}, {hi[i]!r}], tolerance {tol:g}"
        )
    # The lists hold every pair within max(H_i, H_j) at the final H, and the candidates beyond
    # add exact zeros to every sum; large systems keep only those pairs (_COMPACT_ABOVE). Then
    # the closing pass over them, for the slots whose H moved after their last sums.
    wider = n < _COMPACT_ABOVE
    if not wider:
        lists.compact(domain, H)
    if not closed.all():
        list_sums(lists, H, zs, xs, kernel_id, d, active=~closed, out=sums)
    sm = _from_sums(H, sums[:, 0::2], sums[:, 1::2], d, None, None, total_iter, False, order, lists,
                    xs is zs, wider)
    if wider:  # (the lists hold every pair within the search radius R of these positions)
        sm.skin = (pos, R)
    return sm


def _solve_near(domain, pos, x, z, H, kernel_id, eta, tol, max_iter, near):
    """:func:`solve_smoothing_length` on the lists of ``near`` (its frame and ``skin``), or
    ``None`` where a root lies beyond what they hold. ``H`` in particle order."""
    d = domain.dimension
    order = near.order
    base, R_built = near.skin
    ps = take_rows(pos, order)
    # (positions continued from the lists' own, not wrapped: each slot's neighbours keep their
    # plain or minimum-image separations across a periodic boundary)
    step = domain.displacement(ps, base)
    moved = np.sqrt(np.sum(step**2, axis=1))
    # every neighbour within R_built - moved_s - moved_t of slot s is in its list
    R = R_built - moved - float(moved.max(initial=0.0))
    Hs = take_rows(H, order)
    if np.any(Hs >= R):
        return None
    lists = NeighbourLists(off=near.lists.off, nbr=near.lists.nbr, pos=np.zeros((ps.shape[0], 3)),
                           length=near.lists.length, inv_length=near.lists.inv_length,
                           wrap=near.lists.wrap)
    lists.pos[:, :d] = base + step
    xs, zs = _sorted_weights(x, z, order)
    target = eta**d * zs
    n = ps.shape[0]
    lo = np.zeros(n)
    hi = np.full(n, np.inf)
    active = np.ones(n, dtype=bool)
    stuck = np.zeros(n, dtype=bool)
    closed = np.zeros(n, dtype=bool)
    sums = np.zeros((n, 4))
    iterations = 0
    for _ in range(max_iter):
        iterations += 1
        list_sums(lists, Hs, zs, xs, kernel_id, d, active=active, out=sums)
        more = _newton_step(Hs, sums, target, lo, hi, R, active, stuck, closed, tol, d)
        if stuck.any():
            return None
        if not more:
            break
    else:
        return None  # (the full solve iterates further and names the particle)
    if not closed.all():
        list_sums(lists, Hs, zs, xs, kernel_id, d, active=~closed, out=sums)
    sm = _from_sums(Hs, sums[:, 0::2], sums[:, 1::2], d, None, None, iterations, False, order, lists,
                    xs is zs, True)
    sm.skin = near.skin
    return sm


def _from_sums(H, sums, dsums, d, si, sj, iterations, fixed, order, lists=None, same=False,
               wider=False):
    """The :class:`Smoothing` of sums in the sorted frame ``order`` (arrays back in particle
    order). ``same``: the two weights were one array, so ``n_tilde`` equals ``y`` (scattered
    once); ``wider``: the lists hold candidates beyond ``max(H_i, H_j)``."""
    n_tilde, y = sums[:, 0], sums[:, 1]
    if fixed:  # (constants: made in particle order, not scattered)
        omega, psi = np.ones_like(H), np.zeros_like(H)
    else:
        omega = 1.0 + H / (d * n_tilde) * dsums[:, 0]
        psi = H / (d * n_tilde * omega) * dsums[:, 1]
    sm = Smoothing(H=H, y=y, n_tilde=n_tilde, omega=omega, psi=psi, order=order,
                   iterations=iterations, lists=lists, lists_wider=wider,
                   slot_pairs=None if si is None else (si, sj))
    for name in ("H", "y") + (() if same else ("n_tilde",)) + (() if fixed else ("omega", "psi")):
        setattr(sm, name, sm.scatter(getattr(sm, name)))
    if same:
        sm.n_tilde = sm.y.copy()
    return sm


def resum(sm: Smoothing, x: np.ndarray, z: np.ndarray, kernel_id: int, d: int,
          fixed: bool = False) -> Smoothing:
    """Sums ``y``, ``n_tilde`` and the factors ``Omega``, ``psi`` for new weights ``x``, ``z``
    (``(N,)``, particle order) at the positions and ``H`` of ``sm``, over its neighbour lists
    (SPEC §3.2). With ``fixed=True`` (H not tied to the particles) ``Omega = 1``, ``psi = 0``."""
    lists = sm.neighbour_lists()
    o = sm.order
    H = sm.gather(sm.H)
    xs, zs = _sorted_weights(x, z, o)
    sums = list_sums(lists, H, zs, xs, kernel_id, d, derivatives=not fixed)
    return _from_sums(H, sums[:, 0::2], sums[:, 1::2], d, None, None, 0, fixed, o, lists, xs is zs,
                      sm.lists_wider)


def fixed_smoothing(domain: Domain, positions: np.ndarray, x: np.ndarray, z: np.ndarray,
                    H: np.ndarray, kernel_id: int) -> Smoothing:
    """Sums at prescribed ``H`` with ``Omega = 1`` and ``psi = 0`` (SPEC §3.1, fixed H)."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    H = np.ascontiguousarray(H, dtype=np.float64)
    if not np.all(np.isfinite(H)) or np.any(H <= 0):
        i = int(np.flatnonzero(~(np.isfinite(H) & (H > 0)))[0])
        raise StateError(f"particle {i}: smoothing length must be positive, got {H[i]!r}")
    cells = cell_order(domain, pos, float(H.max()))  # (the lists' cells: built fastest)
    o = cells.order
    Hs = take_rows(H, o)
    lists = NeighbourLists.build(domain, take_rows(pos, o), Hs, cells)
    xs, zs = _sorted_weights(x, z, o)
    sums = list_sums(lists, Hs, zs, xs, kernel_id, domain.dimension,
                  derivatives=False)  # (fixed H: Omega = 1, psi = 0)
    return _from_sums(Hs, sums[:, 0::2], sums[:, 1::2], domain.dimension, None, None, 0, True, o, lists,
                      xs is zs)
