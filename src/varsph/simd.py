"""Vector code the compiler does not find by itself: the list search's test of 8 consecutive
candidate slots with their neighbours' indices compress-stored (``llvm.masked.compressstore``,
one ``vpcompressd`` with AVX-512).

:data:`COMPRESS_STORE` says whether the compiled code's target has the instruction; without it
LLVM expands the intrinsic into scalar code, slower than the portable loops, which the callers
then use instead. This module knows no physics.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

_LANES = 8


def _target_has_compress_store() -> bool:
    """Whether numba compiles for a CPU with AVX-512 F and VL (the features it compiles for:
    ``NUMBA_CPU_FEATURES`` when set, else the host's as numba reports them, which honours
    ``NUMBA_ENABLE_AVX=0``)."""
    from numba.core import config
    from numba.core.codegen import get_host_cpu_features

    features = config.CPU_FEATURES
    if features is None:
        features = get_host_cpu_features()
    flags = set(features.split(","))
    return {"+avx512f", "+avx512vl"} <= flags


COMPRESS_STORE: bool = _target_has_compress_store()
"""The compiled code's target has a compress-store instruction (AVX-512 F and VL)."""


def _contiguous(a, dtype) -> bool:
    """Whether the numba type ``a`` is a C-contiguous 1-D array of ``dtype`` (what the
    intrinsics' vector loads assume)."""
    return (isinstance(a, types.Array) and a.dtype == dtype and a.ndim == 1
            and a.layout == "C")


def _store_kept(context, builder, out_type, out, w, values, mask):
    """IR: write the lanes of the ``<8 x i32>`` ``values`` where ``mask`` is set to
    ``out[w:]`` in order (``llvm.masked.compressstore``) and return their number (i64)."""
    i8 = ir.IntType(8)
    dst = builder.gep(context.make_array(out_type)(context, builder, out).data, [w])
    store = cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(ir.VoidType(), [values.type, dst.type, mask.type]),
        "llvm.masked.compressstore.v8i32")
    builder.call(store, [values, dst, mask])
    popcount = cgutils.get_or_insert_function(builder.module, ir.FunctionType(i8, [i8]),
                                              "llvm.ctpop.i8")
    return builder.zext(builder.call(popcount, [builder.bitcast(mask, i8)]), ir.IntType(64))


@intrinsic
def neighbours8(typingctx, x, y, z, r2, lo, valid, x0, y0, z0, shx, shy, shz, Rs2, s, out, w):
    """Test the slots ``t = lo .. lo + 7`` (``t - lo < valid``, ``t != s``) with
    ``((x0 - x[t]) - shx)**2 + ((y0 - y[t]) - shy)**2 + ((z0 - z[t]) - shz)**2 <
    max(Rs2, r2[t])`` (the same operations as the scalar test, in the same order, no fused
    multiply-add: the same results), write the passing ``t`` (uint32) to ``out[w:]`` in order
    and return their number. ``x``, ``y``, ``z``, ``r2`` are contiguous float64 arrays readable
    up to ``lo + 7``; ``out`` (uint32, contiguous) needs room for ``valid`` entries from ``w``;
    slots are below 2**31."""
    arr = (x, y, z, r2)
    if not all(_contiguous(a, types.float64) for a in arr) or not _contiguous(out, types.uint32):
        return None
    sig = types.int64(x, y, z, r2, types.int64, types.int64, types.float64, types.float64,
                      types.float64, types.float64, types.float64, types.float64, types.float64,
                      types.int64, out, types.int64)

    def codegen(context, builder, signature, args):
        ax, ay, az, ar, lo_, nv, x0_, y0_, z0_, sx, sy, sz, R2, s_, aout, w_ = args
        f64 = ir.DoubleType()
        i32 = ir.IntType(32)
        v8d = ir.VectorType(f64, _LANES)
        v8i = ir.VectorType(i32, _LANES)

        def splat(value, vt):
            undef = ir.Constant(vt, ir.Undefined)
            v = builder.insert_element(undef, value, ir.Constant(i32, 0))
            return builder.shuffle_vector(v, undef, ir.Constant(v8i, [0] * _LANES))

        def load8(k, a):
            data = context.make_array(signature.args[k])(context, builder, a).data
            ld = builder.load(builder.bitcast(builder.gep(data, [lo_]), v8d.as_pointer()))
            ld.align = 8
            return ld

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
                         builder.icmp_signed("<", lane, splat(builder.trunc(nv, i32), v8i))),
            builder.icmp_unsigned("!=", idx, splat(builder.trunc(s_, i32), v8i)))
        return _store_kept(context, builder, signature.args[14], aout, w_, idx, mask)

    return sig, codegen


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
        lane = ir.Constant(v8i, list(range(_LANES)))
        undef = ir.Constant(v8i, ir.Undefined)
        nv32 = builder.insert_element(undef, builder.trunc(nv, i32), ir.Constant(i32, 0))
        live = builder.icmp_signed("<", lane, builder.shuffle_vector(
            nv32, undef, ir.Constant(v8i, [0] * _LANES)))

        def load8(k, a, at, vt):
            data = context.make_array(signature.args[k])(context, builder, a).data
            ld = builder.load(builder.bitcast(builder.gep(data, [at]), vt.as_pointer()))
            ld.align = 1
            return ld

        vals = load8(0, avals, k_, v8i)
        keep = builder.and_(builder.icmp_unsigned("!=", load8(2, aflags, j_, v8b),
                                                  ir.Constant(v8b, None)), live)
        return _store_kept(context, builder, signature.args[5], aout, w_, vals, keep)

    return sig, codegen
