"""Generic compiled pair-loop machinery: the gather driver :func:`gather_with` and the
per-particle tables and permutations around it.

A formulation supplies a *pair term* ``term(s, t, dx, dy, dz, r2, props, par, kid, d, opt,
acc) -> acc`` (inlined, see :func:`gather_with`) that adds neighbour ``t``'s contribution to
slot ``s``'s tuple of sums; the driver owns iteration, threading and the minimum image, and
knows no physics. Each pair is computed from both sides, so a term that is antisymmetric under
``s <-> t`` conserves the summed quantity to rounding (the two sides are evaluated in their own
order under the fast-math flags :data:`FAST`, so they are opposite to rounding, not bit for bit).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from .geometry import nearest_image
from .simd import tune_gathers
from .threads import n_threads

FAST = {"reassoc", "nsz", "arcp", "contract"}
"""numba ``fastmath`` flags of the gather passes: reassociation lets the compiler vectorise the
sums over neighbours (the order of additions changes, not their terms; no flag assumes finite
values, so non-finite results still reach the checks)."""


BLOCKS_PER_THREAD = 16
"""Blocks per thread of a gather pass: the threads take the next block as they finish one, so
that a thread slowed by the machine (a descheduled or slower core) takes fewer (with equal
static shares, a pass waits for the slowest)."""


@nb.njit(inline="always")
def block_size(n, nt):
    """Slots per block of a gather pass over ``n`` slots on ``nt`` threads (one block for one
    thread; else ``BLOCKS_PER_THREAD`` per thread, at least 256 slots)."""
    if nt <= 1:
        return max(n, 1)
    return max(256, (n + BLOCKS_PER_THREAD * nt - 1) // (BLOCKS_PER_THREAD * nt))


@intrinsic
def fetch_add(typingctx, counter, value):
    """``counter[0] += value`` atomically, returning the value before (an int64 array's first
    entry; for threads of a pass that share out work)."""
    if counter != types.int64[::1] or not isinstance(value, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, signature.args[0], ary,
                                       [context.get_constant(types.intp, 0)])
        v = context.cast(builder, args[1], signature.args[1], types.int64)
        return builder.atomic_rmw("add", ptr, v, "monotonic")

    return types.int64(counter, value), codegen


@nb.njit(inline="always")
def _list_sum(term, acc, s, off, nbr, pos, length, inv_length, image, props, par, kid, d, opt):
    """``acc`` plus ``term`` over slot ``s``'s list; ``image`` (a constant of the caller, so
    that the branch folds away) takes the minimum image, without it the plain separation."""
    xs = pos[s, 0]
    ys = pos[s, 1]
    zs = pos[s, 2]
    for k in range(np.uint64(off[s]), np.uint64(off[s + 1])):
        t = nbr[k]
        dx = xs - pos[t, 0]
        dy = ys - pos[t, 1]
        dz = zs - pos[t, 2]
        if image:  # (without branches; length 0 on open axes)
            dx = nearest_image(dx, length[0], inv_length[0])
            dy = nearest_image(dy, length[1], inv_length[1])
            dz = nearest_image(dz, length[2], inv_length[2])
        acc = term(s, t, dx, dy, dz, dx * dx + dy * dy + dz * dz, props, par, kid, d, opt, acc)
    return acc


@nb.njit(inline="always")
def _gather_slots(term, zero, s0, s1, off, nbr, pos, length, inv_length, wrap, props, par, kid,
                  d, opt, out, active):
    """:func:`gather_with` for the slots ``s0 <= s < s1`` (one thread)."""
    nk = len(zero)
    for s in range(s0, s1):
        if active.size and not active[s]:
            continue
        if wrap[s]:
            acc = _list_sum(term, zero, s, off, nbr, pos, length, inv_length, True, props, par,
                            kid, d, opt)
        else:  # (no neighbour across a periodic boundary: the plain separation, the same value)
            acc = _list_sum(term, zero, s, off, nbr, pos, length, inv_length, False, props, par,
                            kid, d, opt)
        for k in range(nk):
            out[s, k] = acc[k]


@nb.njit(inline="always")
def gather_with(term, zero, off, nbr, pos, length, inv_length, wrap, props, par, kid, d, opt,
                out, active, nt):
    """The gather loop over neighbour lists: ``out[s, k] = sum over t in nbr[off[s]:off[s+1]]
    of term(...)[k]`` for every slot ``s`` (with ``active`` non-empty: the slots where it is set;
    the other rows are left).

    ``term(s, t, dx, dy, dz, r2, props, par, kid, d, opt, acc) -> acc`` adds the contribution of
    neighbour ``t`` (minimum-image displacement ``r_s - r_t``, squared distance ``r2``) to the
    tuple ``acc`` (start value ``zero``, a tuple of floats) and returns it. ``pos`` is ``(N, 3)``
    (zero beyond the dimension), ``length`` the periodic lengths (0 on open axes) and
    ``inv_length`` their inverses (0 on open axes), ``wrap`` (uint8 ``(N,)``) 0 for a slot
    whose neighbours' plain separations are their minimum images (the minimum image, which
    then changes nothing, is skipped) and 1 for the others
    (:attr:`varsph.engine.neighbours.NeighbourLists.wrap`). ``props`` is an ``(N, k)`` table (a
    particle's quantities together: one or two cache lines per neighbour), ``par`` a float array,
    ``kid`` and ``d`` the kernel id and the dimension, ``opt`` an integer option of the term
    (which of its parts are on); all three are compile-time constants of the caller, so that
    the term's branches on them fold and the loop compiles to vector code. ``t`` is unsigned:
    use it only as an index.

    Each slot's sum is computed by one thread and written once: no races and no per-thread
    accumulators. The slots go in blocks (:func:`block_size`) that the ``nt`` threads take in
    turn (:func:`fetch_add`); a slot's sum is the same code on whichever thread takes it, so
    the results do not depend on the thread count. A pair's contribution is computed from both
    sides; a term antisymmetric in ``(s, t)`` conserves the summed quantity to rounding.
    """
    n = off.size - 1
    # (through the prange also for one thread: prange code has numba's numpy error model, and
    # outside it a division's zero-divisor check keeps the neighbour loop from vectorising)
    size = block_size(n, nt)
    nblk = (n + size - 1) // size
    # (the next block; read only through fetch_add inside the loop: numba does not see the
    # intrinsic's writes, and a plain read after the loop gave the initial 0)
    nxt = np.zeros(1, dtype=np.int64)
    for _th in nb.prange(nt):
        tune_gathers(term)
        b = fetch_add(nxt, 1)
        while b < nblk:
            _gather_slots(term, zero, b * size, min(n, (b + 1) * size), off, nbr, pos, length,
                          inv_length, wrap, props, par, kid, d, opt, out, active)
            b = fetch_add(nxt, 1)


@intrinsic
def float_bits(typingctx, x):
    """The bits of a float64 as an int64 (no conversion). For floats with the sign bit clear
    (``abs(x)``; a NaN then compares above every other value) the order of the bits is the
    order of the values: a maximum over them taken on their bits is an integer reduction,
    which the compiler vectorises without assuming finite values (a NaN still comes out)."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


def uniform(a: np.ndarray) -> bool:
    """Whether every entry of the array ``a`` has one value (False for an empty array and
    for one holding a NaN): a pass can then read a particle's own entry for its neighbour's."""
    return bool(a.size and a.min() == a.max())


@nb.njit(cache=True, parallel=True)
def _put_table(table, order, scalars, ks, vectors, kv):
    ident = order.size == 0  # (no order: the identity)
    for s in nb.prange(table.shape[0]):
        i = np.int64(s) if ident else np.int64(order[s])
        for c in range(ks.size):
            table[s, ks[c]] = scalars[c][i]
        for c in range(kv.size):
            v = vectors[c]
            for m in range(v.shape[1]):
                table[s, kv[c] + m] = v[i, m]


def _rows_as_float(name: str, values: np.ndarray, n: int) -> np.ndarray:
    """``values`` as a writeable contiguous float64 array of ``n`` rows (a copy only where
    needed: numba types read-only arrays apart, which would break the tuples of columns)."""
    v = np.ascontiguousarray(values, dtype=np.float64)
    if not v.flags.writeable:
        v = v.copy()
    if v.ndim not in (1, 2) or v.shape[0] != n:
        raise ValueError(f"{name} has shape {v.shape}, expected ({n},) or ({n}, m)")
    return v


def put_table(table: np.ndarray, columns: list[tuple[int, np.ndarray]],
              order: np.ndarray | None = None) -> None:
    """``table[s, k:k + m] = values[order[s]]`` for each ``(k, values)`` of ``columns``, with
    ``(N,)`` (``m = 1``) or ``(N, m)`` ``values``: the per-particle columns of a gather pass's
    table, in the sorted frame, written row by row in one compiled pass (each row of ``table``
    is written once, and no temporary arrays are made for contiguous float64 inputs). Without
    ``order`` the values are already in the table's order; ``order`` is a permutation of
    ``range(N)``, ``N = table.shape[0]``."""
    n = table.shape[0]
    if order is not None and order.shape != (n,):
        raise ValueError(f"order has shape {order.shape}, expected ({n},)")
    scalars, ks, vectors, kv = [], [], [], []
    for k, values in columns:
        v = _rows_as_float(f"column {k}", values, n)
        if not 0 <= int(k) <= table.shape[1] - (1 if v.ndim == 1 else v.shape[1]):
            raise ValueError(f"column {k} does not fit a table of {table.shape[1]} columns")
        if v.ndim == 1:
            scalars.append(v)
            ks.append(int(k))
        else:
            vectors.append(v)
            kv.append(int(k))
    if n == 0:
        return
    # (an empty group gets a placeholder array, never read: its index array is empty)
    _put_table(table, np.empty(0, dtype=np.int64) if order is None else order,
               tuple(scalars or [np.empty(0)]), np.array(ks, dtype=np.int64),
               tuple(vectors or [np.empty((0, 0))]), np.array(kv, dtype=np.int64))


@nb.njit(cache=True, parallel=True)
def _permute_rows(a, order, out, scatter):
    """``out[s] = a[order[s]]`` (gather) or, with ``scatter``, ``out[order[s]] = a[s]``, for
    ``(N,)`` or ``(N, m)`` arrays (the ``(N,)`` loop apart, faster than rows of one column,
    measurements: docs/engine.md#scalar-permutations; unsigned indices: no negative-index
    wrap)."""
    for s in nb.prange(order.size):
        i = np.uint64(order[s])
        src = np.uint64(s) if scatter else i
        dst = i if scatter else np.uint64(s)
        if a.ndim == 1:
            out[dst] = a[src]
        else:
            for c in range(a.shape[1]):
                out[dst, c] = a[src, c]


@nb.njit(cache=True, parallel=True)
def _displaced(order, window):
    count = 0
    for s in nb.prange(order.size):
        count += abs(np.int64(order[s]) - s) > window
    return count


def displaced(order: np.ndarray, window: int) -> int:
    """The number of slots ``s`` of the permutation ``order`` (``(N,)`` integers) that hold an
    index more than ``window`` away, ``|order[s] - s| > window``: how far a gather with it is
    from reading memory in order."""
    return int(_displaced(order, int(window))) if order.size else 0


def permute_rows_in_place(arrays: list[np.ndarray | None], order: np.ndarray) -> None:
    """``a[...] = a[order]`` (along the first axis) for each array of ``arrays``: an array
    listed twice (the same object) is permuted once, ``None`` is skipped, and arrays that
    overlap otherwise raise ``ValueError`` before any is written. Each goes through one
    scratch buffer, allocated before the first is written (so no array is left permuted and
    another not by a failed allocation), as :func:`take_rows` gathers."""
    n = order.size
    distinct: list[np.ndarray] = []
    for a in arrays:
        if a is None or any(a is b for b in distinct):
            continue
        if a.shape[:1] != (n,) or not a.flags.writeable:
            raise ValueError(f"an array of shape {a.shape} cannot be permuted in place by "
                             f"an order of {n} rows")
        if any(np.may_share_memory(a, b) for b in distinct):
            raise ValueError("arrays to permute in place overlap")
        distinct.append(a)
    if not distinct or n == 0:
        return
    scratch = np.empty(max(a.nbytes for a in distinct), dtype=np.uint8)
    for a in distinct:
        tmp = scratch[:a.nbytes].view(a.dtype).reshape(a.shape)
        _take_into(a, order, tmp)
        a[...] = tmp


def _take_into(a: np.ndarray, order: np.ndarray, out: np.ndarray) -> None:
    """``out[...] = a[order]`` along the first axis (``out`` contiguous, ``a``'s dtype,
    ``order.size`` rows): a float64 ``a``, ``(N,)`` or ``(N, m)``, in one parallel compiled
    pass, other dtypes through numpy."""
    if a.dtype == np.float64 and a.ndim <= 2 and a.shape[0] and order.size:
        _permute_rows(np.ascontiguousarray(a), order, out, False)
    else:
        np.take(a, order, axis=0, out=out)


def take_rows(a: np.ndarray, order: np.ndarray) -> np.ndarray:
    """``a[order]`` along the first axis, as a new contiguous array (a float64 ``a``, ``(N,)``
    or ``(N, m)``, in one parallel compiled pass; other dtypes through numpy). ``order`` holds
    indices in ``range(N)`` (not checked in the compiled pass)."""
    a = np.asarray(a)
    out = np.empty((order.size,) + a.shape[1:], dtype=a.dtype)
    _take_into(a, order, out)
    return out


def scatter_rows(a: np.ndarray, order: np.ndarray) -> np.ndarray:
    """The array ``out`` with ``out[order] = a`` (``order`` a permutation of ``range(N)``; the
    inverse of :func:`take_rows`; a float64 ``a`` in one parallel compiled pass)."""
    a = np.asarray(a)
    if order.shape != (a.shape[0],):
        raise ValueError(f"order has shape {order.shape}, expected ({a.shape[0]},)")
    if a.dtype != np.float64 or a.ndim > 2 or a.shape[0] == 0:
        out = np.empty_like(a)
        out[order] = a
        return out
    out = np.empty(a.shape)
    _permute_rows(np.ascontiguousarray(a), order, out, True)
    return out


@nb.njit(cache=True, parallel=True)
def _move_down(a, src, dst, count, nt):
    gap = src - dst
    chunk = max(gap, (count + nt - 1) // nt)
    nch = (count + chunk - 1) // chunk
    # each chunk's last `gap` entries are overwritten by the next chunk's writes: saved first
    # (a chunk is at least `gap` long; without overlap, gap >= count, there is one chunk)
    tails = np.empty((max(nch - 1, 0), gap), dtype=a.dtype)
    for k in nb.prange(nch - 1):
        end = src + (k + 1) * chunk
        for i in range(gap):
            tails[k, i] = a[end - gap + i]
    for k in nb.prange(nch):
        s0 = src + k * chunk
        d0 = dst + k * chunk
        m = min(chunk, count - k * chunk)
        direct = m - gap if k < nch - 1 else m
        for i in range(direct):  # (forward: each write lands below what is still to be read)
            a[d0 + i] = a[s0 + i]
        if k < nch - 1:
            for i in range(gap):
                a[d0 + direct + i] = tails[k, i]


def move_down(a: np.ndarray, src: int, dst: int, count: int) -> None:
    """``a[dst:dst + count] = a[src:src + count]`` for ``dst <= src`` (the ranges may overlap),
    in place and in parallel: chunks of at least ``src - dst`` entries, each chunk's last
    ``src - dst`` entries saved before the next chunk overwrites them (a temporary of that
    size per chunk). ``a`` is a contiguous 1-D array."""
    src, dst, count = int(src), int(dst), int(count)
    if not (0 <= dst <= src and src + count <= a.size):
        raise ValueError(f"cannot move {count} entries from {src} down to {dst} in {a.size}")
    if count == 0 or src == dst:
        return
    _move_down(a, src, dst, count, n_threads())
