"""Bit-accurate model of the reciprocal unit (`hw/datapath/reciprocal.py`), used for the LDL^T pivots.

Contract (the RTL mirrors every step, stage by stage):

    input   x  signed, `w_in` bits, value x * 2^-f_in      (a pivot: expected > 0)
    output  y  signed, `w_out` bits, value y * 2^-f_out    y = round(2^(f_in+f_out) / x)
            flags: NONPOSITIVE (x <= 0), SATURATED (1/x above the output range, or x <= 0);
            in both cases y = 2^(w_out-1) - 1, the largest positive output.

Algorithm (the stage numbers are the RTL's register ranks, LATENCY = 6):

    1. input register
    2. b = index of x's leading one (x > 0), i.e. x = m * 2^b with m in [1, 2), and
       m = x normalised to 1.M_FRAC bits (left shift; bits below are truncated if x is wider)
    3. linearly interpolated seed: i = top SEED_INDEX bits of m's fraction, dc = the bits below,
       centred on the interval's midpoint (signed), dh = dc truncated to DH_BITS bits;
       (C0, C1) = SEED[i] (minimax line of 1/m on the interval: C0 the offset from 3/4 with
       C0_FRAC bits, pre-biased by half an LSB of yq; C1 the slope magnitude, 0.C1_FRAC);
       yq = floor((C0 * 2^(P - C0_FRAC) - C1 * dh) * 2^-(P - Y0_FRAC)), P = C1_FRAC + DH_LSB;
       y0 = 3/4 + yq: 0.Y0_FRAC in [1/2, 1), yq fits YQ_BITS signed (an 18-bit DSP port)
    4. d = 1 - m * y0: the residual, floored to D_FRAC fraction bits, |d| < 2^-18
       (m * y0 = 3/4 m + m * yq: the 3/4 m term is an adder in stage 3, so the multiply is
       37 x 18 bits)
    5. y2 = y0 + y0 * d (+ one LSB of bias), rounded to 1.Y2_FRAC: one Newton-Raphson step in
       residual form, relative error ~ d^2 (y0 * d = 3/4 d + yq * d: the 3/4 d term is two
       shifted adds, so the multiply is 18 x 24 bits)
    6. y  = y2 * 2^(f_in + f_out - b - Y2_FRAC), rounded half up, saturated, and in parallel
       the floating form: mant = y2 normalised to [1, 2) as 1.MANT_FRAC (rounded half up),
       exp = f_in - b - (1 if y2 < 1 else 0) (+1 if the rounding carried to 2), so
       1/x = mant * 2^(exp - MANT_FRAC) over the whole input range, never saturating. The
       LDL^T units use this form: a product a * (1/x) is a * mant followed by a variable
       rounding shift (see golden/fixed/taskspace/control_step.py, times_reciprocal).

A pivot x <= 0 is replaced by one LSB (x = 1) before step 2, so both output forms are defined
(the largest reciprocal) and flagged NONPOSITIVE.

Rounding everywhere is "add half an LSB, arithmetic shift right" (round half up); truncation
(plain shift) where stated; y2 adds one LSB of bias to its half (Y2_ROUND). Error: the seed's
relative error |d| = |1 - m y0| is below 2^-18.4 (the line's error, at most 2^-19 at m = 1,
plus y0's 2^-20 quantisation; measured 2^-18.42 at the ends and inside of every interval, so
|d| < 2^-18 and D_BITS hold); the Newton step leaves -d^2/m (below 2^-36.8, one-sided, which
the bias of 2^-38 centres), d's floor adds 2^-40 and y2's rounding 2^-39: relative error of y2
against 1/m below 2^-34 (measured 2^-36.5 over every seed interval; the previous two-step unit
measured 2^-35.5; tests/test_reciprocal.py checks the bound). 1/1 is exact (y0 = 1 - 2^-19
there), so every power of two is. The fixed output is within 0.5 LSB + 2^-33 * |y| of the
exact reciprocal, the floating form within 2^-33 relative.

Cost: three multiplies (MULTIPLIERS, 4 DSP48E1 by the limb count) and a 2^SEED_INDEX x
SEED_BITS table (256 x 36: one RAMB18E1, or LUTs).
"""
from __future__ import annotations

from fractions import Fraction
import math

import numpy as np

M_FRAC = 36        # normalised mantissa 1.36 (37 bits unsigned)
SEED_INDEX = 8     # seed table: 256 entries of SEED_BITS (36: C0 22 + C1 14)
DH_BITS = 18       # dh: the centred bits below the index, truncated to 18 bits signed
DH_LSB = SEED_INDEX + DH_BITS   # dh's LSB is 2^-DH_LSB (2^-26)
C0_FRAC = 23       # C0 = (c0 - 3/4) * 2^23 + bias: 22 bits signed (|c0 - 3/4| < 1/4)
C0_BITS = 22
C1_FRAC = 14       # C1 = c1 * 2^14: 14 bits unsigned (c1 in (1/4, 1))
C1_BITS = 14
SEED_BITS = C0_BITS + C1_BITS
Y0_FRAC = 19       # y0 = 3/4 + yq * 2^-19 in [1/2, 1): 0.19 (19 bits unsigned)
YQ_BITS = 18       # yq: 18 bits signed (the DSP's 18-bit port)
D_FRAC = 40        # residual d with 40 fraction bits, |d| < 2^-18: 24 bits signed
D_BITS = 24
Y2_FRAC = 38       # y2 as 1.38 (39 bits unsigned)
MANT_FRAC = 33     # floating output: mantissa 1.33 in [1, 2) (34 bits unsigned: two 18-bit limbs)

_P = C1_FRAC + DH_LSB      # binary point of the seed's product C1 * dh (2^-40)
# y2's rounding constant, in units of y0 * d (2^-(Y0_FRAC + D_FRAC)): half an LSB of y2 plus one
# LSB of bias (the Newton step's error -d^2/m is one-sided; the bias centres it and makes
# 1/1 exact: y0 = 1 - 2^-19, d = 2^-19 there)
Y2_ROUND = 3 << (Y0_FRAC + D_FRAC - Y2_FRAC - 1)

# The unit's multipliers as signed operand widths (an unsigned operand needs one bit more):
# used by the DSP48E1 count in golden/numerics.py (1 + 2 + 1 = 4 slices).
MULTIPLIERS = (("C1 * dh", C1_BITS + 1, DH_BITS),
               ("m * yq", M_FRAC + 2, YQ_BITS),
               ("yq * d", YQ_BITS, D_BITS))

# Pipeline depth of the RTL (hw/datapath/reciprocal.py mirrors the steps above in this many register
# stages, from the cycle an input is accepted to the cycle its result is presented): the one
# place the latency is written, read by the RTL, the scheduler and the numerics study.
LATENCY = 6

NONPOSITIVE = 1    # flag bits
SATURATED = 2


def _seed_yq(c0: int, c1: int, dh: int) -> int:
    """Step 3 on one table entry: yq from C0, C1 and dh (Python ints)."""
    return ((c0 << (_P - C0_FRAC)) - c1 * dh) >> (_P - Y0_FRAC)


def seed_entries() -> list[tuple[int, int]]:
    """(C0, C1) per interval: the minimax line of 1/m on [a, b) = [1 + i/n, 1 + (i+1)/n),
    slope -1/(ab) and offset (chord minus half its largest deviation) at the midpoint, rounded;
    C0 carries the rounding bias of yq (half an LSB of 2^-Y0_FRAC), and is pulled in where an
    end of the interval would leave yq's range (the first and the last interval)."""
    n = 1 << SEED_INDEX
    lo, hi = -(1 << (YQ_BITS - 1)), (1 << (YQ_BITS - 1)) - 1
    dh_lo, dh_hi = -(1 << (DH_BITS - 1)), (1 << (DH_BITS - 1)) - 1
    out = []
    for i in range(n):
        a, b = 1 + Fraction(i, n), 1 + Fraction(i + 1, n)
        mid = (a + b) / 2
        dev = (math.sqrt(b) - math.sqrt(a)) ** 2 / float(a * b)   # chord - curve, at sqrt(ab)
        c0 = float(mid / (a * b)) - dev / 2
        c1 = round(Fraction(1 << C1_FRAC) / (a * b))
        c0i = round((c0 - 0.75) * (1 << C0_FRAC)) + (1 << (C0_FRAC - Y0_FRAC - 1))
        while _seed_yq(c0i, c1, dh_lo) > hi:           # yq falls with dh: ends are extremes
            c0i -= 1
        while _seed_yq(c0i, c1, dh_hi) < lo:
            c0i += 1
        assert -(1 << (C0_BITS - 1)) <= c0i < (1 << (C0_BITS - 1)) and 0 < c1 < (1 << C1_BITS)
        out.append((c0i, c1))
    return out


def seed_table() -> list[int]:
    """The seed ROM's words: C1 in the top C1_BITS, C0 (two's complement) below."""
    return [(c1 << C0_BITS) | (c0 & ((1 << C0_BITS) - 1)) for c0, c1 in seed_entries()]


_ENTRIES = seed_entries()
_C0 = np.array([c0 for c0, _ in _ENTRIES], dtype=object)
_C1 = np.array([c1 for _, c1 in _ENTRIES], dtype=object)


def _rshift_round(v, s):
    """Round half up of v / 2^s for s >= 1 (object arrays of Python ints)."""
    return (v + (1 << (s - 1))) >> s


def shift_range(w_in: int, f_in: int, f_out: int) -> tuple[int, int]:
    """Range of the final right-shift amount s = Y2_FRAC + b - f_in - f_out over b."""
    return Y2_FRAC - f_in - f_out, Y2_FRAC + (w_in - 2) - f_in - f_out


def reciprocal_float(x, w_in: int, f_in: int):
    """Floating form: x (ints, signed w_in bits, binary point f_in) -> (mant, exp, flags) with
    1/x = mant * 2^(exp - MANT_FRAC), mant in [2^MANT_FRAC, 2^(MANT_FRAC+1)); flags has
    NONPOSITIVE only (this form cannot saturate)."""
    st = stages(x, w_in, f_in, w_in, 0)
    return st["mant"], st["exp"], st["flags"] & NONPOSITIVE


def exp_range(w_in: int, f_in: int) -> tuple[int, int]:
    """Range of the floating form's exponent."""
    return f_in - (w_in - 2) - 1, f_in + 1


def reciprocal(x, w_in: int, f_in: int, w_out: int, f_out: int):
    """Integer model: x (array of ints, signed w_in bits) -> (y, flags), both object/int arrays.

    y has the same shape as x (Python ints, object dtype); flags is an int64 array of
    NONPOSITIVE | SATURATED bits. Raises ValueError if x does not fit w_in bits.
    """
    st = stages(x, w_in, f_in, w_out, f_out)
    return st["y"], st["flags"]


def stages(x, w_in: int, f_in: int, w_out: int, f_out: int) -> dict:
    """All intermediate values of `reciprocal` (for tests of the internal widths)."""
    x = np.asarray(x, dtype=object)
    lo, hi = -(1 << (w_in - 1)), (1 << (w_in - 1)) - 1
    if x.size and (np.any(x < lo) or np.any(x > hi)):
        raise ValueError(f"reciprocal input does not fit {w_in} signed bits")
    nonpos = np.asarray(x <= 0, dtype=bool)
    xs = np.where(nonpos, 1, x).astype(object)          # any value: the result is overridden
    # 2. leading one and normalisation to 1.M_FRAC (truncating the bits below)
    b = np.frompyfunc(lambda v: int(v).bit_length() - 1, 1, 1)(xs).astype(object)
    wide = xs << (w_in - 2 - b)                          # leading one at bit w_in-2
    if w_in - 2 >= M_FRAC:
        m = wide >> (w_in - 2 - M_FRAC)
    else:
        m = wide << (M_FRAC - (w_in - 2))
    # 3. linearly interpolated seed y0 = 3/4 + yq * 2^-Y0_FRAC
    low = M_FRAC - SEED_INDEX                             # bits below the index
    idx = ((m >> low) & ((1 << SEED_INDEX) - 1)).astype(np.int64)
    dc = (m & ((1 << low) - 1)) - (1 << (low - 1))        # centred on the interval's midpoint
    dh = dc >> (low - DH_BITS)
    c0, c1 = _C0[idx], _C1[idx]
    yq = ((c0 << (_P - C0_FRAC)) - c1 * dh) >> (_P - Y0_FRAC)
    y0 = yq + (3 << (Y0_FRAC - 2))
    # 4. residual d = 1 - m * y0, floored to D_FRAC bits
    d = ((1 << (M_FRAC + Y0_FRAC)) - m * y0) >> (M_FRAC + Y0_FRAC - D_FRAC)
    # 5. y2 = y0 + y0 * d + one LSB, rounded to 1.Y2_FRAC
    sh = Y0_FRAC + D_FRAC - Y2_FRAC
    y2 = ((y0 << D_FRAC) + (3 << (Y0_FRAC - 2)) * d + yq * d + Y2_ROUND) >> sh
    # 6. denormalise: y = y2 * 2^-(s), s = Y2_FRAC + b - f_in - f_out; round, saturate
    s = Y2_FRAC + b - f_in - f_out
    s_lo, _ = shift_range(w_in, f_in, f_out)
    k = max(0, 1 - s_lo)                                  # pre-shift so the right shift is >= 1
    z = y2 << k
    sk = s + k
    y = (z + (np.ones_like(sk) << (sk - 1))) >> sk
    ymax = (1 << (w_out - 1)) - 1
    sat = nonpos | np.asarray(y > ymax, dtype=bool)
    y = np.where(sat, ymax, y).astype(object)
    flags = np.where(nonpos, NONPOSITIVE, 0) | np.where(sat, SATURATED, 0)
    # 6'. floating form
    below_one = np.asarray(y2 < (1 << Y2_FRAC), dtype=bool)
    k1 = np.where(below_one, Y2_FRAC - MANT_FRAC - 1, Y2_FRAC - MANT_FRAC).astype(object)
    mant = (y2 + (np.ones_like(k1) << (k1 - 1))) >> k1
    carried = np.asarray(mant >= (2 << MANT_FRAC), dtype=bool)      # rounded up to 2.0
    mant = np.where(carried, 1 << MANT_FRAC, mant).astype(object)
    exp = (f_in - b - np.where(below_one, 1, 0) + np.where(carried, 1, 0)).astype(object)
    return dict(b=b, m=m, idx=idx, dh=dh, yq=yq, y0=y0, d=d, y2=y2, y=y, mant=mant, exp=exp,
                flags=flags.astype(np.int64))


def relative_error_bound() -> float:
    """Documented bound on |y2 - 1/m| * m before the final rounding (checked by the tests)."""
    return 2.0 ** -34
