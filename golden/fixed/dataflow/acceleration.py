"""Acceleration unit model: link i's spatial acceleration at ddq = 0 (no gravity), and momenta.

RTL: hw/dataflow/acceleration.py. Inputs: R_rel (pose.rotation_words), the link's v (LIN_VEL), w
(ANG_VEL), dq_i. Carried: the parent's a_prev (LIN_ACC), dw_prev (ANG_ACC), zero for the base
link (folded). Gravity is added by the force unit (R^T g), as in golden.tsctc.link_pass. The
link's momenta (mass m, centre of mass c, mc = m c, inertia I_c about c) depend on v, w only:
they are computed here, on constant lanes, so that the force unit starts with them.

    sd = axis dq                             (ANG_VEL; an axis-aligned joint's sd is +-dq or 0,
                                              aliased: no statement)
    dw = Rr^T dw_prev + w x sd               (ANG_ACC)
    t  = a_prev + dw_prev x r                (LIN_ACC)
    a  = Rr^T t + v x sd                     (LIN_ACC)
    L  = m v + w x mc                        (MOMENTUM,      = m (v + w x c))
    Hc = I_c w                               (ANG_MOMENTUM,  about the centre of mass)
"""
import numpy as np

from golden.fixed.dataflow import pose
from golden.fixed.datapath.formats import (ANG_ACC, ANG_MOMENTUM, ANG_VEL, JOINT_VEL, LIN_ACC, LIN_VEL,
                                  MOMENTUM)
from golden.fixed.datapath.program import UnitBuilder, UnitSpec, cross
from golden.fixed.datapath.symbols import mat, vec


def inputs(robot):
    return {**pose.rotation_words(robot), **{x: LIN_VEL for x in vec("v")},
            **{x: ANG_VEL for x in vec("w")}, "dq": JOINT_VEL}


OUTPUTS = {**{x: LIN_ACC for x in vec("a")}, **{x: ANG_ACC for x in vec("dw")},
           **{x: MOMENTUM for x in vec("L")}, **{x: ANG_MOMENTUM for x in vec("Hc")}}
CARRY = {**dict(zip(vec("aprev"), vec("a"))), **dict(zip(vec("dwprev"), vec("dw")))}
CARRY_FMT = {**{x: LIN_ACC for x in vec("aprev")}, **{x: ANG_ACC for x in vec("dwprev")}}


def link_program(robot, i):
    axis, r = robot.axis[i], robot.p_parent[i]
    known = {x: 0.0 for x in CARRY_FMT} if i == 0 else {}
    Rr, sd, t = mat("Rr"), vec("sd"), vec("t")
    aliases = pose.rotation_of_link(robot, i)
    aligned = all(abs(x) <= pose.EXACT or abs(abs(x) - 1.0) <= pose.EXACT for x in axis)
    if aligned:
        aliases = {**aliases, **{sd[k]: ((float(np.sign(axis[k])), "dq"),) if abs(axis[k]) > 0.5
                                 else () for k in range(3)}}
    b = UnitBuilder({**inputs(robot), **CARRY_FMT}, known, aliases)
    if not aligned:
        for k in range(3):
            b.stmt(sd[k], ANG_VEL, [("dq", axis[k])])
    wxsd, vxsd = cross(vec("w"), sd), cross(vec("v"), sd)
    dwxr = cross(vec("dwprev"), list(r))
    for k in range(3):
        b.stmt(vec("dw")[k], ANG_ACC, [(Rr[j][k], vec("dwprev")[j]) for j in range(3)] + wxsd[k])
    for j in range(3):
        b.stmt(t[j], LIN_ACC, [(vec("aprev")[j], 1.0)] + dwxr[j])
    for k in range(3):
        b.stmt(vec("a")[k], LIN_ACC, [(Rr[j][k], t[j]) for j in range(3)] + vxsd[k])
    mass, Ic = float(robot.mass[i]), robot.inertia[i]
    wxmc = cross(vec("w"), list(mass * robot.com[i]))
    for k in range(3):
        b.stmt(vec("L")[k], MOMENTUM, [(vec("v")[k], mass)] + wxmc[k])
    for k in range(3):
        b.stmt(vec("Hc")[k], ANG_MOMENTUM, [(vec("w")[j], Ic[k, j]) for j in range(3)])
    return b.program(list(OUTPUTS))


def unit(robot) -> UnitSpec:
    return UnitSpec("acceleration", inputs(robot), OUTPUTS, CARRY, CARRY_FMT,
                    [link_program(robot, i) for i in range(robot.n)], list(range(robot.n)))
