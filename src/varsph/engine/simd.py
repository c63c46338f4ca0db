"""Vector code the compiler does not find by itself: the list search's test of 8 consecutive
candidate slots with their neighbours' indices written in order, either packed in a register
by a compress (``vpcompressd`` with AVX-512) and written with one masked store
(:func:`neighbours8`), or, on any CPU, as the block's first slot plus a row of a table of
packed lanes, with one 8-lane store (:func:`neighbours8_packed`,
:func:`neighbours8_unshifted`); the list compaction's blocks of 8 (:func:`compress8`,
:func:`compress8_packed`); and the gather passes' tuning (:func:`tune_gathers`, with
:func:`wide_vectors` marking a term for vectors as wide as the target's).

:data:`COMPRESS_STORE` says whether the compiled code's target has the compress instruction
(AVX-512 F and VL); without it LLVM expands a compress-store into scalar code, slower than the
packed lanes, which the list search then uses instead. This module knows no physics.

Two implementations, with the same signatures and the same results (:class:`Kernels`):
:data:`VECTOR`, numba intrinsics that write LLVM IR by hand (LLVM intrinsics whose names and
signatures can change between LLVM versions: the pointer mangling of ``llvm.masked.store``
already differs between typed and opaque pointers), and :data:`PORTABLE`, plain numba code
(a scalar loop over the 8 slots, the kept indices written in order; the tuning a no-op). The
module's names (:func:`neighbours8` ... :func:`tune_gathers`, those that the list search and
the gather passes import) are :data:`KERNELS`: the vector ones where a probe at import builds
them and they give the portable ones' results on a small fixed input (:func:`vector_problem`:
a small compiled function for each, kept in numba's cache), else, name by name, the portable
ones, with a :class:`RuntimeWarning`; :data:`FALLBACK` names those replaced and why. The
outcome is recorded beside numba's cache of this module (:func:`probe_record_path`), keyed by
all that decides it (:func:`probe_key`: numba's and llvmlite's versions, the target CPU and
features, this file's source ...), and a later process with the same key binds the recorded
choice without compiling or running a probe (a faster start; measurements:
docs/engine.md#the-probe-record); the warning of a fallback is given again from the record.

The environment variable ``VARSPH_PORTABLE_SIMD=1`` (:data:`PORTABLE_ENV`; read at import)
selects the portable ones without a probe, e.g. to test them or to rule out the vector code.
Functions compiled with ``cache=True`` do not record which implementation they call, so a
cache written before the switch keeps the old one: point ``NUMBA_CACHE_DIR`` at a fresh
folder when switching. (A probe's failure needs no such care: numba's cache is keyed by
numba's version, which fixes llvmlite's, and by the target CPU.)
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
import uuid
import warnings
from collections.abc import Callable
from typing import NamedTuple

import llvmlite
import numba as nb
import numpy as np
from llvmlite import binding as llvm
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

_LANES = 8


def _target_feature_string() -> str:
    """The CPU features numba compiles for, as LLVM spells them: ``NUMBA_CPU_FEATURES`` when
    set, else the host's as numba reports them (which honours ``NUMBA_ENABLE_AVX=0``)."""
    from numba.core import config
    from numba.core.codegen import get_host_cpu_features

    features = config.CPU_FEATURES
    return get_host_cpu_features() if features is None else features


def _target_features() -> set[str]:
    """The set of :func:`_target_feature_string`."""
    return set(_target_feature_string().split(","))


COMPRESS_STORE: bool = {"+avx512f", "+avx512vl"} <= _target_features()
"""The compiled code's target has the compress instruction (``vpcompressd``: AVX-512 F and
VL), which :func:`neighbours8` and :func:`compress8` then use."""

PERMUTE8: bool = "+avx2" in _target_features()
"""The compiled code's target has a variable permute of 8 lanes of 32 bits (AVX2
``vpermd``), which :func:`compress8_packed` then uses."""


def _contiguous(a, dtype) -> bool:
    """Whether the numba type ``a`` is a C-contiguous 1-D array of ``dtype`` (what the
    intrinsics' vector loads assume)."""
    return (isinstance(a, types.Array) and a.dtype == dtype and a.ndim == 1
            and a.layout == "C")


def _popcount8(builder, bits):
    """IR: the number of set bits of the i8 ``bits``, as an i64."""
    i8 = ir.IntType(8)
    popcount = cgutils.get_or_insert_function(builder.module, ir.FunctionType(i8, [i8]),
                                              "llvm.ctpop.i8")
    return builder.zext(builder.call(popcount, [bits]), ir.IntType(64))


def _store_kept(context, builder, out_type, out, w, values, mask):
    """IR: write the lanes of the ``<8 x i32>`` ``values`` where ``mask`` is set to
    ``out[w:]`` in order and return their number (i64). Where :data:`COMPRESS_STORE`: the
    lanes packed in a register (``llvm.x86.avx512.mask.compress``, ``vpcompressd`` to a
    register), then a masked store of the first ``popcount(mask)`` lanes, so nothing past
    them is written; not ``vpcompressd`` to memory, which is microcoded on AMD Zen 4
    (measurements: docs/engine.md#compress-to-a-register). Elsewhere
    ``llvm.masked.compressstore``, which LLVM expands into scalar code."""
    i1 = ir.IntType(1)
    i8 = ir.IntType(8)
    i32 = ir.IntType(32)
    v8b = ir.VectorType(i1, _LANES)
    at = builder.gep(context.make_array(out_type)(context, builder, out).data, [w])
    count = _popcount8(builder, builder.bitcast(mask, i8))
    if not COMPRESS_STORE:
        # (a pointer to the element type: i32* with typed pointers, where a <8 x i32>* fails
        # the verifier, LLVM 14; ptr with opaque ones)
        store = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(ir.VoidType(), [values.type, at.type, v8b]),
            "llvm.masked.compressstore.v8i32")
        builder.call(store, [values, at, mask])
        return count
    dst = builder.bitcast(at, values.type.as_pointer())
    compress = cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(values.type, [values.type, values.type, v8b]),
        "llvm.x86.avx512.mask.compress.v8i32")
    packed = builder.call(compress, [values, ir.Constant(values.type, ir.Undefined), mask])
    first = _lanes_below(builder, count)
    # (the pointer's mangling: "p0" with opaque pointers, "p0v8i32" with typed ones)
    ptr = "p0" if str(dst.type) == "ptr" else "p0v8i32"
    store = cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(ir.VoidType(), [values.type, dst.type, i32, v8b]),
        f"llvm.masked.store.v8i32.{ptr}")
    builder.call(store, [packed, dst, ir.Constant(i32, 4), first])
    return count


def _splat(builder, value, n: int):
    """IR: a vector of ``n`` lanes, each ``value``."""
    i32 = ir.IntType(32)
    undef = ir.Constant(ir.VectorType(value.type, n), ir.Undefined)
    v = builder.insert_element(undef, value, ir.Constant(i32, 0))
    return builder.shuffle_vector(v, undef, ir.Constant(ir.VectorType(i32, n), [0] * n))


def _lanes_below(builder, n):
    """IR: the ``<8 x i1>`` mask of the lanes ``k < n`` (``n`` an i64; below 0: none)."""
    i32 = ir.IntType(32)
    lane = ir.Constant(ir.VectorType(i32, _LANES), list(range(_LANES)))
    return builder.icmp_signed("<", lane, _splat(builder, builder.trunc(n, i32), _LANES))


def _load_lanes(context, builder, array_type, array, at, vt, align: int):
    """IR: the vector ``vt`` loaded from ``array[at:]`` (a contiguous 1-D array)."""
    data = context.make_array(array_type)(context, builder, array).data
    ld = builder.load(builder.bitcast(builder.gep(data, [at]), vt.as_pointer()))
    ld.align = align
    return ld


def _block_test_signature(x, y, z, r2, out):
    """The signature of the block tests (:func:`neighbours8` and the packed ones), or None
    where the arrays are not what their vector loads and stores assume."""
    if not (all(_contiguous(a, types.float64) for a in (x, y, z, r2))
            and _contiguous(out, types.uint32)):
        return None
    f64 = types.float64
    return types.int64(x, y, z, r2, types.int64, types.int64, f64, f64, f64, f64, f64, f64, f64,
                       types.int64, out, types.int64)


def _neighbours8_compress(typingctx, x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2, s,
                          out, w):
    """The intrinsic :func:`neighbours8`: the test in 8 lanes, the passing lanes written by
    :func:`_store_kept`."""
    sig = _block_test_signature(x, y, z, r2, out)
    if sig is None:
        return None

    def codegen(context, builder, signature, args):
        ax, ay, az, ar, lo_, nv, x0_, y0_, z0_, sx, sy, sz, R2, s_, aout, w_ = args
        i32 = ir.IntType(32)
        v8d = ir.VectorType(ir.DoubleType(), _LANES)
        v8i = ir.VectorType(i32, _LANES)

        def splat(value, vt):
            return _splat(builder, value, _LANES)

        def load8(k, a):
            return _load_lanes(context, builder, signature.args[k], a, lo_, v8d, 8)

        def sep(c0, k, a, sh):  # (c0 - c[t]) - shift
            return builder.fsub(builder.fsub(splat(c0, v8d), load8(k, a)), splat(sh, v8d))

        dx = sep(x0_, 0, ax, sx)
        dy = sep(y0_, 1, ay, sy)
        dz = sep(z0_, 2, az, sz)
        d2 = builder.fadd(builder.fadd(builder.fmul(dx, dx), builder.fmul(dy, dy)),
                          builder.fmul(dz, dz))
        rs = splat(R2, v8d)
        rt = load8(3, ar)
        rmax = builder.select(builder.fcmp_ordered(">", rs, rt), rs, rt)
        lane = ir.Constant(v8i, list(range(_LANES)))
        idx = builder.add(splat(builder.trunc(lo_, i32), v8i), lane)
        mask = builder.and_(
            builder.and_(builder.fcmp_ordered("<", d2, rmax),
                         _lanes_below(builder, nv)),
            builder.icmp_unsigned("!=", idx, splat(builder.trunc(s_, i32), v8i)))
        return _store_kept(context, builder, signature.args[14], aout, w_, idx, mask)

    return sig, codegen


def _packed_lanes() -> ir.Constant:
    """The ``[256 x <8 x i32>]`` table whose row ``m`` lists the set bits of ``m`` (lane
    numbers, ascending), then zeros: the left-packed lanes of a block with the mask ``m``."""
    i32 = ir.IntType(32)
    rows = []
    for m in range(1 << _LANES):
        lanes = [k for k in range(_LANES) if m >> k & 1]
        lanes += [0] * (_LANES - len(lanes))
        rows.append(ir.Constant(ir.VectorType(i32, _LANES), lanes))
    return ir.Constant(ir.ArrayType(ir.VectorType(i32, _LANES), 1 << _LANES), rows)


def _packed_row(context, builder, mask):
    """IR: the row of :func:`_packed_lanes` for the 8-bit ``mask`` (an i64)."""
    table = context.insert_unique_const(builder.module, "varsph.engine.simd.packed_lanes",
                                        _packed_lanes())
    table.align = 32
    row = builder.load(builder.gep(table, [ir.Constant(ir.IntType(64), 0), mask]))
    row.align = 32
    return row


def _store8(context, builder, out_type, out, w, values, mask):
    """IR: write the 8 lanes of ``values`` (``<8 x i32>``) to ``out[w:w + 8]`` and return the
    number of bits of the 8-bit ``mask`` (an i64): the entries kept, packed first."""
    i8 = ir.IntType(8)
    dst = builder.gep(context.make_array(out_type)(context, builder, out).data, [w])
    st = builder.store(values, builder.bitcast(dst, values.type.as_pointer()))
    st.align = 4
    return _popcount8(builder, builder.trunc(mask, i8))


def _neighbours8_packed(shifted: bool):
    """The intrinsic :func:`neighbours8_packed` (``shifted``) or
    :func:`neighbours8_unshifted`: the test in two halves of 4 lanes (each one vector compare
    and its sign bits), the block's valid lanes and ``t != s`` on the 8-bit mask, the passing
    slots from a table of packed lanes, one 8-lane store."""

    def typer(typingctx, x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2, s, out, w):
        sig = _block_test_signature(x, y, z, r2, out)
        if sig is None:
            return None

        def codegen(context, builder, signature, args):
            ax, ay, az, ar, lo_, nv, x0_, y0_, z0_, sx, sy, sz, R2, s_, aout, w_ = args
            f64 = ir.DoubleType()
            i4 = ir.IntType(4)
            i32 = ir.IntType(32)
            i64 = ir.IntType(64)
            half = _LANES // 2
            v4d = ir.VectorType(f64, half)
            v8i = ir.VectorType(i32, _LANES)

            def splat(value, vt, n):
                return _splat(builder, value, n)

            def load4(k, a, at):
                return _load_lanes(context, builder, signature.args[k], a, at, v4d, 8)

            rs = splat(R2, v4d, half)
            bits = ir.Constant(i32, 0)
            for h in range(2):
                at = builder.add(lo_, ir.Constant(i64, h * half))

                def sep(c0, k, a, sh, at=at):  # (c0 - c[t]) - shift; a zero shift is exact
                    d = builder.fsub(splat(c0, v4d, half), load4(k, a, at))
                    return builder.fsub(d, splat(sh, v4d, half)) if shifted else d

                dx = sep(x0_, 0, ax, sx)
                dy = sep(y0_, 1, ay, sy)
                dz = sep(z0_, 2, az, sz)
                d2 = builder.fadd(builder.fadd(builder.fmul(dx, dx), builder.fmul(dy, dy)),
                                  builder.fmul(dz, dz))
                rt = load4(3, ar, at)
                rmax = builder.select(builder.fcmp_ordered(">", rs, rt), rs, rt)
                m = builder.zext(builder.bitcast(builder.fcmp_ordered("<", d2, rmax), i4), i32)
                bits = builder.or_(bits, builder.shl(m, ir.Constant(i32, h * half)))
            # the valid lanes (valid >= 8: all) and t != s (bit s - lo, when in the block)
            full = ir.Constant(i64, _LANES)
            nvc = builder.select(builder.icmp_signed("<", nv, full), nv, full)
            nvc = builder.select(builder.icmp_signed(">", nvc, ir.Constant(i64, 0)), nvc,
                                 ir.Constant(i64, 0))
            live = builder.sub(builder.shl(ir.Constant(i64, 1), nvc), ir.Constant(i64, 1))
            k = builder.sub(s_, lo_)
            own = builder.select(builder.icmp_unsigned("<", k, full),
                                 builder.shl(ir.Constant(i64, 1), k), ir.Constant(i64, 0))
            keep = builder.and_(builder.and_(builder.zext(bits, i64), live), builder.not_(own))
            lanes = _packed_row(context, builder, keep)
            slots = builder.add(splat(builder.trunc(lo_, i32), v8i, _LANES), lanes)
            return _store8(context, builder, signature.args[14], aout, w_, slots, keep)

        return sig, codegen

    return typer


_TEST_DOC = """Test the slots ``t = lo .. lo + 7`` (``t - lo < valid``, ``t != s``) with
    ``((x0 - x[t]) - shx)**2 + ((y0 - y[t]) - shy)**2 + ((z0 - z[t]) - shz)**2 <
    max(Rs2, r2[t])`` (the same operations as the scalar test, in the same order, no fused
    multiply-add: the same results), write the passing ``t`` (uint32) to ``out[w:]`` in order
    and return their number. ``x``, ``y``, ``z``, ``r2`` are contiguous float64 arrays readable
    up to ``lo + 7``; slots are below 2**31."""

_PACKED_DOC = """

    Without a compress instruction (any CPU): the passing lanes come from a table of the 256
    masks' packed lanes, and one 8-lane store writes ``out[w:w + 8]``, so ``out`` (uint32,
    contiguous) needs room for 8 entries from ``w``; the entries past the passing ones are
    garbage (the next block's write covers them)."""

_vector_neighbours8 = intrinsic(_neighbours8_compress)
_vector_neighbours8.__doc__ = _TEST_DOC + """

    The passing lanes packed in a register (``vpcompressd`` with AVX-512) and written with one
    masked store: ``out`` (uint32, contiguous) needs room
    for ``valid`` entries from ``w``; nothing past the passing entries is written."""

_vector_neighbours8_packed = intrinsic(_neighbours8_packed(True))
_vector_neighbours8_packed.__doc__ = _TEST_DOC + _PACKED_DOC

_vector_neighbours8_unshifted = intrinsic(_neighbours8_packed(False))
_vector_neighbours8_unshifted.__doc__ = _TEST_DOC + _PACKED_DOC + """ The shifts are taken as zero
    and not subtracted (``a - 0.0 == a`` exactly: the same results as with zero shifts)."""


@intrinsic
def _vector_compress8(typingctx, values, k, flags, j, valid, out, w):
    """Write the entries ``values[k + i]`` with ``flags[j + i] != 0``, ``i < min(valid, 8)``,
    to ``out[w:]`` in order and return their number (uint32 ``values`` and ``out``, uint8
    ``flags``, contiguous and readable up to ``k + 7`` and ``j + 7``). ``out`` may be
    ``values`` with ``w <= k`` (the block is read before it is written)."""
    if not (_contiguous(values, types.uint32) and _contiguous(out, types.uint32)
            and _contiguous(flags, types.uint8)):
        return None
    sig = types.int64(values, types.int64, flags, types.int64, types.int64, out, types.int64)

    def codegen(context, builder, signature, args):
        avals, k_, aflags, j_, nv, aout, w_ = args
        i8 = ir.IntType(8)
        i32 = ir.IntType(32)
        v8i = ir.VectorType(i32, _LANES)
        v8b = ir.VectorType(i8, _LANES)
        live = _lanes_below(builder, nv)

        def load8(k, a, at, vt):
            return _load_lanes(context, builder, signature.args[k], a, at, vt, 1)

        vals = load8(0, avals, k_, v8i)
        keep = builder.and_(builder.icmp_unsigned("!=", load8(2, aflags, j_, v8b),
                                                  ir.Constant(v8b, None)), live)
        return _store_kept(context, builder, signature.args[5], aout, w_, vals, keep)

    return sig, codegen


@intrinsic
def _vector_compress8_packed(typingctx, values, k, flags, j, out, w):
    """Write the entries ``values[k + i]`` with ``flags[j + i] != 0``, ``i < 8``, to
    ``out[w:]`` in order and return their number, without a compress instruction: the block's
    flags make an 8-bit mask, whose row of the packed-lanes table permutes the 8 values (one
    ``vpermd`` where :data:`PERMUTE8`, else lane by lane), and one 8-lane store writes
    ``out[w:w + 8]`` (the entries past the number are garbage). A whole block: ``values``,
    ``flags`` and ``out`` (uint32, uint8, uint32, contiguous) readable up to ``k + 7`` and
    ``j + 7``, ``out`` writable up to ``w + 7``; ``out`` may be ``values`` with ``w <= k``
    (the block is read before it is written)."""
    if not (_contiguous(values, types.uint32) and _contiguous(out, types.uint32)
            and _contiguous(flags, types.uint8)):
        return None
    sig = types.int64(values, types.int64, flags, types.int64, out, types.int64)

    def codegen(context, builder, signature, args):
        avals, k_, aflags, j_, aout, w_ = args
        i8 = ir.IntType(8)
        i32 = ir.IntType(32)
        i64 = ir.IntType(64)
        v8i = ir.VectorType(i32, _LANES)
        v8b = ir.VectorType(i8, _LANES)

        def load8(n, a, at, vt):
            return _load_lanes(context, builder, signature.args[n], a, at, vt, 1)

        vals = load8(0, avals, k_, v8i)
        keep = builder.icmp_unsigned("!=", load8(2, aflags, j_, v8b), ir.Constant(v8b, None))
        m = builder.zext(builder.bitcast(keep, i8), i64)
        lanes = _packed_row(context, builder, m)
        if PERMUTE8:
            permd = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(v8i, [v8i, v8i]), "llvm.x86.avx2.permd")
            packed = builder.call(permd, [vals, lanes])
        else:  # (any target: lane by lane, extracted and inserted)
            packed = ir.Constant(v8i, ir.Undefined)
            for i in range(_LANES):
                lane = builder.extract_element(lanes, ir.Constant(i32, i))
                packed = builder.insert_element(packed, builder.extract_element(vals, lane),
                                                ir.Constant(i32, i))
        return _store8(context, builder, signature.args[4], aout, w_, packed, m)

    return sig, codegen


GATHER_TUNING = "+prefer-256-bit,+prefer-no-gather"
"""LLVM tuning features of the gather passes (:func:`tune_gathers`; x86 only): vectors of at
most 256 bits, and a neighbour's columns loaded one by one instead of with gather
instructions. These are tuning flags, not instructions: the code runs on the same CPUs."""

WIDE_GATHER_TUNING = "+prefer-no-gather"
"""The tuning of a pass whose term is marked with :func:`wide_vectors`: the columns loaded one
by one as in :data:`GATHER_TUNING`, in vectors as wide as the target's (512 bits with
AVX-512)."""

_X86: bool = llvm.get_process_triple().startswith(("x86_64", "i386", "i686"))


def wide_vectors(term):
    """Mark the gather term ``term`` (a compiled function) to be compiled with
    :data:`WIDE_GATHER_TUNING` instead of :data:`GATHER_TUNING`: for a term with much
    arithmetic per neighbour, where 8 lanes of AVX-512 beat the 4 of 256-bit vectors (the
    force pass; measurements: docs/engine.md#wide-vectors-for-the-force-pass). Returns
    ``term``."""
    term._wide_vectors = True
    return term


def _tuning_of(term) -> str:
    """The tuning features of a pass over ``term`` (the numba type of the term's function)."""
    dispatcher = getattr(term, "dispatcher", None)
    return WIDE_GATHER_TUNING if getattr(dispatcher, "_wide_vectors", False) else GATHER_TUNING


@intrinsic
def _vector_tune_gathers(typingctx, term):
    """Compile the function this is called in (a gather pass's parallel loop over ``term``)
    with :data:`GATHER_TUNING` (or, for a term marked with :func:`wide_vectors`,
    :data:`WIDE_GATHER_TUNING`) added to the target's features (the LLVM function attribute
    ``target-features``; nothing on other architectures). On AMD Zen 4 (AVX-512) LLVM's cost
    model otherwise loads the neighbours' columns with 512-bit gathers, which are slower than
    loading them one by one, as LLVM does by itself on the other CPUs measured (measurements:
    docs/engine.md#gather-tuning). Returns nothing and generates no code."""
    sig = types.none(term)
    tuning = _tuning_of(term)

    def codegen(context, builder, signature, args):
        attrs = builder.function.attributes
        if _X86 and not any(a.startswith('"target-features"') for a in attrs):
            # (a string attribute, which llvmlite's keyword list does not hold)
            set.add(attrs, f'"target-features"="{_target_feature_string()},{tuning}"')
        return context.get_dummy_value()

    return sig, codegen


# ---------------------------------------------------------------------------------------------
# The portable implementation: plain numba code, the same results


@nb.njit(cache=True)
def _test_block(x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2, s, out, w, shifted):
    """The block test of :data:`_TEST_DOC` in a scalar loop (``shifted``: the shifts
    subtracted), the passing slots written to ``out[w:]`` in order; returns their number.
    Compiled on its own, without fast-math flags whatever its caller's: the operations of the
    vector test, in its order, with no fused multiply-add."""
    lo_ = np.int64(lo)
    s_ = np.int64(s)
    w_ = np.int64(w)
    kept = 0
    for i in range(min(np.int64(valid), 8)):
        t = lo_ + i
        if t == s_:
            continue
        dx = x0 - x[t]
        dy = y0 - y[t]
        dz = z0 - z[t]
        if shifted:
            dx = dx - shx
            dy = dy - shy
            dz = dz - shz
        rt = r2[t]
        if dx * dx + dy * dy + dz * dz < (Rs2 if Rs2 > rt else rt):
            out[w_ + kept] = t
            kept += 1
    return kept


@nb.njit(cache=True)
def _portable_neighbours8(x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2, s, out, w):
    return _test_block(x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2, s, out, w, True)


@nb.njit(cache=True)
def _portable_neighbours8_unshifted(x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2, s,
                                    out, w):
    return _test_block(x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2, s, out, w, False)


_PORTABLE_DOC = """

    Portable (plain numba code): a scalar loop over the slots, only the passing entries
    written (``out`` needs room for them alone; nothing past them is written)."""

_portable_neighbours8.__doc__ = _TEST_DOC + _PORTABLE_DOC
_portable_neighbours8_unshifted.__doc__ = (_TEST_DOC + _PORTABLE_DOC
                                           + " The shifts are not subtracted.")


@nb.njit(cache=True)
def _portable_compress8(values, k, flags, j, valid, out, w):
    """:func:`compress8` in a scalar loop (plain numba code): the flagged entries written to
    ``out[w:]`` in order, each after it is read (so ``out`` may be ``values`` with
    ``w <= k``); returns their number."""
    k_ = np.int64(k)
    j_ = np.int64(j)
    w_ = np.int64(w)
    kept = 0
    for i in range(min(np.int64(valid), 8)):
        if flags[j_ + i] != 0:
            out[w_ + kept] = values[k_ + i]
            kept += 1
    return kept


@nb.njit(cache=True)
def _portable_compress8_packed(values, k, flags, j, out, w):
    """:func:`compress8_packed` in a scalar loop (plain numba code): :func:`compress8` of a
    whole block; only the kept entries are written."""
    return _portable_compress8(values, k, flags, j, 8, out, w)


@intrinsic
def _portable_tune_gathers(typingctx, term):
    """:func:`tune_gathers` that tunes nothing: no code and no function attribute (the gather
    passes compiled with the target's features alone)."""

    def codegen(context, builder, signature, args):
        return context.get_dummy_value()

    return types.none(term), codegen


class Kernels(NamedTuple):
    """One implementation of the module's compiled helpers, by name; every implementation has
    the same signatures and gives the same results (the entries past the kept ones that a
    packed store may write aside)."""

    neighbours8: Callable
    neighbours8_packed: Callable
    neighbours8_unshifted: Callable
    compress8: Callable
    compress8_packed: Callable
    tune_gathers: Callable


VECTOR = Kernels(_vector_neighbours8, _vector_neighbours8_packed, _vector_neighbours8_unshifted,
                 _vector_compress8, _vector_compress8_packed, _vector_tune_gathers)
"""The hand-written LLVM IR (numba intrinsics): the fast implementation, where it builds."""

PORTABLE = Kernels(_portable_neighbours8, _portable_neighbours8, _portable_neighbours8_unshifted,
                   _portable_compress8, _portable_compress8_packed, _portable_tune_gathers)
"""Plain numba code (the packed tests are the compress one; the tuning a no-op): any LLVM."""


# ---------------------------------------------------------------------------------------------
# The probes and the choice


@nb.njit(cache=True)
def _probe_neighbours8(x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2, s, out, w):
    return _vector_neighbours8(x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2, s, out, w)


@nb.njit(cache=True)
def _probe_neighbours8_packed(x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2, s, out,
                              w):
    return _vector_neighbours8_packed(x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2, s,
                                      out, w)


@nb.njit(cache=True)
def _probe_neighbours8_unshifted(x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2, s,
                                 out, w):
    return _vector_neighbours8_unshifted(x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2,
                                         s, out, w)


@nb.njit(cache=True)
def _probe_compress8(values, k, flags, j, valid, out, w):
    return _vector_compress8(values, k, flags, j, valid, out, w)


@nb.njit(cache=True)
def _probe_compress8_packed(values, k, flags, j, out, w):
    return _vector_compress8_packed(values, k, flags, j, out, w)


@nb.njit(cache=True)
def _probe_term(v):
    return v + 1.0


@nb.njit(cache=True)
def _probe_tune_gathers(v):
    _vector_tune_gathers(_probe_term)
    return _probe_term(v)


def _probe_calls(name: str):
    """The probe of the vector kernel ``name`` (a compiled function calling it alone), the
    same call with the portable code run as Python (nothing compiled), and the arguments: on
    24 slots on a grid of eighths (exact ties at the radii) and 24 flagged values, a block
    with an image shift, a partial one and an unshifted one, and compactions of a partial and
    a whole block. Returns ``(probe, expected, make_args)``, ``make_args()`` a fresh tuple
    whose last two entries are the output array and the write position."""
    rng = np.random.default_rng(25)
    x, y, z = (rng.integers(0, 8, 24) / 8.0 for _ in range(3))
    r2 = rng.choice([0.0, 0.0625, 0.25], 24)
    values = rng.integers(0, 2**32, 24, dtype=np.uint32)
    flags = rng.integers(0, 2, 24).astype(np.uint8)
    test = (x, y, z, r2)
    calls = {  # (the block, the position, the shift, s; then the compactions' blocks)
        "neighbours8": test + (0, 8, x[3], y[3], z[3], 0.25, 0.0, 0.0, r2[3], 3),
        "neighbours8_packed": test + (8, 6, x[9], y[9], z[9], 0.0, -0.25, 0.25, r2[9], 9),
        "neighbours8_unshifted": test + (16, 8, x[2], y[2], z[2], 0.0, 0.0, 0.0, r2[2], -1),
        "compress8": (values, 8, flags, 8, 7),
        "compress8_packed": (values, 16, flags, 16),
    }
    head = calls[name]
    if name.startswith("neighbours8"):
        def expected(*args):
            return _test_block.py_func(*args, name != "neighbours8_unshifted")
    elif name == "compress8":
        expected = _portable_compress8.py_func
    else:
        def expected(values, k, flags, j, out, w):
            return _portable_compress8.py_func(values, k, flags, j, 8, out, w)

    def make_args():
        return head + (np.zeros(24, np.uint32), 2)

    return globals()[f"_probe_{name}"], expected, make_args


def _run_probe(name: str) -> str | None:
    """The probe :func:`vector_problem` describes, run now."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # (numba's, about a failing extension's errors)
            if name == "tune_gathers":
                return None if _probe_tune_gathers(1.0) == 2.0 else "the tuned term gave a wrong value"
            probe, expected, make_args = _probe_calls(name)
            got, want = make_args(), make_args()
            n, m = probe(*got), expected(*want)
        w = got[-1]
        if n != m or not np.array_equal(got[-2][w:w + n], want[-2][w:w + m]):
            return "its results differ from the portable code's"
        return None
    except Exception as e:  # (any failure to type, lower, verify or compile the IR)
        lines = [line.strip() for line in str(e).splitlines() if line.strip()]
        return f"{type(e).__name__}: {' | '.join(lines[:3])}"[:400]


_problems: dict[str, str | None] = {}
"""The probes' outcomes, by kernel name (:func:`vector_problem`)."""


def vector_problem(name: str) -> str | None:
    """Why the :data:`VECTOR` kernel ``name`` (a field of :class:`Kernels`) cannot be used
    here, or ``None`` where it can. A block kernel is compiled in a small function of its own
    and run on a fixed input (slots on a grid, with ties), its result compared with the
    :data:`PORTABLE` code's; :func:`tune_gathers` is compiled in a function that calls a term.
    The reason is the exception that building it raised (its type and first lines: LLVM's
    verifier names the intrinsic), or the differing result. Probed once per process (the
    compiled probes are kept in numba's cache)."""
    if name not in Kernels._fields:
        raise ValueError(f"name must be one of {Kernels._fields}, got {name!r}")
    if name not in _problems:
        _problems[name] = _run_probe(name)
    return _problems[name]


PORTABLE_ENV = "VARSPH_PORTABLE_SIMD"
"""The environment variable that, set to anything but ``""``, ``0``, ``false``, ``no`` or
``off`` at import, makes :data:`KERNELS` the :data:`PORTABLE` ones without a probe."""


def portable_forced() -> bool:
    """Whether :data:`PORTABLE_ENV` asks for the portable kernels (as read now)."""
    return os.environ.get(PORTABLE_ENV, "").strip().lower() not in ("", "0", "false", "no", "off")


def _source_digest() -> str | None:
    """The SHA-256 of this module's file (its IR and its probes), or None where unreadable."""
    try:
        with open(__file__, "rb") as f:
            return hashlib.sha256(f.read()).hexdigest()
    except OSError:
        return None


def probe_key(features: str | None = None, forced: bool = False) -> dict[str, object]:
    """What decides the probes' outcome, the key of their record (:func:`select_kernels`):
    numba's, llvmlite's and LLVM's versions, Python's, the target triple, the CPU name numba
    compiles for (``NUMBA_CPU_NAME`` or the host's), its features (``features``, by default
    :func:`_target_feature_string`), the SHA-256 of this module's source and ``forced``
    (:func:`portable_forced`). A key with a ``None`` (the source unreadable) matches no
    record and is not recorded."""
    from numba.core import config

    return {
        "numba": nb.__version__,
        "llvmlite": llvmlite.__version__,
        "llvm": ".".join(map(str, llvm.llvm_version_info)),
        "python": ".".join(map(str, sys.version_info[:2])),
        "triple": llvm.get_process_triple(),
        "cpu": config.CPU_NAME or llvm.get_host_cpu_name(),
        "features": _target_feature_string() if features is None else features,
        "source": _source_digest(),
        "portable": bool(forced),
    }


PROBE_RECORD = "varsph-simd-probe.json"
"""The file name of the probes' record, in numba's cache folder for this module
(:func:`probe_record_path`)."""

_RECORD_ENTRIES = 8
"""The most keys a record keeps (the latest; several set-ups may share a cache folder)."""


def probe_record_path() -> str | None:
    """Where the probes' outcome is recorded: :data:`PROBE_RECORD` in the folder numba's cache
    locator chose for this module's compiled functions (``__pycache__`` beside the source, or
    under ``NUMBA_CACHE_DIR``; a user-wide folder where those are not writable); None where
    numba caches nothing (then the probes run in every process)."""
    folder = getattr(getattr(_probe_term, "_cache", None), "_cache_path", None)
    return None if not isinstance(folder, str) else os.path.join(folder, PROBE_RECORD)


def _entries(path) -> list[dict]:
    """The record's entries (``{"key": ..., "fallback": {name: reason}}``), or none where the
    file is missing, unreadable or not a record."""
    try:
        with open(path, encoding="utf-8") as f:
            entries = json.load(f)["entries"]
        fields = set(Kernels._fields)
        if all(isinstance(e["key"], dict) and isinstance(e["fallback"], dict)
               and set(e["fallback"]) <= fields
               and all(isinstance(v, str) for v in e["fallback"].values()) for e in entries):
            return list(entries)
    except Exception:  # (a missing, unreadable or corrupt file: no entries)
        pass
    return []


def _recorded(path, key: dict) -> dict[str, str] | None:
    """The fallback recorded at ``path`` for ``key``, or None where there is none."""
    if None in key.values():
        return None
    for e in _entries(path):
        if e["key"] == key:
            return dict(e["fallback"])
    return None


def _record(path, key: dict, fallback: dict[str, str]) -> None:
    """Record ``fallback`` for ``key`` at ``path`` (with the latest other entries), written to
    a temporary file in the same folder and renamed over it, so that a reader sees the old
    record or the new one; nothing where the folder is not writable."""
    if None in key.values():
        return
    kept = [e for e in _entries(path) if e["key"] != key][-(_RECORD_ENTRIES - 1):]
    tmp = f"{os.fspath(path)}.{uuid.uuid4().hex}.tmp"
    try:
        with open(tmp, "x", encoding="utf-8") as f:
            json.dump({"entries": kept + [{"key": key, "fallback": fallback}]}, f, indent=1)
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            os.remove(tmp)


def select_kernels(forced: bool = False,
                   problem: Callable[[str], str | None] = vector_problem,
                   cache_path: str | os.PathLike | None = None,
                   key: dict | None = None,
                   ) -> tuple[Kernels, dict[str, str]]:
    """The kernels to use, name by name, and the names given the portable ones with the
    reason: all portable where ``forced`` (no probe, no record), else the vector ones for
    which ``problem`` (:func:`vector_problem`) gives ``None``. With ``cache_path`` (a JSON
    file; :func:`probe_record_path` at import) the outcome is recorded under ``key`` (default
    :func:`probe_key`), and where the file already holds ``key`` its outcome is taken without
    calling ``problem``; a missing, corrupt or unreadable file is a miss, and one that cannot
    be written is left as it is. A :class:`RuntimeWarning` names the kernels replaced after a
    probe failed, now or recorded. What the module binds at import (:data:`KERNELS`,
    :data:`FALLBACK`)."""
    if forced:
        fallback = {name: f"{PORTABLE_ENV} is set" for name in Kernels._fields}
        return PORTABLE, fallback
    recorded = None
    if cache_path is not None:
        key = probe_key(forced=forced) if key is None else key
        recorded = _recorded(cache_path, key)
    if recorded is not None:
        fallback = recorded
    else:
        fallback = {}
        for name in Kernels._fields:
            why = problem(name)
            if why is not None:
                fallback[name] = why
        if cache_path is not None:
            _record(cache_path, key, fallback)
    if fallback:
        when = ("" if recorded is None else
                f" (recorded by an earlier probe in {os.fspath(cache_path)}; delete it to probe "
                f"again)")
        warnings.warn(f"varsph.engine.simd: the hand-written vector code does not build or differs "
                      f"with this numba/llvmlite (numba {nb.__version__}); the portable code is "
                      f"used for {', '.join(fallback)} (the same results, slower): "
                      f"{'; '.join(sorted(set(fallback.values())))}{when}", RuntimeWarning,
                      stacklevel=2)
    chosen = {k: getattr(PORTABLE if k in fallback else VECTOR, k) for k in Kernels._fields}
    return Kernels(**chosen), fallback


KERNELS, FALLBACK = select_kernels(portable_forced(), cache_path=probe_record_path())
"""``KERNELS``: the implementation in use, name by name (:data:`VECTOR` where it builds and
:data:`PORTABLE_ENV` is not set, else :data:`PORTABLE`); ``FALLBACK``: the names bound to the
portable implementation, each with the reason (empty where all are the vector ones)."""

neighbours8 = KERNELS.neighbours8
neighbours8_packed = KERNELS.neighbours8_packed
neighbours8_unshifted = KERNELS.neighbours8_unshifted
compress8 = KERNELS.compress8
compress8_packed = KERNELS.compress8_packed
tune_gathers = KERNELS.tune_gathers
