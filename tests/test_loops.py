"""The sorted-frame helpers of the gather passes (``loops.put_table``, ``take_rows``,
``scatter_rows``) against numpy indexing, including the edge cases, and how the passes share
their work between threads (``fetch_add``, ``block_size``)."""

from __future__ import annotations

import numpy as np
import pytest

from varsph.engine.loops import displaced, permute_rows_in_place, put_table, scatter_rows, take_rows


@pytest.mark.parametrize("with_order", [True, False])
def test_put_table_equals_numpy_indexing(with_order):
    rng = np.random.default_rng(0)
    n = 500
    o = rng.permutation(n) if with_order else None
    a, b = rng.random(n), rng.random(n)
    b.flags.writeable = False  # (read-only inputs are copied, not mistyped)
    v = rng.random((n, 3))[:, ::-1]  # (non-contiguous)
    t = np.full((n, 7), 7.0)
    put_table(t, [(0, a), (5, b), (2, v)], o)
    idx = np.arange(n) if o is None else o
    ref = np.full((n, 7), 7.0)
    ref[:, 0], ref[:, 5], ref[:, 2:5] = a[idx], b[idx], v[idx]
    assert np.array_equal(t, ref)
    # only vectors, only scalars: the other columns stay as they were
    t = np.full((n, 7), 7.0)
    put_table(t, [(1, v)], o)
    ref = np.full((n, 7), 7.0)
    ref[:, 1:4] = v[idx]
    assert np.array_equal(t, ref)
    t = np.full((n, 7), 7.0)
    put_table(t, [(6, a)], o)
    ref = np.full((n, 7), 7.0)
    ref[:, 6] = a[idx]
    assert np.array_equal(t, ref)


def test_put_table_rejects_mismatched_shapes():
    t = np.zeros((10, 3))
    with pytest.raises(ValueError, match="column 0 has shape"):
        put_table(t, [(0, np.zeros(9))])
    with pytest.raises(ValueError, match="does not fit"):
        put_table(t, [(1, np.zeros((10, 3)))])
    with pytest.raises(ValueError, match="order has shape"):
        put_table(t, [(0, np.zeros(10))], np.arange(9))
    put_table(np.zeros((0, 3)), [(0, np.zeros(0))], np.empty(0, np.int64))  # N = 0: nothing


def test_take_and_scatter_rows_equal_numpy():
    rng = np.random.default_rng(1)
    for shape in ((300,), (300, 3), (300, 1)):
        a = rng.random(shape)
        o = rng.permutation(300)
        assert np.array_equal(take_rows(a, o), a[o])
        back = scatter_rows(take_rows(a, o), o)
        assert np.array_equal(back, a)
    ints = np.arange(5)
    assert np.array_equal(take_rows(ints, np.array([4, 0])), [4, 0])
    assert take_rows(np.zeros((0, 3)), np.empty(0, np.int64)).shape == (0, 3)
    assert scatter_rows(np.zeros(0), np.empty(0, np.int64)).shape == (0,)
    with pytest.raises(ValueError, match="order has shape"):
        scatter_rows(np.zeros(4), np.arange(3))


@pytest.mark.parametrize("nt", [1, 2, 3, 8])
def test_move_down_equals_a_copy_of_the_source(nt):
    """The parallel overlapping move (chunks at least the gap long, each chunk's tail saved
    before the next one overwrites it) equals numpy's copy of the source range, for gaps
    smaller and larger than the range and ranges at both ends of the array."""
    from varsph.engine.loops import _move_down, move_down

    rng = np.random.default_rng(nt)
    for _ in range(400):
        n = int(rng.integers(1, 300))
        a = rng.integers(0, 2**32, n, dtype=np.uint32)
        src = int(rng.integers(0, n))
        dst = int(rng.integers(0, src + 1))
        count = int(rng.integers(0, n - src + 1))
        want = a.copy()
        want[dst:dst + count] = a[src:src + count].copy()
        if count and src > dst:
            _move_down(a, src, dst, count, nt)
        assert np.array_equal(a, want), (n, src, dst, count)
    with pytest.raises(ValueError, match="cannot move"):
        move_down(np.zeros(4, dtype=np.uint32), 1, 2, 1)


def test_permute_rows_in_place_permutes_each_array_once():
    """Every array (float and int, ``(N,)`` and ``(N, m)``) becomes ``a[order]`` in place; an
    array listed twice is permuted once; ``None`` is skipped; overlapping arrays raise before
    any is written."""
    rng = np.random.default_rng(2)
    n = 1000
    o = rng.permutation(n)
    v = rng.random((n, 3))
    s = rng.random(n)
    ids = np.arange(n, dtype=np.int64)
    want = [v[o], s[o], ids[o]]
    permute_rows_in_place([v, s, None, ids, s, v], o)
    for got, w in zip([v, s, ids], want, strict=True):
        assert np.array_equal(got, w)
    both = rng.random((n, 2))
    before = both.copy()
    with pytest.raises(ValueError, match="overlap"):
        permute_rows_in_place([both, both[:, 0]], o)
    assert np.array_equal(both, before)
    with pytest.raises(ValueError, match="rows"):
        permute_rows_in_place([s[:10]], o)
    assert displaced(o, 0) == np.count_nonzero(o != np.arange(n))
    assert displaced(np.arange(n), 0) == 0


def test_threads_take_the_blocks_of_a_pass_each_once():
    """``fetch_add`` hands out each block number once to threads that race for them (each
    thread marks the blocks it took in its own row: every block is marked once in all),
    ``block_size`` splits a pass as documented, and the kernel sums of a gather
    pass over many blocks on 2 threads equal those on 1 bit for bit (each slot's sum is the
    same code on whichever thread takes its block)."""
    import numba as nb

    from varsph.engine import loops
    from varsph.engine.geometry import Domain
    from varsph.engine.neighbours import NeighbourLists, spatial_order
    from varsph.engine.smoothing import list_sums
    from varsph.engine.threads import n_threads, set_threads

    @nb.njit(parallel=True)
    def take_all(nblk, nt):
        nxt = np.zeros(1, dtype=np.int64)
        took = np.zeros((nt, nblk), dtype=np.uint8)  # (a row per thread: no races here)
        for th in nb.prange(nt):
            b = loops.fetch_add(nxt, 1)
            while b < nblk:
                took[th, b] += 1
                b = loops.fetch_add(nxt, 1)
        return took

    for nt in (1, 2, 4):
        took = take_all(100000, nt)
        assert np.all(took.sum(axis=0) == 1)  # (each block taken once, by one thread)
    assert loops.block_size(1000, 1) == 1000 and loops.block_size(0, 1) == 1
    assert loops.block_size(1000, 2) == 256
    assert loops.block_size(10**6, 2) == -(-10**6 // (2 * loops.BLOCKS_PER_THREAD))

    if nb.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 threads")
    rng = np.random.default_rng(5)
    n = 20000  # (40 blocks of 500 slots on 2 threads)
    dom = Domain(3, box=[1.0] * 3, periodic=True)
    x = rng.random((n, 3))
    H = rng.uniform(0.8, 1.2, n) * 2.4 * n ** (-1.0 / 3.0)
    o = spatial_order(dom, x, float(H.max()))
    x, H = np.ascontiguousarray(x[o]), np.ascontiguousarray(H[o])
    lists = NeighbourLists.build(dom, x, H)
    z = rng.uniform(1.0, 2.0, n)
    old = n_threads()
    try:
        sums = []
        for t in (1, 2):
            set_threads(t)
            sums.append(list_sums(lists, H, z, None, 0, 3))
    finally:
        set_threads(old)
    assert sums[0].shape == (n, 2) and np.all(sums[0][:, 0] > 0)
    assert np.array_equal(sums[0], sums[1])
