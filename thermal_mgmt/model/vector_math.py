"""exp, log and pow in plain float and integer arithmetic, so that numba's loops vectorise them.

numba calls libm's scalar `exp` and `pow` (no SVML on this machine), one lane at a time; in the
Monte Carlo loop they took most of the time. These are the textbook reductions (Cody and Waite
for exp, the atanh series for log) with the exponent bits handled through a bit cast: no table,
no branch, so LLVM emits packed instructions. Accuracy over the domain (finite, normal numbers,
|x| < 700 for exp) is a few units in the last place (test_model.py checks it against `math`).
"""
import math

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

JIT_OPTIONS = {'cache': True, 'error_model': 'numpy'}

_LN2_HI = 6.93147180369123816490e-01   # ln 2 split so that k * _LN2_HI is exact for |k| < 2^20
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.0 / math.log(2.0)
_SHIFTER = 6755399441055744.0          # 1.5 * 2^52: adding it rounds to an integer in the low bits
_SQRT2 = math.sqrt(2.0)
_MANTISSA = 0x000FFFFFFFFFFFFF
_ONE_BITS = 0x3FF0000000000000
_TWO_52 = 4503599627370496.0
_TWO_52_BITS = 0x4330000000000000
# 1/n! for the exp polynomial (|r| <= ln2/2: the first neglected term is below 5e-18)
_EXP_C = tuple(1.0 / math.factorial(n) for n in range(14))


@intrinsic
def _bits(typingctx, value):
    """The int64 bit pattern of a float64."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.int64(types.float64), codegen


@intrinsic
def _float(typingctx, value):
    """The float64 of an int64 bit pattern."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


@intrinsic
def _exponent_field(typingctx, value):
    """The biased exponent of a positive float64 (a logical shift: AVX2 has no arithmetic one)."""
    def codegen(context, builder, signature, args):
        bits = builder.bitcast(args[0], ir.IntType(64))
        return builder.lshr(bits, ir.Constant(ir.IntType(64), 52))
    return types.int64(types.float64), codegen


@njit(**JIT_OPTIONS)
def exp(x):
    """e^x for |x| < 700."""
    shifted = x * _INV_LN2 + _SHIFTER
    k = shifted - _SHIFTER                       # round(x / ln 2)
    r = (x - k * _LN2_HI) - k * _LN2_LO          # |r| <= ln2 / 2
    # Estrin's scheme: a chain of 4 multiplications deep instead of Horner's 13
    c = _EXP_C
    r2 = r * r
    r4 = r2 * r2
    low = (c[0] + c[1] * r) + (c[2] + c[3] * r) * r2 + ((c[4] + c[5] * r)
                                                         + (c[6] + c[7] * r) * r2) * r4
    high = (c[8] + c[9] * r) + (c[10] + c[11] * r) * r2 + (c[12] + c[13] * r) * r4
    p = low + high * (r4 * r4)
    scale = _float((_bits(shifted) - _bits(_SHIFTER) + 1023) << 52)    # 2^k
    return p * scale


@njit(**JIT_OPTIONS)
def log(x):
    """The natural logarithm of a positive normal x."""
    bits = _bits(x)
    # x = 2^e f with f in [1, 2); e as a float from its bits (AVX2 has no int64 -> double)
    f = _float((bits & _MANTISSA) | _ONE_BITS)
    e = _float(_exponent_field(x) | _TWO_52_BITS) - (_TWO_52 + 1023.0)
    big = f > _SQRT2                             # f in [sqrt(1/2), sqrt(2)): |s| <= 0.172
    f = f * 0.5 if big else f
    e = e + 1.0 if big else e
    s = (f - 1.0) / (f + 1.0)
    z = s * s
    # ln f = 2 atanh(s) = 2 (s + s^3/3 + s^5/5 + ...); z^11 / 23 < 2e-18; Estrin's scheme in z
    z2 = z * z
    z4 = z2 * z2
    low = (1.0 / 3.0 + z * (1.0 / 5.0)) + (1.0 / 7.0 + z * (1.0 / 9.0)) * z2
    middle = (1.0 / 11.0 + z * (1.0 / 13.0)) + (1.0 / 15.0 + z * (1.0 / 17.0)) * z2
    high = (1.0 / 19.0 + z * (1.0 / 21.0)) + (1.0 / 23.0) * z2
    p = low + (middle + high * z4) * z4
    return e * _LN2_HI + (2.0 * s + (2.0 * s * z * p + e * _LN2_LO))


@njit(**JIT_OPTIONS)
def power(x, y):
    """x^y for a positive normal x and |y ln x| < 700 (the error of ln x grows by |y ln x|)."""
    return exp(y * log(x))
