"""Eight float64 lanes in one register for numba: the type ``Vec8`` and its operations.

numba has no SIMD type, and LLVM does not vectorize the m = 3 network loop by itself at
N = 8 (docs/design.md §2 "Lanes"): these intrinsics emit LLVM's ``<8 x double>`` directly,
one IEEE operation per lane (no fast-math reordering: ``vfma`` is one rounding, the others
are the plain operation). They are meant for ``@njit`` code only.

* memory: ``vload(a, i)`` / ``vstore(a, i, v)`` — ``a[i:i+8]`` of a C-contiguous 1-D float64
  array (unaligned; no bounds check: the caller guarantees ``i + 8 ≤ len(a)``);
* lanes: ``vsplat(x)`` (x in every lane), ``vlane(v, k)`` (lane k of v in every lane, k a
  literal int), ``vsum(v)`` (the lanes' sum, a fixed pairwise tree);
* arithmetic: ``vadd``, ``vsub``, ``vmul``, ``vfma(a, b, c) = a·b + c``;
* selects: ``vclip(z, lo, hi)``, ``vclipfma(z, lo, hi, b, a) = a + b·clip(z, lo, hi)``,
  ``vmin_keep(x, m)`` / ``vmax_keep(x, m)`` (the running extremes: a NaN x keeps m).
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.datamodel import models
from numba.extending import intrinsic, register_model

LANES = 8
_LV = ir.VectorType(ir.DoubleType(), LANES)
_I32 = ir.IntType(32)


class Vec8Type(types.Type):
    """Eight float64 lanes (LLVM ``<8 x double>``), a value type held in registers."""

    def __init__(self) -> None:
        super().__init__(name="Vec8")


vec8 = Vec8Type()


@register_model(Vec8Type)
class _Vec8Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _LV)


def _mask(lanes: list[int]) -> ir.Constant:
    return ir.Constant(ir.VectorType(_I32, len(lanes)), lanes)


def _fma(builder, a, b, c):
    fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(_LV, [_LV] * 3),
                                        "llvm.fma.v8f64")
    return builder.call(fn, [a, b, c])


def _address(context, builder, aryty, ary, index):
    data = context.make_array(aryty)(context, builder, ary).data
    return builder.bitcast(builder.gep(data, [index]), _LV.as_pointer())


@intrinsic
def vload(typingctx, a, i):
    """``a[i:i+8]`` as a Vec8."""
    sig = vec8(a, types.intp)

    def codegen(context, builder, sig, args):
        return builder.load(_address(context, builder, sig.args[0], *args), align=8)

    return sig, codegen


@intrinsic
def vstore(typingctx, a, i, v):
    """``a[i:i+8] = v``."""
    sig = types.void(a, types.intp, vec8)

    def codegen(context, builder, sig, args):
        builder.store(args[2], _address(context, builder, sig.args[0], args[0], args[1]),
                      align=8)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def vsplat(typingctx, x):
    """x in every lane."""
    sig = vec8(types.float64)

    def codegen(context, builder, sig, args):
        v = builder.insert_element(ir.Constant(_LV, ir.Undefined), args[0], ir.Constant(_I32, 0))
        return builder.shuffle_vector(v, ir.Constant(_LV, ir.Undefined), _mask([0] * LANES))

    return sig, codegen


@intrinsic
def vlane(typingctx, v, k):
    """Lane k (a literal int) of v in every lane."""
    if not isinstance(k, types.IntegerLiteral):
        return None
    lane = k.literal_value
    sig = vec8(vec8, k)

    def codegen(context, builder, sig, args):
        return builder.shuffle_vector(args[0], ir.Constant(_LV, ir.Undefined),
                                      _mask([lane] * LANES))

    return sig, codegen


@intrinsic
def vsum(typingctx, v):
    """The sum of the lanes: ((v0+v4) + (v2+v6)) + ((v1+v5) + (v3+v7))."""
    sig = types.float64(vec8)

    def codegen(context, builder, sig, args):
        v = args[0]
        s4 = builder.fadd(builder.shuffle_vector(v, v, _mask([0, 1, 2, 3])),
                          builder.shuffle_vector(v, v, _mask([4, 5, 6, 7])))
        s2 = builder.fadd(builder.shuffle_vector(s4, s4, _mask([0, 1])),
                          builder.shuffle_vector(s4, s4, _mask([2, 3])))
        return builder.fadd(builder.extract_element(s2, ir.Constant(_I32, 0)),
                            builder.extract_element(s2, ir.Constant(_I32, 1)))

    return sig, codegen


def _lanewise(emit, doc: str):
    """An intrinsic ``f(a, b) -> Vec8`` whose code is ``emit(builder, a, b)``."""
    @intrinsic
    def f(typingctx, a, b):
        sig = vec8(vec8, vec8)

        def codegen(context, builder, sig, args):
            return emit(builder, *args)

        return sig, codegen

    f.__doc__ = doc
    return f


vadd = _lanewise(lambda b, x, y: b.fadd(x, y), "a + b, lanewise.")
vsub = _lanewise(lambda b, x, y: b.fsub(x, y), "a − b, lanewise.")
vmul = _lanewise(lambda b, x, y: b.fmul(x, y), "a · b, lanewise.")


@intrinsic
def vfma(typingctx, a, b, c):
    """a·b + c, lanewise, one rounding."""
    sig = vec8(vec8, vec8, vec8)

    def codegen(context, builder, sig, args):
        return _fma(builder, *args)

    return sig, codegen


def _clip(builder, z, lo, hi, zv, lov, hiv):
    """The lanes of (zv, lov, hiv) chosen as clip(z, lo, hi) chooses: lo if z < lo, hi if
    z > hi, else z (a NaN z compares false and keeps zv)."""
    r = builder.select(builder.fcmp_ordered("<", z, lo), lov, zv)
    return builder.select(builder.fcmp_ordered(">", z, hi), hiv, r)


@intrinsic
def vclip(typingctx, z, lo, hi):
    """clip(z, lo, hi) lanewise, as :func:`.rk4._clip` (NaN passes through)."""
    sig = vec8(vec8, vec8, vec8)

    def codegen(context, builder, sig, args):
        z, lo, hi = args
        return _clip(builder, z, lo, hi, z, lo, hi)

    return sig, codegen


@intrinsic
def vclipfma(typingctx, z, lo, hi, b, a):
    """``vfma(b, vclip(z, lo, hi), a)``, the same bits, with the fmas issued before the
    clip's selects (the compares run alongside them: shorter dependency chain)."""
    sig = vec8(vec8, vec8, vec8, vec8, vec8)

    def codegen(context, builder, sig, args):
        z, lo, hi, b, a = args
        return _clip(builder, z, lo, hi, _fma(builder, b, z, a), _fma(builder, b, lo, a),
                     _fma(builder, b, hi, a))

    return sig, codegen


def _keep(op: str):
    """x where ``x op m``, else m (a NaN x compares false and keeps m)."""
    return lambda b, x, m: b.select(b.fcmp_ordered(op, x, m), x, m)


vmin_keep = _lanewise(_keep("<"), "x where x < m, else m (lanewise; a NaN x keeps m): a running "
                                  "minimum.")
vmax_keep = _lanewise(_keep(">"), "x where x > m, else m (lanewise; a NaN x keeps m): a running "
                                  "maximum.")
