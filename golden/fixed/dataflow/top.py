"""The dataflow part of the accelerator, bit-accurate: the chain of the RTL's units.

    input stage (clamp q, dq to the limits, flags) -> sincos -> pose -> velocity ->
    acceleration -> force -> [line buffer, reversed] -> torque;  end effector on the last link

Public API (used by the RTL tests, the CLI and the numerics study):

    consts = fixed_constants(robot)                 # every constant, generated from golden.robot
    qf, dqf, flags = quantize_states(q, dq)         # host side float -> fixed (saturating)
    out = run_dataflow(consts, qf, dqf)             # dict of int64 arrays, see run_dataflow
    si = to_si(out)                                 # p R dx dJdq h link_R link_p in SI units
"""
from __future__ import annotations

import weakref

from dataclasses import dataclass

import numpy as np

from golden.fixed.dataflow import acceleration, end_effector, force, pose, torque, velocity

from golden.fixed.datapath import sincos
from golden.fixed.datapath.formats import (ANG_ACC, ANG_VEL, ANGLE, FLAG_DQ_CLAMPED, FLAG_INPUT_SAT,
                                  FLAG_OVERFLOW, FLAG_Q_CLAMPED, JOINT_VEL, LIN_ACC, LIN_VEL,
                                  POS, ROT, TORQUE)
from golden.fixed.datapath.symbols import flat, mat, vec


# Accuracy of the dataflow outputs converted to SI against the float golden / Pinocchio, for
# states within the limits (max abs error; tests/test_fixed_dataflow.py measures the actual
# maxima, 3-7x below these: p 3.3e-8 m, R 3.4e-8, dx 1.5e-7, dJdq 1.5e-6, h 2.9e-5 N m on
# 1,000 Panda states + edge cases; the 25-bit constants set p and R). The RTL is bit-exact to
# this model, so the same bounds hold for it.
SI_TOLERANCE = {"p": 1e-7, "R": 1e-7, "dx": 1e-6, "dJdq": 1e-5, "h": 2e-4}


@dataclass
class FixedConstants:
    """Everything the hardware needs to know about one robot, generated from golden.robot."""
    robot: object
    n: int
    q_min: np.ndarray        # ANGLE ints
    q_max: np.ndarray
    dq_max: np.ndarray       # JOINT_VEL ints
    units: dict              # name -> golden.fixed.datapath.program.UnitSpec


_CONSTANTS = weakref.WeakKeyDictionary()       # robot -> its FixedConstants (read-only)


def fixed_constants(robot) -> FixedConstants:
    """The dataflow's constants of `robot` (unit programs, limits in their words), built once
    per Robot object: a closed loop asks for them every step."""
    if robot not in _CONSTANTS:
        _CONSTANTS[robot] = _build_constants(robot)
    return _CONSTANTS[robot]


def _build_constants(robot) -> FixedConstants:
    units = {u.name: u for u in (pose.unit(robot), velocity.unit(robot),
                                 acceleration.unit(robot), force.unit(robot),
                                 torque.unit(robot), end_effector.unit(robot))}
    # Limits rounded like the states (to nearest), so a state exactly on a limit is not flagged;
    # a clamped value is then within half an lsb (1.9e-9 rad, 3.7e-9 rad/s) of the URDF limit.
    q_min = np.round(robot.q_min * 2.0 ** ANGLE.frac).astype(np.int64)
    q_max = np.round(robot.q_max * 2.0 ** ANGLE.frac).astype(np.int64)
    dq_max = np.round(robot.dq_max * 2.0 ** JOINT_VEL.frac).astype(np.int64)
    if np.any(np.abs(q_min) > ANGLE.max_int) or np.any(np.abs(q_max) > ANGLE.max_int):
        raise ValueError(f"{robot.name}: joint limits exceed the angle format's range "
                         f"+-{ANGLE.max_value:.3g} rad")
    if np.any(dq_max > JOINT_VEL.max_int):
        raise ValueError(f"{robot.name}: velocity limits exceed the joint-velocity format")
    return FixedConstants(robot=robot, n=robot.n, q_min=q_min, q_max=q_max, dq_max=dq_max,
                          units=units)


def quantize_states(q, dq):
    """Host side: float (B, n) rad, rad/s -> ANGLE, JOINT_VEL ints and FLAG_INPUT_SAT per state."""
    qf, qs = ANGLE.to_fixed(q)
    dqf, ds = JOINT_VEL.to_fixed(dq)
    flags = np.where(np.any(qs, -1) | np.any(ds, -1), FLAG_INPUT_SAT, 0).astype(np.int64)
    return qf, dqf, flags


def input_stage(consts, qf, dqf):
    """RTL input stage: clamp q to [q_min, q_max], dq to +-dq_max, with flags (B,)."""
    qc = np.clip(qf, consts.q_min, consts.q_max)
    dqc = np.clip(dqf, -consts.dq_max, consts.dq_max)
    flags = (np.where(np.any(qc != qf, -1), FLAG_Q_CLAMPED, 0)
             | np.where(np.any(dqc != dqf, -1), FLAG_DQ_CLAMPED, 0))
    return qc, dqc, flags.astype(np.int64)


def _pick(d, names):
    return {x: d[x] for x in names}


def run_dataflow(consts: FixedConstants, q_fixed, dq_fixed) -> dict:
    """Bit-accurate dataflow pass for states (B, n) of ANGLE / JOINT_VEL ints.

    Returns int64 arrays: p (B,3) POS, R (B,3,3) ROT, dx (B,6) LIN_VEL;ANG_VEL,
    dJdq (B,6) LIN_ACC;ANG_ACC, h (B,n) TORQUE, link_R (B,n,3,3), link_p (B,n,3) (the per-link
    poses kept for the Jacobian / mass-matrix units), flags (B,) (FLAG_* bits), and `units`:
    {unit name: (inputs per program, outputs per program)} for unit-level tests."""
    qf = np.asarray(q_fixed, dtype=np.int64)
    dqf = np.asarray(dq_fixed, dtype=np.int64)
    B, n = qf.shape
    if n != consts.n:
        raise ValueError(f"{consts.robot.name} has {consts.n} joints, states have {n}")
    U = consts.units
    q, dq, flags = input_stage(consts, qf, dqf)
    s, c = sincos.sincos(q)
    sat = np.zeros(B, dtype=bool)
    trace = {}

    def run(name, ins):
        nonlocal sat
        outs, st = U[name].run(ins, B)
        sat |= st
        trace[name] = (ins, outs)
        return outs

    P = run("pose", [{"s": s[:, i], "c": c[:, i]} for i in range(n)])
    rot_words = list(pose.rotation_words(consts.robot))

    def rot(i):
        """The words that carry link i's relative rotation (Rr, or s and c)."""
        return _pick({"s": s[:, i], "c": c[:, i], **P[i]}, rot_words)

    V = run("velocity", [{**rot(i), "dq": dq[:, i]} for i in range(n)])
    A = run("acceleration", [{**rot(i), **V[i], "dq": dq[:, i]} for i in range(n)])
    F = run("force", [{**_pick(P[i], flat(mat("R"))), **V[i], **A[i]} for i in range(n)])
    last = n - 1
    E = run("end_effector",
            [{**_pick(P[last], flat(mat("R")) + vec("p")), **V[last], **A[last]}])[0]
    T = run("torque", [{**rot(i), **F[i]} for i in reversed(range(n))])
    h = np.stack([T[n - 1 - i]["h"] for i in range(n)], axis=1)
    flags = flags | np.where(sat, FLAG_OVERFLOW, 0)

    def stack(d, names):
        return np.stack([d[x] for x in names], axis=-1)

    return {
        "p": stack(E, vec("P")),
        "R": stack(E, flat(mat("Ree"))).reshape(B, 3, 3),
        "dx": stack(E, vec("dxl") + vec("dxa")),
        "dJdq": stack(E, vec("dJl") + vec("dJa")),
        "h": h,
        "link_R": np.stack([stack(P[i], flat(mat("R"))).reshape(B, 3, 3) for i in range(n)], 1),
        "link_p": np.stack([stack(P[i], vec("p")) for i in range(n)], 1),
        "flags": flags.astype(np.int64),
        "s": s, "c": c, "q_clamped": q, "dq_clamped": dq,
        "units": trace,
    }


def to_si(out: dict) -> dict:
    """Fixed outputs -> float SI: p m, R, dx (m/s; rad/s), dJdq (m/s^2; rad/s^2), h N m,
    link_R, link_p (those of the keys present in `out`)."""
    conv = {
        "p": POS.to_float, "R": ROT.to_float, "h": TORQUE.to_float, "link_R": ROT.to_float,
        "link_p": POS.to_float,
        "dx": lambda x: np.concatenate([LIN_VEL.to_float(x[..., :3]),
                                        ANG_VEL.to_float(x[..., 3:])], -1),
        "dJdq": lambda x: np.concatenate([LIN_ACC.to_float(x[..., :3]),
                                          ANG_ACC.to_float(x[..., 3:])], -1),
    }
    return {k: f(out[k]) for k, f in conv.items() if k in out}
