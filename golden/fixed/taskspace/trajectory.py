"""Bit-accurate model of the trajectory unit: packed segment + control tick -> targets.

A segment (golden.trajectory.Segment, docs/TRAJECTORY.md) is packed by the host into 32-bit
words (`SEGMENT_WORDS`, generated from golden.trajectory.LAYOUT: each field becomes its words
in its format, t0 and the duration become what the hardware needs, see `pack_segment`).
Each control tick k (t = k * CONTROL_PERIOD) then gives the targets of the control step
p_d (POS), R_d (ROT, row-major), dx_d (LIN_VEL; ANG_VEL), ddx_d (LIN_ACC; ANG_ACC): the
words hw.taskspace.control_step.step_layout takes. The formats are
golden.fixed.datapath.formats.TRAJ_FORMATS.

    time stage  (integer logic, no multiply; the RTL does the same in one comb stage)
      e_full = (k - t0_tick) * 2^20 - t0_frac          elapsed ticks, TRAJ_ELAPSED (exact)
      early = e_full < 0, expired = e_full > dur        (dur = T / period in ticks)
      e = clamp(e_full, 0, dur), live = 1.0 unless early or expired (TRAJ_TAU, 0 or 2^30)
    program 0 (per segment)   u = R0^T axis, C = axis u^T, D = R0 - C, A = [axis]x R0
    program 1 (per tick)      tau = e * (rate_hi + rate_lo), tau^2, tau^3, 2tau, 3tau^2, 6tau
                              p = p0 + sum_k pos_k tau^k                       (x, y, z)
                              theta = sum_k angle_k tau^k
                              dp/dtau, d2p/dtau2, dtheta/dtau, d2theta/dtau2 (one sum each)
                              v = dp/dtau * live/T, a = d2p/dtau2 * live/T^2, the same for theta;
                              w = axis dtheta/dt, dw = axis d2theta/dt2
    sin/cos     golden.fixed.datapath.sincos (the CORDIC) of theta
    program 2 (per tick)      R_d = C + s A + c D    (= Rot(axis, theta) R0, Rodrigues)

Every program statement is a golden.fixed.datapath.program statement (exact sum of products rounded
once, saturated with a flag), so hw/taskspace/trajectory.py generates its RTL from these very
programs. Before t0 the unit holds the start pose (tau = 0) with zero dx_d, ddx_d and reports
`early` (the float golden refuses such a time); after t0 + T it holds the final pose (tau = 1) with
zero dx_d, ddx_d and reports `expired`. FLAG_BITS has no free bit, so both are separate 1-bit
outputs. `pack_segment` refuses (ValueError) what the words cannot hold, and checks bounds that keep
every statement inside its format: a packed segment never saturates.
"""
from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from golden.fixed.datapath import sincos
from golden.fixed.datapath.formats import (ANG_ACC, ANG_VEL, ANGLE, LIN_ACC, LIN_VEL, POS, ROT,
                                  TRAJ_DANGLE, TRAJ_DPOS, TRAJ_ELAPSED, TRAJ_INV_T,
                                  TRAJ_INV_T2, TRAJ_MIN_DURATION, TRAJ_RATE_HI, TRAJ_RATE_LO, TRAJ_TAU,
                                  TRAJ_TAU_SCALED, TRAJ_TICK, TRIG, QFormat)
from golden.fixed.datapath.program import Program, UnitBuilder, UnitSpec, cross, execute
from golden.trajectory import DEGREE, LAYOUT, Segment, Setpoint

CONTROL_PERIOD = 1e-3          # s: the default control period, the one place it is set
ELAPSED_ONE = 1 << TRAJ_ELAPSED.frac      # one tick in TRAJ_ELAPSED
LIVE = 1 << TRAJ_TAU.frac                 # the derivative gate "on" (1.0 in TRAJ_TAU)

# ---- the packed segment words (generated from golden.trajectory.LAYOUT) ---------------------

FIELD_FORMATS = {"p0": POS, "R0": ROT, "pos": POS, "axis": ROT, "angle": ANGLE}
DERIVED_WORDS = {   # LAYOUT fields the hardware takes in another form (pack_segment)
    "t0": (("t0_tick", TRAJ_TICK), ("t0_frac", TRAJ_ELAPSED)),
    "duration": (("dur", TRAJ_ELAPSED), ("rate_hi", TRAJ_RATE_HI), ("rate_lo", TRAJ_RATE_LO),
                 ("inv_t", TRAJ_INV_T), ("inv_t2", TRAJ_INV_T2)),
}
TIME_WORDS = ("t0_tick", "t0_frac", "dur")     # held by the time stage, not the engine


def word_name(field: str, index: tuple) -> str:
    """Packed word name of one entry of a LAYOUT field: p0_1, R0_2_0, pos_1_3 (axis 1,
    tau^3), axis_0, angle_2."""
    return "_".join([field, *map(str, index)])


def _segment_words() -> dict:
    words = {}
    for name, shape in LAYOUT:
        if name in DERIVED_WORDS:
            words.update(DERIVED_WORDS[name])
        else:
            words.update({word_name(name, i): FIELD_FORMATS[name] for i in np.ndindex(shape)})
    return words


SEGMENT_WORDS = _segment_words()               # {word: QFormat}, in stream order
ENGINE_SEGMENT_WORDS = [w for w in SEGMENT_WORDS if w not in TIME_WORDS]
TICK_INPUTS = {"e": TRAJ_ELAPSED, "live": TRAJ_TAU}
SINCOS_INPUTS = {"s": TRIG, "c": TRIG}
TARGET_REGS = {"p_d": [f"pd_{k}" for k in range(3)],
               "R_d": [f"Rd_{r}_{c}" for r in range(3) for c in range(3)],
               "dx_d": [f"dxd_{k}" for k in range(6)],
               "ddx_d": [f"ddxd_{k}" for k in range(6)]}
THETA = "theta"


# ---- packing (host side) ---------------------------------------------------------------------

def _fixed(fmt: QFormat, value, what: str):
    """float -> int in fmt, or ValueError naming the word."""
    x, sat = fmt.to_fixed(value)
    if np.any(sat):
        raise ValueError(f"segment {what} = {value!r} does not fit {fmt.name} "
                         f"[{fmt.min_value:.4g}, {fmt.max_value:.4g}] {fmt.unit}")
    return int(x)


def _time_words(seg: Segment, period: float) -> dict:
    """t0 in ticks (whole + fraction), duration in ticks, tau per tick (62 bits), 1/T, 1/T^2."""
    if not (np.isfinite(period) and period > 0):
        raise ValueError(f"control period must be finite and > 0 s, got {period}")
    t0 = round(Fraction(seg.t0) / Fraction(period) * ELAPSED_ONE)
    whole = t0 >> TRAJ_ELAPSED.frac
    if not TRAJ_TICK.min_int <= whole <= TRAJ_TICK.max_int:
        raise ValueError(f"segment t0 = {seg.t0} s is {whole} ticks, outside {TRAJ_TICK.name}")
    dur = round(Fraction(seg.duration) / Fraction(period) * ELAPSED_ONE)
    if dur > TRAJ_ELAPSED.max_int:
        raise ValueError(f"segment duration {seg.duration} s is {dur / ELAPSED_ONE:.1f} ticks, "
                         f"more than {TRAJ_ELAPSED.name} holds ({TRAJ_ELAPSED.max_value:.1f})")
    rate = round(Fraction(period) / Fraction(seg.duration) * (1 << TRAJ_RATE_LO.frac))
    if rate >> TRAJ_RATE_HI.frac > TRAJ_RATE_HI.max_int:
        raise ValueError(f"segment duration {seg.duration} s must exceed one control period "
                         f"({period} s)")
    if seg.duration < TRAJ_MIN_DURATION:
        raise ValueError(f"segment duration {seg.duration} s is below {TRAJ_MIN_DURATION:.4g}"
                         f" s, the shortest {TRAJ_INV_T.name} / {TRAJ_INV_T2.name} hold")
    lo_bits = TRAJ_RATE_LO.frac - TRAJ_RATE_HI.frac
    return {"t0_tick": whole, "t0_frac": t0 - (whole << TRAJ_ELAPSED.frac), "dur": dur,
            "rate_hi": rate >> lo_bits, "rate_lo": rate & ((1 << lo_bits) - 1),
            "inv_t": _fixed(TRAJ_INV_T, 1.0 / seg.duration, "1/T"),
            "inv_t2": _fixed(TRAJ_INV_T2, 1.0 / seg.duration ** 2, "1/T^2")}


def _check_bounds(w: dict):
    """Worst cases over tau in [0, 1] from the packed words: no statement can saturate."""
    inv_t, inv_t2 = TRAJ_INV_T.to_float(w["inv_t"]), TRAJ_INV_T2.to_float(w["inv_t2"])

    def check(value, fmt, what):
        if value * (1 + 2.0 ** -20) + 8 * fmt.lsb > fmt.max_value:
            raise ValueError(f"segment {what} can reach {value:.4g} {fmt.unit}, beyond "
                             f"{fmt.name} (+-{fmt.max_value:.4g}): coefficients too large")

    polys = [([w[word_name("pos", (i, k))] * POS.lsb for k in range(DEGREE + 1)], f"axis {i}",
              POS, TRAJ_DPOS, LIN_VEL, LIN_ACC, abs(w[f"p0_{i}"]) * POS.lsb) for i in range(3)]
    polys.append(([w[f"angle_{k}"] * ANGLE.lsb for k in range(DEGREE + 1)], "angle", ANGLE,
                  TRAJ_DANGLE, ANG_VEL, ANG_ACC, 0.0))
    for c, name, fv, fd, f1, f2, base in polys:
        a = np.abs(c)
        d1, d2 = a[1] + 2 * a[2] + 3 * a[3], 2 * a[2] + 6 * a[3]
        check(base + a.sum(), fv, f"{name} value")
        check(d1, fd, f"{name} first tau-derivative")
        check(d2, fd, f"{name} second tau-derivative")
        check(d1 * inv_t, f1, f"{name} velocity")
        check(d2 * inv_t2, f2, f"{name} acceleration")


def pack_segment(seg, period: float = CONTROL_PERIOD) -> dict:
    """Segment (or its flat LAYOUT array) -> {word: int} in SEGMENT_WORDS order, as the host
    sends it. Raises ValueError for what golden.trajectory.Segment refuses (non-finite values,
    a duration <= 0, a non-unit axis, a non-rotation R0, wrong shapes), a duration outside
    [TRAJ_MIN_DURATION, 2047 ticks] or not above one control period, a t0 beyond the tick
    range, a coefficient outside its format, and coefficients whose worst case over
    tau in [0, 1] would leave a format of the evaluation (so no statement ever saturates)."""
    if not isinstance(seg, Segment):
        seg = Segment.from_array(seg)
    w = _time_words(seg, float(period))
    for name, shape in LAYOUT:
        if name in DERIVED_WORDS:
            continue
        value = np.asarray(getattr(seg, name), dtype=float).reshape(shape)
        for i in np.ndindex(shape):
            w[word_name(name, i)] = _fixed(FIELD_FORMATS[name], value[i], word_name(name, i))
    _check_bounds(w)
    return {k: w[k] for k in SEGMENT_WORDS}


# ---- the programs ------------------------------------------------------------------------------

def _v(name, k):
    return [f"{name}_{j}" for j in range(k)]


def _segment_program(b: UnitBuilder):
    """Program 0: C = axis (R0^T axis)^T, D = R0 - C, A = [axis]x R0 (ROT each)."""
    a = _v("axis", 3)
    R0 = [[f"R0_{r}_{c}" for c in range(3)] for r in range(3)]
    for j in range(3):
        b.stmt(f"u_{j}", ROT, [(a[m], R0[m][j]) for m in range(3)])
    for i in range(3):
        for j in range(3):
            b.stmt(f"C_{i}_{j}", ROT, [(a[i], f"u_{j}")])
            b.stmt(f"D_{i}_{j}", ROT, [(R0[i][j], 1.0), (a[i], f"u_{j}", -1)])
    for j in range(3):
        for i, products in enumerate(cross(a, [R0[r][j] for r in range(3)])):
            b.stmt(f"A_{i}_{j}", ROT, products)


def _tau_powers(b: UnitBuilder):
    """tau = e * tau-per-tick (62 bits), its powers, the derivative factors and gated 1/T^k."""
    b.stmt("tau", TRAJ_TAU, [("e", "rate_hi"), ("e", "rate_lo")])
    b.stmt("tau2", TRAJ_TAU, [("tau", "tau")])
    b.stmt("tau3", TRAJ_TAU, [("tau2", "tau")])
    b.stmt("tau_x2", TRAJ_TAU_SCALED, [("tau", 2.0)])
    b.stmt("tau2_x3", TRAJ_TAU_SCALED, [("tau2", 3.0)])
    b.stmt("tau_x6", TRAJ_TAU_SCALED, [("tau", 6.0)])
    b.stmt("g1", TRAJ_INV_T, [("live", "inv_t")])       # live/T: exact (live is 0 or 1)
    b.stmt("g2", TRAJ_INV_T2, [("live", "inv_t2")])


def _cubic(b: UnitBuilder, coef, value, fv, dfmt, dst1, f1, dst2, f2, base=None):
    """value = [base +] sum_k coef_k tau^k (fv); dst1 = (d/dtau) * g1 (f1), dst2 =
    (d2/dtau2) * g2 (f2), through the tau-derivatives dst1_t, dst2_t (dfmt)."""
    b.stmt(value, fv, ([(base, 1.0)] if base else []) + [(coef[0], 1.0), (coef[1], "tau"),
                                                         (coef[2], "tau2"), (coef[3], "tau3")])
    b.stmt(f"{dst1}_t", dfmt, [(coef[1], 1.0), (coef[2], "tau_x2"), (coef[3], "tau2_x3")])
    b.stmt(f"{dst2}_t", dfmt, [(coef[2], 2.0), (coef[3], "tau_x6")])
    b.stmt(dst1, f1, [(f"{dst1}_t", "g1")])
    b.stmt(dst2, f2, [(f"{dst2}_t", "g2")])


def _tick_program(b: UnitBuilder):
    """Program 1: tau, p_d, v_d, dv_d, theta, w_d = axis dtheta/dt, dw_d = axis d2theta/dt2."""
    _tau_powers(b)
    for i in range(3):
        _cubic(b, [word_name("pos", (i, k)) for k in range(DEGREE + 1)], f"pd_{i}", POS,
               TRAJ_DPOS, f"dxd_{i}", LIN_VEL, f"ddxd_{i}", LIN_ACC, base=f"p0_{i}")
    _cubic(b, _v("angle", DEGREE + 1), THETA, ANGLE, TRAJ_DANGLE, "dtheta", ANG_VEL,
           "ddtheta", ANG_ACC)
    for i in range(3):
        b.stmt(f"dxd_{3 + i}", ANG_VEL, [(f"axis_{i}", "dtheta")])
        b.stmt(f"ddxd_{3 + i}", ANG_ACC, [(f"axis_{i}", "ddtheta")])


def _rotation_program(b: UnitBuilder):
    """Program 2: R_d = C + s A + c D = Rot(axis, theta) R0 (Rodrigues, ROT)."""
    for i in range(3):
        for j in range(3):
            b.stmt(f"Rd_{i}_{j}", ROT, [(f"C_{i}_{j}", 1.0), ("s", f"A_{i}_{j}"),
                                        ("c", f"D_{i}_{j}")])


@dataclass
class TrajectoryProgram:
    """The trajectory unit's three programs on one register file (0: per segment, 1: per
    tick up to theta and the derivatives, 2: R_d from sin/cos theta), the formats of every
    register, the inputs each program's item writes, and the output registers."""
    programs: list
    formats: dict
    program_inputs: list
    outputs: list

    def unit_spec(self) -> UnitSpec:
        """The programs as a hw.datapath.engine unit (meta.link = program index, no carried state)."""
        return UnitSpec(name="trajectory",
                        inputs={x: self.formats[x] for p in self.program_inputs for x in p},
                        outputs={x: self.formats[x] for x in self.outputs}, carry={},
                        carry_fmt={}, programs=list(self.programs), link_order=[0, 1, 2],
                        program_inputs=[set(p) for p in self.program_inputs])

    def mults(self) -> dict:
        """program index -> (register x register, register x constant) multiplies."""
        return {k: (sum(t.kind == "vv" for s in p.stmts for t in s.terms),
                    sum(t.kind == "vc" for s in p.stmts for t in s.terms))
                for k, p in enumerate(self.programs)}


_PROGRAM = []


def build_program() -> TrajectoryProgram:
    """The trajectory programs (built once: they depend on no robot)."""
    if not _PROGRAM:
        inputs = [ENGINE_SEGMENT_WORDS, list(TICK_INPUTS), list(SINCOS_INPUTS)]
        b = UnitBuilder({**{w: SEGMENT_WORDS[w] for w in ENGINE_SEGMENT_WORDS}, **TICK_INPUTS,
                         **SINCOS_INPUTS})
        progs = []
        for part in (_segment_program, _tick_program, _rotation_program):
            start = len(b.stmts)
            part(b)
            progs.append(Program(stmts=b.stmts[start:], known=dict(b.known)))
        outs = [x for regs in TARGET_REGS.values() for x in regs] + [THETA]
        _PROGRAM.append(TrajectoryProgram(programs=progs, formats=dict(b.fmt),
                                          program_inputs=inputs, outputs=outs))
    return _PROGRAM[0]


# ---- running the model -------------------------------------------------------------------------

@dataclass
class FixedTargets:
    """Model outputs for B ticks: integer words p_d (B,3) POS, R_d (B,9) ROT row-major,
    dx_d (B,6) LIN_VEL;ANG_VEL, ddx_d (B,6) LIN_ACC;ANG_ACC, expired / early (B,) bool,
    saturated (B,) bool (a statement saturated: never for a packed segment)."""
    p_d: np.ndarray
    R_d: np.ndarray
    dx_d: np.ndarray
    ddx_d: np.ndarray
    expired: np.ndarray
    early: np.ndarray
    saturated: np.ndarray

    def si(self) -> Setpoint:
        """SI view as a golden.trajectory.Setpoint (expired as is; early is not in it)."""
        lin_ang = (lambda x, f, g: np.concatenate([f.to_float(x[:, :3]), g.to_float(x[:, 3:])],
                                                  axis=1))
        return Setpoint(p=POS.to_float(self.p_d), R=ROT.to_float(self.R_d).reshape(-1, 3, 3),
                        dx=lin_ang(self.dx_d, LIN_VEL, ANG_VEL),
                        ddx=lin_ang(self.ddx_d, LIN_ACC, ANG_ACC), expired=self.expired)


def time_stage(words: dict, ticks):
    """The time stage (module docstring) on B ticks (int array) -> (e TRAJ_ELAPSED ints,
    live TRAJ_TAU ints, expired bool, early bool), exact integer arithmetic."""
    k = np.asarray(ticks, dtype=object)
    full = (k - words["t0_tick"]) * ELAPSED_ONE - words["t0_frac"]
    early, expired = full < 0, full > words["dur"]
    e = np.where(early, 0, np.where(expired, words["dur"], full))
    live = np.where(early | expired, 0, LIVE)
    return (e.astype(np.int64), live.astype(np.int64), np.asarray(early, dtype=bool),
            np.asarray(expired, dtype=bool))


def evaluate_fixed(words: dict, ticks) -> FixedTargets:
    """Targets at control ticks (int array (B,)) of one packed segment (pack_segment), exactly
    as the RTL computes them (time stage, programs 0-2, CORDIC)."""
    tp = build_program()
    ticks = np.atleast_1d(np.asarray(ticks, dtype=np.int64))
    B = len(ticks)
    regs = {w: np.full(B, words[w], dtype=np.int64) for w in ENGINE_SEGMENT_WORDS}
    e, live, early, expired = time_stage(words, ticks)
    regs.update(e=e, live=live)
    regs, sat0 = execute(tp.programs[0], regs, B)
    regs, sat1 = execute(tp.programs[1], regs, B)
    regs["s"], regs["c"] = sincos.sincos(regs[THETA])
    regs, sat2 = execute(tp.programs[2], regs, B)
    out = {k: np.stack([regs[x] for x in names], axis=1) for k, names in TARGET_REGS.items()}
    return FixedTargets(**out, expired=expired, early=early, saturated=sat0 | sat1 | sat2)


def ticks_of(times, period: float = CONTROL_PERIOD) -> np.ndarray:
    """Times (s) on the tick grid -> tick indices (round to nearest)."""
    return np.round(np.asarray(times, dtype=float) / period).astype(np.int64)
