"""Numerics study of the whole fixed-point TS-CTC chain (`make numerics`).

    python -m golden.numerics [--robot panda] [--states 10000] [--seed 4] [--no-write]

1. Formats of every quantity: the dataflow's from golden/fixed/datapath/formats.py, the task space's
   from golden/fixed/taskspace/control_step.py (rendered here, never restated by hand).
2. DSP48E1 cost of each multiply, counted from the models' own statements (dataflow programs,
   task-space units), and an estimate of the task-space DSP budget.
3. Error of the complete chain (bit-accurate dataflow model -> task-space model) against the
   float golden (golden.tsctc.control) on seeded random states within limits, binned by
   sigma_min(J), with the pass/fail verdict of SPEC §4.

The tables are written into docs/NUMERICS.md between the GENERATED markers (the hand-written
text around them is kept). Exit status 1 if SPEC §4 is not met.
"""
from __future__ import annotations

import argparse
from fractions import Fraction
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from golden.fixed.dataflow import top as dfm
from golden.fixed.datapath import reciprocal as recip
from golden.fixed.datapath import sincos
from golden.fixed.taskspace import control_step as ts
from golden.fixed.datapath.program import reciprocal_format
from golden.fixed.datapath.formats import (ANGLE, FLAG_OVERFLOW, IMM_BITS, OUTPUT_FORMATS, TRIG,
                                           WORD, QFormat, dsp_cost, format_table_markdown)
from golden.robot import load_robot
from golden.tsctc import axis_rotation, clamp_torque, control, terms

DOC = Path(__file__).resolve().parent.parent / "docs" / "NUMERICS.md"
BEGIN = "<!-- BEGIN GENERATED: make numerics -->"
END = "<!-- END GENERATED -->"

SIGMA_BINS = [0.0, 0.005, 0.01, 0.02, 0.05, 0.1, np.inf]
SIGMA_OK = 0.05                  # SPEC §4: the bound holds where sigma_min(J) >= 0.05
RMS_BOUND, MAX_BOUND = 1e-3, 1e-2

# Control inputs of the study (what a tracking controller sees in practice)
KP, KV = 400.0, 40.0
POS_ERR_STD = 0.02               # m, per axis: tracking errors of a few cm
ORI_ERR_STD = 0.05               # rad, rotation about a random axis
VEL_ERR_STD = 0.05               # m/s and rad/s, per component of dx_d - dx
ACC_STD = 1.0                    # m/s^2 and rad/s^2, per component of ddx_d


# ---- DSP48E1 cost -------------------------------------------------------------------------

def reciprocal_dsp() -> int:
    """DSP48E1 slices of the reciprocal unit, from its multiplier widths."""
    return sum(dsp_cost(wa, wb) for _, wa, wb in recip.MULTIPLIERS)


def dataflow_mults(consts) -> dict:
    """unit -> (register x register, register x immediate) multiplies per step, counted from
    the dataflow programs themselves (WORD x WORD and WORD x IMM_BITS)."""
    out = {}
    for name, unit in consts.units.items():
        terms = [t.kind for prog in unit.programs for s in prog.stmts for t in s.terms]
        out[name] = (terms.count("vv"), terms.count("vc"))
    return out


# ---- the error study ----------------------------------------------------------------------

@dataclass
class Study:
    """Result of run_study: per-state errors of the fixed chain against the float golden,
    flags, and the statistics of the formats (peaks, saturations, multiplies)."""
    seed: int
    states: int
    sigma: np.ndarray
    err_raw: np.ndarray          # |tau_fixed - tau_float| before the clamp, (B, n)
    err_clamped: np.ndarray      # after clamping both to tau_max
    flags: np.ndarray
    tau_float: np.ndarray
    damping_effect: np.ndarray   # |tau(damping) - tau(0)| of the float golden, (B, n)
    term_err: dict               # name -> (B,) relative max error of an intermediate
    dataflow_err: dict           # name -> max abs error of the dataflow outputs
    mults: dict
    sat_by: dict
    peak: dict
    acc_bits: dict
    seconds: float


def make_targets(robot, t, rng):
    """Desired pose/twist/acceleration near the current state: tracking errors of a few cm."""
    B = t.p.shape[0]
    p_d = t.p + rng.normal(0.0, POS_ERR_STD, (B, 3))
    axis = rng.normal(size=(B, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.normal(0.0, ORI_ERR_STD, B)
    R_d = np.einsum("bij,bjk->bik", t.R,
                    np.stack([axis_rotation(axis[b], angle[b:b + 1])[0] for b in range(B)]))
    dx_d = t.dx + rng.normal(0.0, VEL_ERR_STD, (B, 6))
    ddx_d = rng.normal(0.0, ACC_STD, (B, 6))
    return p_d, R_d, dx_d, ddx_d


def rounded_dataflow(robot, q, dq, t) -> dict:
    """The float golden's dataflow outputs rounded to the dataflow formats: what the chain would
    see from a dataflow part with no internal rounding (isolates the task-space error)."""
    from golden.fixed.datapath.formats import (ANG_ACC, ANG_VEL, JOINT_VEL, LIN_ACC, LIN_VEL, POS, ROT,
                                      TORQUE)
    from golden.tsctc import link_pass
    lp = link_pass(robot, q, dq)

    def tw(v, fl, fa):
        return np.concatenate([fl.to_fixed(v[:, :3])[0], fa.to_fixed(v[:, 3:])[0]], -1)
    return {"p": POS.to_fixed(t.p)[0], "R": ROT.to_fixed(t.R)[0],
            "dx": tw(t.dx, LIN_VEL, ANG_VEL), "dJdq": tw(t.dJdq, LIN_ACC, ANG_ACC),
            "h": TORQUE.to_fixed(t.h)[0], "link_R": ROT.to_fixed(lp.R)[0],
            "link_p": POS.to_fixed(lp.p)[0], "flags": np.zeros(len(q), dtype=np.int64),
            "dq_clamped": JOINT_VEL.to_fixed(dq)[0]}


def run_study(robot, states: int, seed: int, damping: float = ts.DEFAULT_DAMPING,
              exact_dataflow: bool = False) -> Study:
    t0 = time.time()
    rng = np.random.default_rng(seed)
    q, dq = robot.random_states(states, rng)
    tf = terms(robot, q, dq, damping=damping)
    p_d, R_d, dx_d, ddx_d = make_targets(robot, tf, rng)
    consts = dfm.fixed_constants(robot)
    qf, dqf, in_flags = dfm.quantize_states(q, dq)
    df = dfm.run_dataflow(consts, qf, dqf)
    df["flags"] = df["flags"] | in_flags
    if exact_dataflow:
        df = rounded_dataflow(robot, q, dq, tf)
    out = ts.run_taskspace(robot, df, p_d, R_d, dx_d, ddx_d, KP, KV, damping=damping)
    tau_f = control(robot, q, dq, p_d, R_d, dx_d, ddx_d, KP, KV, damping=damping)
    tau_0 = control(robot, q, dq, p_d, R_d, dx_d, ddx_d, KP, KV, damping=0.0)
    si = out.si()
    err_raw = np.abs(si["tau_raw"] - tau_f)
    err_cl = np.abs(si["tau"] - clamp_torque(robot, tau_f)[0])
    sigma = np.linalg.svd(tf.J, compute_uv=False)[:, -1]

    def rel(a, b):
        ax = tuple(range(1, a.ndim))
        return np.abs(a - b).max(axis=ax) / np.maximum(np.abs(b).max(axis=ax), 1e-300)

    term_err = {"J": rel(si["J"], tf.J), "M": rel(si["M"], tf.M),
                "Lambda": rel(si["Lambda"], tf.Lambda), "hx": rel(si["hx"], tf.hx)}
    dsi = dfm.to_si(df)
    dataflow_err = {k: float(np.abs(dsi[k] - getattr(tf, k)).max())
                    for k in ("p", "R", "dx", "dJdq", "h")}
    return Study(seed=seed, states=states, sigma=sigma, err_raw=err_raw, err_clamped=err_cl,
                 flags=out.flags, tau_float=tau_f, damping_effect=np.abs(tau_f - tau_0),
                 term_err=term_err, dataflow_err=dataflow_err, mults=out.mults, sat_by=out.sat_by,
                 peak=out.peak, acc_bits=out.acc_bits,
                 seconds=time.time() - t0)


def bin_rows(st: Study):
    """Per sigma bin: dict of statistics (also the SPEC row sigma >= SIGMA_OK)."""
    rows = []
    edges = list(zip(SIGMA_BINS[:-1], SIGMA_BINS[1:])) + [(SIGMA_OK, np.inf)]
    for k, (lo, hi) in enumerate(edges):
        sel = (st.sigma >= lo) & (st.sigma < hi)
        if not sel.any():
            continue
        e, ec = st.err_raw[sel], st.err_clamped[sel]
        fl = st.flags[sel]
        near = (fl & ts.FLAG_NEAR_SINGULAR) != 0
        unflagged = e[~near] if (~near).any() else None
        rows.append(dict(
            label=(f"[{lo:g}, {hi:g})" if k < len(edges) - 1 else f"all >= {SIGMA_OK:g} (SPEC)"),
            spec=(k == len(edges) - 1), n=int(sel.sum()),
            rms=float(np.sqrt((e ** 2).mean())), max=float(e.max()),
            rms_c=float(np.sqrt((ec ** 2).mean())), max_c=float(ec.max()),
            max_unflagged=None if unflagged is None else float(unflagged.max()),
            near=float(near.mean()), overflow=float(((fl & FLAG_OVERFLOW) != 0).mean()),
            pivot=float(((fl & ts.FLAG_PIVOT) != 0).mean()),
            clamp=float(((fl & ts.FLAG_TAU_CLAMPED) != 0).mean()),
            tau_max=float(np.abs(st.tau_float[sel]).max()),
            damp=float(st.damping_effect[sel].max())))
    return rows


@contextmanager
def taskspace_formats(transform):
    """Temporarily replace every task-space format f by transform(f) (ablations, sensitivity);
    the real formats are restored on exit."""
    saved = {k: v for k, v in vars(ts).items()
             if isinstance(v, QFormat) and v.name in ts.TS_FORMATS}
    try:
        for k, f in saved.items():
            setattr(ts, k, transform(f))
        yield
    finally:
        for k, f in saved.items():
            setattr(ts, k, f)


def to_32bit(f: QFormat) -> QFormat:
    """Same range, 32-bit word (the dataflow's): frac reduced by width - 32."""
    if f.width <= WORD:
        return f
    return QFormat(name=f.name, frac=f.frac - (f.width - WORD), unit=f.unit, why=f.why,
                   width=WORD)


def widened(bits: int):
    """Same range, `bits` more (or fewer) fraction bits and word bits."""
    return lambda f: QFormat(name=f.name, frac=f.frac + bits, unit=f.unit, why=f.why,
                             width=f.width + bits)


def spec_row(robot, states, seed, damping, transform=None):
    if transform is None:
        st = run_study(robot, states, seed, damping)
    else:
        with taskspace_formats(transform):
            st = run_study(robot, states, seed, damping)
    return next(r for r in bin_rows(st) if r["spec"])


def error_budget(robot, states: int, seed: int, damping: float, bits: int = 8):
    """Where the error comes from: [(label, spec row)] for the chain as built, with the dataflow
    part replaced by rounded float outputs, and with one task-space format `bits` wider."""
    rows = [("chain as built", spec_row(robot, states, seed, damping))]
    st = run_study(robot, states, seed, damping, exact_dataflow=True)
    rows.append(("dataflow outputs = float golden rounded to their formats",
                 next(r for r in bin_rows(st) if r["spec"])))
    for name in ts.TS_FORMATS:
        one = (lambda f, nm=name: widened(bits)(f) if f.name == nm else f)
        rows.append((f"{name} {bits:+d} bits", spec_row(robot, states, seed, damping, one)))
    return rows


def ablation_32bit(robot, states: int, seed: int, damping: float):
    """(rms, max, states) raw torque error where sigma_min >= SIGMA_OK, all-32-bit formats."""
    row = spec_row(robot, states, seed, damping, to_32bit)
    return row["rms"], row["max"], states


def sensitivity(robot, states: int, seed: int, damping: float,
                shifts=(-12, -10, -8, -6, -4, -2)):
    """[(bits, spec row, states)] with every task-space format `bits` wider (negative:
    narrower)."""
    return [(b, spec_row(robot, states, seed, damping, widened(b)), states) for b in shifts]


def other_arms(names, states: int, seed: int, damping: float):
    """The same study on other arms: [(name, spec row, saturated states, states)]."""
    out = []
    for name in names:
        st = run_study(load_robot(name), states, seed, damping)
        row = next(r for r in bin_rows(st) if r["spec"])
        sat = int(np.any(np.stack(list(st.sat_by.values())), axis=0).sum()) if st.sat_by else 0
        out.append((name, row, sat, states))
    return out


# ---- side measurements: sin/cos and reciprocal units ----------------------------------------

def sincos_error(points: int = 200001) -> float:
    """Max |sin - s|, |cos - c| of the CORDIC model over the +-2 pi angle range."""
    qi = np.linspace(-2 * np.pi, 2 * np.pi, points)
    qf, _ = ANGLE.to_fixed(qi)
    s, c = sincos.sincos(qf)
    ang = ANGLE.to_float(qf)
    return float(max(np.abs(TRIG.to_float(s) - np.sin(ang)).max(),
                     np.abs(TRIG.to_float(c) - np.cos(ang)).max()))


def reciprocal_error(fmt_in, count: int = 20000, seed: int = 0) -> float:
    """Max relative error of the reciprocal unit's floating form (what the LDL^T units use)
    over log-uniform positive inputs of format fmt_in, against exact rationals."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(2, fmt_in.width, count)
    xs = [int(rng.integers(1 << (b - 1), 1 << b)) for b in bits]
    mant, exp, _ = recip.reciprocal_float(np.array(xs, dtype=object), fmt_in.width,
                                          fmt_in.frac)
    worst = Fraction(0)
    for x, mt, e in zip(xs, mant, exp):
        value = Fraction(int(mt)) * Fraction(2) ** (int(e) - recip.MANT_FRAC)
        worst = max(worst, abs(value * x / (1 << fmt_in.frac) - 1))
    return float(worst)


# ---- trajectory unit (golden/fixed/taskspace/trajectory.py) --------------------------------------

TRAJ_SEGMENTS = 300              # policy-like segments of the trajectory study


def trajectory_segment(rng):
    """A policy-like segment: T in [1/30, 0.3] s (1 to 9 policy steps at 30 Hz), speeds up to
    ~1 m/s and ~2 rad/s, a random start pose and axis."""
    from golden.trajectory import Segment
    T = rng.uniform(1 / 30, 0.3)
    axis, u = rng.normal(size=3), rng.normal(size=3)
    return Segment(t0=rng.uniform(0, 100), duration=T, p0=rng.uniform(-0.8, 0.8, size=3),
                   R0=axis_rotation(u / np.linalg.norm(u), np.array([rng.uniform(0, 3)]))[0],
                   pos=rng.normal(scale=0.3 * T, size=(3, 4)), axis=axis / np.linalg.norm(axis),
                   angle=rng.normal(scale=0.6 * T, size=4) + [rng.uniform(-2, 2), 0, 0, 0])


def trajectory_error(segments: int = TRAJ_SEGMENTS, seed: int = 0) -> dict:
    """Error of the fixed trajectory model against golden.trajectory.Segment.evaluate, SI,
    every control tick of each segment and a few after its end: {quantity: (max abs, rms)}
    for p (m), R, v (m/s), w (rad/s), dv (m/s^2), dw (rad/s^2); "ticks" the count."""
    from golden.fixed.taskspace import trajectory as tr
    rng = np.random.default_rng(seed)
    diffs = {k: [] for k in ("p", "R", "v", "w", "dv", "dw")}
    for _ in range(segments):
        seg = trajectory_segment(rng)
        k = np.arange(int(np.ceil(seg.t0 / tr.CONTROL_PERIOD - 1e-9)),
                      int(seg.t_end / tr.CONTROL_PERIOD) + 5)
        k = k[np.abs(k * tr.CONTROL_PERIOD - seg.t_end) > 1e-9]
        f, g = tr.evaluate_fixed(tr.pack_segment(seg), k).si(), seg.evaluate(k * tr.CONTROL_PERIOD)
        for name, a, b in (("p", f.p, g.p), ("R", f.R, g.R), ("v", f.dx[:, :3], g.dx[:, :3]),
                           ("w", f.dx[:, 3:], g.dx[:, 3:]), ("dv", f.ddx[:, :3], g.ddx[:, :3]),
                           ("dw", f.ddx[:, 3:], g.ddx[:, 3:])):
            diffs[name].append((a - b).reshape(len(k), -1))
    out = {k: (float(np.abs(np.concatenate(v)).max()), float(np.sqrt(np.mean(np.concatenate(v)
                                                                              ** 2))))
           for k, v in diffs.items()}
    out["ticks"] = sum(len(v) for v in diffs["p"])
    return out


def trajectory_section(segments: int = TRAJ_SEGMENTS, seed: int = 0) -> str:
    """Markdown: the trajectory unit's formats, multiplies, DSP48E1 and evaluation error."""
    from golden.fixed.datapath.formats import traj_format_table_markdown
    from golden.fixed.taskspace import trajectory as tr
    err = trajectory_error(segments, seed)
    mults = tr.build_program().mults()
    units = {"p": "m", "R": "", "v": "m/s", "w": "rad/s", "dv": "m/s^2", "dw": "rad/s^2"}
    L = ["### Trajectory unit (golden/fixed/taskspace/trajectory.py, hw/taskspace/trajectory.py)", "",
         traj_format_table_markdown(), "",
         "Multiplies (register x register / register x constant): per segment "
         f"{mults[0][0]} / {mults[0][1]}, per tick {mults[1][0] + mults[2][0]} / "
         f"{mults[1][1] + mults[2][1]}; a full 32 x 32 lane is {dsp_cost(WORD, WORD)} DSP48E1, "
         "a constant one " f"{dsp_cost(WORD, IMM_BITS)} (the unit's lanes: hw/taskspace/trajectory.py).",
         "", f"Error against golden.trajectory.Segment.evaluate (SI), {segments} policy-like "
         f"segments (golden.numerics.trajectory_segment, seed {seed}), every 1 ms tick and "
         f"a few after the end ({err['ticks']} ticks):", "",
         "| quantity | max abs error | rms error |", "|---|---|---|"]
    for k, u in units.items():
        L.append(f"| {k} ({u or '1'}) | {err[k][0]:.2e} | {err[k][1]:.2e} |")
    return "\n".join(L)


# ---- report -------------------------------------------------------------------------------

GATE_STEPS = 200
GATE_THRESHOLDS = (0.0, 0.001, 0.002, 0.005, 0.01, 0.02)


def smooth_motion(robot, count: int):
    """`count` consecutive 1 kHz states of a smooth joint motion: q_home + 0.3 rad sin(2 pi
    0.5 Hz t), the base joints moving most -> (q, dq) (B, n)."""
    t = np.arange(count) * 1e-3
    w = 2 * np.pi * 0.5
    shape = np.linspace(1.0, 0.3, robot.n)
    q = robot.q_home + 0.3 * np.sin(w * t)[:, None] * shape
    dq = 0.3 * w * np.cos(w * t)[:, None] * shape
    return q, dq


def gate_section(robot, steps: int = GATE_STEPS, thresholds=GATE_THRESHOLDS) -> str:
    """Markdown: the approximation gate on smooth_motion (fixed model, gate on at each
    threshold against the gate off): skips per group and the torque difference it costs."""
    from golden.fixed.taskspace import gate
    q, dq = smooth_motion(robot, steps)
    t = terms(robot, q, dq, damping=ts.DEFAULT_DAMPING)     # p, R, dx: any pose, singular too
    targets = (t.p + 0.01, t.R, t.dx, np.zeros((steps, 6)), KP, KV)
    qf, dqf, _ = dfm.quantize_states(q, dq)
    df = dfm.run_dataflow(dfm.fixed_constants(robot), qf, dqf)
    base = ts.run_taskspace(robot, df, *targets)
    L = ["### Approximation gate (golden/fixed/taskspace/gate.py)", "",
         f"{robot.name}, {steps} consecutive 1 kHz steps of golden.numerics.smooth_motion "
         "(targets 1 cm off), the fixed chain with the gate on against the gate off: the "
         "share of steps that reused each group and what the reuse changes in tau (N m; an "
         "approximation, not rounding: the closed-loop study decides the threshold).", "",
         "| threshold | J skipped | M skipped | Lambda skipped | max abs tau change (N m) |",
         "|---|---|---|---|---|"]
    for thr in thresholds:
        out = ts.run_taskspace(robot, df, *targets, gate_on=True, threshold=thr)
        bits = np.stack([(out.updated >> g) & 1 for g in range(len(gate.GROUP_NAMES))], -1)
        skip = 1.0 - bits.mean(axis=0)
        diff = np.abs(ts.TORQUE.to_float(out.tau_raw) - ts.TORQUE.to_float(base.tau_raw)).max()
        L.append(f"| {thr:g} | " + " | ".join(f"{100 * x:.0f} %" for x in skip)
                 + f" | {diff:.2e} |")
    return "\n".join(L)


def ts_format_table(peak: dict) -> str:
    rows = ["| quantity | width | Q format | range | lsb | peak in study | unit | what |",
            "|---|---|---|---|---|---|---|---|"]
    for f in ts.TS_FORMATS.values():
        pk = f"{peak[f.name] * f.lsb:.3g}" if f.name in peak else "-"
        rows.append(f"| {f.name} | {f.width} | Q{f.width - 1 - f.frac}.{f.frac} | "
                    f"+-{f.max_value:.4g} | {f.lsb:.2g} | {pk} | {f.unit} | {f.why} |")
    return "\n".join(rows)


def dsp_tables(st: Study, consts) -> str:
    lines = ["DSP48E1 slices of one multiplier: signed a x b on the 25 x 18 ports, operands "
             "wider than a port split into limbs (`golden.numerics.dsp_cost`). Counts are "
             "multiplies per control step, from the models' own statements.", "",
             "Dataflow part (words 32 bits, constants IMM_BITS = "
             f"{IMM_BITS}: register x register {WORD} x {WORD} = {dsp_cost(WORD, WORD)} "
             f"DSP48E1, register x constant {WORD} x {IMM_BITS} = {dsp_cost(WORD, IMM_BITS)}; "
             "the RTL's lanes are built that way, hw/datapath/mac.py):", "",
             "| unit | register x register / step | register x constant / step |",
             "|---|---|---|"]
    for name, (vv, vc) in dataflow_mults(consts).items():
        lines.append(f"| {name} | {vv} | {vc} |")
    lines += ["", "Task-space part (widths from the format tables):", "",
              "| unit | operand widths | multiplies / step | DSP per multiplier |",
              "|---|---|---|---|"]
    per_unit = {}
    for (unit, wa, wb), k in sorted(st.mults.items()):
        c = dsp_cost(wa, wb)
        lines.append(f"| {unit} | {wa} x {wb} | {k} | {c} |")
        u = per_unit.setdefault(unit, [0, 0])
        u[0] += k
        u[1] = max(u[1], c)
    rc = reciprocal_dsp()
    lines += ["", "Estimate of the task-space DSP budget with ONE pipelined multiply-accumulate "
              "lane per unit (the lane is as wide as the unit's widest multiply; a unit's cycles "
              "are then about its multiplies, all units in sequence) plus one reciprocal unit "
              f"shared by both factorisations ({rc} DSP48E1, hw/datapath/reciprocal.py: "
              + ", ".join(f"{nm} {wa}x{wb} {dsp_cost(wa, wb)}" for nm, wa, wb in recip.MULTIPLIERS)
              + "):", "",
              "| unit | multiplies / step | lane DSP48E1 | ~cycles | exact accumulator (bits, "
              "seen) |", "|---|---|---|---|---|"]
    total_dsp, total_cyc = rc, 0
    for unit, (k, c) in per_unit.items():
        lines.append(f"| {unit} | {k} | {c} | {k} | {st.acc_bits.get(unit, '-')} |")
        total_dsp += c
        total_cyc += k
    LATENCY = recip.LATENCY
    piv = 13                                  # 7 pivots of M, 6 of A
    rcyc = piv * LATENCY                      # each pivot's reciprocal gates its column
    lines += [f"| reciprocal ({piv} pivots, {LATENCY}-cycle latency each on the "
              f"factorisations' critical path) | - | {rc} | {rcyc} | - |",
              f"| **total task space** | {sum(v[0] for v in per_unit.values())} | "
              f"**{total_dsp}** | ~{total_cyc + rcyc} | |", "",
              "The accumulator column is the widest exact sum of products (products aligned to "
              "their finest binary point) seen in the study: what an RTL lane must hold before "
              "its single rounding.", "",
              f"At 200 MHz that is about {(total_cyc + rcyc) / 200:.0f} us per full update of the "
              "task-space terms (the approximation gate skips most updates of J, M, Lambda); "
              "the paper's total is 122 DSP48E1, the dataflow part's budget 60."]
    return "\n".join(lines)


def render(st: Study, robot, consts, damping, ablation=None, others=(), sens=(),
           undamped=None, budget=(), traj: str | None = None) -> str:
    rows = bin_rows(st)
    spec = next(r for r in rows if r["spec"])
    ok = spec["rms"] <= RMS_BOUND and spec["max"] <= MAX_BOUND
    sc = sincos_error()
    rm = reciprocal_error(ts.MASS_TS)
    ra = reciprocal_error(ts.A_TS)
    L = [BEGIN, "",
         f"Generated by `make numerics` (`python -m golden.numerics --states {st.states} "
         f"--seed {st.seed}`), robot `{robot.name}`, {st.states} states, seed {st.seed} "
         "(deterministic: the file changes only when the numbers do).", "",
         "### Formats: dataflow part (golden/fixed/datapath/formats.py)", "",
         format_table_markdown(), "",
         "Dataflow outputs: " + ", ".join(f"{k} {v.name}" for k, v in OUTPUT_FORMATS.items())
         + ". Converted to SI, the tests hold them (model and RTL alike) to "
         "`golden.fixed.dataflow.top.SI_TOLERANCE` against Pinocchio: "
         + ", ".join(f"{k} {v:g}" for k, v in dfm.SI_TOLERANCE.items()) + " (max abs).", "",
         "### Formats: task-space part (golden/fixed/taskspace/control_step.py)", "",
         ts_format_table(st.peak), "",
         f"Sized for `{robot.name}` from its URDF (golden.fixed.taskspace.control_step.robot_formats: "
         f"peaks over {ts.SIZING_STATES} seeded states x {ts.SIZING_MARGIN:g}; a word only "
         "gains integer bits): " + (", ".join(
             f"{k} Q{f.width - 1 - f.frac}.{f.frac}" for k, f in
             sorted(ts.build_program(robot).sized.items())) or "the table as it is") + ".", "",
         "'peak in study' is the largest magnitude of the quantity over all states of the "
         "study below (before any saturation); the 'what' column quotes maxima measured on "
         "the Panda and the UR10 (the widest ranges of the supported arms).", "",
         "J is in the dataflow table's `jacobian` format; tau in its `torque` format; the "
         "control law's targets p_d, R_d, dx_d, ddx_d in pos, rot, lin_vel;ang_vel, "
         "lin_acc;ang_acc. The `mass` row of formats.py is provisional and NOT used: the task "
         "space's M is `ts_mass` (35 bits) because the mass matrix's small pivots (Panda "
         "0.005 kg m^2) need more than 24 fraction bits.", "",
         "Rounding: every result is an exact sum of products rounded once, half up, then "
         "saturated to its width with FLAG_OVERFLOW; the reciprocal unit saturates and flags "
         "(FLAG_PIVOT) a pivot <= 0 or one whose reciprocal exceeds the output range.", "",
         "### Arithmetic units", "",
         f"- sin/cos (CORDIC, golden/fixed/datapath/sincos.py): measured max |error| over +-2 pi: "
         f"{sc:.2e} (TRIG lsb {TRIG.lsb:.1e}).",
         f"- reciprocal (golden/fixed/datapath/reciprocal.py): normalised 1.{recip.M_FRAC} input "
         f"mantissa, linearly interpolated seed (table 2^{recip.SEED_INDEX} x {recip.SEED_BITS} "
         f"bits: offset and slope), one Newton-Raphson step in residual form, "
         f"{recip.LATENCY} cycles; the LDL^T units use its floating form (mantissa "
         f"1.{recip.MANT_FRAC} in [1, 2) and an exponent, `{reciprocal_format(ts.MASS_TS).name}`, `{reciprocal_format(ts.A_TS).name}`: one register each, golden.fixed.datapath.program.pack_reciprocal), so a reciprocal "
         "keeps its relative precision whatever the pivot's size. Measured on 20,000 "
         f"log-uniform inputs each in {ts.MASS_TS.name} and {ts.A_TS.name}: max relative "
         f"error {max(rm, ra):.2e} (documented bound 2^-33 = {2.0 ** -33:.2e}). A pivot <= 0 "
         "is taken as one LSB (the largest reciprocal) and flagged.", "",
         "### DSP48E1 cost", "", dsp_tables(st, consts), "",
         "### Error of the fixed chain against the float golden", "",
         f"Control inputs: kp = {KP:g}, kv = {KV:g} on all six task axes; p_d = p + N(0, "
         f"{POS_ERR_STD:g} m) per axis; R_d = R rotated by N(0, {ORI_ERR_STD:g} rad) about a "
         f"random axis; dx_d = dx + N(0, {VEL_ERR_STD:g}) per component; ddx_d = N(0, "
         f"{ACC_STD:g}) per component; damping = {damping:g} in both the fixed chain and the "
         "float golden (`golden.tsctc.control(..., damping=...)`). States uniform within the "
         "joint position and velocity limits. Torque errors in N m over all joints; "
         "'raw' = before the clamp (the SPEC §4 figure), 'clamped' = both clamped to tau_max.",
         "",
         "| sigma_min(J) | states | rms raw | max raw | rms clamped | max clamped | "
         "max unflagged | near-singular flag | overflow flag | pivot flag | tau clamped | "
         "max abs tau (float) | max damping effect |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        b = "**" if r["spec"] else ""  # noqa: the SPEC row in bold
        L.append(f"| {b}{r['label']}{b} | {r['n']} | {b}{r['rms']:.2e}{b} | {b}{r['max']:.2e}{b} "
                 f"| {r['rms_c']:.2e} | {r['max_c']:.2e} | "
                 f"{'-' if r['max_unflagged'] is None else format(r['max_unflagged'], '.2e')} | "
                 f"{100 * r['near']:.1f} % | {100 * r['overflow']:.1f} % | "
                 f"{100 * r['pivot']:.1f} % | {100 * r['clamp']:.1f} % | {r['tau_max']:.3g} | "
                 f"{r['damp']:.3g} |")
    okmask = st.sigma >= SIGMA_OK
    L += ["", f"**SPEC §4 (sigma_min(J) >= {SIGMA_OK:g}): torque rms {spec['rms']:.2e} N m "
          f"(bound {RMS_BOUND:g}), max {spec['max']:.2e} N m (bound {MAX_BOUND:g}): "
          f"{'MET' if ok else 'NOT MET'}.**", "",
          "'max unflagged' is the largest raw error among states without FLAG_NEAR_SINGULAR; "
          "'max damping effect' is |tau(damping) - tau(0)| of the float golden, i.e. what the "
          "damping changes in the control law itself (not a numerics error).", "",
          "Saturations (states, of all): " + (", ".join(
              f"{k} {int(v.sum())}" for k, v in st.sat_by.items()) or "none") + ".", "",
          f"Intermediate terms, max over states with sigma_min >= {SIGMA_OK:g} of the relative "
          "error max|fixed - float| / max|float| per state:", "",
          "| term | max relative error | median |", "|---|---|---|"]
    for k, v in st.term_err.items():
        L.append(f"| {k} | {v[okmask].max():.2e} | {np.median(v[okmask]):.2e} |")
    if undamped is not None:
        met = undamped["rms"] <= RMS_BOUND and undamped["max"] <= MAX_BOUND
        L += ["", f"With damping = 0 (SPEC §2's default; the DAMPING register set to 0), same "
              f"{st.states} states: torque rms {undamped['rms']:.2e} N m, max "
              f"{undamped['max']:.2e} N m where sigma_min(J) >= {SIGMA_OK:g} "
              f"({'meets' if met else 'misses'} SPEC §4); near singularities Lambda then "
              "saturates its format (flagged) instead of being bounded by the damping."]
    if ablation is not None:
        L += ["", f"Ablation, all task-space words narrowed to {WORD} bits with the same ranges "
              f"({ablation[2]} states, same seed): torque rms {ablation[0]:.2e} N m, max "
              f"{ablation[1]:.2e} N m where sigma_min(J) >= {SIGMA_OK:g} "
              f"({'meets' if ablation[0] <= RMS_BOUND and ablation[1] <= MAX_BOUND else 'misses'}"
              " SPEC §4): why the task-space words are wider than the dataflow's."]
    if sens:
        L += ["", f"Margin of the chosen formats: every task-space format k bits wider (negative: "
              f"narrower; same range), {sens[0][2]} states, same seed, "
              f"sigma_min >= {SIGMA_OK:g}:", "",
              "| k | rms raw | max raw | SPEC §4 |", "|---|---|---|---|"]
        for b, row, _ in sens:
            met = row["rms"] <= RMS_BOUND and row["max"] <= MAX_BOUND
            L.append(f"| {b:+d} | {row['rms']:.2e} | {row['max']:.2e} | "
                     f"{'met' if met else 'missed'} |")
    if budget:
        L += ["", f"Error budget (sigma_min >= {SIGMA_OK:g}, {budget[0][2]} states, same seed): "
              "the chain as built, then with one change each; a row well below the first "
              "names a quantity whose rounding matters:", "",
              "| variant | rms raw | max raw |", "|---|---|---|"]
        for label, row, _ in budget:
            L.append(f"| {label} | {row['rms']:.2e} | {row['max']:.2e} |")
    if others:
        L += ["", f"Other arms, same formats, control inputs and seed, {others[0][3]} states each "
              "(SPEC §4 is contracted for the default robot, the Panda):", "",
              f"| robot | states with sigma_min >= {SIGMA_OK:g} | rms raw | max raw | "
              "near-singular flag | states with a saturation (all) |", "|---|---|---|---|---|---|"]
        for name, row, sat, _ in others:
            L.append(f"| {name} | {row['n']} | {row['rms']:.2e} | {row['max']:.2e} | "
                     f"{100 * row['near']:.1f} % | {sat} |")
    if traj:
        L += ["", traj]
    L += ["", "Dataflow outputs (bit-accurate dataflow model, golden.fixed.dataflow.top) against "
          "the float golden, max abs error over all states:", "",
          "| output | max abs error |", "|---|---|"]
    for k, v in st.dataflow_err.items():
        L.append(f"| {k} | {v:.2e} |")
    L += ["", END]
    return "\n".join(L), ok


def write_doc(text: str, path: Path = DOC):
    if path.exists():
        old = path.read_text()
        if BEGIN in old and END in old:
            new = old[:old.index(BEGIN)] + text + old[old.index(END) + len(END):]
        else:
            new = old.rstrip() + "\n\n" + text + "\n"
    else:
        new = "# Numerics\n\n" + text + "\n"
    path.write_text(new)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot", default="panda")
    ap.add_argument("--states", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--damping", type=float, default=ts.DEFAULT_DAMPING)
    ap.add_argument("--no-write", action="store_true", help="print only, leave docs alone")
    ap.add_argument("--no-ablation", action="store_true",
                    help="skip the all-32-bit ablation, the margin rows and the other arms")
    ap.add_argument("--extra-bits", type=int, default=0,
                    help="widen every task-space format by this many bits (print only)")
    args = ap.parse_args(argv)
    robot = load_robot(args.robot)
    print(f"numerics study: robot {robot.name}, {args.states} states, seed {args.seed}, "
          f"damping {args.damping:g}", flush=True)
    if args.extra_bits:
        with taskspace_formats(widened(args.extra_bits)):
            st = run_study(robot, args.states, args.seed, args.damping)
            text, ok = render(st, robot, dfm.fixed_constants(robot), args.damping)
        print(text.replace(BEGIN, "").replace(END, "").strip())
        print(f"\n(every task-space format {args.extra_bits:+d} bits; docs not written)")
        return 0 if ok else 1
    st = run_study(robot, args.states, args.seed, args.damping)
    sens = () if args.no_ablation else sensitivity(robot, min(args.states, 2000), args.seed,
                                                   args.damping)
    abl = None if args.no_ablation else ablation_32bit(robot, min(args.states, 2000), args.seed,
                                                       args.damping)
    others = () if args.no_ablation else other_arms(
        [a for a in ("ur3", "ur5", "ur10") if a != robot.name], min(args.states, 2000),
        args.seed, args.damping)
    undamped = None if args.no_ablation or args.damping == 0 else spec_row(
        robot, args.states, args.seed, 0.0)
    nb = min(args.states, 1000)
    budget = () if args.no_ablation else [
        (label, row, nb) for label, row in error_budget(robot, nb, args.seed, args.damping)]
    traj = None if args.no_ablation else (trajectory_section(seed=args.seed) + "\n\n"
                                          + gate_section(robot))
    text, ok = render(st, robot, dfm.fixed_constants(robot), args.damping, abl, others, sens,
                      undamped, budget, traj)
    body = text.replace(BEGIN, "").replace(END, "").strip()
    print(body)
    print(f"\nmain study: {st.seconds:.1f} s")
    if not args.no_write:
        write_doc(text)
        print(f"\nwrote {DOC.relative_to(DOC.parent.parent)}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
