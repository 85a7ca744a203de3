"""Fixed-point formats of the Corki-HW accelerator: THE table (one place for every format).

Every datapath word is a 32-bit two's-complement integer with a per-quantity binary point:
a real value x is stored as the integer X = round(x * 2**frac), |X| < 2**31 (Qm.f with
m = 31 - frac integer bits plus sign). Amaranth 0.5 has no fixed-point type, so the RTL carries
plain `signed(32)` signals and this table says where each one's binary point is.

Arithmetic rules (the same in the RTL and in the bit-accurate model, see
golden.fixed.datapath.program):
- A result is a sum of products sum_k (a_k * b_k) << d_k computed exactly (wide accumulator),
  then rounded ONCE to the destination format: round half up, i.e. (acc + 2**(s-1)) >> s with
  an arithmetic (floor) shift, s = product binary point - destination binary point.
- Then saturated to [-2**31, 2**31 - 1]; a saturation raises the step's status flag
  (never a silent wrap).
- Conversions from float (host side, `QFormat.to_fixed`) round to nearest and saturate with a flag.

The ranges below are worst cases over the supported arms (Panda, UR3/5/10) at their velocity
limits, with margin; the numerics study (docs/NUMERICS.md, `make numerics`) measures the error.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

WORD = 32                       # datapath word width, bits (a 32x32 multiply = 4 DSP48E1)
WORD_MIN = -(1 << (WORD - 1))
WORD_MAX = (1 << (WORD - 1)) - 1


@dataclass(frozen=True)
class QFormat:
    """Signed fixed-point format: `width` bits, `frac` fractional bits, unit `unit`.

    Range [-2**(width-1-frac), 2**(width-1-frac) - 2**-frac], resolution 2**-frac.
    """
    name: str
    frac: int
    unit: str = ""
    why: str = ""
    width: int = WORD

    @property
    def lsb(self) -> float:
        return 2.0 ** -self.frac

    @property
    def max_int(self) -> int:
        return (1 << (self.width - 1)) - 1

    @property
    def min_int(self) -> int:
        return -(1 << (self.width - 1))

    @property
    def max_value(self) -> float:
        return self.max_int * self.lsb

    @property
    def min_value(self) -> float:
        return self.min_int * self.lsb

    def to_fixed(self, x):
        """float array -> (int64 array, bool array saturated). Rounds to nearest; NaN saturates."""
        x = np.asarray(x, dtype=float)
        scaled = np.round(x * (2.0 ** self.frac))
        bad = ~np.isfinite(scaled)
        hi = scaled > self.max_int
        lo = scaled < self.min_int
        out = np.where(bad, 0.0, scaled)
        out = np.where(hi | (bad & (x > 0)), self.max_int, out)
        out = np.where(lo | (bad & ~(x > 0)), self.min_int, out)
        return out.astype(np.int64), (hi | lo | bad)

    def to_float(self, X):
        """int array -> float array (exact for |X| < 2**53)."""
        return np.asarray(X, dtype=np.int64).astype(float) * self.lsb

    def saturate(self, X):
        """Python/NumPy ints -> (ints clipped to the word, saturated flags)."""
        X = np.asarray(X)
        sat = (X > self.max_int) | (X < self.min_int)
        return np.clip(X, self.min_int, self.max_int), sat


def _q(name, frac, unit, why):
    return QFormat(name=name, frac=frac, unit=unit, why=why)


# ---- the table -------------------------------------------------------------------------------
ANGLE = _q("angle", 28, "rad",
           "joint angle q: +-8 rad covers the UR arms' +-2*pi limits; lsb 3.7e-9 rad")
JOINT_VEL = _q("joint_vel", 27, "rad/s",
               "joint velocity dq: +-16 rad/s, limits are <= 3.2 rad/s; lsb 7.5e-9")
TRIG = _q("trig", 30, "",
          "sin q, cos q (CORDIC output): |.| <= 1 plus rounding; +-2 range, lsb 9.3e-10")
ROT = _q("rot", 30, "",
         "rotation-matrix entries (link R, relative R_rel, end-effector R): |.| <= 1")
POS = _q("pos", 28, "m",
         "positions (link origins, end effector, world): +-8 m, arms reach < 1.5 m")
LIN_VEL = _q("lin_vel", 26, "m/s",
             "link/end-effector linear velocity: +-32 m/s >= reach 1.5 m * sum of dq limits")
ANG_VEL = _q("ang_vel", 26, "rad/s",
             "angular velocity w and the axis rate s*dq: +-32 rad/s >= sum of dq limits (19)")
LIN_ACC = _q("lin_acc", 21, "m/s^2",
             "linear acceleration at ddq=0 (centripetal/Coriolis, +gravity in force unit): "
             "+-1024 >= |w|^2 * reach = 19^2 * 1.5 + 9.81")
ANG_ACC = _q("ang_acc", 21, "rad/s^2",
             "angular acceleration at ddq=0 (w x s dq): +-1024 >= 19^2")
MOMENTUM = _q("momentum", 21, "kg m/s",
              "link linear momentum m (v + w x c): +-1024 >= 13 kg * 40 m/s")
ANG_MOMENTUM = _q("ang_momentum", 23, "kg m^2/s",
                  "link angular momentum about its centre of mass I_c w: +-256")
FORCE = _q("force", 17, "N",
           "per-link and accumulated (backward pass) forces: +-16384 N >= n * 13 kg * 1000 m/s^2")
MOMENT = _q("moment", 17, "N m",
            "per-link and accumulated moments about the link origin: +-16384 N m")
TORQUE = _q("torque", 17, "N m",
            "joint torques h = RNEA(q, dq, 0) (and tau later): +-16384 N m, lsb 7.6e-6 N m")

# The Jacobian is a 32-bit word like the dataflow's; the wider task-space words (M, its LDL^T
# factors, Lambda, hx, F) are in golden/fixed/taskspace/control_step.py (TS_FORMATS), chosen by the
# study.
JACOBIAN = _q("jacobian", 28, "m or 1",
              "geometric Jacobian entries: linear rows <= reach 1.5 m, angular rows <= 1")

FORMATS = {f.name: f for f in (ANGLE, JOINT_VEL, TRIG, ROT, POS, LIN_VEL, ANG_VEL, LIN_ACC,
                               ANG_ACC, MOMENTUM, ANG_MOMENTUM, FORCE, MOMENT, TORQUE,
                               JACOBIAN)}

# Constant (ROM / immediate) words are IMM_BITS-bit signed: 25 bits, the DSP48E1's wide
# multiplier port, so a register x constant product takes two DSP48E1 instead of four
# (hw.datapath.mac); 24 bits of mantissa keep 7.2 significant digits, more than a URDF writes. Each
# constant gets the finest binary point that fits it and the accumulation it feeds
# (golden.fixed.datapath.program chooses it, at most CONST_GUARD bits finer than the destination's
# binary point).
DSP_A_BITS = 25                 # DSP48E1 multiplier ports, signed: 25 x 18
DSP_B_BITS = 18
IMM_BITS = DSP_A_BITS
IMM_MAX = (1 << (IMM_BITS - 1)) - 1
CONST_GUARD = 32


def dsp_pieces(width: int, port: int) -> int:
    """Signed operand of `width` bits on a `port`-bit signed DSP input: the top limb is signed
    (port bits), lower limbs unsigned (port - 1 bits)."""
    return 1 if width <= port else 1 + math.ceil((width - port) / (port - 1))


def dsp_cost(wa: int, wb: int) -> int:
    """DSP48E1 slices of one signed wa x wb multiplier (25 x 18 ports, limbs tiled)."""
    return min(dsp_pieces(wa, DSP_A_BITS) * dsp_pieces(wb, DSP_B_BITS),
               dsp_pieces(wb, DSP_A_BITS) * dsp_pieces(wa, DSP_B_BITS))


# Output quantities of the dataflow part and their formats.
OUTPUT_FORMATS = {
    "p": POS, "R": ROT, "dx_lin": LIN_VEL, "dx_ang": ANG_VEL,
    "dJdq_lin": LIN_ACC, "dJdq_ang": ANG_ACC, "h": TORQUE,
}

# Status flag bits (output `flags`), shared by the RTL and the model.
FLAG_Q_CLAMPED = 1 << 0      # some q outside [q_min, q_max]: clamped to the limit
FLAG_DQ_CLAMPED = 1 << 1     # some |dq| > dq_max: clamped to +-dq_max
FLAG_OVERFLOW = 1 << 2       # some intermediate saturated to its format's range
FLAG_INPUT_SAT = 1 << 3      # host conversion float -> fixed saturated (set by the host side)
FLAG_PIVOT = 1 << 4          # an LDL^T pivot <= 0 (indefinite / singular matrix)
FLAG_NEAR_SINGULAR = 1 << 5  # max_k Lambda_kk > taskspace.LAMBDA_SINGULAR
FLAG_TAU_CLAMPED = 1 << 6    # some |tau_i| > tau_max_i: clamped to the URDF effort limit
FLAG_RATE_LIMITED = 1 << 7   # some |tau_i - previous tau_i| > the torque-rate limit: limited
FLAG_BITS = 8                # width of every status word (meta.flags, result flags)


def format_table_markdown() -> str:
    """The table above as Markdown (for docs)."""
    rows = ["| quantity | Q format | range | lsb | unit | why |", "|---|---|---|---|---|---|"]
    for f in FORMATS.values():
        rows.append(f"| {f.name} | Q{f.width - 1 - f.frac}.{f.frac} | +-{f.max_value:.4g} | "
                    f"{f.lsb:.2g} | {f.unit} | {f.why} |")
    return "\n".join(rows)


# ---- trajectory unit (golden/fixed/taskspace/trajectory.py, hw/taskspace/trajectory.py) ----------
# Its own table: the tick words are not Q-format datapath words of the
# dataflow (frac 0 .. 62), so they are kept out of FORMATS. The outputs p_d, R_d, dx_d, ddx_d are in
# POS, ROT, LIN_VEL;ANG_VEL, LIN_ACC;ANG_ACC (what hw.taskspace.control_step.step_layout takes), the
# segment's p0 and position coefficients in POS, R0 and the axis in ROT, the angle coefficients and
# theta in ANGLE (the sin/cos unit's input). Durations are limited to [TRAJ_MIN_DURATION, 2047
# ticks].
TRAJ_MIN_DURATION = 1.0 / 64    # s: the shortest segment INV_T / INV_T2 hold (policy: >= 1/30 s)
TRAJ_TICK = _q("traj_tick", 0, "tick",
               "control tick index (t = tick * control period) and t0's whole ticks: "
               "+-2^31 ticks, 24.8 days at 1 ms")
TRAJ_ELAPSED = _q("traj_elapsed", 20, "tick",
                  "time since the segment start, the duration and t0's fraction, in ticks: "
                  "+-2048 ticks (2.05 s at 1 ms >= 9 policy steps at 30 Hz), lsb 1 ns at 1 ms")
TRAJ_RATE_HI = _q("traj_rate_hi", 31, "1/tick",
                  "tau per tick (control period / T), high word: [0, 1), T > one tick")
TRAJ_RATE_LO = _q("traj_rate_lo", 62, "1/tick",
                  "tau per tick, the 31 bits below rate_hi's lsb: 62 bits in all, so tau is "
                  "within 1 lsb at the end of a 2048-tick segment")
TRAJ_TAU = _q("traj_tau", 30, "",
              "normalised time tau, tau^2, tau^3 in [0, 1] and the 0/1 derivative gate")
TRAJ_TAU_SCALED = _q("traj_tau_scaled", 28, "",
                     "derivative factors 2 tau, 3 tau^2, 6 tau: [0, 6] in +-8")
TRAJ_INV_T = _q("traj_inv_t", 25, "1/s",
                "1/T: <= 64 (T >= TRAJ_MIN_DURATION), lsb 3e-8 (relative 9e-9 at T = 0.3 s)")
TRAJ_INV_T2 = _q("traj_inv_t2", 19, "1/s^2",
                 "1/T^2: <= 4096 (T >= TRAJ_MIN_DURATION), lsb 1.9e-6")
TRAJ_DPOS = _q("traj_dpos", 28, "m",
               "dp/dtau, d2p/dtau2 (= v T, a T^2): +-8 m, checked when the segment is packed")
TRAJ_DANGLE = _q("traj_dangle", 28, "rad",
                 "dtheta/dtau, d2theta/dtau2: +-8 rad, checked when the segment is packed")
TRAJ_FORMATS = {f.name: f for f in (TRAJ_TICK, TRAJ_ELAPSED, TRAJ_RATE_HI, TRAJ_RATE_LO,
                                    TRAJ_TAU, TRAJ_TAU_SCALED, TRAJ_INV_T, TRAJ_INV_T2,
                                    TRAJ_DPOS, TRAJ_DANGLE)}


def traj_format_table_markdown() -> str:
    """TRAJ_FORMATS as Markdown (for docs/NUMERICS.md)."""
    rows = ["| quantity | Q format | range | lsb | unit | why |", "|---|---|---|---|---|---|"]
    for f in TRAJ_FORMATS.values():
        rows.append(f"| {f.name} | Q{f.width - 1 - f.frac}.{f.frac} | +-{f.max_value:.4g} | "
                    f"{f.lsb:.2g} | {f.unit} | {f.why} |")
    return "\n".join(rows)
