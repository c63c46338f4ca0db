"""The list search's block kernels, both implementations (the hand-written IR of
:data:`varsph.engine.simd.VECTOR`, on any CPU: without AVX-512 LLVM emulates the compress-store, and the
plain numba code of :data:`varsph.engine.simd.PORTABLE`), against plain numpy and against each other
(identical neighbour lists); the choice between them; and the gather passes' tuning attribute."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import warnings

import numba as nb
import numpy as np
import pytest

from varsph.engine import simd
from varsph.engine.geometry import Domain
from varsph.engine.neighbours import neighbour_lists, spatial_order
from varsph.engine.simd import GATHER_TUNING, WIDE_GATHER_TUNING, wide_vectors

_PROBLEMS = {name: simd.vector_problem(name) for name in simd.Kernels._fields}
"""Why each vector kernel cannot be used here (None: it can)."""
_KERNELS = {"vector": simd.VECTOR, "portable": simd.PORTABLE}
_BLOCKS = ("neighbours8", "neighbours8_packed", "neighbours8_unshifted", "compress8",
           "compress8_packed")


def _vector_builds(names=_BLOCKS) -> bool:
    return all(_PROBLEMS[n] is None for n in names)


def _kernels(impl: str) -> simd.Kernels:
    """The implementation ``impl``; skips the test where a vector block kernel does not build
    here."""
    if impl == "vector" and not _vector_builds():
        pytest.skip(f"vector kernels that do not build here: {_PROBLEMS}")
    return _KERNELS[impl]


_IMPLS = pytest.mark.parametrize("impl", ["vector", "portable"])
_compiled: dict[tuple[str, str], object] = {}


def _once(name: str, impl: str, make):
    """The compiled driver ``name`` over the kernels ``impl``, made once per process."""
    if (name, impl) not in _compiled:
        _compiled[name, impl] = make(_kernels(impl))
    return _compiled[name, impl]


def _compress_all_of(k: simd.Kernels):
    compress8 = k.compress8

    @nb.njit
    def run(values, flags, n, out):
        w = 0
        for b in range(0, n, 8):
            w += compress8(values, b, flags, b, n - b, out, w)
        return w
    return run


@_IMPLS
@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 16, 1001])
def test_compress8_keeps_the_flagged_entries_in_order(impl, n):
    """Blocks of 8 with a partial last one: the flagged entries, in order, into another array
    and in place; entries past ``valid`` (readable, flagged) are not taken."""
    run = _once("compress_all", impl, _compress_all_of)
    rng = np.random.default_rng(n)
    values = rng.integers(0, 2**32, n + 8, dtype=np.uint32)
    flags = rng.integers(0, 3, n + 8).astype(np.uint8)
    flags[n:] = 1
    want = values[:n][flags[:n] != 0]
    out = np.zeros(n + 8, dtype=np.uint32)
    assert run(values, flags, n, out) == want.size
    assert np.array_equal(out[:want.size], want)
    inplace = values.copy()
    assert run(inplace, flags, n, inplace) == want.size
    assert np.array_equal(inplace[:want.size], want)


def _compress_blocks_of(k: simd.Kernels):
    compress8_packed = k.compress8_packed

    @nb.njit
    def run(values, flags, n, out):
        w = 0
        b = 0
        while b + 8 <= n:
            w += compress8_packed(values, b, flags, b, out, w)
            b += 8
        return w
    return run


@_IMPLS
@pytest.mark.parametrize("n", [0, 8, 16, 1000])
def test_compress8_packed_keeps_the_flagged_entries_in_order(impl, n):
    """Whole blocks through the packed-lanes permute (or the portable loop): the flagged
    entries in order, into another array and in place, with at most 8 entries written per
    block (nothing past the last block's 8)."""
    run = _once("compress_blocks", impl, _compress_blocks_of)
    rng = np.random.default_rng(n + 1)
    values = rng.integers(0, 2**32, n, dtype=np.uint32)
    flags = rng.integers(0, 3, n).astype(np.uint8)
    want = values[flags != 0]
    out = np.full(n + 8, 7, dtype=np.uint32)
    got = run(values, flags, n, out)
    assert got == want.size
    assert np.array_equal(out[:got], want)
    assert np.all(out[got + 8:] == 7)  # (the last block's store ends at most 8 past)
    inplace = values.copy()
    assert run(inplace, flags, n, inplace) == want.size
    assert np.array_equal(inplace[:want.size], want)


def _test_all_of(k: simd.Kernels):
    n8, n8p, n8u = k.neighbours8, k.neighbours8_packed, k.neighbours8_unshifted

    @nb.njit
    def run(x, y, z, r2, lo, valid, p, sh, Rs2, s, out, w, how):
        if how == 0:
            return n8(x, y, z, r2, lo, valid, p[0], p[1], p[2], sh[0], sh[1], sh[2], Rs2, s,
                      out, w)
        if how == 1:
            return n8p(x, y, z, r2, lo, valid, p[0], p[1], p[2], sh[0], sh[1], sh[2], Rs2, s,
                       out, w)
        return n8u(x, y, z, r2, lo, valid, p[0], p[1], p[2], sh[0], sh[1], sh[2], Rs2, s, out, w)
    return run


@_IMPLS
@pytest.mark.parametrize("how", ["compress", "packed", "unshifted"])
def test_neighbours8_equals_the_scalar_test(impl, how):
    """The slots of a block with ``((p - x_t) - shift)**2`` summed below ``max(Rs2, r2_t)``,
    ``t - lo < valid`` and ``t != s``, in order: equal to the test in float64 numpy, with
    entries at exactly the radius (not taken), ``valid`` from below 0 to above 8 and ``s``
    in, before and after the block. The compress-store (and the portable code) writes only
    the passing entries, the packed lanes exactly the 8 entries from ``w``; the unshifted test
    takes zero shifts."""
    run = _once("test_all", impl, _test_all_of)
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
        got = run(x, y, z, r2, lo, valid, p, sh, Rs2, s, out, w, code)
        t = np.arange(lo, lo + 8)
        d2 = ((p[0] - x[t]) - sh[0])**2 + ((p[1] - y[t]) - sh[1])**2 + ((p[2] - z[t]) - sh[2])**2
        want = t[(d2 < np.maximum(Rs2, r2[t])) & (t - lo < valid) & (t != s)]
        assert got == want.size
        assert np.array_equal(out[w:w + got], want)
        assert np.all(out[:w] == 12345)  # (nothing before w is written)
        exact = how == "compress" or impl == "portable"
        past = out[w + (got if exact else 8):]
        assert np.all(past == 12345)


def _list_builder_of(k: simd.Kernels):
    """A list search over all slots (blocks of 8, every image), written as the production
    fill writes it (``how`` 0: the compress kernel; 1: the packed ones, unshifted where the
    image shift is zero), with the production's unsigned slot indices."""
    n8, n8p, n8u = k.neighbours8, k.neighbours8_packed, k.neighbours8_unshifted

    @nb.njit
    def build(x, y, z, r2, n, shifts, how, off, out):
        w = 0
        for s in range(n):
            us = np.uint64(s)
            for g in range(shifts.shape[0]):
                shx = shifts[g, 0]
                shy = shifts[g, 1]
                shz = shifts[g, 2]
                zero = shx == 0.0 and shy == 0.0 and shz == 0.0
                for b in range(0, n, 8):
                    lo = np.uint64(b)
                    valid = np.uint64(n - b)
                    if how == 0:
                        w += n8(x, y, z, r2, lo, valid, x[s], y[s], z[s], shx, shy, shz, r2[s],
                                us, out, w)
                    elif zero:
                        w += n8u(x, y, z, r2, lo, valid, x[s], y[s], z[s], shx, shy, shz, r2[s],
                                 us, out, w)
                    else:
                        w += n8p(x, y, z, r2, lo, valid, x[s], y[s], z[s], shx, shy, shz, r2[s],
                                 us, out, w)
            off[s + 1] = w
    return build


def _compactor_of(k: simd.Kernels):
    """The production compaction of lists in place by per-entry flags (``how`` 0: blocks
    through the compress kernel while readable; 1: whole blocks through the packed one), the
    rest one by one."""
    c8, c8p = k.compress8, k.compress8_packed

    @nb.njit
    def compact(off, nbr, flags, how, new_off):
        total = np.uint64(off[-1])
        w = 0
        for s in range(off.size - 1):
            k0 = np.uint64(off[s])
            m = np.uint64(off[s + 1]) - k0
            j0 = np.uint64(0)
            if how == 0:
                while j0 < m and k0 + j0 + np.uint64(8) <= total:
                    w += c8(nbr, k0 + j0, flags, k0 + j0, m - j0, nbr, w)
                    j0 += np.uint64(8)
            else:
                while j0 + np.uint64(8) <= m:
                    w += c8p(nbr, k0 + j0, flags, k0 + j0, nbr, w)
                    j0 += np.uint64(8)
            for j in range(j0, m):
                nbr[w] = nbr[k0 + j]
                w += flags[k0 + j]
            new_off[s + 1] = w
    return compact


def _points(d: int, periodic: bool, seed: int, ties: bool):
    """150 particles in the unit box of dimension ``d``, in the production's spatial order (its
    list search then runs the block kernels), with radii below a third of the box (three cells
    or more along a periodic axis; at most one image of a pair within reach): on a grid of
    sixteenths with radii of a few sixteenths (exact ties at the radii) or uniform."""
    rng = np.random.default_rng(seed)
    n = 150
    if ties:
        pos = rng.integers(0, 16, (n, d)) / 16.0
        R = rng.choice([2 / 16, 3 / 16, 4 / 16], n) if d > 1 else rng.choice([1 / 16, 2 / 16], n)
    else:
        pos = rng.uniform(0.0, 1.0, (n, d))
        R = rng.uniform(0.05, 0.3 if d > 1 else 0.1, n)
    dom = Domain(d, box=[1.0] * d, periodic=periodic)
    order = spatial_order(dom, pos, float(R.max()))
    return dom, np.ascontiguousarray(pos[order]), np.ascontiguousarray(R[order])


def _lists(k_impl: str, how: int, dom: Domain, pos: np.ndarray, R: np.ndarray):
    """The lists of :func:`_list_builder_of` (``off``, and ``nbr`` cut to its lists)."""
    n, d = pos.shape
    cols = np.zeros((3, n + 8))  # (padded: the vector kernels read whole blocks)
    cols[:d, :n] = pos.T
    r2 = np.zeros(n + 8)
    r2[:n] = R * R
    images = [[-1.0, 0.0, 1.0] if dom.periodic[a] else [0.0] for a in range(d)]
    images += [[0.0]] * (3 - d)
    shifts = np.array([(a, b, c) for c in images[2] for b in images[1] for a in images[0]])
    off = np.zeros(n + 1, dtype=np.int64)
    out = np.zeros(n * n * len(shifts) + 8, dtype=np.uint32)
    build = _once("lists", k_impl, _list_builder_of)
    build(cols[0], cols[1], cols[2], r2, n, shifts, how, off, out)
    return off, out[:off[-1]].copy(), cols, r2, shifts


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("periodic", [False, True])
def test_both_implementations_give_identical_neighbour_lists(d, periodic):
    """On random sets (1-D/2-D/3-D, periodic and open, on a grid with exact ties and uniform),
    the lists written through the vector and the portable kernels, each way the production
    fill writes them, are bit-identical, equal numpy's test in the same order and, as sets,
    the production lists (:func:`varsph.engine.neighbours.neighbour_lists`, which runs the kernels
    :data:`varsph.engine.simd.KERNELS`); their compactions to a smaller radius through either
    implementation's compress kernels are bit-identical too."""
    impls = ["portable"] + (["vector"] if _vector_builds() else [])
    for seed, ties in ((d, True), (10 + d, False)):
        dom, pos, R = _points(d, periodic, seed + 20 * periodic, ties)
        n = len(R)
        runs = {(impl, how): _lists(impl, how, dom, pos, R) for impl in impls for how in (0, 1)}
        off, nbr, cols, r2, shifts = runs["portable", 0]
        assert nbr.dtype == np.uint32 and off[-1] > n  # (neighbours to list)
        for key, (o, b, *_) in runs.items():
            assert np.array_equal(o, off) and np.array_equal(b, nbr), key
        # numpy's test, slot by slot and image by image in the same order
        want = []
        t = np.arange(n)
        for s in range(n):
            for sh in shifts:
                d2 = (((cols[0, s] - cols[0, :n]) - sh[0])**2
                      + ((cols[1, s] - cols[1, :n]) - sh[1])**2
                      + ((cols[2, s] - cols[2, :n]) - sh[2])**2)
                want.append(t[(d2 < np.maximum(r2[s], r2[:n])) & (t != s)])
        assert np.array_equal(nbr, np.concatenate(want))
        # the production lists, as sets
        poff, pnbr = neighbour_lists(dom, pos, R)
        assert np.array_equal(poff, off)
        for s in range(n):
            assert np.array_equal(np.sort(pnbr[poff[s]:poff[s + 1]]), np.sort(nbr[off[s]:off[s + 1]]))
        # compaction to 0.8 of the radii, in place
        ones = np.repeat(np.arange(n), np.diff(off))
        dx = [(cols[a, ones] - cols[a, nbr.astype(np.int64)]) for a in range(3)]
        for a in range(3):
            if dom.dimension > a and dom.periodic[a]:
                dx[a] -= np.round(dx[a])
        keep = (dx[0]**2 + dx[1]**2 + dx[2]**2 < (0.8 * np.maximum(R[ones], R[nbr]))**2)
        flags = np.zeros(nbr.size + 8, dtype=np.uint8)
        flags[:nbr.size] = keep
        want_off = np.cumsum([0] + [int(keep[off[s]:off[s + 1]].sum()) for s in range(n)])
        for impl in impls:
            for how in (0, 1):
                lists = nbr.copy()
                new_off = np.zeros(n + 1, dtype=np.int64)
                _once("compact", impl, _compactor_of)(off, lists, flags, how, new_off)
                assert np.array_equal(new_off, want_off), (impl, how)
                assert np.array_equal(lists[:new_off[-1]], nbr[keep]), (impl, how)


def test_the_portable_kernels_replace_the_failing_ones_only():
    """Forced: every name portable, no probe, no warning. Failing probes: those names
    portable, with the reason and a warning, the others the vector ones; none failing: all
    vector, no warning."""
    k, why = simd.select_kernels(True, problem=lambda name: pytest.fail("probed"))
    assert k == simd.PORTABLE and set(why) == set(simd.Kernels._fields)
    failing = {"compress8": "boom", "tune_gathers": "bang"}
    with pytest.warns(RuntimeWarning, match="compress8, tune_gathers .*bang; boom"):
        k, why = simd.select_kernels(problem=failing.get)
    assert why == failing
    for name in simd.Kernels._fields:
        impl = simd.PORTABLE if name in failing else simd.VECTOR
        assert getattr(k, name) is getattr(impl, name), name
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert simd.select_kernels(problem=lambda name: None) == (simd.VECTOR, {})
    with pytest.raises(ValueError, match="name must be"):
        simd.vector_problem("blocks")


def _counting(outcomes: dict[str, str]):
    """A probe giving ``outcomes.get(name)`` and the list of the names it was called with."""
    calls: list[str] = []

    def probe(name):
        calls.append(name)
        return outcomes.get(name)
    return probe, calls


def _no_probe(name):
    pytest.fail(f"probed {name}")


def test_a_recorded_choice_is_taken_without_a_probe(tmp_path):
    """The first selection with a record probes every name and records the outcome (the file
    renamed into place, no temporary left); the second with the same key takes it from the
    file without a probe: the same kernels and reasons, and the warning again (naming the
    record); a record of no fallback gives the vector kernels without a warning."""
    path = tmp_path / "record.json"
    probe, calls = _counting({"compress8": "boom"})
    with pytest.warns(RuntimeWarning, match="for compress8 .*boom$"):
        first = simd.select_kernels(problem=probe, cache_path=path)
    assert calls == list(simd.Kernels._fields)
    assert first[1] == {"compress8": "boom"} and first[0].compress8 is simd.PORTABLE.compress8
    assert [p.name for p in tmp_path.iterdir()] == ["record.json"]
    with pytest.warns(RuntimeWarning, match="for compress8 .*boom .recorded .*record.json"):
        assert simd.select_kernels(problem=_no_probe, cache_path=path) == first
    clean = simd.probe_key(features="+clean")
    simd.select_kernels(problem=lambda name: None, cache_path=path, key=clean)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert simd.select_kernels(problem=_no_probe, cache_path=path,
                                   key=clean) == (simd.VECTOR, {})
    with pytest.warns(RuntimeWarning):  # (the first key's entry is kept beside)
        assert simd.select_kernels(problem=_no_probe, cache_path=path) == first


def test_the_key_holds_what_decides_the_outcome():
    """:func:`varsph.engine.simd.probe_key` of this process: the versions, the CPU, its features as
    the IR is compiled for them, this module's source (nothing unknown)."""
    key = simd.probe_key()
    assert key["numba"] == nb.__version__ and key["features"] == simd._target_feature_string()
    assert key["portable"] is False and None not in key.values()
    assert simd.probe_key(features="+sse2")["features"] == "+sse2"
    assert simd.probe_key(forced=True)["portable"] is True


@pytest.mark.parametrize("field", list(simd.probe_key()))
def test_a_changed_key_probes_again(tmp_path, field):
    """A key that differs in any part (numba's version, the features, the source ...) is a
    miss: every name probed again and recorded beside the first key's entry, which still
    holds; a key with an unknown part (``None``) is probed every time and not recorded."""
    path = tmp_path / "record.json"
    key = simd.probe_key()
    simd.select_kernels(problem=lambda name: None, cache_path=path, key=key)
    other = dict(key, **{field: "changed" if field != "portable" else True})
    probe, calls = _counting(dict.fromkeys(simd.Kernels._fields, "bang"))
    with pytest.warns(RuntimeWarning, match="bang$"):
        k, why = simd.select_kernels(problem=probe, cache_path=path, key=other)
    assert calls == list(simd.Kernels._fields) and k == simd.PORTABLE
    with pytest.warns(RuntimeWarning, match="bang .recorded"):
        assert simd.select_kernels(problem=_no_probe, cache_path=path, key=other)[1] == why
    assert simd.select_kernels(problem=_no_probe, cache_path=path, key=key) == (simd.VECTOR, {})
    unknown = dict(key, **{field: None})
    for _ in range(2):
        probe, calls = _counting({})
        assert simd.select_kernels(problem=probe, cache_path=path, key=unknown)[1] == {}
        assert calls == list(simd.Kernels._fields)


@pytest.mark.parametrize("content", [b"{not json", b"\xff\xfe\x00garbage", b"[]", b"null",
                                     b'{"entries": [{"key": 1, "fallback": {}}]}',
                                     b'{"entries": [{"key": {}, "fallback": {"blocks": "x"}}]}',
                                     b'{"entries": {"key": {}}}', b""])
def test_a_corrupt_record_is_a_miss_and_rewritten(tmp_path, content):
    """A record that is not JSON, or JSON of another shape, is a miss: the names probed and
    the file rewritten, so that the next selection takes it without a probe."""
    path = tmp_path / "record.json"
    path.write_bytes(content)
    probe, calls = _counting({})
    assert simd.select_kernels(problem=probe, cache_path=path) == (simd.VECTOR, {})
    assert calls == list(simd.Kernels._fields)
    (entry,) = json.loads(path.read_text())["entries"]
    assert entry == {"key": simd.probe_key(), "fallback": {}}
    assert simd.select_kernels(problem=_no_probe, cache_path=path) == (simd.VECTOR, {})


def test_an_unwritable_record_probes_every_time(tmp_path):
    """A record whose folder cannot be written (here: missing) is no error: each selection
    probes, and nothing is left behind."""
    path = tmp_path / "missing" / "record.json"
    for _ in range(2):
        probe, calls = _counting({"tune_gathers": "bang"})
        with pytest.warns(RuntimeWarning, match="bang$"):
            assert simd.select_kernels(problem=probe, cache_path=path)[1] == {"tune_gathers": "bang"}
        assert calls == list(simd.Kernels._fields)
    assert list(tmp_path.iterdir()) == []
    forced = simd.select_kernels(True, problem=_no_probe, cache_path=tmp_path / "forced.json")
    assert forced[0] == simd.PORTABLE and list(tmp_path.iterdir()) == []  # (forced: no record)


def test_a_later_import_takes_the_record():
    """The module's record lies in numba's cache folder of the module (beside its index
    files), holds this process's key, and a later process with the same set-up binds the same
    kernels at import without compiling a probe."""
    path = simd.probe_record_path()
    if simd.portable_forced():
        pytest.skip(f"{simd.PORTABLE_ENV} is set: no probe, no record")
    if path is None or not os.path.exists(path):
        pytest.skip(f"no record here (numba's cache folder not writable?): {path}")
    assert any(f.startswith("simd.") and f.endswith(".nbi")
               for f in os.listdir(os.path.dirname(path)))
    with open(path, encoding="utf-8") as f:
        assert simd.probe_key() in [e["key"] for e in json.load(f)["entries"]]
    code = ("import warnings; warnings.simplefilter('ignore'); from varsph.engine import simd; "
            "probes = [n for n in dir(simd) if n.startswith('_probe_') "
            "and hasattr(getattr(simd, n), 'signatures')]; "
            "assert len(probes) == 7, probes; "
            "assert not any(getattr(simd, n).signatures for n in probes), 'a probe ran'; "
            "print(sorted(simd.FALLBACK.items()))")
    out = subprocess.run([sys.executable, "-c", code], check=True, timeout=300,
                         capture_output=True, text=True).stdout
    assert out.strip() == str(sorted(simd.FALLBACK.items()))


def test_the_environment_variable_selects_the_portable_kernels():
    """``VARSPH_PORTABLE_SIMD=1`` at import: the module's names, and so the list search's, are
    the portable kernels; unset or ``0``: the vector ones where they build (this process)."""
    code = ("from varsph.engine import neighbours, simd; "
            "assert simd.KERNELS == simd.PORTABLE and set(simd.FALLBACK) == set(simd.Kernels._fields); "
            "assert neighbours.neighbours8 is simd.PORTABLE.neighbours8")
    env = dict(os.environ, VARSPH_PORTABLE_SIMD="1")
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=300)
    if not simd.portable_forced():
        for name in simd.Kernels._fields:
            impl = simd.VECTOR if _PROBLEMS[name] is None else simd.PORTABLE
            assert getattr(simd, name) is getattr(impl, name), name


@nb.njit(inline="always")
def _plain_term(x):
    return x


@wide_vectors
@nb.njit(inline="always")
def _wide_term(x):
    return x


def _tuned_gather(term, tune):
    @nb.njit(parallel=True)
    def run(a, idx, nt):
        out = np.zeros(nt)
        for th in nb.prange(nt):
            tune(term)
            acc = 0.0
            for k in range(idx.size):
                acc += term(a[idx[k]])
            out[th] = acc
        return out
    return run


@pytest.mark.parametrize("impl", ["vector", "portable"])
@pytest.mark.parametrize(("term", "tuning"), [(_plain_term, GATHER_TUNING),
                                              (_wide_term, WIDE_GATHER_TUNING)])
def test_tune_gathers_sets_the_tuning_of_its_loop_only(impl, term, tuning):
    """On x86 the parallel loop that calls the vector :func:`varsph.engine.simd.tune_gathers` is
    compiled with the target's features plus :data:`varsph.engine.simd.GATHER_TUNING` (the one
    ``target-features`` value of its IR), or :data:`varsph.engine.simd.WIDE_GATHER_TUNING` for a term
    marked with :func:`varsph.engine.simd.wide_vectors`, and computes the same sums; elsewhere, and
    with the portable one, nothing is added."""
    if impl == "vector" and not _vector_builds(["tune_gathers"]):
        pytest.skip(f"the vector tuning does not build here: {_PROBLEMS['tune_gathers']}")
    run = _tuned_gather(term, _KERNELS[impl].tune_gathers)
    a = np.arange(100.0)
    idx = np.arange(100)[::-1].copy()
    assert np.array_equal(run(a, idx, 2), [4950.0, 4950.0])
    # (the loop's IR: in the function's library or, numba < 0.6x, the outlined loop's own)
    library = run.overloads[run.signatures[0]].library
    libraries = [library] + list(getattr(library, "_linking_libraries", ()))
    tuned = {m for lib in libraries
             for m in re.findall(r'"target-features"="[^"]*"', lib.get_llvm_str())}
    if simd._X86 and impl == "vector":
        assert tuned == {f'"target-features"="{simd._target_feature_string()},{tuning}"'}
    else:
        assert not tuned
