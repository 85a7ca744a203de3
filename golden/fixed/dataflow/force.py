"""Force unit model: link i's net force and moment (about its origin, its frame), with gravity.

RTL: hw/dataflow/force.py. Inputs: the link's world rotation R (ROT), v, w, a, dw (a is the spatial
acceleration of the link origin, as in golden.tsctc.link_pass) and its momenta L, Hc (computed
by the acceleration unit, which sees v and w first and has constant lanes to spare). Constants
per link: mass m, centre of mass c, mc = m * c, inertia I_c about the centre of mass, g_up =
-gravity (the base accelerates upwards at g: the RNEA gravity trick). Newton and Euler about the
centre of mass, the moment then moved to the origin (60 multiplies a link with the momenta,
against 72 for the spatial form about the origin):

    ag  = a + R^T g_up                       (LIN_ACC)
    f   = m ag + dw x mc + w x L             (FORCE,     = m * centre-of-mass acceleration)
    n   = I_c dw + w x Hc + c x f            (MOMENT, about the origin)
"""
from golden.fixed.datapath.formats import (ANG_ACC, ANG_MOMENTUM, ANG_VEL, FORCE, LIN_ACC, LIN_VEL,
                                  MOMENT, MOMENTUM, ROT)
from golden.fixed.datapath.program import UnitBuilder, UnitSpec, cross
from golden.fixed.datapath.symbols import flat, mat, vec

INPUTS = {**{x: ROT for x in flat(mat("R"))}, **{x: LIN_VEL for x in vec("v")},
          **{x: ANG_VEL for x in vec("w")}, **{x: LIN_ACC for x in vec("a")},
          **{x: ANG_ACC for x in vec("dw")}, **{x: MOMENTUM for x in vec("L")},
          **{x: ANG_MOMENTUM for x in vec("Hc")}}
OUTPUTS = {**{x: FORCE for x in vec("f")}, **{x: MOMENT for x in vec("m")}}


def link_program(robot, i):
    mass, c = float(robot.mass[i]), list(robot.com[i])
    Ic = robot.inertia[i]
    mc = list(mass * robot.com[i])
    g_up = -robot.gravity
    b = UnitBuilder(INPUTS)
    R, v, w, a, dw = mat("R"), vec("v"), vec("w"), vec("a"), vec("dw")
    ag, L, Hc, f = vec("ag"), vec("L"), vec("Hc"), vec("f")
    for k in range(3):
        b.stmt(ag[k], LIN_ACC, [(a[k], 1.0)] + [(R[j][k], g_up[j]) for j in range(3)])
    dwxmc, wxL = cross(dw, mc), cross(w, L)
    for k in range(3):
        b.stmt(f[k], FORCE, [(ag[k], mass)] + dwxmc[k] + wxL[k])
    wxHc, cxf = cross(w, Hc), cross(c, f)
    for k in range(3):
        b.stmt(vec("m")[k], MOMENT, [(dw[j], Ic[k, j]) for j in range(3)] + wxHc[k] + cxf[k])
    return b.program(list(OUTPUTS))


def unit(robot) -> UnitSpec:
    return UnitSpec("force", INPUTS, OUTPUTS, {}, {},
                    [link_program(robot, i) for i in range(robot.n)], list(range(robot.n)))
