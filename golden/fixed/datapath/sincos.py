"""Sin/cos unit model: range reduction + 30-iteration rotation-mode CORDIC, bit-accurate.

RTL: hw/datapath/sincos.py (SinCosUnit: one angle per cycle, its register stages holding
hw.datapath.sincos.PER_STAGE of the iterations below each; IterativeSinCosUnit: the same
iterations from one stage, one angle at a time). Input: angle q in ANGLE (Q3.28), |q| <=
3*pi (the sequencer clamps q to the joint limits first, and every supported limit is within +-2*pi).
Output: s = sin q, c = cos q in TRIG (Q1.30).

  stage 0   q > pi: q -= 2pi;  q < -pi: q += 2pi          (now |q| <= pi)
            q > pi/2: q -= pi, flip;  q < -pi/2: q += pi, flip   (now |q| <= pi/2)
            z = q << 2 (Q1.30), x = flip ? -K : K (CORDIC gain, Q1.30), y = 0
            (starting from -K turns the result by the half-turn removed from q)
  stage i   d = (z >= 0);  x -= d ? y >> i : -(y >> i);  y += d ? x >> i : -(x >> i);
            z -= d ? atan(2^-i) : -atan(2^-i)           (i = 0 .. ITERATIONS-1; >> = floor)
  result    (c, s) = (x, y)

Error over the whole +-2*pi range (tests/test_fixed_dataflow.py, 200,001 angles): max
|sin - s|, |cos - c| = 1.33e-8 (about 14 lsb of Q1.30; the test holds it below 2e-8): the floor
shifts of 30 iterations, the rounding of pi, the atan table and the angle's lsb (3.7e-9 rad).
"""
import math

import numpy as np

from golden.fixed.datapath.formats import ANGLE, TRIG

ITERATIONS = 30
ZSHIFT = TRIG.frac - ANGLE.frac                     # angle -> CORDIC z binary point
ATAN = [int(round(math.atan(2.0 ** -i) * 2 ** TRIG.frac)) for i in range(ITERATIONS)]
GAIN = 1.0
for _i in range(ITERATIONS):
    GAIN /= math.sqrt(1.0 + 2.0 ** (-2 * _i))
X0 = int(round(GAIN * 2 ** TRIG.frac))
PI = int(round(math.pi * 2 ** ANGLE.frac))
TWO_PI = int(round(2 * math.pi * 2 ** ANGLE.frac))
HALF_PI = int(round(0.5 * math.pi * 2 ** ANGLE.frac))


def reduce(q):
    """Stage 0: (z in Q1.30, flip) for angles q (int array, ANGLE)."""
    q = np.asarray(q, dtype=np.int64)
    q = np.where(q > PI, q - TWO_PI, np.where(q < -PI, q + TWO_PI, q))
    hi, lo = q > HALF_PI, q < -HALF_PI
    q = np.where(hi, q - PI, np.where(lo, q + PI, q))
    return q << ZSHIFT, hi | lo


def sincos(q):
    """int array of angles (ANGLE) -> (s, c) int64 arrays (TRIG)."""
    z, flip = reduce(q)
    x = np.where(flip, -X0, X0).astype(np.int64)
    y = np.zeros(z.shape, dtype=np.int64)
    for i in range(ITERATIONS):
        d = z >= 0
        xs, ys = x >> i, y >> i
        x, y = np.where(d, x - ys, x + ys), np.where(d, y + xs, y - xs)
        z = np.where(d, z - ATAN[i], z + ATAN[i])
    return y, x
