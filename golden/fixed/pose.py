"""Pose unit model: link i's rotation relative to its parent, world rotation and origin.

RTL: hw/pose.py. Inputs per link: s = sin q_i, c = cos q_i (TRIG). Carried: the previous
link's world pose R_prev (ROT), p_prev (POS); for the base link they are the identity and zero,
folded into its program. With K = skew(axis_i) and Rodrigues' formula
R_rel = R_parent (I + s K + (1 - c) K^2) = R_parent (I + K^2) + s R_parent K - c R_parent K^2,
so each entry is one bias plus two constant multiplies (zero constants dropped: an axis-aligned
joint needs far fewer):

    Rr = R_parent(I+K^2) + s A + c B        (ROT)
    R  = R_prev Rr                          (ROT)
    p  = p_prev + R_prev p_parent           (POS)
"""
import numpy as np

from golden.fixed.formats import POS, ROT, TRIG
from golden.fixed.program import UnitBuilder, UnitSpec
from golden.fixed.symbols import flat, mat, vec

INPUTS = {"s": TRIG, "c": TRIG}
OUTPUTS = {**{x: ROT for x in flat(mat("Rr"))}, **{x: ROT for x in flat(mat("R"))},
           **{x: POS for x in vec("p")}}
CARRY = {**dict(zip(flat(mat("Rprev")), flat(mat("R")))), **dict(zip(vec("pprev"), vec("p")))}
CARRY_FMT = {**{x: ROT for x in flat(mat("Rprev"))}, **{x: POS for x in vec("pprev")}}


def _skew(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]], dtype=float)


def link_program(robot, i):
    K = _skew(robot.axis[i])
    Rp, r = robot.R_parent[i], robot.p_parent[i]
    bias, A, Bm = Rp @ (np.eye(3) + K @ K), Rp @ K, -(Rp @ K @ K)
    known = {}
    if i == 0:
        known = {**{x: float(j == k) for j, row in enumerate(mat("Rprev"))
                    for k, x in enumerate(row)}, **{x: 0.0 for x in vec("pprev")}}
    b = UnitBuilder({**INPUTS, **CARRY_FMT}, known)
    Rr, R, Rprev, pprev = mat("Rr"), mat("R"), mat("Rprev"), vec("pprev")
    for j in range(3):
        for k in range(3):
            b.stmt(Rr[j][k], ROT, [(bias[j, k], 1.0), ("s", A[j, k]), ("c", Bm[j, k])])
    for j in range(3):
        b.stmt(vec("p")[j], POS, [(pprev[j], 1.0)] + [(Rprev[j][l], r[l]) for l in range(3)])
    for j in range(3):
        for k in range(3):
            b.stmt(R[j][k], ROT, [(Rprev[j][l], Rr[l][k]) for l in range(3)])
    return b.program(list(OUTPUTS))


def unit(robot) -> UnitSpec:
    return UnitSpec("pose", INPUTS, OUTPUTS, CARRY, CARRY_FMT,
                    [link_program(robot, i) for i in range(robot.n)], list(range(robot.n)))
