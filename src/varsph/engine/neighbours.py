"""Cell order, the per-particle neighbour lists, and the pair list taken from them.

For a per-particle radius ``R`` (the support radius ``H`` or a search radius above it), the
neighbours of particle ``s`` are the ``t != s`` with ``|r_s - r_t| < max(R_s, R_t)`` (minimum
image on periodic axes). :func:`neighbour_lists` writes them as compressed lists ``(off,
nbr)``, each pair in both lists, without making a pair list: the particles are binned into
cells at least ``max(R)`` wide, numbered with axis 0 fastest and the rows in blocks along
axis 1 (:func:`cell_order`; by the first coordinate inside a cell), and each particle tests
the slots of each row of cells adjacent to its own (one slot range) that lie within ``max(R)``
along axis 0. Positions already in that cell order (the sorted frame of a step) are written
in one pass, each thread appending to its own region of one buffer, the candidates tested in
blocks of 8 by the vector code of :mod:`varsph.engine.simd`; other orders take a counting pass and a
write pass, and a periodic box with fewer than 3 cells along an axis an explicit cell stencil
(each pair once, then the lists). Time and memory are O(N) for a bounded neighbour number.
:class:`NeighbourLists` holds the lists of a sorted frame with what the gather passes need
(:func:`varsph.engine.loops.gather_with`), :func:`compact_csr` cuts lists to a smaller radius in
place, and :func:`find_pairs` gives each pair once (``i < j``), from the lists. This module
knows nothing about physics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from ..errors import StateError
from .geometry import Domain, nearest_image
from .loops import move_down
from .memory import kept_buffer
from .phases import timed
from .simd import (
    COMPRESS_STORE,
    PERMUTE8,
    compress8,
    compress8_packed,
    neighbours8,
    neighbours8_packed,
    neighbours8_unshifted,
)
from .threads import n_threads

_CELL_MARGIN = 1e-7
"""Relative margin of the cell size and of the list search's axis-0 window over ``max(R)``: far
above the rounding of the binning (``eps`` times the cells per axis), far below anything a
search pays for."""


_YBLOCK = 8
"""Rows of cells (along axis 0) are numbered in blocks of ``_YBLOCK`` consecutive rows along
axis 1, each block through all of axis 2 (:func:`_cell_id`). A sweep over the cells in this
order touches the table rows of about ``3 (_YBLOCK + 2)`` rows of cells at a time, instead of
three whole planes, few enough to stay in a core's L2 cache (measurements:
docs/engine.md#cell-numbering-in-blocks)."""


@nb.njit(cache=True, inline="always")
def _cell_id(cx, cy, cz, ncell):
    """The index of cell ``(cx, cy, cz)``: ``cx`` fastest (a row of cells holds consecutive
    indices), then the rows in blocks of ``_YBLOCK`` along axis 1 (row ``cy`` inside its block,
    then ``cz``), then the blocks. The identity order in 1-D and 2-D."""
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    b = cy // _YBLOCK
    nb_ = min(_YBLOCK, ny - b * _YBLOCK)  # (the last block may be smaller)
    return cx + nx * (b * _YBLOCK * nz + cz * nb_ + (cy - b * _YBLOCK))


@nb.njit(cache=True, inline="always")
def _cell_xyz(c, ncell):
    """The inverse of :func:`_cell_id`: ``(cx, cy, cz)`` of cell index ``c``."""
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    cx = c % nx
    r = c // nx
    b = r // (_YBLOCK * nz)
    rr = r - b * _YBLOCK * nz
    nb_ = min(_YBLOCK, ny - b * _YBLOCK)
    return cx, b * _YBLOCK + rr % nb_, rr // nb_


@nb.njit(cache=True, inline="always")
def _axis_cell(pos, i, k, lower, width, ncell):
    """Cell index of particle ``i`` along axis ``k`` (0 beyond the dimension), clamped."""
    if k >= pos.shape[1]:
        return 0
    ik = int(np.floor((pos[i, k] - lower[k]) / width[k]))
    return min(max(ik, 0), ncell[k] - 1)


@nb.njit(cache=True, parallel=True)
def _bin(pos, lower, width, ncell):
    n = pos.shape[0]
    cell = np.empty(n, dtype=np.int64)
    for i in nb.prange(n):
        cell[i] = _cell_id(_axis_cell(pos, i, 0, lower, width, ncell),
                           _axis_cell(pos, i, 1, lower, width, ncell),
                           _axis_cell(pos, i, 2, lower, width, ncell), ncell)
    return cell


@nb.njit(cache=True)
def _count_sort(cell, ncells):
    count = np.zeros(ncells, dtype=np.int64)
    for c in cell:
        count[c] += 1
    start = np.zeros(ncells + 1, dtype=np.int64)
    for c in range(ncells):
        start[c + 1] = start[c] + count[c]
    fill = start[:-1].copy()
    order = np.empty(cell.size, dtype=np.int64)
    for i in range(cell.size):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1
    return start, order


@nb.njit(cache=True, parallel=True)
def _sort_by_x(start, order, x):
    """Sort each cell's entries of ``order`` by ``x`` (stable; in place, in parallel; the keys
    are first gathered in cell order, so that the sorts read contiguous memory)."""
    key = np.empty(order.size)
    for s in nb.prange(order.size):
        key[s] = x[order[s]]
    for c in nb.prange(start.size - 1):
        a = start[c]
        b = start[c + 1]
        if b - a > 32:
            sub = order[a:b].copy()
            idx = np.argsort(key[a:b], kind="mergesort")
            for k in range(b - a):
                order[a + k] = sub[idx[k]]
            continue
        for k in range(a + 1, b):  # insertion sort: a cell holds few particles
            o = order[k]
            xo = key[k]
            m = k
            while m > a and key[m - 1] > xo:
                order[m] = order[m - 1]
                key[m] = key[m - 1]
                m -= 1
            order[m] = o
            key[m] = xo


def _sort_cells(cell: np.ndarray, ncells: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(start, order)``: the particles by cell (cell ``c`` holds ``order[start[c]:start[c+1]]``),
    by their first coordinate ``x`` inside a cell. Rows of cells (consecutive along axis 0) are
    then sorted by ``x`` as a whole, which bounds the candidates of the list search."""
    start, order = _count_sort(cell, ncells)
    _sort_by_x(start, order, np.ascontiguousarray(x))
    return start, order


_PAD = 16
"""The list search's inner loops run over whole blocks of ``_PAD`` candidates (the vector
width times the compiler's unrolling, so that no scalar remainder loop runs); the block past a
range's end is masked out."""


@nb.njit(cache=True, parallel=True)
def _gather(pos, R, order):
    """Coordinates ``(3, N + _PAD)`` (zero beyond ``d``) and squared radii ``(N + _PAD,)`` in
    cell order, contiguous; the ``_PAD`` entries at the end are zero (read, never used, by the
    list search's vector loops)."""
    n, d = pos.shape
    sp = np.zeros((3, n + _PAD))
    sR2 = np.zeros(n + _PAD)
    for s in nb.prange(n):
        i = order[s]
        sR2[s] = R[i] * R[i]
        for k in range(d):
            sp[k, s] = pos[i, k]
    return sp, sR2


@nb.njit(cache=True)
def _stencil(ncell, periodic, length, d):
    """The distinct cells adjacent to every cell (itself included), with their periodic shifts.

    Returns ``nbr (ncells, 27)`` (``-1`` pads), ``shift (ncells, 27, 3)`` (the image offset to add
    to a neighbour's position) and ``mi (3,)``: axes (periodic with fewer than 3 cells) on which
    the shift is ambiguous and the search falls back to the minimum image per pair.
    """
    ncells = ncell[0] * ncell[1] * ncell[2]
    nbr = np.full((ncells, 27), -1, dtype=np.int64)
    shift = np.zeros((ncells, 27, 3))
    mi = np.zeros(3, dtype=np.int64)
    for k in range(d):
        if periodic[k] and ncell[k] < 3:
            mi[k] = 1
    ax = np.empty((3, 3), dtype=np.int64)
    sh = np.zeros((3, 3))
    na = np.ones(3, dtype=np.int64)
    c3 = np.empty(3, dtype=np.int64)
    for c in range(ncells):
        c3[0], c3[1], c3[2] = _cell_xyz(c, ncell)
        for k in range(3):
            m = 0
            if k >= d:
                ax[k, 0] = 0
                sh[k, 0] = 0.0
                na[k] = 1
                continue
            for off in (-1, 0, 1):
                ck = c3[k] + off  # (the adjacent cell along axis k, and its image shift)
                shift_k = 0.0
                if periodic[k]:
                    if ck < 0:
                        ck += ncell[k]
                        shift_k = -length[k]
                    elif ck >= ncell[k]:
                        ck -= ncell[k]
                        shift_k = length[k]
                elif ck < 0 or ck >= ncell[k]:
                    continue
                dup = False
                for q in range(m):
                    if ax[k, q] == ck:
                        dup = True
                if not dup:
                    ax[k, m] = ck
                    sh[k, m] = 0.0 if mi[k] else shift_k
                    m += 1
            na[k] = m
        w = 0
        for a in range(na[0]):
            for b in range(na[1]):
                for e in range(na[2]):
                    cc = _cell_id(ax[0, a], ax[1, b], ax[2, e], ncell)
                    if cc < c:  # each cell pair once: the later cell is searched from the earlier
                        continue
                    nbr[c, w] = cc
                    shift[c, w, 0] = sh[0, a]
                    shift[c, w, 1] = sh[1, b]
                    shift[c, w, 2] = sh[2, e]
                    w += 1
    return nbr, shift, mi


@nb.njit(cache=True, inline="always")
def _wrap(t, L, on):
    if on:
        t -= L * np.floor(t / L + 0.5)
    return t


@nb.njit(cache=True, parallel=True)
def _cell_pairs(sp, sR2, start, nbr, shift, mi, length, order, off, pi, pj, fill):
    """Count (``fill=False``) or write the pairs found from each cell, in cell order.

    A slot ``s`` (a particle in cell order) is paired with the later slots ``t > s`` of its own
    and of the adjacent later cells; pairs are written as original indices ``(min, max)``.
    The test is ``r**2 < max(R_s, R_t)**2``.
    """
    ncells = start.size - 1
    x = sp[0]
    y = sp[1]
    z = sp[2]
    anymi = mi[0] + mi[1] + mi[2] > 0
    counts = np.zeros(ncells, dtype=np.int64)
    for c in nb.prange(ncells):
        w = off[c] if fill else 0
        cnt = 0
        for q in range(27):
            cc = nbr[c, q]
            if cc < 0:
                break
            for s in range(start[c], start[c + 1]):
                xs = x[s] - shift[c, q, 0]
                ys = y[s] - shift[c, q, 1]
                zs = z[s] - shift[c, q, 2]
                Rs2 = sR2[s]
                t0 = max(start[cc], s + 1)
                t1 = start[cc + 1]
                if not fill and not anymi:
                    for t in range(t0, t1):
                        dx = xs - x[t]
                        dy = ys - y[t]
                        dz = zs - z[t]
                        cnt += dx * dx + dy * dy + dz * dz < max(Rs2, sR2[t])
                    continue
                for t in range(t0, t1):
                    dx = _wrap(xs - x[t], length[0], mi[0])
                    dy = _wrap(ys - y[t], length[1], mi[1])
                    dz = _wrap(zs - z[t], length[2], mi[2])
                    if dx * dx + dy * dy + dz * dz < max(Rs2, sR2[t]):
                        if fill:
                            a = order[s]
                            b = order[t]
                            pi[w + cnt] = min(a, b)
                            pj[w + cnt] = max(a, b)
                        cnt += 1
        counts[c] = cnt
    return counts


@nb.njit(cache=True, inline="always")
def _axis_image(ck, n, periodic, L):
    """Cell index ``ck`` folded into ``[0, n)`` on a periodic axis with its image shift; ``-1``
    when it lies outside a non-periodic axis."""
    if ck < 0:
        if periodic:
            return ck + n, -L
        return -1, 0.0
    if ck >= n:
        if periodic:
            return ck - n, L
        return -1, 0.0
    return ck, 0.0


@nb.njit(cache=True, inline="always")
def _segments(c, start, ncell, periodic, length, seg):
    """The slot ranges holding the cells adjacent to cell ``c`` (itself included), with their
    image shifts: ``seg[k] = (lo, hi, shift_x, shift_y, shift_z)``; returns their number.

    Cells are at least the largest radius wide, so the adjacent cells are those within one
    along each axis; the cells of one row (consecutive along axis 0) hold consecutive slots, so
    each (axis-1, axis-2) offset is one contiguous range (two where it crosses a periodic
    boundary). Needs at least 3 cells on a periodic axis of the dimension (no cell is its own
    image); axes beyond the dimension have one cell.
    """
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    cx, cy, cz = _cell_xyz(c, ncell)
    m = 0
    for oz in range(-1 if nz > 1 else 0, 2 if nz > 1 else 1):
        tz, shz = _axis_image(cz + oz, nz, periodic[2], length[2])
        if tz < 0:
            continue
        for oy in range(-1 if ny > 1 else 0, 2 if ny > 1 else 1):
            ty, shy = _axis_image(cy + oy, ny, periodic[1], length[1])
            if ty < 0:
                continue
            row = _cell_id(0, ty, tz, ncell)
            for piece in range(3):
                # piece 0: the cells inside [0, nx); 1: wrapped below 0; 2: wrapped above nx
                x0 = cx - 1 if nx > 1 else cx
                x1 = cx + 1 if nx > 1 else cx
                shx = 0.0
                if piece == 0:
                    x0 = max(x0, 0)
                    x1 = min(x1, nx - 1)
                elif piece == 1:
                    if x0 >= 0 or not periodic[0]:
                        continue
                    x0 += nx
                    x1 = nx - 1
                    shx = -length[0]
                else:
                    if x1 < nx or not periodic[0]:
                        continue
                    x0 = 0
                    x1 -= nx
                    shx = length[0]
                lo = start[row + x0]
                hi = start[row + x1 + 1]
                if hi > lo:
                    seg[m, 0] = lo
                    seg[m, 1] = hi
                    seg[m, 2] = shx
                    seg[m, 3] = shy
                    seg[m, 4] = shz
                    m += 1
    return m


@nb.njit(cache=True, parallel=True)
def _wrap_flags(start, ncell, periodic, length, order, nt):
    """Per particle (``order[s]`` for slot ``s``): 1 where its cell is adjacent to a periodic
    boundary (a row range of its search has an image shift), else 0. A particle with 0 has
    only neighbours found without a shift, at ``|x_s - x_t| < max(R) <= L / 3`` along every
    axis, whose plain separation is then its minimum image exactly. Threads take contiguous
    ranges of cells."""
    ncells = start.size - 1
    wrap = np.empty(order.size, dtype=np.uint8)
    chunk = (ncells + nt - 1) // nt
    for th in nb.prange(nt):
        seg = np.empty((27 * 3, 5))
        for c in range(th * chunk, min(ncells, (th + 1) * chunk)):
            if start[c + 1] == start[c]:
                continue
            m = _segments(c, start, ncell, periodic, length, seg)
            w = 0
            for g in range(m):
                if seg[g, 2] != 0.0 or seg[g, 3] != 0.0 or seg[g, 4] != 0.0:
                    w = 1
            for s in range(start[c], start[c + 1]):
                wrap[order[s]] = w
    return wrap


@nb.njit(cache=True, inline="always")
def _is_neighbour(x, y, z, sR2, t, s, x0, y0, z0, shx, shy, shz, Rs2):
    """The list search's test: slot ``t != s`` within ``max(R_s, R_t)`` of slot ``s`` at
    ``(x0, y0, z0)`` (image shift ``sh``). The separation is ``(x_s - x_t) - shift``, which
    rounds alike from both sides, so the lists are symmetric at ties."""
    dx = (x0 - x[t]) - shx
    dy = (y0 - y[t]) - shy
    dz = (z0 - z[t]) - shz
    return (dx * dx + dy * dy + dz * dz < max(Rs2, sR2[t])) & (t != s)


_COUNT, _WRITE, _APPEND = 0, 1, 2
"""Modes of :func:`_slot_lists`: count the neighbours, write the counted lists, or write
the lists of an identity order into per-thread regions without counting first."""


@nb.njit(cache=True, parallel=True, fastmath={"nsz"})
def _slot_lists(sp, sR2, start, ncell, periodic, length, order, off, nbr, mode, stride, state,
                fill, nt):
    """Find every slot's neighbours ``t != s`` with ``r**2 < max(R_s, R_t)**2``.

    Slots are the cell order of ``sp``/``sR2``. The candidates of a slot are, in each row range
    of adjacent cells, those within ``max(R)`` along axis 0 (slots are by axis 0 inside a cell:
    :func:`_sort_cells`). Threads take contiguous ranges of cells (``state`` has a row per
    thread). ``mode``:

    * ``_COUNT``: ``off[order[s] + 1]`` = the number of neighbours, for the slots of the cells
      ``c`` with ``c % stride == 0``; ``state[th, :2] = (neighbours, slots)`` counted by thread
      ``th``, ``state[th, 3]`` the most candidates of a counted slot.
    * ``_WRITE``: the lists of the particles ``order[s]``, at ``nbr[off[order[s]]:...]`` as
      ``order[t]`` (``off`` from a full count).
    * ``_APPEND`` (``order`` the identity): thread ``th`` appends its slots' lists to its region
      of ``nbr``, from slot ``state[th, 0]`` at entry ``state[th, 1]`` until its range is done
      or the next slot's candidates (a bound of its writes) exceed the room left in the region
      (which ends at entry ``state[th, 2]``); it leaves the next slot and entry there, the
      most candidates of a slot it met (that one included) in ``state[th, 3]``, and
      ``off[s + 1]`` = slot ``s``'s length. ``fill`` says how (the same lists each way):
      ``_FILL_COMPRESS`` (:data:`varsph.engine.simd.COMPRESS_STORE`) tests each block of 8
      candidates and writes its neighbours in vector code (:func:`varsph.engine.simd.neighbours8`,
      one compress-store); ``_FILL_PACKED`` the same with the packed lanes from a table and
      an 8-lane store (:func:`varsph.engine.simd.neighbours8_packed`, any CPU); ``_FILL_PORTABLE``
      is branch-free scalar code: the tests of a row range go to a small buffer (a loop that
      vectorises), then every candidate is written at the next free entry, which advances
      only for a neighbour, so a rejected candidate is overwritten by the next write. A
      slot's writes reach at most its candidates + 8 entries past its start.
    """
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    ncells = nx * ny * nz
    x = sp[0]
    y = sp[1]
    z = sp[2]
    n = order.size
    maxrow = 0
    for c in range(ncells):
        maxrow = max(maxrow, start[c + 1] - start[c])
    maxrow = 3 * maxrow + _PAD
    # the axis-0 window: max(R) with margins for the rounding of x_s - shift - x_t
    xabs = 0.0
    for s in range(n):
        xabs = max(xabs, abs(x[s]))
    Rmax = np.sqrt(sR2.max()) * (1.0 + _CELL_MARGIN) + 8.0 * np.finfo(np.float64).eps * (
        xabs + abs(length[0])) if n else 0.0
    chunk = (ncells + nt - 1) // nt
    for th in nb.prange(nt):
        c0 = min(th * chunk, ncells)
        c1 = min((th + 1) * chunk, ncells)
        seg = np.empty((27 * 3, 5))
        plo = np.empty(27 * 3, dtype=np.uint64)
        phi = np.empty(27 * 3, dtype=np.uint64)
        buf = np.empty(maxrow, dtype=np.uint8)
        first = state[th, 0] if mode == _APPEND else 0
        w = state[th, 1] if mode == _APPEND else 0
        end = state[th, 2] if mode == _APPEND else 0
        found = 0
        slots = 0
        most = 0  # (the most candidates of a slot)
        stop = False
        for c in range(c0, c1):
            s0 = start[c]
            s1 = start[c + 1]
            if s1 <= first or s0 == s1 or (mode == _COUNT and c % stride):
                continue
            m = _segments(c, start, ncell, periodic, length, seg)
            for g in range(m):
                plo[g] = np.uint64(seg[g, 0])
                phi[g] = np.uint64(seg[g, 0])
            for s in range(max(s0, first), s1):
                x0 = x[s]
                # the candidates with |x_t - x_s| <= R_max: a row range is sorted by x and a
                # cell's slots come by x, so both ends only move forward
                total = np.uint64(0)
                for g in range(m):
                    xs = x0 - seg[g, 2]
                    rend = np.uint64(seg[g, 1])
                    while plo[g] < rend and x[plo[g]] < xs - Rmax:
                        plo[g] += 1
                    while phi[g] < rend and x[phi[g]] <= xs + Rmax:
                        phi[g] += 1
                    total += phi[g] - plo[g]
                most = max(most, np.int64(total))
                # (a bound of the writes: the candidates and a packed block's spill)
                if mode == _APPEND and w + np.int64(total) + _PAD > end:
                    first = s
                    stop = True
                    break
                a = order[s]
                Rs2 = sR2[s]
                us = np.uint64(s)
                ws = off[a] if mode == _WRITE else w
                cnt = 0
                y0 = y[s]
                z0 = z[s]
                for g in range(m):
                    shx = seg[g, 2]
                    shy = seg[g, 3]
                    shz = seg[g, 4]
                    lo = plo[g]
                    ln = phi[g] - lo
                    # whole blocks of _PAD (sp and sR2 are padded; the block's tail is masked)
                    lnp = (ln + np.uint64(_PAD - 1)) & ~np.uint64(_PAD - 1)
                    # unsigned slots: no negative-index wrap, so the loops vectorise
                    if mode == _COUNT:
                        for j in range(lnp):
                            t = lo + j
                            cnt += (_is_neighbour(x, y, z, sR2, t, us, x0, y0, z0, shx, shy, shz,
                                                  Rs2) & (j < ln))
                    elif mode == _WRITE:
                        for j in range(ln):
                            t = lo + j
                            if _is_neighbour(x, y, z, sR2, t, us, x0, y0, z0, shx, shy, shz, Rs2):
                                nbr[ws + cnt] = order[t]
                                cnt += 1
                    elif fill == _FILL_COMPRESS:
                        for b in range(0, ln, 8):
                            w += neighbours8(x, y, z, sR2, lo + b, ln - b, x0, y0, z0, shx, shy,
                                             shz, Rs2, us, nbr, w)
                    elif fill == _FILL_PACKED and shx == 0.0 and shy == 0.0 and shz == 0.0:
                        for b in range(0, ln, 8):  # (no image shift: none subtracted)
                            w += neighbours8_unshifted(x, y, z, sR2, lo + b, ln - b, x0, y0,
                                                       z0, shx, shy, shz, Rs2, us, nbr, w)
                    elif fill == _FILL_PACKED:
                        for b in range(0, ln, 8):
                            w += neighbours8_packed(x, y, z, sR2, lo + b, ln - b, x0, y0, z0,
                                                    shx, shy, shz, Rs2, us, nbr, w)
                    else:
                        for j in range(lnp):
                            t = lo + j
                            buf[j] = _is_neighbour(x, y, z, sR2, t, us, x0, y0, z0, shx, shy,
                                                   shz, Rs2)
                        for j in range(ln):
                            nbr[w] = lo + j
                            w += buf[j]
                if mode == _APPEND:
                    off[s + 1] = w - ws
                elif mode == _COUNT:
                    off[a + 1] = cnt
                    found += cnt
                    slots += 1
            if stop:
                break
        if mode == _APPEND:
            state[th, 0] = first if stop else n
            state[th, 1] = w
            state[th, 3] = most
        elif mode == _COUNT:
            state[th, 0] = found
            state[th, 1] = slots
            state[th, 3] = most


@nb.njit(cache=True)
def _is_identity(order):
    for s in range(order.size):
        if order[s] != s:
            return False
    return True


def _join_regions(nbr, state, base):
    """Move the filled part of each thread's region (``base[th]`` to ``state[th, 1]``) down
    to follow the previous one (:func:`varsph.engine.loops.move_down`, in parallel); returns the
    number of entries."""
    w = 0
    for th in range(base.size):
        m = int(state[th, 1] - base[th])
        move_down(nbr, base[th], w, m)  # (the first region is in place)
        w += m
    return w


_FILL_PORTABLE, _FILL_COMPRESS, _FILL_PACKED = 0, 1, 2
"""How :func:`_slot_lists` writes the lists in cell order (the same lists each way)."""

_FILL = _FILL_COMPRESS if COMPRESS_STORE else _FILL_PACKED
"""The list fill: a compress-store where the target has one, else the packed-lanes table
(faster than the portable loops on every CPU measured; measurements:
docs/engine.md#the-list-fill)."""

_KEEP = (_FILL_COMPRESS if COMPRESS_STORE else _FILL_PACKED if PERMUTE8 else _FILL_PORTABLE)
"""How :func:`_csr_keep` compacts the lists (the same lists each way): blocks of 8 through
:func:`varsph.engine.simd.compress8` (a compress-store), whole blocks of 8 through
:func:`varsph.engine.simd.compress8_packed` (a variable permute, AVX2) and the rest one by one, or
all one by one (the portable loop)."""

_REGION_MARGIN = 1.05
"""Size of a thread's region of the lists (:func:`_append_lists`) over the neighbours
expected from its sampled cells: a region that runs short is grown (one copy of it)."""

FILLS = {"portable": _FILL_PORTABLE, "compress": _FILL_COMPRESS, "packed": _FILL_PACKED}
"""The names of the ways to write and compact the lists (``fill`` of
:meth:`NeighbourLists.build`, ``keep`` of :meth:`NeighbourLists.compact`): the same lists bit
for bit each way, at different speeds. ``"compress"``: blocks of 8 through a compress-store
(:data:`varsph.engine.simd.COMPRESS_STORE`; LLVM emulates it on a CPU without one); ``"packed"``: the
packed lanes from a table and an 8-lane store (any CPU); ``"portable"``: plain loops."""


def _way(name: str | None, default: int, what: str) -> int:
    """The code in :data:`FILLS` of ``name`` (``None``: ``default``)."""
    if name is None:
        return default
    try:
        return FILLS[name]
    except KeyError:
        raise ValueError(f"{what} must be one of {sorted(FILLS)} or None, got {name!r}") from None


def _append_lists(sp, sR2, start, ncell3, per3, length3, order, nt, fill=_FILL,
                  margin=_REGION_MARGIN):
    """The lists of an identity ``order`` through :func:`_slot_lists` ``_APPEND``, without a
    counting pass: each thread's region is sized from the neighbours of a sample of its cells
    (times ``margin``, :data:`_REGION_MARGIN`), grown (the filled part copied) when it runs
    short, and the regions joined in the end; ``fill`` (:data:`_FILL`) writes them."""
    n = order.size
    ncells = start.size - 1
    off = np.zeros(n + 1, dtype=np.int64)
    state = np.zeros((nt, 4), dtype=np.int64)
    # (about 1000 slots of each thread's range sampled; an odd stride, against aliasing
    # with a lattice's rows)
    stride = max(1, n // (1000 * nt)) | 1
    _slot_lists(sp, sR2, start, ncell3, per3, length3, order, off, np.empty(0, np.uint32),
                _COUNT, stride, state, _FILL_PORTABLE, nt)
    chunk = (ncells + nt - 1) // nt
    first = start[np.minimum(np.arange(nt) * chunk, ncells)]
    slots = start[np.minimum((np.arange(nt) + 1) * chunk, ncells)] - first
    mean = state[:, 0].sum() / max(1, state[:, 1].sum())
    per = np.where(state[:, 1] > 0, state[:, 0] / np.maximum(state[:, 1], 1), mean)
    # (room at a region's end for a slot's candidates, which bound its writes: twice the most
    # of a sampled slot; a slot with more makes its region grow)
    spare = 2 * int(state[:, 3].max()) + _PAD
    need = (margin * per * slots).astype(np.int64) + spare
    base = np.concatenate([[0], np.cumsum(need)[:-1]]).astype(np.int64)
    # (below memory.TRIM_ABOVE particles the buffer of the last build, its pages resident)
    nbr = kept_buffer("lists", int(need.sum()), np.uint32, n)
    state[:, 0] = first
    state[:, 1] = base
    state[:, 2] = base + need
    while True:
        _slot_lists(sp, sR2, start, ncell3, per3, length3, order, off, nbr, _APPEND, 1, state,
                    fill, nt)
        short = state[:, 0] < n
        if not short.any():
            break
        # grow the regions that ran short to their filled part's rate over all their slots,
        # with room for twice the most candidates of a slot met (the one that did not fit too)
        done = np.maximum(state[:, 0] - first, 1)
        filled = state[:, 1] - base
        room = 2 * np.maximum(state[:, 3], spare)
        need = np.where(short, (1.1 * filled / done * slots).astype(np.int64) + room, need)
        new_base = np.concatenate([[0], np.cumsum(need)[:-1]]).astype(np.int64)
        grown = kept_buffer("lists", int(need.sum()), np.uint32, n)  # (not nbr: in use)
        for th in range(nt):
            grown[new_base[th]:new_base[th] + filled[th]] = nbr[base[th]:state[th, 1]]
        nbr, base = grown, new_base
        state[:, 1] = base + filled
        state[:, 2] = base + need
    m = _join_regions(nbr, state, base)
    np.cumsum(off, out=off)
    if nbr.base is None:  # (a new array: nothing else refers to it, its memory shrinks in place)
        nbr.resize(m, refcheck=False)
    else:  # (a view of the kept buffer)
        nbr = nbr[:m]
    return off, nbr


@nb.njit(cache=True)
def _exclusive_cumsum(counts):
    off = np.empty(counts.size + 1, dtype=np.int64)
    off[0] = 0
    for i in range(counts.size):
        off[i + 1] = off[i] + counts[i]
    return off


@nb.njit(cache=True)
def _bounds(pos):
    """Per-axis minimum and maximum of ``(N, d)`` positions (one pass; N >= 1)."""
    lo = pos[0].copy()
    hi = pos[0].copy()
    for i in range(1, pos.shape[0]):
        for k in range(pos.shape[1]):
            lo[k] = min(lo[k], pos[i, k])
            hi[k] = max(hi[k], pos[i, k])
    return lo, hi


def _cells(domain: Domain, pos: np.ndarray, cs: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bin ``(N, d)`` positions into cells at least ``cs`` wide (grown until there are at most
    ``4 N + 27``; periodic axes split evenly, open axes span the particles): ``(ncell (3,),
    width (d,), cell (N,))``."""
    n = pos.shape[0]
    per = domain.periodic
    # (a relative margin: extent / ncell and the binning round, and the searches rely on
    # cells at least cs wide)
    cs *= 1.0 + _CELL_MARGIN
    lower = domain.lower.copy()
    extent = domain.length.copy()
    if not per.all():  # open axes span the particles
        lo, hi = _bounds(pos)
        lower = np.where(per, lower, lo)
        extent = np.where(per, extent, hi - lo)
    while True:
        ncell = np.maximum(1, np.floor(extent / cs).astype(np.int64) + np.where(per, 0, 1))
        if np.prod(ncell.astype(np.float64)) <= 4.0 * n + 27.0:
            break
        cs *= 1.25
    width = np.where(per, extent / ncell, cs)
    ncell3 = np.ones(3, dtype=np.int64)
    ncell3[:pos.shape[1]] = ncell
    return ncell3, width, _bin(pos, lower, width, ncell3)


def _checked(domain: Domain, positions: np.ndarray, radius: np.ndarray):
    """Validated contiguous ``(N, d)`` positions and ``(N,)`` radii, with the periodic flags
    and lengths padded to 3 axes (``(3,)`` int64, ``(3,)`` float, 1 on open axes)."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    R = np.ascontiguousarray(radius, dtype=np.float64)
    n, d = pos.shape
    if d != domain.dimension:
        raise StateError(f"positions have {d} columns, the domain has dimension {domain.dimension}")
    if n >= 2**31 - 1:
        raise StateError(f"{n} particles: the neighbour lists and pairs hold 32-bit indices "
                         "(at most 2**31 - 2)")
    if R.shape != (n,):
        raise StateError(f"radius has shape {R.shape}, expected ({n},)")
    per = domain.periodic
    per3 = np.zeros(3, dtype=np.int64)
    per3[:d] = per
    length3 = np.ones(3)
    length3[:d] = np.where(per, domain.length, 1.0)
    if n == 0:
        return pos, R, per3, length3
    rmax = float(R.max())
    if not np.isfinite(rmax) or rmax <= 0.0:
        raise StateError(f"interaction radii must be positive and finite, max is {rmax!r}")
    for k in np.flatnonzero(per):
        if rmax > 0.5 * domain.length[k] * (1.0 + 1e-12):
            i = int(np.argmax(R))
            raise StateError(
                f"particle {i}: interaction radius {rmax:.6g} exceeds half the periodic box "
                f"length {domain.length[k]:.6g} along axis {k}; use more particles or a larger box"
            )
    return pos, R, per3, length3


def find_pairs(domain: Domain, positions: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All pairs ``i < j`` with ``|r_i - r_j| < max(R_i, R_j)`` (minimum image on periodic axes).

    Parameters
    ----------
    domain:
        The :class:`~varsph.engine.geometry.Domain`.
    positions:
        ``(N, d)`` float64 positions; on periodic axes inside the box.
    radius:
        ``(N,)`` positive interaction radii ``R`` (length units). On a periodic axis every
        ``R`` must be at most half the box length, so that the minimum image is the only image
        in range.

    Returns
    -------
    (pi, pj):
        int32 arrays of equal length with ``pi < pj``, each pair once, sorted by ``pi`` (the
        pairs of :func:`neighbour_lists`).
    """
    return pairs_from_csr(*neighbour_lists(domain, positions, radius))


def neighbour_lists(domain: Domain, positions: np.ndarray, radius: np.ndarray,
                    cells: CellOrder | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Every particle's neighbours: the ``t != s`` with ``|r_s - r_t| < max(R_s, R_t)``
    (minimum image on periodic axes), as ``(off, nbr)``: ``nbr[off[s]:off[s + 1]]`` are those
    of particle ``s`` (``off`` int64 ``(N + 1,)``, ``nbr`` uint32; each pair in both lists).

    Arguments as for :func:`find_pairs`. Particles are binned into cells at least ``max(R)``
    wide and each particle scans the cells adjacent to its own, in parallel over cells. Time
    and memory are O(N) for a bounded neighbour number, and no pair list is made. Positions
    already in the order of this binning (:func:`spatial_order` with ``cell_size = max(R)``)
    are written fastest, in one pass without a count (each list in cell order); other orders
    take a counting pass and a write pass. In a periodic box with fewer than 3 cells along an
    axis the pairs are found with an explicit cell stencil instead.

    ``cells`` (:func:`cell_order` of the particles at a cell size of at least ``max(R)``, the
    positions given in its order) saves binning them again.
    """
    return _lists(domain, positions, radius, cells)[:2]


def _lists(domain: Domain, positions: np.ndarray, radius: np.ndarray,
           cells: CellOrder | None = None, fill: int = _FILL,
           margin: float = _REGION_MARGIN) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`neighbour_lists` and the particles' :func:`_wrap_flags` (uint8 ``(N,)``; all 1
    where the pairs come from the explicit stencil of a small periodic box); ``fill`` and
    ``margin`` as in :func:`_append_lists`."""
    pos, R, per3, length3 = _checked(domain, positions, radius)
    n, d = pos.shape
    if n == 0:
        return np.zeros(1, dtype=np.int64), np.empty(0, dtype=np.uint32), np.empty(0, np.uint8)
    rmax = float(R.max())
    if cells is None:
        ncell3, _, cell = _cells(domain, pos, rmax)
        start, order = _sort_cells(cell, int(np.prod(ncell3)), pos[:, 0])
        identity = _is_identity(order)
    else:
        if (cells.order.size != n or cells.size < rmax
                or not _sorted_in_cells(cells.start, np.ascontiguousarray(pos[:, 0]))):
            raise ValueError(f"cells of {cells.order.size} particles at cell size {cells.size!r} "
                             f"do not fit {n} particles with radii up to {rmax!r} (positions in "
                             "the cells' order?)")
        ncell3, start, order = cells.ncell, cells.start, np.arange(n)
        identity = True
    sp, sR2 = _gather(pos, R, order)
    nt = n_threads()
    if np.all((per3 == 0) | (ncell3 >= 3)):
        wrap = _wrap_flags(start, ncell3, per3, length3, order, nt)
        if identity:
            return _append_lists(sp, sR2, start, ncell3, per3, length3, order, nt, fill,
                                 margin) + (wrap,)
        off = np.zeros(n + 1, dtype=np.int64)
        state = np.zeros((nt, 4), dtype=np.int64)
        _slot_lists(sp, sR2, start, ncell3, per3, length3, order, off, np.empty(0, np.uint32),
                    _COUNT, 1, state, _FILL_PORTABLE, nt)
        np.cumsum(off, out=off)
        nbr = np.empty(off[-1], dtype=np.uint32)
        _slot_lists(sp, sR2, start, ncell3, per3, length3, order, off, nbr, _WRITE, 1, state,
                    _FILL_PORTABLE, nt)
        return off, nbr, wrap
    # small periodic boxes (fewer than 3 cells along an axis): explicit stencil, minimum image,
    # each pair once, then the lists
    nbrc, shift, mi = _stencil(ncell3, per3, length3, d)
    dummy = np.empty(0, np.int32)
    counts = _cell_pairs(sp, sR2, start, nbrc, shift, mi, length3, order, start, dummy, dummy,
                         False)
    offp = _exclusive_cumsum(counts)
    pi = np.empty(offp[-1], dtype=np.int32)
    pj = np.empty(offp[-1], dtype=np.int32)
    _cell_pairs(sp, sR2, start, nbrc, shift, mi, length3, order, offp, pi, pj, True)
    return _csr(pi, pj, n) + (np.ones(n, dtype=np.uint8),)


@nb.njit(cache=True)
def _sorted_in_cells(start, x):
    """Whether ``x`` is non-decreasing inside each cell (a check that positions are in the
    order of a :class:`CellOrder`)."""
    for c in range(start.size - 1):
        for s in range(start[c] + 1, start[c + 1]):
            if x[s] < x[s - 1]:
                return False
    return True


@dataclass(frozen=True)
class CellOrder:
    """A binning of particles into cells (:func:`cell_order`)."""

    order: np.ndarray
    """``(N,)`` int64 permutation: slot ``s`` of the cell order is particle ``order[s]``."""
    ncell: np.ndarray
    """``(3,)`` int64 cells per axis (1 beyond the dimension)."""
    start: np.ndarray
    """``(ncells + 1,)`` int64: cell ``c`` holds the slots ``start[c]:start[c + 1]``."""
    size: float
    """The cell size asked for (the cells are at least this wide)."""


@timed("neighbours")
def cell_order(domain: Domain, positions: np.ndarray, cell_size: float) -> CellOrder:
    """The particles binned into cells of about ``cell_size`` (at least, and at most ``4 N``
    cells), numbered by :func:`_cell_id` (axis 0 fastest, rows in blocks along axis 1), and
    the permutation that puts them in cell order, by the first coordinate inside a cell (ties
    in the original order). Arrays gathered with it are spatially local, which makes the pair
    loops' memory accesses cache-friendly; :func:`neighbour_lists` of the positions in this
    order can take it instead of binning them again."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    cs = float(cell_size)
    if not (np.isfinite(cs) and cs > 0):
        raise StateError(f"cell size must be positive and finite, got {cell_size!r}")
    if pos.shape[0] == 0:
        return CellOrder(np.empty(0, np.int64), np.ones(3, np.int64), np.zeros(2, np.int64), cs)
    ncell3, _, cell = _cells(domain, pos, cs)
    start, order = _sort_cells(cell, int(np.prod(ncell3)), pos[:, 0])
    return CellOrder(order, ncell3, start, cs)


def spatial_order(domain: Domain, positions: np.ndarray, cell_size: float) -> np.ndarray:
    """The permutation (int64) of :func:`cell_order`: it puts the particles in cell order."""
    return cell_order(domain, positions, cell_size).order


def brute_force_pairs(domain: Domain, positions: np.ndarray, radius: np.ndarray) -> set[tuple[int, int]]:
    """Reference O(N^2) pair set (for tests and small N only)."""
    pos = np.asarray(positions, dtype=np.float64)
    n = pos.shape[0]
    i, j = np.triu_indices(n, k=1)
    dx = domain.displacement(pos[i], pos[j])
    r = np.sqrt((dx * dx).sum(axis=1))
    R = np.asarray(radius)
    sel = r < np.maximum(R[i], R[j])
    return set(zip(i[sel].tolist(), j[sel].tolist(), strict=True))


@nb.njit(cache=True)
def _csr(si, sj, n):
    deg = np.zeros(n + 1, dtype=np.int64)
    for p in range(si.size):
        deg[si[p] + 1] += 1
        deg[sj[p] + 1] += 1
    for s in range(n):
        deg[s + 1] += deg[s]
    off = deg
    fill = off[:-1].copy()
    nbr = np.empty(2 * si.size, dtype=np.uint32)
    for p in range(si.size):
        a = si[p]
        b = sj[p]
        nbr[fill[a]] = b
        fill[a] += 1
        nbr[fill[b]] = a
        fill[b] += 1
    return off, nbr


@nb.njit(cache=True)
def _csr_slot_pairs(off, nbr):
    n = off.size - 1
    m = 0
    for s in range(n):
        for k in range(off[s], off[s + 1]):
            m += nbr[k] > s
    si = np.empty(m, dtype=np.int32)
    sj = np.empty(m, dtype=np.int32)
    m = 0
    for s in range(n):
        for k in range(off[s], off[s + 1]):
            if nbr[k] > s:
                si[m] = s
                sj[m] = nbr[k]
                m += 1
    return si, sj


def pairs_from_csr(off: np.ndarray, nbr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pair list ``(si, sj)`` (int32, ``si < sj``, each pair once) of neighbour lists."""
    return _csr_slot_pairs(off, nbr)


@nb.njit(cache=True, parallel=True, fastmath={"nsz"})
def _csr_keep(off, nbr, pos, length, inv_length, R, kept, ends, keep, nt):
    """Compact the lists of each thread's contiguous slot range to the front of that range, in
    place (a list's entries only move down); ``kept[s]`` is slot ``s``'s new length and
    ``ends[th]`` where thread ``th``'s kept entries end. The tests of a list go to a buffer (a
    loop that vectorises), then the list is compacted (``keep``, see :data:`_KEEP`): in blocks
    of 8 (``_FILL_COMPRESS``: :func:`varsph.engine.simd.compress8`), in whole blocks of 8 and the
    rest one by one (``_FILL_PACKED``: :func:`varsph.engine.simd.compress8_packed`, whose 8-entry
    store stays inside the block's list: ``w <= k``), or without branches, one entry at a
    time."""
    n = off.size - 1
    total = nbr.size
    most = 0
    for s in range(n):
        most = max(most, off[s + 1] - off[s])
    chunk = (n + nt - 1) // nt
    for th in nb.prange(nt):
        buf = np.empty(most + 8, dtype=np.uint8)  # (+8: compress8 reads whole blocks)
        s0 = min(th * chunk, n)
        w = off[s0]
        for s in range(s0, min((th + 1) * chunk, n)):
            xs = pos[s, 0]
            ys = pos[s, 1]
            zs = pos[s, 2]
            Rs = R[s]
            k0 = np.uint64(off[s])
            m = np.uint64(off[s + 1]) - k0
            for j in range(m):
                t = nbr[k0 + j]
                dx = nearest_image(xs - pos[t, 0], length[0], inv_length[0])
                dy = nearest_image(ys - pos[t, 1], length[1], inv_length[1])
                dz = nearest_image(zs - pos[t, 2], length[2], inv_length[2])
                Rm = max(Rs, R[t])
                buf[j] = dx * dx + dy * dy + dz * dz < Rm * Rm
            w0 = w
            j0 = np.uint64(0)
            if keep == _FILL_COMPRESS:  # (whole blocks inside nbr; the rest below)
                while j0 < m and k0 + j0 + np.uint64(8) <= total:
                    w += compress8(nbr, k0 + j0, buf, j0, m - j0, nbr, w)
                    j0 += np.uint64(8)
            elif keep == _FILL_PACKED:  # (whole blocks of the list; the rest below)
                while j0 + np.uint64(8) <= m:
                    w += compress8_packed(nbr, k0 + j0, buf, j0, nbr, w)
                    j0 += np.uint64(8)
            for j in range(j0, m):
                nbr[w] = nbr[k0 + j]  # written always, kept if inside (w <= k0 + j: in place)
                w += buf[j]
            kept[s] = w - w0
        ends[th] = w


def _csr_join(off, nbr, ends, new_off, nt):
    """Move each thread range's kept block (after :func:`_csr_keep`) down to its final place
    (:func:`varsph.engine.loops.move_down`, in parallel)."""
    n = off.size - 1
    chunk = (n + nt - 1) // nt
    for th in range(1, nt):
        s0 = min(th * chunk, n)
        move_down(nbr, off[s0], new_off[s0], ends[th] - off[s0])


def compact_csr(off: np.ndarray, nbr: np.ndarray, pos: np.ndarray, length: np.ndarray,
                inv_length: np.ndarray, radius: np.ndarray,
                keep: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The lists ``(off, nbr)`` of the neighbours within ``max(R_s, R_t)`` (order kept):
    ``nbr`` is compacted in place (the lists are its first ``off[-1]`` entries, in parallel
    per thread range, then one forward move per range); ``off`` is new. ``pos`` is ``(N, 3)``, ``length`` and
    ``inv_length`` as in :class:`NeighbourLists`. ``keep``: how the lists are compacted, a name
    of :data:`FILLS` (``None``: the fastest this CPU has, :data:`_KEEP`; the same lists each
    way)."""
    nt = n_threads()
    kept = np.empty(off.size - 1, dtype=np.int64)
    ends = np.zeros(nt, dtype=np.int64)
    _csr_keep(off, nbr, pos, length, inv_length, np.ascontiguousarray(radius, dtype=np.float64),
              kept, ends, _way(keep, _KEEP, "keep"), nt)
    new_off = np.zeros(off.size, dtype=np.int64)
    np.cumsum(kept, out=new_off[1:])
    _csr_join(off, nbr, ends, new_off, nt)
    return new_off, nbr


@dataclass
class NeighbourLists:
    """Neighbour lists in a sorted frame, with what the gather loops
    (:func:`varsph.engine.loops.gather_with`) need besides them."""

    off: np.ndarray
    """``(N + 1,)`` int64: slot ``s``'s neighbours are ``nbr[off[s]:off[s + 1]]``."""
    nbr: np.ndarray
    """uint32 neighbour slots (each pair in both lists)."""
    pos: np.ndarray
    """``(N, 3)`` positions of the slots (zero beyond the dimension)."""
    length: np.ndarray
    """``(3,)`` periodic lengths, 0 on open axes."""
    inv_length: np.ndarray
    """``(3,)`` their inverses, 0 on open axes."""
    wrap: np.ndarray
    """``(N,)`` uint8: 1 where a slot's list may hold a neighbour across a periodic boundary,
    so that the passes take the minimum image; 0 where every neighbour's plain separation is
    its minimum image (the slot's cell is not adjacent to a periodic boundary)."""

    @classmethod
    @timed("neighbours")
    def build(cls, domain: Domain, positions: np.ndarray, radius: np.ndarray,
              cells: CellOrder | None = None, *, fill: str | None = None,
              region_margin: float | None = None) -> NeighbourLists:
        """The lists of the pairs with ``r < max(R_s, R_t)`` for ``(N, d)`` positions (slots;
        ``cells`` as for :func:`neighbour_lists`).

        Where the positions are in cell order (written in one pass, each thread into its own
        region of the lists), ``fill`` names how the lists are written (:data:`FILLS`;
        ``None``: the fastest this CPU has, :data:`_FILL`) and ``region_margin`` sizes each
        thread's region over the neighbours expected from a sample (``None``:
        :data:`_REGION_MARGIN`; a small one makes regions run short and grow). Either way the
        lists are the same, bit for bit: they are there to compare the fills, measure them and
        test the regions' growth."""
        margin = _REGION_MARGIN if region_margin is None else float(region_margin)
        if not (np.isfinite(margin) and margin > 0.0):
            raise ValueError(f"region_margin must be positive and finite, got {region_margin!r}")
        pos = np.ascontiguousarray(positions, dtype=np.float64)
        n, d = pos.shape
        off, nbr, wrap = _lists(domain, pos, radius, cells, _way(fill, _FILL, "fill"), margin)
        pos3 = np.zeros((n, 3))
        pos3[:, :d] = pos
        length = np.zeros(3)
        inv = np.zeros(3)
        for k in np.flatnonzero(domain.periodic):
            length[k] = domain.length[k]
            inv[k] = 1.0 / domain.length[k]
        return cls(off=off, nbr=nbr, pos=pos3, length=length, inv_length=inv, wrap=wrap)

    def arrays(self) -> tuple[np.ndarray, ...]:
        """``(off, nbr, pos, length, inv_length, wrap)``: the lists' arguments of a gather
        pass (:func:`varsph.engine.loops.gather_with`), in its order."""
        return self.off, self.nbr, self.pos, self.length, self.inv_length, self.wrap

    @timed("neighbours")
    def compact(self, domain: Domain, radius: np.ndarray, *, keep: str | None = None) -> None:
        """Keep the neighbours within ``max(R_s, R_t)`` (``keep``: how, as for
        :func:`compact_csr`)."""
        self.off, nbr = compact_csr(self.off, self.nbr, self.pos, self.length, self.inv_length,
                                    radius, keep)
        self.nbr = None
        m = int(self.off[-1])
        try:  # shrink in place (the memory of the tail goes back) when nothing else refers to it
            nbr.resize(m)
        except ValueError:
            nbr = nbr[:m]
        self.nbr = nbr

    def within(self, radius: np.ndarray) -> NeighbourLists:
        """A copy holding the neighbours within ``max(R_s, R_t)`` for the ``(N,)`` radii
        ``radius`` (slots' order; these lists unchanged)."""
        off, nbr = compact_csr(self.off, self.nbr[:int(self.off[-1])].copy(), self.pos,
                               self.length, self.inv_length, radius)
        return NeighbourLists(off=off, nbr=nbr[:int(off[-1])], pos=self.pos,
                              length=self.length, inv_length=self.inv_length, wrap=self.wrap)

    def pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """``(si, sj)``: each pair once (int32, ``si < sj``)."""
        return pairs_from_csr(self.off, self.nbr)

    @property
    def n_pairs(self) -> int:
        """The number of pairs (each once)."""
        return int(self.off[-1]) // 2
