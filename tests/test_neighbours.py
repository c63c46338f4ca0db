"""The cell-list pair finder returns exactly the brute-force pair set (each pair once, i < j)."""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import matrix
from hypothesis import given, settings
from hypothesis import strategies as st

from varsph.engine.geometry import Domain
from varsph.engine.neighbours import FILLS, NeighbourLists, brute_force_pairs, find_pairs
from varsph.errors import StateError


@st.composite
def point_sets(draw):
    d = draw(st.integers(1, 3))
    n = draw(st.integers(1, 120))
    periodic = draw(st.lists(st.booleans(), min_size=d, max_size=d))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    box = rng.uniform(0.5, 2.0, d)
    clustered = draw(st.booleans())
    if clustered:  # strongly non-uniform: a dense clump plus sparse points
        x = np.where(rng.random((n, 1)) < 0.7, 0.5 + 0.05 * rng.normal(size=(n, d)),
                     rng.random((n, d)))
        x = np.mod(x, 1.0) * box
    else:
        x = rng.random((n, d)) * box
    x = np.minimum(x, np.nextafter(box, 0))  # stay inside [0, L)
    rmax = 0.5 * box.min() if any(periodic) else box.max()
    R = rng.uniform(0.01, 1.0, n) * draw(st.floats(0.05, 1.0)) * rmax
    return Domain(d, box=box, periodic=periodic), x, R


@settings(max_examples=150, deadline=None)
@given(point_sets())
def test_pairs_equal_brute_force(case):
    domain, x, R = case
    pi, pj = find_pairs(domain, x, R)
    found = list(zip(pi.tolist(), pj.tolist(), strict=True))
    assert all(i < j for i, j in found)
    assert len(set(found)) == len(found)  # each pair once
    assert set(found) == brute_force_pairs(domain, x, R)


def test_radius_above_half_box_is_rejected():
    dom = Domain(2, box=[1.0, 1.0], periodic=True)
    x = np.random.default_rng(1).random((10, 2))
    R = np.full(10, 0.2)
    R[7] = 0.6
    with pytest.raises(StateError, match="particle 7.*half the periodic box"):
        find_pairs(dom, x, R)


def test_memory_and_count_scale_linearly():
    """O(N): the pair count per particle stays fixed as N grows at fixed neighbour number."""
    counts = []
    for n in (1000, 8000):
        rng = np.random.default_rng(2)
        dom = Domain(3, box=[1.0, 1.0, 1.0], periodic=True)
        x = rng.random((n, 3))
        R = np.full(n, 1.5 * n ** (-1 / 3))
        pi, _ = find_pairs(dom, x, R)
        counts.append(pi.size / n)
    assert abs(counts[1] / counts[0] - 1.0) < 0.05


@pytest.mark.parametrize(*matrix({"periodic": [True, False, "mixed"], "d": [1, 2, 3]},
                                 lambda periodic, d: d < 3 or periodic == "mixed"))  # (3-D: 10 s each)
def test_pairs_equal_brute_force_many_cells(d, periodic):
    """Larger sets (many cells per axis: the half-radius cell rows, image shifts at the box
    faces), uniform and clumped, with varying radii."""
    rng = np.random.default_rng(10 * d + (periodic is True))
    per = [k % 2 == 0 for k in range(d)] if periodic == "mixed" else periodic
    box = np.array([1.0, 0.7, 1.3][:d])
    n = {1: 400, 2: 1200, 3: 2000}[d]
    for clumped in (False, True):
        x = rng.random((n, d)) * box
        if clumped:
            x = np.mod(0.5 * box + 0.08 * box * rng.normal(size=(n, d)), box)
        x = np.minimum(x, np.nextafter(box, 0))
        R = rng.uniform(0.5, 1.0, n) * 2.5 * (box.prod() / n) ** (1 / d)
        dom = Domain(d, box=box, periodic=per)
        pi, pj = find_pairs(dom, x, R)
        found = list(zip(pi.tolist(), pj.tolist(), strict=True))
        assert all(i < j for i, j in found) and len(set(found)) == len(found)
        assert set(found) == brute_force_pairs(dom, x, R)


@settings(max_examples=60, deadline=None)
@given(point_sets(), st.floats(0.2, 1.0))
def test_neighbour_lists_hold_each_pair_both_ways(case, shrink):
    """The gather passes' lists: every brute-force pair in both particles' lists, nothing else;
    compaction to smaller radii and the pair list made from them agree with a fresh search."""
    domain, x, R = case
    lists = NeighbourLists.build(domain, x, R)
    n = x.shape[0]
    assert lists.nbr.dtype == np.uint32 and lists.off[-1] == lists.nbr.size
    entries = {(s, int(t)) for s in range(n) for t in lists.nbr[lists.off[s]:lists.off[s + 1]]}
    assert len(entries) == lists.nbr.size  # no duplicates
    ref = brute_force_pairs(domain, x, R)
    assert entries == ref | {(j, i) for i, j in ref}
    lists.compact(domain, R * shrink)
    si, sj = lists.pairs()
    assert set(zip(si.tolist(), sj.tolist(), strict=True)) == brute_force_pairs(domain, x, R * shrink)
    assert lists.n_pairs == si.size


# (3-D: each case 5-10 s of brute-force pairs on 2 cores; the default run keeps one 3-D case
# per fill, the one with the most in it: mixed axes, 2 threads, every region grown)
@pytest.mark.parametrize(*matrix(
    {"fill": ["compress", "packed", "portable"], "margin": [1.05, 0.01], "threads": [1, 2],
     "periodic": [True, False, "mixed"], "d": [1, 2, 3]},
    lambda fill, margin, threads, periodic, d: d < 3 or (periodic == "mixed" and threads == 2
                                                         and margin == 0.01)))
def test_neighbour_lists_in_cell_order(d, periodic, threads, margin, fill):
    """Positions already in the binning's cell order take the fill without a count (each
    thread appends to its own region; ``margin`` 0.01: every region runs short and is grown),
    through the compress-store blocks (on a CPU without the instruction LLVM emulates it), the
    packed-lanes blocks (8 entries written per block, past a region's filled part too) or the
    portable loops (rejected candidates overwritten by the next write);
    with isolated particles (empty lists, also at the end of a thread's range) and clumps, on
    1 and 2 threads, the lists are exactly the brute-force pairs both ways, in the same order
    for any thread count."""
    import numba

    from varsph.engine.neighbours import spatial_order

    rng = np.random.default_rng(7 * d + threads)
    per = [k % 2 == 0 for k in range(d)] if periodic == "mixed" else periodic
    box = np.array([1.0, 0.8, 1.2][:d])
    n = {1: 300, 2: 1500, 3: 3000}[d]
    clump = rng.random(n) < 0.5
    x = np.where(clump[:, None], 0.5 * box + 0.05 * box * rng.normal(size=(n, d)),
                 rng.random((n, d)) * box)
    x = np.minimum(np.mod(x, box), np.nextafter(box, 0))
    spacing = (box.prod() / n) ** (1 / d)
    R = rng.uniform(0.3, 1.0, n) * np.where(clump, 2.0, 0.3) * spacing
    dom = Domain(d, box=box, periodic=per)
    x = np.ascontiguousarray(x[spatial_order(dom, x, float(R.max()))])
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        lists = NeighbourLists.build(dom, x, R, fill=fill, region_margin=margin)
        numba.set_num_threads(1)
        serial = NeighbourLists.build(dom, x, R, fill=fill, region_margin=margin)
    finally:
        numba.set_num_threads(old)
    sizes = np.diff(lists.off)
    assert (sizes == 0).sum() > 10  # isolated particles are part of the case
    entries = [(s, int(t)) for s in range(n) for t in lists.nbr[lists.off[s]:lists.off[s + 1]]]
    assert len(set(entries)) == len(entries) == lists.nbr.size
    ref = brute_force_pairs(dom, x, R)
    assert set(entries) == ref | {(j, i) for i, j in ref}
    assert np.array_equal(serial.off, lists.off) and np.array_equal(serial.nbr, lists.nbr)


def test_neighbour_lists_are_symmetric_at_ties_across_a_periodic_boundary():
    """A lattice with the radius an exact multiple of the spacing: pairs at r = R to rounding,
    some across the periodic boundary. Each pair is in both lists or in neither (each side's
    separation rounds alike)."""
    from varsph.engine.neighbours import neighbour_lists

    for d, n, R in ((1, 10, 0.3), (2, 12, 1.0 / 3.0), (3, 6, 1.0 / 3.0)):
        side = (np.arange(n) / n,) * d
        x = np.stack([g.ravel() for g in np.meshgrid(*side, indexing="ij")], axis=1)
        dom = Domain(d, box=[1.0] * d, periodic=True)
        off, nbr = neighbour_lists(dom, x, np.full(x.shape[0], R))
        entries = {(s, int(t)) for s in range(x.shape[0]) for t in nbr[off[s]:off[s + 1]]}
        assert entries == {(t, s) for s, t in entries}


def test_cell_index_is_a_bijection_with_rows_contiguous():
    """The blocked cell numbering (rows in blocks along axis 1, a smaller last block) is a
    bijection onto 0..ncells-1 that it inverts, and a row of cells has consecutive indices."""
    from varsph.engine.neighbours import _YBLOCK, _cell_id, _cell_xyz

    for ncell in ((5, 1, 1), (4, 7, 1), (3, 2 * _YBLOCK + 3, 4), (6, _YBLOCK, 5), (2, 1, 9)):
        nc = np.array(ncell, dtype=np.int64)
        ids = {}
        for cz in range(ncell[2]):
            for cy in range(ncell[1]):
                for cx in range(ncell[0]):
                    c = _cell_id(cx, cy, cz, nc)
                    ids[c] = (cx, cy, cz)
                    assert _cell_xyz(c, nc) == (cx, cy, cz)
                    if cx:
                        assert c == _cell_id(0, cy, cz, nc) + cx
        assert sorted(ids) == list(range(int(np.prod(ncell))))


@pytest.mark.parametrize("periodic", [True, False, "mixed"])
def test_neighbour_lists_over_many_row_blocks(periodic):
    """A 3-D box long along axis 1 (over two blocks of rows plus a partial one): the lists
    equal the brute-force pairs both ways, from any particle order and from cell order."""
    from varsph.engine.neighbours import _YBLOCK, spatial_order

    rng = np.random.default_rng(3)
    per = [True, False, True] if periodic == "mixed" else periodic
    box = np.array([0.3, 2.0, 0.3])  # (3 cells along axes 0 and 2: the row search, no fallback)
    n = 3000
    x = rng.random((n, 3)) * box
    R = rng.uniform(0.5, 1.0, n) * 0.09
    dom = Domain(3, box=box, periodic=per)
    assert int(np.floor(box[1] / R.max())) > 2 * _YBLOCK  # (the case: several row blocks)
    ref = brute_force_pairs(dom, x, R)
    both = ref | {(j, i) for i, j in ref}
    o = spatial_order(dom, x, float(R.max()))
    for xs, Rs, perm in ((x, R, np.arange(n)), (x[o], R[o], o)):
        lists = NeighbourLists.build(dom, np.ascontiguousarray(xs), Rs)
        entries = {(int(perm[s]), int(perm[t])) for s in range(n)
                   for t in lists.nbr[lists.off[s]:lists.off[s + 1]]}
        assert len(entries) == lists.nbr.size and entries == both


def test_compress_store_lists_equal_the_portable_ones():
    """The vector fills (:func:`varsph.engine.simd.neighbours8`, compress-store, and
    :func:`varsph.engine.simd.neighbours8_packed`/``neighbours8_unshifted``, packed lanes), the vector
    compactions (:func:`varsph.engine.simd.compress8` and ``compress8_packed``) and the portable
    loops give the same lists in the same order, bit for bit (on a CPU without compress-store
    too: LLVM emulates it): on a lattice with pairs at exactly r = R (across the periodic
    boundary too) and on random points with unequal radii, in 1-D to 3-D."""
    from varsph.engine.neighbours import spatial_order
    rng = np.random.default_rng(11)
    cases = []
    for d, n, R in ((1, 64, 0.125), (2, 32, 0.125), (3, 16, 0.25)):  # (exact: r = R at ties)
        side = (np.arange(n) / n,) * d
        cases.append((d, np.stack([g.ravel() for g in np.meshgrid(*side, indexing="ij")], axis=1),
                      np.full(n**d, R)))
    for d in (1, 2, 3):
        n = 2000
        cases.append((d, rng.random((n, d)), rng.uniform(0.3, 1.0, n) * 2.5 * n ** (-1.0 / d)))
    for d, x, R in cases:
        dom = Domain(d, box=[1.0] * d, periodic=True)
        x = np.ascontiguousarray(x[spatial_order(dom, x, float(R.max()))])
        got = {}
        for fill in ("compress", "packed", "portable"):
            lists = NeighbourLists.build(dom, x, R, fill=fill)
            full = (lists.off.copy(), lists.nbr.copy())
            lists.compact(dom, 0.8 * R, keep=fill)  # (the compaction's blocks of 8 and its scalar rest)
            got[fill] = full + (lists.off, lists.nbr)
        assert 0 < got["portable"][3].size < got["portable"][1].size
        for fill in ("compress", "packed"):
            for a, b in zip(got[fill], got["portable"], strict=True):
                assert np.array_equal(a, b)


def test_unknown_fills_and_margins_are_rejected():
    """``fill``, ``keep`` and ``region_margin`` take the names of ``FILLS`` (or ``None``) and a
    positive margin; anything else raises before a list is written."""
    dom = Domain(1, box=[1.0], periodic=True)
    x = np.linspace(0.0, 1.0, 20, endpoint=False)[:, None]
    R = np.full(20, 0.12)
    with pytest.raises(ValueError, match="fill must be one of"):
        NeighbourLists.build(dom, x, R, fill="avx")
    for margin in (0.0, -1.0, np.nan):
        with pytest.raises(ValueError, match="region_margin"):
            NeighbourLists.build(dom, x, R, region_margin=margin)
    lists = NeighbourLists.build(dom, x, R, fill="portable", region_margin=0.5)
    entries = lists.nbr.copy()
    with pytest.raises(ValueError, match="keep must be one of"):
        lists.compact(dom, 0.5 * R, keep="avx")
    assert np.array_equal(lists.nbr, entries)


@pytest.mark.parametrize("fill", ["compress", "packed", "portable"])
def test_the_fill_writes_nothing_past_its_region(fill):
    """A thread's region of the one-pass fill (``_APPEND``) ending at ``end``: the fill stops
    before a slot whose candidates (a bound of its writes, the packed blocks' 8-entry stores
    included) might not fit, writes nothing at or past ``end`` (sentinels there stay), and the
    lists it wrote are the first ones of the full lists."""
    from varsph.engine import neighbours as nbm
    from varsph.engine.neighbours import neighbour_lists, spatial_order

    rng = np.random.default_rng(3)
    n = 3000
    dom = Domain(3, box=[1.0] * 3, periodic=True)
    x = rng.random((n, 3))
    # (few candidates a slot, some with none: a block's 8-entry store then reaches past them)
    R = rng.uniform(0.3, 1.0, n) * 0.7 * n ** (-1.0 / 3.0)
    x = np.ascontiguousarray(x[spatial_order(dom, x, float(R.max()))])
    off_all, nbr_all = neighbour_lists(dom, x, R)
    pos, R3, per3, length3 = nbm._checked(dom, x, R)
    ncell3, _, cell = nbm._cells(dom, pos, float(R3.max()))
    start, order = nbm._sort_cells(cell, int(np.prod(ncell3)), pos[:, 0])
    assert np.array_equal(order, np.arange(n))
    sp, sR2 = nbm._gather(pos, R3, order)
    sentinel = np.uint32(2**32 - 1)
    for end in (0, 7, 20, 101, 333, 1001):
        nbr = np.full(end + 64, sentinel, dtype=np.uint32)
        off = np.zeros(n + 1, dtype=np.int64)
        state = np.array([[0, 0, end, 0]], dtype=np.int64)
        nbm._slot_lists(sp, sR2, start, ncell3, per3, length3, order, off, nbr, nbm._APPEND, 1,
                        state, FILLS[fill], 1)
        stop, filled = int(state[0, 0]), int(state[0, 1])
        assert 0 <= stop < n and filled <= end
        assert np.all(nbr[end:] == sentinel)
        assert filled == off_all[stop] and np.array_equal(off[1:stop + 1], np.diff(off_all[:stop + 1]))
        assert np.array_equal(nbr[:filled], nbr_all[:filled])


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("periodic", [True, "mixed"])
@pytest.mark.parametrize("ordered", [True, False])
def test_wrap_flags_mark_the_slots_with_neighbours_across_the_boundary(d, periodic, ordered):
    """``NeighbourLists.wrap``: 0 exactly for the slots whose cell is not adjacent to a periodic
    boundary, and for those every neighbour's plain separation is its minimum image; kernel
    sums through the gather driver, which skips the minimum image there, equal the sums with
    the minimum image everywhere (all flags 1) to rounding, and differ when the boundary slots
    are flagged 0. Positions in the cell order (the one-pass fill) and not (count and write)."""
    from varsph.engine.geometry import nearest_image
    from varsph.engine.neighbours import _cell_xyz, _cells, spatial_order
    from varsph.engine.smoothing import list_sums

    rng = np.random.default_rng(d)
    n = {1: 400, 2: 2000, 3: 6000}[d]
    box = np.array([1.0, 0.8, 1.2][:d])
    per = [k % 2 == 0 for k in range(d)] if periodic == "mixed" else [True] * d
    dom = Domain(d, box=box, periodic=per)
    x = rng.random((n, d)) * box
    R = rng.uniform(0.8, 1.0, n) * 2.5 * (box.prod() / n) ** (1 / d)
    if ordered:
        x = np.ascontiguousarray(x[spatial_order(dom, x, float(R.max()))])
    lists = NeighbourLists.build(dom, x, R)
    ncell, _, cell = _cells(dom, x, float(R.max()))
    xyz = np.array([_cell_xyz(c, ncell) for c in cell])  # (each particle's cell indices)
    edge = np.zeros(n, dtype=bool)
    for k in range(d):
        if per[k]:
            edge |= (xyz[:, k] == 0) | (xyz[:, k] == ncell[k] - 1)
    assert np.array_equal(lists.wrap.astype(bool), edge)
    assert 0 < edge.sum() < n
    for s in np.flatnonzero(~edge):
        t = lists.nbr[lists.off[s]:lists.off[s + 1]]
        for k in range(d):
            raw = lists.pos[s, k] - lists.pos[t, k]
            assert np.array_equal(nearest_image(raw, lists.length[k], lists.inv_length[k]), raw)
    z = rng.uniform(0.5, 1.5, n)
    got = list_sums(lists, R, z, None, 0, d)
    flags = lists.wrap.copy()
    lists.wrap[:] = 1
    full = list_sums(lists, R, z, None, 0, d)
    np.testing.assert_allclose(got, full, rtol=1e-13, atol=0)
    lists.wrap[:] = 0  # (the boundary slots without the minimum image)
    wrong = list_sums(lists, R, z, None, 0, d)
    lists.wrap[:] = flags
    assert np.abs(wrong[:, 0] - full[:, 0]).max() > 1e-3 * np.abs(full[:, 0]).max()


def test_lists_from_a_given_cell_order_equal_a_fresh_binning():
    """``neighbour_lists(..., cells=cell_order(...))`` of the positions in that order equals
    the lists of a fresh binning; positions not in the cells' order, too few particles, or
    cells smaller than the radius are refused."""
    from varsph.engine.neighbours import cell_order, neighbour_lists

    rng = np.random.default_rng(4)
    n = 3000
    x = rng.random((n, 3))
    R = rng.uniform(0.04, 0.08, n)
    dom = Domain(3, box=[1.0] * 3, periodic=[True, False, True])
    cells = cell_order(dom, x, float(R.max()))
    xs = np.ascontiguousarray(x[cells.order])
    Rs = R[cells.order]
    got = neighbour_lists(dom, xs, Rs, cells)
    fresh = neighbour_lists(dom, xs, Rs)
    assert np.array_equal(got[0], fresh[0]) and np.array_equal(got[1], fresh[1])
    for bad in ((x, Rs), (xs[:-1], Rs[:-1]), (xs, 1.5 * Rs)):
        with pytest.raises(ValueError, match="do not fit"):
            neighbour_lists(dom, np.ascontiguousarray(bad[0]), bad[1], cells)


def test_lists_built_again_leave_the_lists_still_held_intact():
    """The lists' fill writes into the buffer kept from the last build
    (:func:`varsph.engine.memory.kept_buffer`) only once no lists refer to it: lists still held
    (and a view of them, and compacted lists) keep their entries through later builds, and
    a build after they are dropped reuses their memory."""
    from varsph.engine.neighbours import spatial_order

    rng = np.random.default_rng(11)
    n = 3000
    dom = Domain(3, box=[1.0] * 3, periodic=True)
    R = np.full(n, 0.09)

    def build(seed):
        x = np.random.default_rng(seed).random((n, 3))
        return NeighbourLists.build(dom, np.ascontiguousarray(x[spatial_order(dom, x, 0.09)]), R)

    a = build(1)
    a_nbr = a.nbr.copy()
    b = build(2)
    assert not np.shares_memory(a.nbr, b.nbr)
    b_view = b.nbr[5:]
    b_nbr = b.nbr.copy()
    del b
    c = build(3)
    c.compact(dom, rng.uniform(0.5, 1.0, n) * R)  # (in place, in its buffer)
    c_nbr = c.nbr.copy()
    e = build(4)
    assert np.array_equal(a.nbr, a_nbr) and np.array_equal(b_view, b_nbr[5:])
    assert np.array_equal(c.nbr, c_nbr)
    address = e.nbr.__array_interface__["data"][0]
    del e
    d = build(5)
    assert d.nbr.__array_interface__["data"][0] == address
    assert np.array_equal(a.nbr, a_nbr) and np.array_equal(c.nbr, c_nbr)
