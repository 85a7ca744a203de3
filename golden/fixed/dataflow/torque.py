"""Torque unit model: the backward pass, tip to base, giving h_i = RNEA(q, dq, 0)_i.

RTL: hw/dataflow/torque.py. Links arrive in reverse order (n-1 .. 0) from the line buffer. Inputs:
R_rel (pose.rotation_words), the link's own force f and moment m (FORCE, MOMENT). Carried: fc, mc,
the child's force/moment already expressed in this link's frame (zero for the tip link, folded):

    h   = axis . (m + mc)                     (TORQUE)
    fcn = Rr (f + fc)                         (FORCE, sent to the parent)
    mcn = Rr (m + mc) + r x fcn               (MOMENT, sent to the parent)
"""
from golden.fixed.dataflow import pose
from golden.fixed.datapath.formats import FORCE, MOMENT, TORQUE
from golden.fixed.datapath.program import UnitBuilder, UnitSpec, cross
from golden.fixed.datapath.symbols import mat, vec


def inputs(robot):
    return {**pose.rotation_words(robot), **{x: FORCE for x in vec("f")},
            **{x: MOMENT for x in vec("m")}}


OUTPUTS = {"h": TORQUE}
CARRY = {**dict(zip(vec("fc"), vec("fcn"))), **dict(zip(vec("mc"), vec("mcn")))}
CARRY_FMT = {**{x: FORCE for x in vec("fc")}, **{x: MOMENT for x in vec("mc")}}


def link_program(robot, i):
    axis, r = robot.axis[i], robot.p_parent[i]
    known = {x: 0.0 for x in CARRY_FMT} if i == robot.n - 1 else {}
    b = UnitBuilder({**inputs(robot), **CARRY_FMT}, known, pose.rotation_of_link(robot, i))
    Rr, f, m, fc, mc, fcn = mat("Rr"), vec("f"), vec("m"), vec("fc"), vec("mc"), vec("fcn")
    b.stmt("h", TORQUE, [(m[k], axis[k]) for k in range(3)] + [(mc[k], axis[k]) for k in range(3)])
    for j in range(3):
        b.stmt(fcn[j], FORCE, [(Rr[j][k], f[k]) for k in range(3)]
               + [(Rr[j][k], fc[k]) for k in range(3)])
    rxf = cross(list(r), fcn)
    for j in range(3):
        b.stmt(vec("mcn")[j], MOMENT, [(Rr[j][k], m[k]) for k in range(3)]
               + [(Rr[j][k], mc[k]) for k in range(3)] + rxf[j])
    needed = list(OUTPUTS) + (list(CARRY.values()) if i > 0 else [])
    return b.program(needed)


def unit(robot) -> UnitSpec:
    order = list(reversed(range(robot.n)))
    return UnitSpec("torque", inputs(robot), OUTPUTS, CARRY, CARRY_FMT,
                    [link_program(robot, i) for i in order], order)
