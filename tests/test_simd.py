"""The vector intrinsics of the list search against plain numpy (on any CPU: without AVX-512
LLVM emulates the compress-store), and the gather passes' tuning attribute."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from varsph import simd
from varsph.simd import (
    GATHER_TUNING,
    WIDE_GATHER_TUNING,
    compress8,
    compress8_packed,
    neighbours8,
    neighbours8_packed,
    neighbours8_unshifted,
    tune_gathers,
    wide_vectors,
)


@nb.njit
def _compress_all(values, flags, n, out):
    w = 0
    for b in range(0, n, 8):
        w += compress8(values, b, flags, b, n - b, out, w)
    return w


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 16, 1001])
def test_compress8_keeps_the_flagged_entries_in_order(n):
    """Blocks of 8 with a partial last one: the flagged entries, in order, into another array
    and in place; entries past ``valid`` (readable, flagged) are not taken."""
    rng = np.random.default_rng(n)
    values = rng.integers(0, 2**32, n + 8, dtype=np.uint32)
    flags = rng.integers(0, 3, n + 8).astype(np.uint8)
    flags[n:] = 1
    want = values[:n][flags[:n] != 0]
    out = np.zeros(n + 8, dtype=np.uint32)
    assert _compress_all(values, flags, n, out) == want.size
    assert np.array_equal(out[:want.size], want)
    inplace = values.copy()
    assert _compress_all(inplace, flags, n, inplace) == want.size
    assert np.array_equal(inplace[:want.size], want)


@nb.njit
def _compress_blocks(values, flags, n, out):
    w = 0
    b = 0
    while b + 8 <= n:
        w += compress8_packed(values, b, flags, b, out, w)
        b += 8
    return w


@pytest.mark.parametrize("n", [0, 8, 16, 1000])
def test_compress8_packed_keeps_the_flagged_entries_in_order(n):
    """Whole blocks through the packed-lanes permute: the flagged entries in order, into
    another array and in place, with 8 entries written per block (nothing past the last
    block's 8)."""
    rng = np.random.default_rng(n + 1)
    values = rng.integers(0, 2**32, n, dtype=np.uint32)
    flags = rng.integers(0, 3, n).astype(np.uint8)
    want = values[flags != 0]
    out = np.full(n + 8, 7, dtype=np.uint32)
    got = _compress_blocks(values, flags, n, out)
    assert got == want.size
    assert np.array_equal(out[:got], want)
    assert np.all(out[got + 8:] == 7)  # (the last block's store ends at most 8 past)
    inplace = values.copy()
    assert _compress_blocks(inplace, flags, n, inplace) == want.size
    assert np.array_equal(inplace[:want.size], want)


@nb.njit
def _test_all(x, y, z, r2, lo, valid, p, sh, Rs2, s, out, w, how):
    if how == 0:
        return neighbours8(x, y, z, r2, lo, valid, p[0], p[1], p[2], sh[0], sh[1], sh[2], Rs2,
                           s, out, w)
    if how == 1:
        return neighbours8_packed(x, y, z, r2, lo, valid, p[0], p[1], p[2], sh[0], sh[1],
                                  sh[2], Rs2, s, out, w)
    return neighbours8_unshifted(x, y, z, r2, lo, valid, p[0], p[1], p[2], sh[0], sh[1], sh[2],
                                 Rs2, s, out, w)


@pytest.mark.parametrize("how", ["compress", "packed", "unshifted"])
def test_neighbours8_equals_the_scalar_test(how):
    """The slots of a block with ``((p - x_t) - shift)**2`` summed below ``max(Rs2, r2_t)``,
    ``t - lo < valid`` and ``t != s``, in order: equal to the test in float64 numpy, with
    entries at exactly the radius (not taken), ``valid`` from below 0 to above 8 and ``s``
    in, before and after the block. The compress-store writes only the passing entries, the
    packed lanes exactly the 8 entries from ``w``; the unshifted test takes zero shifts."""
    rng = np.random.default_rng(5)
    code = {"compress": 0, "packed": 1, "unshifted": 2}[how]
    for trial in range(600):
        m = 40
        x, y, z = (rng.integers(0, 8, m) / 8.0 for _ in range(3))  # (exact squares: ties)
        r2 = rng.choice([0.0, 0.0625, 0.25], m)
        p = rng.integers(0, 8, 3) / 8.0
        sh = rng.choice([-1.0, 0.0, 1.0], 3) if how != "unshifted" else np.zeros(3)
        Rs2 = float(rng.choice([0.0625, 0.25]))
        lo = int(rng.integers(0, m - 8))
        valid = int(rng.integers(-2, 12))
        s = int(rng.integers(lo - 10, lo + 10)) if trial % 2 else -1
        w = int(rng.integers(0, 4))
        out = np.full(16, 12345, dtype=np.uint32)
        got = _test_all(x, y, z, r2, lo, valid, p, sh, Rs2, s, out, w, code)
        t = np.arange(lo, lo + 8)
        d2 = ((p[0] - x[t]) - sh[0])**2 + ((p[1] - y[t]) - sh[1])**2 + ((p[2] - z[t]) - sh[2])**2
        want = t[(d2 < np.maximum(Rs2, r2[t])) & (t - lo < valid) & (t != s)]
        assert got == want.size
        assert np.array_equal(out[w:w + got], want)
        assert np.all(out[:w] == 12345)  # (nothing before w is written)
        past = out[w + (got if how == "compress" else 8):]
        assert np.all(past == 12345)


@nb.njit(inline="always")
def _plain_term(x):
    return x


@wide_vectors
@nb.njit(inline="always")
def _wide_term(x):
    return x


def _tuned_gather(term):
    @nb.njit(parallel=True)
    def run(a, idx, nt):
        out = np.zeros(nt)
        for th in nb.prange(nt):
            tune_gathers(term)
            acc = 0.0
            for k in range(idx.size):
                acc += term(a[idx[k]])
            out[th] = acc
        return out
    return run


@pytest.mark.parametrize(("term", "tuning"), [(_plain_term, GATHER_TUNING),
                                              (_wide_term, WIDE_GATHER_TUNING)])
def test_tune_gathers_sets_the_tuning_of_its_loop_only(term, tuning):
    """On x86 the parallel loop that calls :func:`varsph.simd.tune_gathers` is compiled with
    the target's features plus :data:`varsph.simd.GATHER_TUNING` (one ``target-features``
    attribute), or :data:`varsph.simd.WIDE_GATHER_TUNING` for a term marked with
    :func:`varsph.simd.wide_vectors`, and computes the same sums; elsewhere nothing is
    added."""
    run = _tuned_gather(term)
    a = np.arange(100.0)
    idx = np.arange(100)[::-1].copy()
    assert np.array_equal(run(a, idx, 2), [4950.0, 4950.0])
    ir = run.inspect_llvm(run.signatures[0])
    tuned = [line for line in ir.splitlines() if '"target-features"' in line]
    if simd._X86:
        assert len(tuned) == 1
        assert f'"target-features"="{simd._target_feature_string()},{tuning}"' in tuned[0]
    else:
        assert not tuned
