"""Bit-accurate model of the reciprocal unit (`hw/reciprocal.py`), used for the LDL^T pivots.

Contract (the RTL mirrors every step, stage by stage):

    input   x  signed, `w_in` bits, value x * 2^-f_in      (a pivot: expected > 0)
    output  y  signed, `w_out` bits, value y * 2^-f_out    y = round(2^(f_in+f_out) / x)
            flags: NONPOSITIVE (x <= 0), SATURATED (1/x above the output range, or x <= 0);
            in both cases y = 2^(w_out-1) - 1, the largest positive output.

Algorithm (one stage per line, see hw/reciprocal.py for the pipeline registers):

    1. b  = index of x's leading one (x > 0), i.e. x = m * 2^b with m in [1, 2)
    2. m  = x normalised to 1.M_FRAC bits (left shift; bits below are truncated if x is wider)
    3. y0 = SEED[top SEED_INDEX bits of m's fraction]   0.SEED_FRAC, midpoint reciprocal
    4. t1 = m1 * y0            m1 = m truncated to 1.M1_FRAC (25-bit DSP port)
    5. y1 = y0 * (2 - t1)      Newton-Raphson step, (2 - t1) truncated to 1.E1_FRAC;
                               y1 rounded to 1.Y1_FRAC
    6. d  = 1 - m * y1         residual, truncated to D_FRAC fraction bits, |d| < 2^-18
    7. y2 = y1 + y1 * d        second Newton-Raphson step in residual form (narrow multiply),
                               rounded to 1.Y2_FRAC
    8. y  = y2 * 2^(f_in + f_out - b - Y2_FRAC), rounded half up, saturated
    8'. in parallel, the floating form: mant = y2 normalised to [1, 2) as 1.MANT_FRAC (rounded
       half up), exp = f_in - b - (1 if y2 < 1 else 0) (+1 if the rounding carried to 2), so
       1/x = mant * 2^(exp - MANT_FRAC) over the whole input range, never saturating. The
       LDL^T units use this form: a product a * (1/x) is a * mant followed by a variable
       rounding shift (see golden/fixed/taskspace.py, times_reciprocal).

A pivot x <= 0 is replaced by one LSB (x = 1) before step 1, so both output forms are defined
(the largest reciprocal) and flagged NONPOSITIVE.

Rounding everywhere is "add half an LSB, arithmetic shift right" (round half up); truncation
(plain shift) where stated. Relative error of y2 against 1/m: below 2^-34 (seed error <= 2^-9,
quadratic convergence: 2^-18 after step 5, ~2^-36 after step 7, plus roundings); the output is
within 0.5 LSB + 2^-33 * |y| of the exact reciprocal (tests/test_reciprocal.py checks this).
"""
from __future__ import annotations

import numpy as np

M_FRAC = 36        # normalised mantissa 1.36 (37 bits unsigned)
SEED_INDEX = 8     # seed table: 256 entries
SEED_FRAC = 17     # seed 0.17 (17 bits unsigned: fits the 18-bit DSP port)
M1_FRAC = 23       # m for the first step: 1.23 (24 bits unsigned: fits the 25-bit port)
E1_FRAC = 23       # 2 - t1 as 1.23
Y1_FRAC = 23       # y1 as 1.23 (24 bits unsigned)
D_FRAC = 40        # residual d with 40 fraction bits, |d| < 2^-18: 24 bits signed
Y2_FRAC = 36       # y2 as 1.36 (37 bits unsigned)
D_BITS = 24        # residual register width (signed): |d| < 2^22 over every seed interval
MANT_FRAC = 33     # floating output: mantissa 1.33 in [1, 2) (34 bits unsigned: two 18-bit limbs)

# The unit's multipliers as signed operand widths (an unsigned operand needs one bit more):
# used by the DSP48E1 count in golden/numerics.py (1 + 2 + 3 + 2 = 8 slices).
MULTIPLIERS = (("m1 * y0", M1_FRAC + 2, SEED_FRAC + 1),
               ("y0 * (2 - t1)", SEED_FRAC + 1, E1_FRAC + 3),
               ("m * y1", M_FRAC + 2, Y1_FRAC + 2),
               ("y1 * d", Y1_FRAC + 2, D_BITS))

# Pipeline depth of the RTL (hw/reciprocal.py mirrors the steps above in this many register
# stages, from the cycle an input is accepted to the cycle its result is presented): the one
# place the latency is written, read by the RTL, the scheduler and the numerics study.
LATENCY = 14

NONPOSITIVE = 1    # flag bits
SATURATED = 2


def seed_table() -> list[int]:
    """SEED[i] = round(2^SEED_FRAC / (1 + (i + 1/2) / 2^SEED_INDEX)): midpoint reciprocals."""
    n = 1 << SEED_INDEX
    # exact integer rounding: 2^(SEED_FRAC+SEED_INDEX+1) / (2n + 2i + 1), half up
    return [(2 * (1 << (SEED_FRAC + SEED_INDEX + 1)) + (2 * n + 2 * i + 1))
            // (2 * (2 * n + 2 * i + 1)) for i in range(n)]


_SEED = np.array(seed_table(), dtype=object)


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
    # 1-2. leading one and normalisation to 1.M_FRAC (truncating the bits below)
    b = np.frompyfunc(lambda v: int(v).bit_length() - 1, 1, 1)(xs).astype(object)
    wide = xs << (w_in - 2 - b)                          # leading one at bit w_in-2
    if w_in - 2 >= M_FRAC:
        m = wide >> (w_in - 2 - M_FRAC)
    else:
        m = wide << (M_FRAC - (w_in - 2))
    # 3. seed from the SEED_INDEX bits below the leading one
    idx = (m >> (M_FRAC - SEED_INDEX)) & ((1 << SEED_INDEX) - 1)
    y0 = _SEED[idx.astype(np.int64)] if m.ndim else _SEED[int(idx)]
    # 4-5. first Newton-Raphson step on a 25 x 18 multiplier
    m1 = m >> (M_FRAC - M1_FRAC)
    t1 = m1 * y0                                          # frac M1_FRAC + SEED_FRAC
    e1 = (2 << E1_FRAC) - (t1 >> (M1_FRAC + SEED_FRAC - E1_FRAC))
    y1 = _rshift_round(y0 * e1, SEED_FRAC + E1_FRAC - Y1_FRAC)
    # 6. residual d = 1 - m * y1, truncated (floor) to D_FRAC bits
    t2 = m * y1                                           # frac M_FRAC + Y1_FRAC
    d = ((1 << (M_FRAC + Y1_FRAC)) - t2) >> (M_FRAC + Y1_FRAC - D_FRAC)
    # 7. y2 = y1 + y1 * d
    y2 = (y1 << (Y2_FRAC - Y1_FRAC)) + _rshift_round(y1 * d, Y1_FRAC + D_FRAC - Y2_FRAC)
    # 8. denormalise: y = y2 * 2^-(s), s = Y2_FRAC + b - f_in - f_out; round, saturate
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
    # 8'. floating form
    below_one = np.asarray(y2 < (1 << Y2_FRAC), dtype=bool)
    k1 = np.where(below_one, Y2_FRAC - MANT_FRAC - 1, Y2_FRAC - MANT_FRAC).astype(object)
    mant = (y2 + (np.ones_like(k1) << (k1 - 1))) >> k1
    carried = np.asarray(mant >= (2 << MANT_FRAC), dtype=bool)      # rounded up to 2.0
    mant = np.where(carried, 1 << MANT_FRAC, mant).astype(object)
    exp = (f_in - b - np.where(below_one, 1, 0) + np.where(carried, 1, 0)).astype(object)
    return dict(b=b, m=m, y0=y0, t1=t1, e1=e1, y1=y1, t2=t2, d=d, y2=y2, y=y, mant=mant, exp=exp,
                flags=flags.astype(np.int64))


def relative_error_bound() -> float:
    """Documented bound on |y2 - 1/m| * m before the final rounding (checked by the tests)."""
    return 2.0 ** -34
