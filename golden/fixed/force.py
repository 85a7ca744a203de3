"""Force unit model: link i's net force and moment (about its origin, its frame), with gravity.

RTL: hw/force.py. Inputs: the link's world rotation R (ROT), v, w, a, dw. Constants per link:
mass m, mc = m * com, inertia about the origin I_o = I_c - m [c]x^2, g_up = -gravity (the base
accelerates upwards at g: the RNEA gravity trick):

    ag = a + R^T g_up                        (LIN_ACC)
    L  = m v + w x mc                        (MOMENTUM,  = m (v + w x c))
    H  = I_o w + mc x v                      (ANG_MOMENTUM)
    f  = m ag + dw x mc + w x L              (FORCE)
    n  = I_o dw + mc x ag + w x H + v x L    (MOMENT)
"""
import numpy as np

from golden.fixed.formats import (ANG_ACC, ANG_MOMENTUM, ANG_VEL, FORCE, LIN_ACC, LIN_VEL,
                                  MOMENT, MOMENTUM, ROT)
from golden.fixed.program import UnitBuilder, UnitSpec, cross
from golden.fixed.symbols import flat, mat, vec

INPUTS = {**{x: ROT for x in flat(mat("R"))}, **{x: LIN_VEL for x in vec("v")},
          **{x: ANG_VEL for x in vec("w")}, **{x: LIN_ACC for x in vec("a")},
          **{x: ANG_ACC for x in vec("dw")}}
OUTPUTS = {**{x: FORCE for x in vec("f")}, **{x: MOMENT for x in vec("m")}}


def _skew(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]], dtype=float)


def link_program(robot, i):
    mass, c = float(robot.mass[i]), robot.com[i]
    Io = robot.inertia[i] - mass * (_skew(c) @ _skew(c))
    mc = list(mass * c)
    g_up = -robot.gravity
    b = UnitBuilder(INPUTS)
    R, v, w, a, dw = mat("R"), vec("v"), vec("w"), vec("a"), vec("dw")
    ag, L, H = vec("ag"), vec("L"), vec("H")
    for k in range(3):
        b.stmt(ag[k], LIN_ACC, [(a[k], 1.0)] + [(R[j][k], g_up[j]) for j in range(3)])
    wxmc, mcxv = cross(w, mc), cross(mc, v)
    for k in range(3):
        b.stmt(L[k], MOMENTUM, [(v[k], mass)] + wxmc[k])
    for k in range(3):
        b.stmt(H[k], ANG_MOMENTUM, [(w[j], Io[k, j]) for j in range(3)] + mcxv[k])
    dwxmc, wxL = cross(dw, mc), cross(w, L)
    for k in range(3):
        b.stmt(vec("f")[k], FORCE, [(ag[k], mass)] + dwxmc[k] + wxL[k])
    mcxag, wxH, vxL = cross(mc, ag), cross(w, H), cross(v, L)
    for k in range(3):
        b.stmt(vec("m")[k], MOMENT, [(dw[j], Io[k, j]) for j in range(3)]
               + mcxag[k] + wxH[k] + vxL[k])
    return b.program(list(OUTPUTS))


def unit(robot) -> UnitSpec:
    return UnitSpec("force", INPUTS, OUTPUTS, {}, {},
                    [link_program(robot, i) for i in range(robot.n)], list(range(robot.n)))
