"""Pose unit model: link i's world rotation and origin (and, if needed, its relative rotation).

RTL: hw/dataflow/pose.py. Inputs per link: s = sin q_i, c = cos q_i (TRIG). Carried: the previous
link's world pose R_prev (ROT), p_prev (POS); for the base link they are the identity and zero,
folded into its program. With K = skew(axis_i) and Rodrigues' formula
R_rel = R_parent (I + s K + (1 - c) K^2) = R_parent (I + K^2) + s R_parent K - c R_parent K^2,
so each entry of R_rel is a constant plus constant multiples of s and c:

    Rr = R_parent(I+K^2) + s A + c B        (ROT)
    R  = R_prev Rr                          (ROT)
    p  = p_prev + R_prev p_parent           (POS)

Axis-aligned robots (`rotation_aliases`: every joint axis along an axis of its frame and every
fixed rotation a signed permutation, as for the Panda and the UR arms, whose URDF constants are
within EXACT of 0 or +-1): every entry of R_rel is 0, +-1, +-s or +-c (the very value the
general statement would compute from the quantised constants), so R_rel is never computed: the
units that need it (here, velocity,
acceleration, torque) multiply by s and c directly, zero entries cost nothing, and the stream
carries s, c instead of nine words (`rotation_words`). Other robots compute and send Rr.
"""
import numpy as np

from golden.fixed.datapath.formats import POS, ROT, TRIG
from golden.fixed.datapath.program import UnitBuilder, UnitSpec
from golden.fixed.datapath.symbols import flat, mat, vec
from golden.tsctc import skew

INPUTS = {"s": TRIG, "c": TRIG}
CARRY = {**dict(zip(flat(mat("Rprev")), flat(mat("R")))), **dict(zip(vec("pprev"), vec("p")))}
CARRY_FMT = {**{x: ROT for x in flat(mat("Rprev"))}, **{x: POS for x in vec("pprev")}}
# A URDF rotation constant within 1/64 lsb of ROT of 0 or +-1 is taken as that value: the UR
# files write pi/2 with 11 digits (entries 4.9e-12 off), far below what the formats resolve.
EXACT = ROT.lsb / 64


def _rodrigues(robot, i):
    """R_rel of link i = bias + A sin q + B cos q (3x3 constants each)."""
    K = skew(np.asarray(robot.axis[i], dtype=float))
    Rp = robot.R_parent[i]
    return Rp @ (np.eye(3) + K @ K), Rp @ K, -(Rp @ K @ K)


def rotation_aliases(robot):
    """Per link {Rr_jk: ((+-1, 's' | 'c' | None), ...)}, each entry of R_rel as a signed s, c or
    1 (empty: zero), if that holds for every entry of every link; else None."""
    Rr = mat("Rr")
    links = []
    for i in range(robot.n):
        bias, A, Bm = _rodrigues(robot, i)
        link = {}
        for j in range(3):
            for k in range(3):
                parts = [(v, w) for v, w in ((bias[j, k], None), (A[j, k], "s"), (Bm[j, k], "c"))
                         if abs(v) > EXACT]
                if len(parts) > 1 or any(abs(abs(v) - 1.0) > EXACT for v, _ in parts):
                    return None
                link[Rr[j][k]] = tuple((float(np.sign(v)), w) for v, w in parts)
        links.append(link)
    return links


def rotation_words(robot) -> dict:
    """{word: format} that carry a link's relative rotation on the streams for this robot."""
    if rotation_aliases(robot) is not None:
        return dict(INPUTS)
    return {x: ROT for x in flat(mat("Rr"))}


def rotation_of_link(robot, i) -> dict:
    """Aliases for UnitBuilder: link i's R_rel entries in terms of s, c (empty if Rr is sent)."""
    aliases = rotation_aliases(robot)
    return aliases[i] if aliases is not None else {}


def outputs(robot) -> dict:
    words = {} if rotation_aliases(robot) is not None else rotation_words(robot)
    return {**words, **{x: ROT for x in flat(mat("R"))}, **{x: POS for x in vec("p")}}


def link_program(robot, i):
    bias, A, Bm = _rodrigues(robot, i)
    r = robot.p_parent[i]
    known = {}
    if i == 0:
        known = {**{x: float(j == k) for j, row in enumerate(mat("Rprev"))
                    for k, x in enumerate(row)}, **{x: 0.0 for x in vec("pprev")}}
    b = UnitBuilder({**INPUTS, **CARRY_FMT}, known, rotation_of_link(robot, i))
    Rr, R, Rprev, pprev = mat("Rr"), mat("R"), mat("Rprev"), vec("pprev")
    if rotation_aliases(robot) is None:
        for j in range(3):
            for k in range(3):
                b.stmt(Rr[j][k], ROT, [(bias[j, k], 1.0), ("s", A[j, k]), ("c", Bm[j, k])])
    for j in range(3):
        b.stmt(vec("p")[j], POS, [(pprev[j], 1.0)] + [(Rprev[j][l], r[l]) for l in range(3)])
    for j in range(3):
        for k in range(3):
            b.stmt(R[j][k], ROT, [(Rprev[j][l], Rr[l][k]) for l in range(3)])
    return b.program(list(outputs(robot)))


def unit(robot) -> UnitSpec:
    return UnitSpec("pose", INPUTS, outputs(robot), CARRY, CARRY_FMT,
                    [link_program(robot, i) for i in range(robot.n)], list(range(robot.n)))
