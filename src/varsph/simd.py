"""Vector code the compiler does not find by itself: the list search's test of 8 consecutive
candidate slots with their neighbours' indices written in order, either packed in a register
by a compress (``vpcompressd`` with AVX-512) and written with one masked store
(:func:`neighbours8`), or, on any CPU, as the block's first slot plus a row of a table of
packed lane numbers, with one 8-lane store (:func:`neighbours8_packed`,
:func:`neighbours8_unshifted`); and the gather passes' tuning (:func:`tune_gathers`).

:data:`COMPRESS_STORE` says whether the compiled code's target has the compress instruction
(AVX-512 F and VL); without it LLVM expands a compress-store into scalar code, slower than the
packed lanes, which the list search then uses instead. This module knows no physics.
"""

from __future__ import annotations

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
    them is written; not ``vpcompressd`` to memory, which is microcoded on AMD Zen 4 (the
    equal-work evaluation took 1.6x as long with it: docs/engine.md). Elsewhere
    ``llvm.masked.compressstore``, which LLVM expands into scalar code."""
    i1 = ir.IntType(1)
    i8 = ir.IntType(8)
    i32 = ir.IntType(32)
    v8b = ir.VectorType(i1, _LANES)
    dst = builder.bitcast(builder.gep(context.make_array(out_type)(context, builder, out).data,
                                      [w]), values.type.as_pointer())
    count = _popcount8(builder, builder.bitcast(mask, i8))
    if not COMPRESS_STORE:
        store = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(ir.VoidType(), [values.type, dst.type, v8b]),
            "llvm.masked.compressstore.v8i32")
        builder.call(store, [values, dst, mask])
        return count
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
    table = context.insert_unique_const(builder.module, "varsph.simd.packed_lanes",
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

neighbours8 = intrinsic(_neighbours8_compress)
neighbours8.__doc__ = _TEST_DOC + """

    The passing lanes packed in a register (``vpcompressd`` with AVX-512) and written with one
    masked store: ``out`` (uint32, contiguous) needs room
    for ``valid`` entries from ``w``; nothing past the passing entries is written."""

neighbours8_packed = intrinsic(_neighbours8_packed(True))
neighbours8_packed.__doc__ = _TEST_DOC + _PACKED_DOC

neighbours8_unshifted = intrinsic(_neighbours8_packed(False))
neighbours8_unshifted.__doc__ = _TEST_DOC + _PACKED_DOC + """ The shifts are taken as zero
    and not subtracted (``a - 0.0 == a`` exactly: the same results as with zero shifts)."""


@intrinsic
def compress8(typingctx, values, k, flags, j, valid, out, w):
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
def compress8_packed(typingctx, values, k, flags, j, out, w):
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
    force pass on AMD Zen 4: docs/engine.md). Returns ``term``."""
    term._wide_vectors = True
    return term


def _tuning_of(term) -> str:
    """The tuning features of a pass over ``term`` (the numba type of the term's function)."""
    dispatcher = getattr(term, "dispatcher", None)
    return WIDE_GATHER_TUNING if getattr(dispatcher, "_wide_vectors", False) else GATHER_TUNING


@intrinsic
def tune_gathers(typingctx, term):
    """Compile the function this is called in (a gather pass's parallel loop over ``term``)
    with :data:`GATHER_TUNING` (or, for a term marked with :func:`wide_vectors`,
    :data:`WIDE_GATHER_TUNING`) added to the target's features (the LLVM function attribute
    ``target-features``; nothing on other architectures). On AMD Zen 4 (AVX-512) LLVM's cost
    model otherwise loads the neighbours' columns with 512-bit gathers, and the force and
    density passes took 1.3x as long (docs/engine.md); on the other CPUs measured it already
    loads them one by one. Returns nothing and generates no code."""
    sig = types.none(term)
    tuning = _tuning_of(term)

    def codegen(context, builder, signature, args):
        attrs = builder.function.attributes
        if _X86 and not any(a.startswith('"target-features"') for a in attrs):
            # (a string attribute, which llvmlite's keyword list does not hold)
            set.add(attrs, f'"target-features"="{_target_feature_string()},{tuning}"')
        return context.get_dummy_value()

    return sig, codegen
