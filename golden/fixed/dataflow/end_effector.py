"""End-effector unit model: FK, twist dx and dJdq of the end-effector frame, world axes.

RTL: hw/dataflow/end_effector.py. Runs once per step, on the last link: inputs its world R (ROT), p
(POS), v, w, a, dw (link frame). Constants: the end-effector frame (R_ee, p_ee = r) in the
last link's frame:

    P    = p + R r                             (POS)     end-effector origin
    Ree  = R R_ee                              (ROT)
    vpt  = v + w x r                           (LIN_VEL) origin velocity, link axes
    dx   = (R vpt ; R w)                       (LIN_VEL ; ANG_VEL)
    apt  = a + dw x r + w x vpt                (LIN_ACC) classical acceleration, link axes
    dJdq = (R apt ; R dw)                      (LIN_ACC ; ANG_ACC)
"""
from golden.fixed.datapath.formats import ANG_ACC, ANG_VEL, LIN_ACC, LIN_VEL, POS, ROT
from golden.fixed.datapath.program import UnitBuilder, UnitSpec, cross
from golden.fixed.datapath.symbols import flat, mat, vec

INPUTS = {**{x: ROT for x in flat(mat("R"))}, **{x: POS for x in vec("p")},
          **{x: LIN_VEL for x in vec("v")}, **{x: ANG_VEL for x in vec("w")},
          **{x: LIN_ACC for x in vec("a")}, **{x: ANG_ACC for x in vec("dw")}}
OUTPUTS = {**{x: POS for x in vec("P")}, **{x: ROT for x in flat(mat("Ree"))},
           **{x: LIN_VEL for x in vec("dxl")}, **{x: ANG_VEL for x in vec("dxa")},
           **{x: LIN_ACC for x in vec("dJl")}, **{x: ANG_ACC for x in vec("dJa")}}


def program(robot):
    r, Ree = list(robot.p_ee), robot.R_ee
    b = UnitBuilder(INPUTS)
    R, p, v, w, a, dw = mat("R"), vec("p"), vec("v"), vec("w"), vec("a"), vec("dw")
    vpt, apt = vec("vpt"), vec("apt")
    for j in range(3):
        b.stmt(vec("P")[j], POS, [(p[j], 1.0)] + [(R[j][l], r[l]) for l in range(3)])
    for j in range(3):
        for k in range(3):
            b.stmt(mat("Ree")[j][k], ROT, [(R[j][l], Ree[l, k]) for l in range(3)])
    wxr = cross(w, r)
    for k in range(3):
        b.stmt(vpt[k], LIN_VEL, [(v[k], 1.0)] + wxr[k])
    for j in range(3):
        b.stmt(vec("dxa")[j], ANG_VEL, [(R[j][k], w[k]) for k in range(3)])
        b.stmt(vec("dJa")[j], ANG_ACC, [(R[j][k], dw[k]) for k in range(3)])
    for j in range(3):
        b.stmt(vec("dxl")[j], LIN_VEL, [(R[j][k], vpt[k]) for k in range(3)])
    dwxr, wxv = cross(dw, r), cross(w, vpt)
    for k in range(3):
        b.stmt(apt[k], LIN_ACC, [(a[k], 1.0)] + dwxr[k] + wxv[k])
    for j in range(3):
        b.stmt(vec("dJl")[j], LIN_ACC, [(R[j][k], apt[k]) for k in range(3)])
    return b.program(list(OUTPUTS))


def unit(robot) -> UnitSpec:
    return UnitSpec("end_effector", INPUTS, OUTPUTS, {}, {}, [program(robot)], [robot.n - 1])
