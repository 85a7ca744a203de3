"""Velocity unit model: link i's spatial velocity in its own frame (ddq-independent).

RTL: hw/dataflow/velocity.py. Inputs: R_rel of link i (as pose.rotation_words: Rr, or s and c),
dq_i (JOINT_VEL). Carried: the
parent's v_prev (LIN_VEL), w_prev (ANG_VEL), zero for the base link (folded). r = p_parent[i],
axis = axis[i] are constants:

    u = v_prev + w_prev x r                  (LIN_VEL)
    w = Rr^T w_prev + axis dq                (ANG_VEL)
    v = Rr^T u                               (LIN_VEL)
"""
from golden.fixed.dataflow import pose
from golden.fixed.datapath.formats import ANG_VEL, JOINT_VEL, LIN_VEL
from golden.fixed.datapath.program import UnitBuilder, UnitSpec, cross
from golden.fixed.datapath.symbols import mat, vec


def inputs(robot):
    return {**pose.rotation_words(robot), "dq": JOINT_VEL}


OUTPUTS = {**{x: LIN_VEL for x in vec("v")}, **{x: ANG_VEL for x in vec("w")}}
CARRY = {**dict(zip(vec("vprev"), vec("v"))), **dict(zip(vec("wprev"), vec("w")))}
CARRY_FMT = {**{x: LIN_VEL for x in vec("vprev")}, **{x: ANG_VEL for x in vec("wprev")}}


def link_program(robot, i):
    axis, r = robot.axis[i], robot.p_parent[i]
    known = {x: 0.0 for x in CARRY_FMT} if i == 0 else {}
    b = UnitBuilder({**inputs(robot), **CARRY_FMT}, known, pose.rotation_of_link(robot, i))
    Rr, vp, wp, u = mat("Rr"), vec("vprev"), vec("wprev"), vec("u")
    wxr = cross(wp, list(r))
    for j in range(3):
        b.stmt(u[j], LIN_VEL, [(vp[j], 1.0)] + wxr[j])
    for k in range(3):
        b.stmt(vec("w")[k], ANG_VEL, [(Rr[j][k], wp[j]) for j in range(3)] + [("dq", axis[k])])
    for k in range(3):
        b.stmt(vec("v")[k], LIN_VEL, [(Rr[j][k], u[j]) for j in range(3)])
    return b.program(list(OUTPUTS))


def unit(robot) -> UnitSpec:
    return UnitSpec("velocity", inputs(robot), OUTPUTS, CARRY, CARRY_FMT,
                    [link_program(robot, i) for i in range(robot.n)], list(range(robot.n)))
