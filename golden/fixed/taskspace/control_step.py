"""Bit-accurate model of the task-space chain (the accelerator's yellow blocks) as programs.

The chain is written once, here, as statements of golden.fixed.datapath.program (rounded sums of
products, and reciprocals as their own operation), exactly like the dataflow units: the model
runs the programs (`execute`), the RTL (hw/taskspace/control_step.py) schedules the very same
programs onto its multiply-accumulate and reciprocal lanes. Multiply counts come from the programs.
The statements split into programs on the same registers: program 0 (FULL) needs only the link
poses (and the damping, targets, dq, gains), so it runs while the dataflow part still computes
velocities, forces and h; a gated step runs its segments instead (SEGMENTS); the tail reads what
they left plus dx, dJdq and h. A FULL step's tail is one program (TAIL + law); a gated step's is
split at h (TAIL_EE + law on dx, dJdq, TAIL_H + law on h), so that only h's part follows h.

    group          statements                                   inputs
    jacobian       p_ee, R_ee; z_i (joint axes, world), J       link R, p
    mass_matrix    M (n x n) by composite bodies                link R, p; z
    ldlt_m         M = L D L^T, 1/D by the reciprocal unit      M
    project        Y = L^-1 J^T, Z = D^-1 Y, A = Z^T Y + damping^2 I,
                   G = Z^T L^-1 = J M^-1
    ldlt_a         A = L_A D_A L_A^T, 1/D_A
    lambda         Lambda = L_A^-T D_A^-1 L_A^-1 (explicit: the gate reuses it)
    bias_force     v = G h - dJdq, hx = Lambda v
    control_law    e_p, e_o, de, u = ddx_d + Kp e + Kv de; F = Lambda (u + v) (paper) or
                   Lambda (u - dJdq) (joint-bias); split tail, paper: F = Lambda u + hx
    torque         tau = J^T F (+ h, joint-bias) + Kn null-space term; split tail:
                   c = J^T (Lambda u or F) + Kn term before h, tau = c + J^T hx or c + h
                   (then the output stage)

Output stage (after the program, hw/taskspace/output.py's `OutputStage`): tau clamped to
+-tau_max (FLAG_TAU_CLAMPED), FLAG_NEAR_SINGULAR when max_k Lambda_kk > LAMBDA_SINGULAR, FLAG_PIVOT
when a reciprocal saw a pivot <= 0, FLAG_OVERFLOW when a statement saturated.

Arithmetic (golden/fixed/datapath/program.py): every result is an exact sum of products rounded ONCE
to its format (round half up), then saturated to its width with a flag. Robot constants (masses,
first moments, inertias about the joint origins, axes) are IMM_BITS-bit immediates at the finest
binary point that fits. Joint axes along +-e_k make z_i a signed column of R_i (an alias: no
statement), and J's angular rows are z itself (in ROT).

Singular poses: the program always adds damping^2 I (DAMPING register, default 0.01), so
Lambda <= 1/damping^2 stays inside LAMBDA's range; reciprocals are in floating form
(golden.fixed.datapath.program: mantissa and exponent in one register, never saturating), and a
pivot <= 0 is taken as one LSB (FLAG_PIVOT).
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from golden.fixed.datapath.formats import (ANG_ACC, ANG_VEL, FLAG_NEAR_SINGULAR, FLAG_OVERFLOW,
                                  FLAG_PIVOT, FLAG_RATE_LIMITED, FLAG_TAU_CLAMPED, IMM_BITS,
                                  JACOBIAN, JOINT_VEL, LIN_ACC, LIN_VEL, POS, ROT, TORQUE,
                                  QFormat)
from golden.fixed.taskspace import gate
from golden.fixed.datapath.program import Program, UnitBuilder, UnitSpec, cross, execute

# ---- task-space formats (signed; `width` bits, `frac` fraction bits) ------------------------


def _f(name, width, frac, unit, why):
    return QFormat(name=name, frac=frac, unit=unit, why=why, width=width)


# The "why" strings quote maxima measured over random states of the Panda and the UR10 (the
# widest ranges of the supported arms); docs/NUMERICS.md shows the peaks of its own study.
MOMENT1 = _f("ts_first_moment", 48, 41, "kg m",
             "composite first moment about p_k, m r and mc d (Panda 6, UR10 13)")
IWORLD = _f("ts_inertia", 48, 41, "kg m^2",
            "R_k I_k^o: link inertia about its joint origin, rotated to world (one side)")
COMP_INERTIA = _f("ts_comp_inertia", 48, 41, "kg m^2",
                  "composite inertia about p_k, world (Panda 4.4, UR10 11.4)")
MOMENTUM = _f("ts_momentum", 48, 41, "kg m or kg m^2",
              "L_k = z_k x sigma_k, H_k = C_k z_k, H_k + (p_k - p_j) x L_k")
MASS_TS = _f("ts_mass", 35, 30, "kg m^2",
             "M and its LDL^T unscaled columns E (Panda 3.7, UR10 11.4)")
L_M = _f("ts_ldl_m", 35, 31, "", "unit lower factor of M (<= 2.9)")
Y_J = _f("ts_y", 35, 31, "m or 1", "Y = L^-1 J^T (<= 2.9)")
Z_J = _f("ts_z", 48, 36, "", "Z = D^-1 Y (Panda 155, UR10 1.9e3)")
A_TS = _f("ts_lambda_inv", 48, 36, "1/kg",
          "A = J M^-1 J^T + damping^2 I and its LDL^T columns (Panda 151, UR10 1.9e3)")
L_A = _f("ts_ldl_a", 43, 33, "", "unit lower factor of A (<= 255 near singularities)")
LINV = _f("ts_linv", 35, 23, "", "L_A^-1 (Panda 207, UR10 1.3e3 near singularities)")
W_TS = _f("ts_dlinv", 48, 24, "kg", "D_A^-1 L_A^-1 (<= 1/damping^2 * max L_A^-1)")
LAMBDA = _f("ts_lambda", 48, 32, "kg or kg m", "Lambda = A^-1 (<= 1/damping^2)")
G_M = _f("ts_jminv", 48, 34, "1/(kg m)",
         "G = J M^-1 (poses only; the tail's g = G h; Panda 155, UR10 1.9e3)")
GDQ_TS = _f("ts_jminv_dq", 48, 32, "1/(kg m s)",
            "G dq (null-space damping: Jbar^T dq = Lambda G dq)")
BIAS_ACC = _f("ts_bias_acc", 48, 24, "m/s^2 or rad/s^2",
              "v = G h - dJdq (hx = Lambda v) and w = u + v (F = Lambda w)")
ORI_ERR = _f("ts_ori_err", 32, 30, "rad", "orientation error e_o = 1/2 sum R_i x R_d,i")
GAIN = _f("ts_gain", 32, 19, "1/s^2 or 1/s", "gains kp, kv per task axis (<= 4096)")
U_TS = _f("ts_u", 35, 24, "m/s^2", "u = ddx_d + kp e + kv de (commanded acceleration)")
PDQ_TS = _f("ts_jbar_dq", 48, 32, "m/s or rad/s",
            "Jbar^T dq = P dq (null-space damping; P = Lambda J M^-1)")
JPDQ_TS = _f("ts_null_dq", 48, 32, "rad/s", "J^T Jbar^T dq (null-space damping)")
FORCE_TS = _f("ts_force", 48, 24, "N or N m",
              "hx, Lu = Lambda u and F = Lu + hx (<= 1/damping^2 * |u|)")
TAU_PART = _f("ts_tau_part", 48, 24, "N m",
              "c = J^T Lu (or J^T F) + Kn (J^T Jbar^T dq - dq): tau's part known before h")
DAMPING = _f("ts_damping", 32, 30, "", "damping (register); damping^2 is added in A_TS")
# The register words the driver writes and the hardware accepts (hw/host/registers.py: the bus
# slave saturates a word outside them and sets STATUS.CONFIG_SAT): gains >= 0, damping in [0, 1).
GAIN_WORDS = (0, GAIN.max_int)
DAMPING_WORDS = (0, (1 << DAMPING.frac) - 1)

TS_FORMATS = {f.name: f for f in (MOMENT1, IWORLD, COMP_INERTIA, MOMENTUM, MASS_TS, L_M,
                                  Y_J, Z_J, A_TS, L_A, LINV, W_TS, LAMBDA, G_M, GDQ_TS, BIAS_ACC,
                                  ORI_ERR, GAIN, U_TS, PDQ_TS, JPDQ_TS, FORCE_TS, TAU_PART,
                                  DAMPING)}
# Inputs of the control law taken in the dataflow's formats: p_d POS, R_d ROT, dx_d
# LIN_VEL;ANG_VEL, ddx_d LIN_ACC;ANG_ACC (what the trajectory unit produces). tau: TORQUE.

TASK_AXES = 6                  # rows of J: linear x, y, z; angular x, y, z (world axes)
DEFAULT_DAMPING = 0.01
LAMBDA_SINGULAR = 100.0        # max_k Lambda_kk above this: FLAG_NEAR_SINGULAR (Panda: regular
                               # poses, sigma_min(J) >= 0.05, stay below 80; docs/NUMERICS.md)
# (FLAG_PIVOT, FLAG_NEAR_SINGULAR, FLAG_TAU_CLAMPED live with the other flags in formats.py.)

GROUPS = ("axes", "jacobian", "moments", "mass_matrix", "gravity", "ldlt_m", "project",
          "ldlt_a", "lambda", "bias_force", "control_law", "torque")
LAWS = ("paper", "joint-bias")    # program TAIL + index: the tail of each control law
# The approximation gate's matrix groups (paper Sec. 4.3) and the statement groups each one
# recomputes; a skipped group leaves its registers as the last update wrote them. J's angular
# rows are columns of the link rotations (or "axes" statements): current every step.
GATED = dict(zip(gate.GROUP_NAMES, (("jacobian",), ("mass_matrix", "ldlt_m"),
                                     ("project", "ldlt_a", "lambda"))))
# Programs of the unit, in meta.link order: program 0 is the whole poses-time chain in one
# schedule (a step that updates every group); a gated step runs "always", the updated
# groups' segments and "post" (what reads a gated group but must follow dq) instead; then
# the law's tail: TAIL + law in one item when the dataflow's result is complete, or TAIL_EE +
# law as soon as its end-effector words (dx, dJdq) are, then TAIL_H + law once h is (the same
# statements either way, so the same values: only h's part then follows h).
SEGMENTS = ("always", *GATED, "post")
FULL, TAIL = 0, 1 + len(SEGMENTS)
TAIL_EE = TAIL + len(LAWS)
TAIL_H = TAIL_EE + len(LAWS)


# ---- register names (shared with the RTL's stream fields) ----------------------------------

def link_R(i):
    return [[f"R{i}_{r}{c}" for c in range(3)] for r in range(3)]


def link_p(i):
    return [f"p{i}_{k}" for k in range(3)]


def _v(name, k):
    return [f"{name}_{j}" for j in range(k)]


def _m(name, rows, cols):
    return [[f"{name}_{r}_{c}" for c in range(cols)] for r in range(rows)]


TWIST = (LIN_VEL,) * 3 + (ANG_VEL,) * 3
ACCEL = (LIN_ACC,) * 3 + (ANG_ACC,) * 3


def pose_inputs(n) -> dict:
    """{register: QFormat} of the link poses and the damping."""
    f = {}
    for i in range(n):
        f.update({x: ROT for row in link_R(i) for x in row})
        f.update({x: POS for x in link_p(i)})
    f["damping"] = DAMPING
    return f


def late_inputs(n) -> dict:
    """{register: QFormat} of the tail's inputs: the step's targets (they may come from the
    trajectory unit, later than the link poses) and what arrives with the dataflow's result:
    dx, dJdq, h."""
    f = {x: POS for x in _v("pd", 3)}
    f.update({x: ROT for row in _m("Rd", 3, 3) for x in row})
    f.update(dict(zip(_v("dxd", 6), TWIST)))
    f.update(dict(zip(_v("ddxd", 6), ACCEL)))
    f.update(dict(zip(_v("dx", 6), TWIST)))
    f.update(dict(zip(_v("dJ", 6), ACCEL)))
    f.update({x: TORQUE for x in _v("h", n)})
    return f


def early_inputs(n) -> dict:
    """{register: QFormat} of program 0's inputs (item 0): the link poses, the damping, and
    what came with the state (the clamped dq) or sits in registers (gains, kn)."""
    f = pose_inputs(n)
    f.update({x: GAIN for x in _v("kp", 6) + _v("kv", 6)})
    f.update({x: JOINT_VEL for x in _v("dq", n)})
    f["kn"] = GAIN
    return f


def input_formats(n) -> dict:
    """{register: QFormat} of the program's inputs, in stream order: program 0's
    (early_inputs), then the tail's (late_inputs)."""
    return {**early_inputs(n), **late_inputs(n)}


def _axis_kind(axis):
    """(k, sign) if axis is +-e_k exactly (a column select), else None."""
    nz = np.flatnonzero(np.abs(axis) > 0)
    if len(nz) == 1 and abs(abs(axis[nz[0]]) - 1.0) == 0.0:
        return int(nz[0]), int(np.sign(axis[nz[0]]))
    return None


# ---- the program, group by group ----------------------------------------------------------

class _Builder:
    """A UnitBuilder that records the group of every statement, and the LDL^T group (used by
    the chain twice, and alone by the tests)."""

    def __init__(self, inputs):
        self.b = UnitBuilder(inputs)
        self.group_of = {}
        self.group = "?"

    def S(self, dst, fmt, products, halve=0):
        self.b.stmt(dst, fmt, products, halve)
        self.group_of[dst] = self.group
        return dst

    lane = None                 # the reciprocal unit's input format (None: the operand's)

    def R(self, dst, src):
        self.b.recip(dst, src, self.lane)
        self.group_of[dst] = self.group
        return dst

    def ldlt(self, name, A, size, fmt_a, fmt_l):
        """Left-looking LDL^T (no square roots): E_ij = A_ij - sum_{k<j} E_ik L_jk (i >= j),
        r_j = 1/E_jj (reciprocal unit), L_ij = E_ij r_j (i > j). Returns (L, r)."""
        self.group = f"ldlt_{name}"
        E = [[None] * size for _ in range(size)]
        L = [[None] * size for _ in range(size)]
        r = [None] * size
        for j in range(size):
            for i in range(j, size):
                E[i][j] = self.S(f"E{name}_{i}_{j}", fmt_a, [(A[i][j], 1.0)]
                                 + [(E[i][k], L[j][k], -1) for k in range(j)])
            r[j] = self.R(f"r{name}_{j}", E[j][j])
            for i in range(j + 1, size):
                L[i][j] = self.S(f"L{name}_{i}_{j}", fmt_l, [(E[i][j], r[j])])
        return L, r


class _Chain(_Builder):
    """Builds the task-space program; each method is one group (the table above)."""

    def __init__(self, robot, law="paper", split=False):
        super().__init__(input_formats(robot.n))
        if law not in LAWS:
            raise ValueError(f"law must be one of {LAWS}, got {law!r}")
        self.robot = robot
        self.n = robot.n
        self.law = law
        self.split = split        # the tail as two programs, before and after h (TAIL_EE)

    def jacobian(self):
        """z_i = R_i axis_i (alias of a signed column when axis_i = +-e_k); J_lin,i = z_i x
        (p_ee - p_i); J_ang,i = z_i."""
        self.group = "axes"
        n = self.n
        pe, Re = self.end_effector_pose()
        self.pe, self.Re = pe, Re
        self.z = [_v(f"z{i}", 3) for i in range(n)]
        for i in range(n):
            R, kind = link_R(i), _axis_kind(self.robot.axis[i])
            for r in range(3):
                if kind is not None:
                    self.b.aliases[self.z[i][r]] = ((float(kind[1]), R[r][kind[0]]),)
                else:
                    self.S(self.z[i][r], ROT,
                           [(R[r][c], float(self.robot.axis[i][c])) for c in range(3)])
        self.group = "jacobian"
        self.J = [[None] * n for _ in range(6)]
        for i in range(n):
            d = [self.S(f"d{i}_{k}", POS, [(pe[k], 1.0), (link_p(i)[k], 1.0, -1)])
                 for k in range(3)]
            for a, prods in enumerate(cross(self.z[i], d)):
                self.J[a][i] = self.S(f"J_{a}_{i}", JACOBIAN, prods)
            for a in range(3):
                self.J[3 + a][i] = self.z[i][a]

    def end_effector_pose(self):
        """p_ee = p + R r, R_ee = R R_e of the last link (the end-effector unit's statements,
        golden/fixed/dataflow/end_effector.py, so the same words): from the poses alone, so the
        Jacobian need not wait for the end-effector unit."""
        last, r, Rt = self.n - 1, list(self.robot.p_ee), self.robot.R_ee
        R, p = link_R(last), link_p(last)
        pe = [self.S(f"pe_{j}", POS, [(p[j], 1.0)] + [(R[j][k], float(r[k])) for k in range(3)])
              for j in range(3)]
        Re = [[self.S(f"Re_{j}_{k}", ROT, [(R[j][m], float(Rt[m, k])) for m in range(3)])
               for k in range(3)] for j in range(3)]
        return pe, Re

    def mass_matrix(self):
        """Composite rigid bodies about the joint origins, tip to base (no world-origin moments:
        every lever is a short difference). For body k = links k..n-1 about p_k:
            RI_k    = R_k I_k^o            (I_k^o: link inertia about its joint origin)
            sigma_k = R_k (m c)_k + t_k,   t_k = mc_{k+1} d_k + sigma_{k+1}, d_k = p_{k+1} - p_k
            C_k     = RI_k R_k^T + C_{k+1} + (q_k . d_k) I - t_k d_k^T - d_k sigma_{k+1}^T,
                      q_k = mc_{k+1} d_k + 2 sigma_{k+1}  (the diagonal: sum_{e != a} q_e d_e)
            L_k = z_k x sigma_k,  H_k = C_k z_k
            M_jk = z_j . (H_k + (p_k - p_j) x L_k) = z_j . N_k + w_j . L_k, j < k, with
            N_k = H_k + p_k x L_k, w_j = p_j x z_j (M_kk = z_k . H_k), mirrored."""
        self.group = "mass_matrix"
        rb, n = self.robot, self.n
        sig = C = None
        sigma_of = [None] * n
        mc_next = 0.0
        self.Lk, self.Hk = [None] * n, [None] * n
        for k in reversed(range(n)):
            self.group = "mass_matrix"
            R, m, c = link_R(k), float(rb.mass[k]), np.asarray(rb.com[k], float)
            Io = np.asarray(rb.inertia[k], float) + m * (c @ c * np.eye(3) - np.outer(c, c))
            RI = [[self.S(f"RI{k}_{a}{e}", IWORLD, [(R[a][j], float(Io[j, e])) for j in range(3)])
                   for e in range(3)] for a in range(3)]
            own = [[(R[a][j], float(m * c[j])) for j in range(3)] for a in range(3)]
            self.group = "moments"          # sigma (and what it needs): g(q) reads it too
            if k < n - 1:
                d = [self.S(f"dk{k}_{a}", POS, [(link_p(k + 1)[a], 1.0), (link_p(k)[a], 1.0, -1)])
                     for a in range(3)]
                # t = md + sigma_{k+1}, q = md + 2 sigma_{k+1} (md = mc_{k+1} d): the shift
                # of C_{k+1} from p_{k+1} to p_k is then 2 products an entry.
                t = [self.S(f"t{k}_{a}", MOMENT1, [(d[a], mc_next), (sig[a], 1.0)])
                     for a in range(3)]
                new_sig = [self.S(f"sig{k}_{a}", MOMENT1, own[a] + [(t[a], 1.0)])
                           for a in range(3)]
                self.group = "mass_matrix"
                q = [self.S(f"q{k}_{a}", MOMENT1, [(d[a], mc_next), (sig[a], 2.0)])
                     for a in range(3)]
            else:
                new_sig = [self.S(f"sig{k}_{a}", MOMENT1, own[a]) for a in range(3)]
                self.group = "mass_matrix"
            new_C = {}
            for a in range(3):
                for bb in range(a, 3):
                    prods = [(RI[a][e], R[bb][e]) for e in range(3)]
                    if k < n - 1:
                        prods.append((C[a, bb], 1.0))
                        if a == bb:
                            prods += [(q[e], d[e]) for e in range(3) if e != a]
                        else:
                            prods += [(t[a], d[bb], -1), (d[a], sig[bb], -1)]
                    new_C[a, bb] = new_C[bb, a] = self.S(f"C{k}_{a}{bb}", COMP_INERTIA, prods)
            sig, C = new_sig, new_C
            sigma_of[k] = sig
            mc_next += m
            self.Lk[k] = [self.S(f"L{k}_{a}", MOMENTUM, pr)
                          for a, pr in enumerate(cross(self.z[k], sig))]
            self.Hk[k] = [self.S(f"H{k}_{a}", MOMENTUM,
                                 [(C[a, e], self.z[k][e]) for e in range(3)]) for a in range(3)]
        self.M = [[None] * n for _ in range(n)]
        self.sigma = sigma_of
        # Moments about the world origin make every entry a 6-term dot product: with
        # N_k = H_k + p_k x L_k and w_j = p_j x z_j,
        #   z_j . (H_k + (p_k - p_j) x L_k) = z_j . N_k + w_j . L_k.
        w = [[self.S(f"w{j}_{a}", MOMENTUM, pr) for a, pr in
              enumerate(cross(link_p(j), self.z[j]))] for j in range(n)]
        N = [[self.S(f"N{k}_{a}", MOMENTUM, [(self.Hk[k][a], 1.0)] + pr) for a, pr in
              enumerate(cross(link_p(k), self.Lk[k]))] if k else None for k in range(n)]
        for k in range(n):
            for j in range(k + 1):
                prods = [(self.z[j][a], self.Hk[k][a]) for a in range(3)]
                if j < k:
                    prods = ([(self.z[j][a], N[k][a]) for a in range(3)]
                             + [(w[j][a], self.Lk[k][a]) for a in range(3)])
                self.M[j][k] = self.M[k][j] = self.S(f"M_{j}_{k}", MASS_TS, prods)

    def gravity(self):
        """g(q), the joint torques that hold the arm against gravity: g_k = z_k . (sigma_k x
        -g_world), sigma_k the composite first moment about p_k (mass_matrix's), for the
        gravity-free torque output (a Franka adds its own gravity)."""
        self.group = "gravity"
        gw = -np.asarray(self.robot.gravity, float)
        self.grav = []
        for k in range(self.n):
            sk = self.sigma[k]
            w = [self.S(f"gw{k}_{a}", MOMENTUM, [(x, float(c), sgn) for x, c, sgn in
                                                 cross(sk, list(gw))[a] if c != 0.0])
                 for a in range(3)]
            self.grav.append(self.S(f"grav_{k}", TORQUE,
                                    [(self.z[k][a], w[a]) for a in range(3)]))

    def project(self):
        """Y = L^-1 J'^T (forward substitution), Z = D^-1 Y, A = Z^T Y + d^2 I (upper triangle,
        mirrored), and G = J M^-1 (as G'^T = L^-T Z, back substitution), so the tail needs
        only P = Lambda G. The factors are of M' = Q M Q, the joints in reverse order (Q the
        reversal, J' = J Q): M's tip-end entries are the first the composite-body recursion
        finishes, so the factorisation runs beside it. A does not depend on the order; G's
        row i' is joint n-1-i'."""
        self.group = "project"
        n, L, r = self.n, self.LM, self.rM
        joint = [n - 1 - i for i in range(n)]
        Y = [[None] * 6 for _ in range(n)]
        for i in range(n):
            for a in range(6):
                Y[i][a] = self.S(f"Y_{i}_{a}", Y_J, [(self.J[a][joint[i]], 1.0)]
                                 + [(L[i][k], Y[k][a], -1) for k in range(i)])
        Z = [[self.S(f"Z_{i}_{a}", Z_J, [(Y[i][a], r[i])]) for a in range(6)] for i in range(n)]
        d2 = self.S("damping_sq", A_TS, [("damping", "damping")])
        self.A = [[None] * 6 for _ in range(6)]
        for a in range(6):
            for c in range(a, 6):
                prods = [(Z[i][a], Y[i][c]) for i in range(n)] + ([(d2, 1.0)] if a == c else [])
                self.A[a][c] = self.A[c][a] = self.S(f"A_{a}_{c}", A_TS, prods)
        GT = [[None] * 6 for _ in range(n)]
        for i in reversed(range(n)):
            for a in range(6):
                GT[i][a] = self.S(f"GT_{joint[i]}_{a}", G_M, [(Z[i][a], 1.0)]
                                  + [(L[k][i], GT[k][a], -1) for k in range(i + 1, n)])
        self.GT = [GT[joint[j]] for j in range(n)]     # by joint

    def lambda_matrix(self):
        """Linv = L_A^-1 (Linv_ij = -sum_{j<=k<i} L_ik Linv_kj, unit diagonal), W = D^-1 Linv,
        Lambda_ab = sum_{k>=b} W_ka Linv_kb (upper triangle, mirrored)."""
        self.group = "lambda"
        L, r = self.LA, self.rA
        Li = [[None] * 6 for _ in range(6)]
        for j in range(6):
            Li[j][j] = f"Linv_{j}_{j}"
            self.b.known[Li[j][j]] = 1.0
            for i in range(j + 1, 6):
                Li[i][j] = self.S(f"Linv_{i}_{j}", LINV,
                                  [(L[i][k], Li[k][j], -1) for k in range(j, i)])
        W = [[self.S(f"W_{k}_{a}", W_TS, [(Li[k][a], r[k])]) if k >= a else None
              for a in range(6)] for k in range(6)]
        self.Lam = [[None] * 6 for _ in range(6)]
        for a in range(6):
            for c in range(a, 6):
                self.Lam[a][c] = self.Lam[c][a] = self.S(
                    f"Lam_{a}_{c}", LAMBDA, [(W[k][a], Li[k][c]) for k in range(c, 6)])

    def bias_force(self):
        """v = G h - dJdq, hx = Lambda v (G = J M^-1 from project); and G dq for the
        null-space damping (dq comes with the state: program 0)."""
        self.group = "bias_force"
        n, G = self.n, self.GT
        self.Gdq = [self.S(f"Gdq_{a}", GDQ_TS, [(G[i][a], f"dq_{i}") for i in range(n)])
                    for a in range(6)]
        self.v = [self.S(f"v_{a}", BIAS_ACC, [(G[i][a], f"h_{i}") for i in range(n)]
                         + [(f"dJ_{a}", 1.0, -1)]) for a in range(6)]
        self.hx = [self.S(f"hx_{a}", FORCE_TS, [(self.Lam[a][c], self.v[c]) for c in range(6)])
                   for a in range(6)]

    def control_law(self):
        """e_p = p_d - p, e_o = 1/2 sum_i R[:,i] x R_d[:,i], de = dx_d - dx,
        u = ddx_d + kp e + kv de (per task axis); paper: F = Lambda (u + v), joint-bias:
        F = Lambda (u - dJdq). Split tail (paper): F = Lu + hx, Lu = Lambda u known before h,
        so only hx's product with Lambda follows h."""
        self.group = "control_law"
        Re, Rd = self.Re, _m("Rd", 3, 3)
        e = [self.S(f"e_{k}", POS, [(f"pd_{k}", 1.0), (self.pe[k], 1.0, -1)]) for k in range(3)]
        col = [[[Re[r][i] for r in range(3)], [Rd[r][i] for r in range(3)]] for i in range(3)]
        e += [self.S(f"e_{3 + k}", ORI_ERR,
                     [pr for i in range(3) for pr in cross(*col[i])[k]], halve=1)
              for k in range(3)]
        de = [self.S(f"de_{k}", TWIST[k], [(f"dxd_{k}", 1.0), (f"dx_{k}", 1.0, -1)])
              for k in range(6)]
        u = [self.S(f"u_{k}", U_TS, [(f"kp_{k}", e[k]), (f"kv_{k}", de[k]),
                                     (f"ddxd_{k}", 1.0)]) for k in range(6)]
        if self.law == "paper" and self.split:
            self.Lu = [self.S(f"Lu_{a}", FORCE_TS, [(self.Lam[a][c], u[c]) for c in range(6)])
                       for a in range(6)]
            self.F = [self.S(f"F_{a}", FORCE_TS, [(self.Lu[a], 1.0), (self.hx[a], 1.0)])
                      for a in range(6)]
            return
        bias = self.v[:] if self.law == "paper" else [(f"dJ_{k}") for k in range(6)]
        sign = 1 if self.law == "paper" else -1
        w = [self.S(f"w_{k}", BIAS_ACC, [(u[k], 1.0), (bias[k], 1.0, sign)]) for k in range(6)]
        self.F = [self.S(f"F_{a}", FORCE_TS, [(self.Lam[a][c], w[c]) for c in range(6)])
                  for a in range(6)]

    def torque(self):
        """tau = J^T F (+ h for joint-bias) + Kn (J^T Jbar^T dq - dq): null-space joint
        damping (I - J^T Jbar^T)(-Kn dq), Jbar^T dq = Lambda G dq; Kn 0 adds nothing. Split
        tail: c = J^T Lu (paper) or J^T F (joint-bias), plus the null-space term, is known
        before h; tau = c + J^T hx (paper) or c + h (joint-bias) follows it."""
        self.group = "torque"
        n = self.n
        y = [self.S(f"pdq_{a}", PDQ_TS, [(self.Lam[a][c], self.Gdq[c]) for c in range(6)])
             for a in range(6)]
        t = [self.S(f"jpdq_{i}", JPDQ_TS, [(self.J[a][i], y[a]) for a in range(6)])
             for i in range(n)]
        bias = (lambda i: [(f"h_{i}", 1.0)]) if self.law == "joint-bias" else (lambda i: [])
        if not self.split:
            self.tau = [self.S(f"tau_{i}", TORQUE, [(self.J[a][i], self.F[a]) for a in range(6)]
                               + [("kn", t[i]), ("kn", f"dq_{i}", -1)] + bias(i))
                        for i in range(n)]
            return
        null = [self.S(f"nk_{i}", TAU_PART, [("kn", t[i]), ("kn", f"dq_{i}", -1)])
                for i in range(n)]
        part = self.Lu if self.law == "paper" else self.F
        rest = ((lambda i: [(self.J[a][i], self.hx[a]) for a in range(6)])
                if self.law == "paper" else bias)
        c = [self.S(f"c_{i}", TAU_PART, [(self.J[a][i], part[a]) for a in range(6)]
                    + [(null[i], 1.0)]) for i in range(n)]
        self.tau = [self.S(f"tau_{i}", TORQUE, [(c[i], 1.0)] + rest(i)) for i in range(n)]

    def build(self):
        # One reciprocal unit for both factorisations: a format that holds M's and A's pivots.
        self.lane = recip_lane_format(MASS_TS, A_TS)
        self.jacobian()
        self.mass_matrix()
        self.gravity()
        rev = list(reversed(range(self.n)))              # tip first: see project()
        self.LM, self.rM = self.ldlt("m", [[self.M[i][j] for j in rev] for i in rev], self.n,
                                     MASS_TS, L_M)
        self.project()
        self.LA, self.rA = self.ldlt("a", self.A, 6, A_TS, L_A)
        self.lambda_matrix()
        self.bias_force()
        self.control_law()
        self.torque()
        self.outputs = exposed(self)
        whole = self.b.program([x for names in self.outputs.values() for x in names
                                if x in self.b.fmt])
        # Program 0 is everything computable before the dataflow's result (poses, targets,
        # dq, gains); the tail is whatever reads (transitively) dx, dJdq or h, and splits
        # into the part before h (reads dx, dJdq only) and the part after it.
        early, tail = _split(whole.stmts, set(late_inputs(self.n)))
        tails = _split(tail, {f"h_{i}" for i in range(self.n)}) if self.split else (tail,)
        self.programs = [Program(stmts=p, known=whole.known)
                         for p in (early, *self.segments(early), *tails)]
        return self

    def segments(self, early):
        """program 0's statements by SEGMENTS: a gated group's own, "post" for the rest that
        read one (transitively), "always" for the others."""
        seg_of_group = {g: name for name, groups in GATED.items() for g in groups}
        seg, after = {}, set()
        for st in early:
            reads = {x for t in st.terms for x in (t.a, t.b) if x is not None}
            name = seg_of_group.get(self.group_of[st.dst])
            if name is None:
                name = "post" if reads & after else "always"
            elif reads & {x for x, s_ in seg.items() if s_ == "post"}:
                raise AssertionError(f"{st.dst} (a gated group) reads a post statement")
            if name != "always":
                after.add(st.dst)
            seg[st.dst] = name
        return [[st for st in early if seg[st.dst] == name] for name in SEGMENTS]


def _split(stmts, inputs) -> tuple:
    """(statements that read none of `inputs`, transitively; those that do), in order."""
    reached, before, after = set(inputs), [], []
    for st in stmts:
        if {x for t in st.terms for x in (t.a, t.b) if x is not None} & reached:
            reached.add(st.dst)
        (after if st.dst in reached else before).append(st)
    return before, after


def recip_lane_format(*formats) -> QFormat:
    """The narrowest format holding each of `formats` exactly on a common binary point."""
    frac = max(f.frac for f in formats)
    ints = max(f.width - f.frac for f in formats)
    return QFormat(name="ts_pivot", width=ints + frac, frac=frac, unit="",
                   why="the reciprocal unit's input: "
                       + ", ".join(f.name for f in formats) + " aligned")


def ldlt_program(size, fmt_a, fmt_l):
    """The LDL^T group alone on a symmetric input matrix A_i_j (i >= j, fmt_a):
    -> (Program, L names [i][j] (i > j), reciprocal names [j])."""
    bld = _Builder({f"A_{i}_{j}": fmt_a for i in range(size) for j in range(i + 1)})
    A = [[f"A_{max(i, j)}_{min(i, j)}" for j in range(size)] for i in range(size)]
    L, r = bld.ldlt("x", A, size, fmt_a, fmt_l)
    return bld.b.program([x for row in L for x in row if x] + r), L, r


def exposed(chain) -> dict:
    """{output name: register names (row-major)} of the results the chain exposes."""
    n = chain.n
    return {"tau": chain.tau, "J": [chain.J[a][i] for a in range(6) for i in range(n)],
            "M": [chain.M[j][k] for j in range(n) for k in range(n)],
            "Lambda": [chain.Lam[a][c] for a in range(6) for c in range(6)],
            "hx": chain.hx, "F": chain.F, "gravity": chain.grav}


@dataclass
class TaskSpaceProgram:
    """The task-space chain of one robot: two programs run one after the other on the same
    registers (0: from the link poses alone; 1: the tail, once the dataflow results and the
    targets are in), their register formats, aliases (J's angular rows and axis-aligned z are
    columns of the link rotations), the group of every statement, the exposed outputs and the
    input fields in stream order with the part each program takes."""
    robot: object
    programs: list           # FULL, SEGMENTS, then by law: TAIL, TAIL_EE, TAIL_H
    formats: dict            # register -> QFormat (inputs and results)
    aliases: dict            # symbol -> ((+-1, register),)
    group_of: dict           # dst -> group name (GROUPS)
    outputs: dict            # output name -> register or alias names
    inputs: list             # input register names in stream order
    program_inputs: list     # per program, the inputs its item writes
    sized: dict = None       # format name -> this robot's format where it differs (sizing)

    def resolve(self, name):
        """(register, sign) of an output name (an alias is a signed register)."""
        if name in self.aliases:
            (sign, reg), = self.aliases[name]
            return reg, int(sign)
        return name, 1

    def mults(self, law: str = "paper") -> dict:
        """(group, width a, width b) -> multiplies of a step that updates every group (FULL and
        the law's tail; the segments are FULL's statements again), counted from the programs
        (once per law: a closed loop asks every step)."""
        cache = self.__dict__.setdefault("_mults", {})
        if law not in cache:
            cache[law] = self._count_mults(law)
        return dict(cache[law])

    def _count_mults(self, law):
        out = {}
        steps = step_programs(gate.ALL_UPDATED, law)
        for s in (st for k in steps for st in self.programs[k].stmts):
            for t in s.terms:
                if t.kind == "vv":
                    w = (self.formats[t.a].width, self.formats[t.b].width)
                elif t.kind == "vr":
                    wa = self.formats[t.a].width if t.a is not None else IMM_BITS
                    w = (wa, self.formats[t.b].frac + 2)
                elif t.kind == "vc":
                    w = (self.formats[t.a].width, IMM_BITS)
                else:
                    continue
                key = (self.group_of[s.dst], *sorted(w, reverse=True))
                out[key] = out.get(key, 0) + 1
        return out


def output_registers(tsp) -> list:
    """The registers behind every exposed output (aliases resolved), each once, in order."""
    out = []
    for names in tsp.outputs.values():
        for x in names:
            reg = tsp.resolve(x)[0]
            if reg not in out:
                out.append(reg)
    return out


def unit_spec(tsp) -> UnitSpec:
    """The task-space program as a one-program unit for hw.datapath.engine (no carried state)."""
    outs = output_registers(tsp)
    return UnitSpec(name="taskspace", inputs={x: tsp.formats[x] for x in tsp.inputs},
                    outputs={x: tsp.formats[x] for x in outs if x not in tsp.inputs},
                    carry={}, carry_fmt={}, programs=list(tsp.programs),
                    link_order=list(range(len(tsp.programs))),
                    program_inputs=[set(x) for x in tsp.program_inputs])


_CACHE = {}

# Per-robot sizing (`robot_formats`): the robot-dependent words (those program 0 computes from
# the poses) get the integer bits the arm needs: peaks over SIZING_STATES seeded random states
# within the limits, times SIZING_MARGIN; a word's binary point only ever moves left of the
# table's (an arm like the Panda keeps the table), by at most MAX_EXTRA_BITS (beyond that the
# precision SPEC §4 needs is gone: the arm is refused with a clear error).
SIZING_STATES = 400
SIZING_SEED = 0
SIZING_MARGIN = 4.0
MAX_EXTRA_BITS = 10
SIZED = ("ts_first_moment", "ts_inertia", "ts_comp_inertia", "ts_momentum", "ts_mass",
         "ts_ldl_m", "ts_y", "ts_z", "ts_lambda_inv", "ts_ldl_a", "ts_linv", "ts_dlinv",
         "ts_lambda", "ts_jminv", "ts_jminv_dq", "ts_bias_acc", "ts_jbar_dq", "ts_null_dq")


@contextmanager
def formats_replaced(mapping: dict):
    """Temporarily replace task-space formats by name ({name: QFormat}); restored on exit."""
    saved = {k: v for k, v in globals().items() if isinstance(v, QFormat)
             and v.name in mapping}
    try:
        for k, f in saved.items():
            globals()[k] = mapping[f.name]
        yield
    finally:
        globals().update(saved)


def _peaks(robot, batch=SIZING_STATES, seed=SIZING_SEED) -> dict:
    """{format name: largest magnitude (SI)} of the program's words over sampled states, run
    with every sized word 24 integer bits wider (nothing saturates)."""
    from golden.fixed.dataflow.top import fixed_constants, quantize_states, run_dataflow
    wide = {f.name: QFormat(name=f.name, frac=f.frac, unit=f.unit, why=f.why,
                            width=f.width + 24) for f in TS_FORMATS.values() if f.name in SIZED}
    rng = np.random.default_rng(seed)
    q, dq = robot.random_states(batch, rng)
    df = run_dataflow(fixed_constants(robot), *quantize_states(q, dq)[:2])
    with formats_replaced(wide):
        ch = _Chain(robot, "paper").build()
        tsp = TaskSpaceProgram(robot=robot, programs=ch.programs, formats=dict(ch.b.fmt),
                               aliases=dict(ch.b.aliases), group_of=ch.group_of,
                               outputs=ch.outputs, inputs=list(input_formats(robot.n)),
                               program_inputs=[])
        p, R = df["p"], df["R"]
        dxd = np.zeros((batch, 6), dtype=np.int64)
        kp, kv = gains_fixed(0.0, 0.0, batch)
        words = input_words(tsp, df, p, R, dxd, dxd, kp, kv,
                            damping_fixed(DEFAULT_DAMPING, batch))
        _, _, _, _, st, _ = run_program(tsp, words, np.zeros(batch, dtype=np.int64))
        return {k: v * wide[k].lsb for k, v in st.peak.items() if k in wide}


def robot_formats(robot) -> dict:
    """{format name: QFormat} of `robot`'s task-space words: the table's, with integer bits
    added where the arm's sampled peaks (x SIZING_MARGIN) need them. Raises ValueError when a
    word would need more than MAX_EXTRA_BITS extra integer bits."""
    out = {}
    for name, peak in _peaks(robot).items():
        f = TS_FORMATS[name]
        need = int(np.ceil(np.log2(max(peak * SIZING_MARGIN, 2.0 ** -60))))
        frac = min(f.frac, f.width - 1 - need)
        if f.frac - frac > MAX_EXTRA_BITS:
            raise ValueError(
                f"{robot.name}: the task-space word {name} would need {f.frac - frac} more "
                f"integer bits than the table's {f.width - 1 - f.frac} (peak {peak:.3g} "
                f"{f.unit} over {SIZING_STATES} states), more than {MAX_EXTRA_BITS}: no "
                f"{f.width}-bit format holds it at the precision SPEC §4 needs")
        if frac != f.frac:
            out[name] = QFormat(name=name, frac=frac, unit=f.unit, width=f.width,
                                why=f"{f.why}; {robot.name}: peak {peak:.3g}, "
                                    f"{f.frac - frac} integer bits more than the table")
    return out


def build_program(robot) -> TaskSpaceProgram:
    """The task-space programs of `robot` with its sized formats (robot_formats), cached per
    robot and per format table."""
    key = (id(robot), tuple(sorted((k, v) for k, v in globals().items()
                                   if isinstance(v, QFormat))))
    if key not in _CACHE:
        sized = robot_formats(robot)
        with formats_replaced(sized):
            chains = [_Chain(robot, law, split).build()
                      for split in (False, True) for law in LAWS]
        # FULL is followed by the whole tail, a gated step's segments by the split one.
        ch, sp = chains[0], chains[len(LAWS)]
        if (any(c.programs[FULL] != ch.programs[FULL] for c in chains[:len(LAWS)])
                or any(c.programs[1:TAIL] != sp.programs[1:TAIL] for c in chains[len(LAWS):])):
            raise AssertionError("the laws' poses programs differ")
        early, late = list(early_inputs(robot.n)), list(late_inputs(robot.n))
        h = [f"h_{i}" for i in range(robot.n)]
        ee = [x for x in late if x not in h]
        whole = [c.programs[TAIL] for c in chains[:len(LAWS)]]
        split = [c.programs[TAIL + k] for k in (0, 1) for c in chains[len(LAWS):]]
        _CACHE[key] = (robot, TaskSpaceProgram(
            robot=robot, programs=ch.programs[:1] + sp.programs[1:TAIL] + whole + split,
            formats={k: v for c in chains for k, v in c.b.fmt.items()},
            aliases={k: v for k, v in ch.b.aliases.items()},
            group_of={k: v for c in chains for k, v in c.group_of.items()},
            outputs=ch.outputs, inputs=list(input_formats(robot.n)),
            program_inputs=[early, early] + [[]] * (TAIL - 2)
            + [late] * len(LAWS) + [ee] * len(LAWS) + [h] * len(LAWS),
            sized=sized))
    return _CACHE[key][1]


# ---- running it ------------------------------------------------------------------------------

@dataclass
class TaskSpaceOut:
    """Model outputs: integer arrays in the formats of their registers (J rows 0-2 JACOBIAN,
    rows 3-5 ROT; M MASS_TS; Lambda LAMBDA; hx, F FORCE_TS; tau TORQUE)."""
    J: np.ndarray
    M: np.ndarray
    A: np.ndarray
    Lambda: np.ndarray
    hx: np.ndarray
    e: np.ndarray
    de: np.ndarray
    u: np.ndarray
    F: np.ndarray
    tau_raw: np.ndarray      # TORQUE ints before the clamp
    tau: np.ndarray          # TORQUE ints, clamped
    flags: np.ndarray        # FLAG_* bits (B,)
    updated: np.ndarray      # golden.fixed.taskspace.gate bits (B,): groups recomputed this step
    mults: dict              # (group, width a, width b) -> multiplies per state
    sat_by: dict             # format name -> (B,) bool, states where that format saturated
    peak: dict               # format name -> largest |integer| seen before saturation
    acc_bits: dict           # group -> widest exact accumulator seen (signed bits)
    regs: dict               # every register of the program (B,) ints
    expired: np.ndarray = None   # (B,) bool: targets from the trajectory unit, tick past it
    early: np.ndarray = None     # (B,) bool: ... tick before it (None: host targets)

    def si(self) -> dict:
        """Float views of the main outputs in SI units."""
        J = np.concatenate([JACOBIAN.to_float(self.J[:, :3]), ROT.to_float(self.J[:, 3:])], 1)
        return {"J": J, "M": MASS_TS.to_float(self.M), "Lambda": LAMBDA.to_float(self.Lambda),
                "hx": FORCE_TS.to_float(self.hx), "F": FORCE_TS.to_float(self.F),
                "tau_raw": TORQUE.to_float(self.tau_raw), "tau": TORQUE.to_float(self.tau)}


def gains_fixed(kp, kv, batch):
    """Gains (scalar, (6,) or (B,6)) -> GAIN ints (B,6); raises on out-of-range gains."""
    out = []
    for name, k in (("kp", kp), ("kv", kv)):
        k = np.asarray(k, dtype=float)
        if k.shape not in ((), (6,), (batch, 6)):
            raise ValueError(f"{name} must be a scalar or one gain per task axis (6,), got "
                             f"shape {k.shape}")
        k = np.broadcast_to(k, (batch, 6))
        ki, sat = GAIN.to_fixed(k)
        if np.any(sat) or np.any(k < 0) or not np.all(np.isfinite(k)):
            raise ValueError(f"gains must be finite and in [0, {GAIN.max_value:.4g}]")
        out.append(ki)
    return out


def damping_fixed(damping, batch):
    """Damping (scalar or (B,)) -> DAMPING ints (B,); raises outside [0, 1) and for a
    positive damping that rounds to a zero word (it would silently turn the damping off)."""
    d = np.broadcast_to(np.asarray(damping, dtype=float), (batch,))
    if not np.all(np.isfinite(d)) or np.any(d < 0) or np.any(d >= 1.0):
        raise ValueError("damping must be finite and in [0, 1)")
    words = DAMPING.to_fixed(d)[0]
    if np.any(words > DAMPING_WORDS[1]):
        raise ValueError("damping must be finite and in [0, 1): it rounds to 1")
    if np.any((words <= 0) & (d > 0)):
        raise ValueError(f"damping {d[(words <= 0) & (d > 0)][0]:g} is below its word's "
                         f"resolution ({DAMPING.lsb:.3g}): give 0 or at least that")
    return words


ROTATION_TOLERANCE = 1e-6      # |R^T R - I| and |det R - 1| a target rotation may show


def check_rotations(R):
    """Raise ValueError unless every (3, 3) matrix of R is a rotation (orthonormal, det +1,
    within ROTATION_TOLERANCE); NaN and inf fail too. The control law's orientation error
    is meaningless for anything else (a zero matrix gives e_o = 0: no orientation control)."""
    R = np.asarray(R, float).reshape(-1, 3, 3)
    with np.errstate(invalid="ignore"):
        ortho = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2))
        det = np.abs(np.linalg.det(R) - 1.0) if len(R) else np.zeros(0)
    bad = ~((ortho <= ROTATION_TOLERANCE) & (det <= ROTATION_TOLERANCE))
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"R_d[{k}] is not a rotation matrix (|R^T R - I| = {ortho[k]:.3g}, "
                         f"|det - 1| = {det[k]:.3g}; tolerance {ROTATION_TOLERANCE:g})")


def targets_fixed(p_d, R_d, dx_d, ddx_d, batch):
    """Float targets -> fixed inputs of the control law (what the trajectory unit delivers):
    (p_d POS (B,3), R_d ROT (B,3,3), dx_d (B,6), ddx_d (B,6), saturated (B,))."""
    p_d = np.broadcast_to(np.asarray(p_d, float), (batch, 3))
    R_d = np.broadcast_to(np.asarray(R_d, float), (batch, 3, 3))
    check_rotations(R_d)
    dx_d = np.broadcast_to(np.asarray(dx_d, float), (batch, 6))
    ddx_d = np.broadcast_to(np.asarray(ddx_d, float), (batch, 6))
    sat = np.zeros(batch, dtype=bool)
    pd, s1 = POS.to_fixed(p_d)
    Rd, s2 = ROT.to_fixed(R_d)
    vl, s3 = LIN_VEL.to_fixed(dx_d[:, :3])
    va, s4 = ANG_VEL.to_fixed(dx_d[:, 3:])
    al, s5 = LIN_ACC.to_fixed(ddx_d[:, :3])
    aa, s6 = ANG_ACC.to_fixed(ddx_d[:, 3:])
    for s in (s1, s2, s3, s4, s5, s6):
        sat |= s.reshape(batch, -1).any(axis=1)
    return pd, Rd, np.concatenate([vl, va], -1), np.concatenate([al, aa], -1), sat


def input_words(tsp: TaskSpaceProgram, df: dict, pd, Rd, dxd, ddxd, kp, kv, damping,
                kn=0) -> dict:
    """{input register: (B,) ints} from the dataflow outputs (incl. the clamped dq) and the
    fixed targets, gains, damping and null-space gain kn (GAIN)."""
    n = tsp.robot.n
    w = {}
    for i in range(n):
        for r in range(3):
            for c in range(3):
                w[link_R(i)[r][c]] = df["link_R"][:, i, r, c]
            w[link_p(i)[r]] = df["link_p"][:, i, r]
    for k in range(3):
        w[f"pe_{k}"] = df["p"][:, k]
        w[f"pd_{k}"] = pd[:, k]
        for c in range(3):
            w[f"Re_{k}_{c}"] = df["R"][:, k, c]
            w[f"Rd_{k}_{c}"] = Rd[:, k, c]
    for k in range(6):
        w[f"dx_{k}"], w[f"dJ_{k}"] = df["dx"][:, k], df["dJdq"][:, k]
        w[f"dxd_{k}"], w[f"ddxd_{k}"] = dxd[:, k], ddxd[:, k]
        w[f"kp_{k}"], w[f"kv_{k}"] = kp[:, k], kv[:, k]
    for i in range(n):
        w[f"h_{i}"] = df["h"][:, i]
        w[f"dq_{i}"] = df["dq_clamped"][:, i]
    w["damping"] = np.asarray(damping, dtype=np.int64)
    w["kn"] = np.broadcast_to(np.asarray(kn, dtype=np.int64), (len(w["damping"]),))
    missing = set(tsp.inputs) - set(w)
    if missing:
        raise KeyError(f"task-space inputs not supplied: {sorted(missing)[:5]}")
    return {x: np.asarray(w[x], dtype=np.int64) for x in tsp.inputs}


def tau_limit(robot) -> np.ndarray:
    """tau_max in TORQUE ints, rounded inwards (a clamped torque never exceeds the limit)."""
    return np.floor(robot.tau_max * 2.0 ** TORQUE.frac).astype(np.int64)


def lambda_singular_word() -> int:
    """LAMBDA_SINGULAR in LAMBDA ints (the output stage's comparison constant)."""
    return int(round(LAMBDA_SINGULAR * 2.0 ** LAMBDA.frac))


class _Stats:
    """Peaks, saturations and accumulator widths per format / group (numerics study)."""

    def __init__(self, tsp, batch):
        self.tsp, self.batch = tsp, batch
        self.sat_by, self.peak, self.acc_bits = {}, {}, {}

    def __call__(self, s, value):
        v = np.asarray(value, dtype=object)
        if not v.size:
            return
        big = max(int(np.max(v)), -int(np.min(v)))
        f = s.fmt
        self.peak[f.name] = max(self.peak.get(f.name, 0), big)
        g = self.tsp.group_of.get(s.dst, "?")
        self.acc_bits[g] = max(self.acc_bits.get(g, 0), big.bit_length() + s.shift + 1)
        bad = np.asarray((v > f.max_int) | (v < f.min_int), dtype=bool)
        if bad.any():
            self.sat_by[f.name] = self.sat_by.get(f.name, False) | bad


@dataclass(frozen=True)
class Options:
    """Run-time registers of the task-space part (hw/taskspace/control_step.py ControlStep ports):
    law (LAWS), kn (null-space damping gain, GAIN int), gravity_free (output tau - g(q): a
    Franka adds its own gravity), rate (torque-rate limit per step, TORQUE int; 0 = off),
    gate (the approximation gate on), threshold (golden.fixed.taskspace.gate.THRESHOLD int)
    and factors (the gate's impact-factor registers, G x n words; None: the URDF's,
    golden.fixed.taskspace.gate.factor_words)."""
    law: str = "paper"
    kn: int = 0
    gravity_free: bool = False
    rate: int = 0
    gate: bool = False
    threshold: int = 0
    factors: tuple = None

    def __post_init__(self):
        if self.law not in LAWS:
            raise ValueError(f"law must be one of {LAWS}, got {self.law!r}")
        if not 0 <= self.kn <= GAIN.max_int or not 0 <= self.rate <= TORQUE.max_int:
            raise ValueError("kn and the rate limit must be non-negative and fit their words")
        if not 0 <= self.threshold <= gate.THRESHOLD.max_int:
            raise ValueError("the gate threshold must be non-negative and fit its word")


def options_fixed(law="paper", kn=0.0, gravity_free=False, rate_limit=None, gate_on=False,
                  threshold=0.0) -> Options:
    """Float options (kn in N m s/rad, rate_limit in N m per step or None, threshold a
    relative change) -> Options."""
    for name, v in (("kn", kn), ("rate limit", 0.0 if rate_limit is None else rate_limit)):
        if not np.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be finite and >= 0, got {v}")
    kni, s1 = GAIN.to_fixed(kn)
    rate = 0 if rate_limit is None else int(np.floor(rate_limit * 2.0 ** TORQUE.frac))
    if s1 or rate > TORQUE.max_int or (rate_limit is not None and rate == 0):
        raise ValueError("kn or the rate limit is out of range of its word")
    return Options(law=law, kn=int(kni), gravity_free=bool(gravity_free), rate=rate,
                   gate=bool(gate_on), threshold=gate.threshold_word(threshold))


def output_stage(tsp, regs, batch, opts: Options = Options(), prev=None):
    """The RTL's output stage, steps in order: tau (minus g(q) if gravity_free; exact,
    saturating) clamped to +-tau_max (FLAG_TAU_CLAMPED), then limited to prev +- rate
    (FLAG_RATE_LIMITED; rate 0 or a negative word written raw over the bus: off, so the
    effort clamp always holds; prev: the previous step's output, zeros after reset)
    -> (tau_raw, tau out (B, n), clamped (B,), rate-limited (B,), near-singular (B,))."""
    raw = np.stack([regs[x] for x in tsp.outputs["tau"]], -1).astype(np.int64)
    if opts.gravity_free:
        grav = np.stack([regs[x] for x in tsp.outputs["gravity"]], -1).astype(np.int64)
        raw = np.clip(raw - grav, TORQUE.min_int, TORQUE.max_int)
    lim = tau_limit(tsp.robot)
    tau = np.clip(raw, -lim, lim)
    clamped = np.any(tau != raw, axis=-1)
    limited = np.zeros(batch, dtype=bool)
    if opts.rate > 0:                           # a negative word (written raw): off
        last = np.zeros(raw.shape[1], dtype=np.int64) if prev is None else np.asarray(prev)
        for b in range(batch):                  # a sequence: each step against the last
            step = np.clip(tau[b], last - opts.rate, last + opts.rate)
            limited[b] = np.any(step != tau[b])
            tau[b] = last = step
    diag = np.stack([regs[tsp.outputs["Lambda"][7 * k]] for k in range(6)], -1)
    near = np.any(diag.astype(object) > lambda_singular_word(), axis=-1)
    return raw, tau, clamped, limited, np.asarray(near, dtype=bool)


def step_programs(updated: int, law: str = "paper") -> list:
    """Program indices a step runs, for `updated` (golden.fixed.taskspace.gate bits): FULL and
    the law's whole tail when every group is recomputed, else "always", the updated groups,
    "post" and the law's tail split at h (TAIL_EE, TAIL_H: only h's part then follows h)."""
    k = LAWS.index(law)
    if updated == gate.ALL_UPDATED:
        return [FULL, TAIL + k]
    groups = [1 + SEGMENTS.index(g) for k_, g in enumerate(gate.GROUP_NAMES) if updated >> k_ & 1]
    return [1 + SEGMENTS.index("always"), *groups, 1 + SEGMENTS.index("post"),
            TAIL_EE + k, TAIL_H + k]


@dataclass
class Carry:
    """What the accelerator keeps from one step to the next until a reset, for models that
    run steps one call at a time (a closed loop): the gate's registers, the task-space
    registers a gated step may reuse, and the last output tau (the rate limit's reference;
    None: zeros, as after reset)."""
    n: int
    gate: gate.GateState = None
    regs: dict = field(default_factory=dict)
    last_tau: np.ndarray = None

    def __post_init__(self):
        if self.gate is None:
            self.gate = gate.GateState(self.n)


def run_program(tsp: TaskSpaceProgram, words: dict, in_flags, opts: Options = Options(),
                q=None, carry: Carry = None):
    """Execute a step's programs on input words -> (regs, tau_raw, tau, flags (B,), stats,
    updated (B,)). Gate off: every state on its own (FULL and the tail, vectorised). Gate on:
    the states are consecutive steps (q: their clamped ANGLE ints (B, n)), each reusing the
    registers of the groups the gate skips. carry: the state the steps continue from (None:
    from reset), updated in place; with it the gate state follows gate-off steps too."""
    batch = len(next(iter(words.values())))
    if opts.gate:
        return _run_gated(tsp, words, in_flags, opts, q, carry)
    regs = dict(words)
    events = {}
    stats = _Stats(tsp, batch)
    sat = np.zeros(batch, dtype=bool)
    for prog in (tsp.programs[p] for p in step_programs(gate.ALL_UPDATED, opts.law)):
        regs, s = execute(prog, regs, batch, events=events, on_result=stats)
        sat |= s
    updated = np.full(batch, gate.ALL_UPDATED, dtype=np.int64)
    if carry is not None:
        if q is None or len(q) != batch:
            raise ValueError("a carried state needs the clamped q of every step")
        for b in range(batch):        # the RTL's gate registers follow every step
            gate.decide(tsp.robot, carry.gate, q[b], int(words["damping"][b]), opts.threshold,
                        False, opts.factors)
        carry.regs = {k: np.asarray(v)[-1:] for k, v in regs.items()}
    return (regs, *_finish_step(tsp, regs, batch, opts, in_flags, sat, events.get("pivot", False),
                                carry), stats, updated)


def _finish_step(tsp, regs, batch, opts, in_flags, sat, pivot, carry=None):
    """Output stage and flags of executed steps -> (tau_raw, tau, flags)."""
    prev = None if carry is None else carry.last_tau
    raw, tau, clamped, limited, near = output_stage(tsp, regs, batch, opts, prev)
    if carry is not None:
        carry.last_tau = tau[-1].copy()
    flags = np.asarray(in_flags, dtype=np.int64).copy()
    flags |= np.where(sat, FLAG_OVERFLOW, 0)
    flags |= np.where(np.asarray(pivot), FLAG_PIVOT, 0)
    flags |= np.where(near, FLAG_NEAR_SINGULAR, 0)
    flags |= np.where(clamped, FLAG_TAU_CLAMPED, 0)
    flags |= np.where(limited, FLAG_RATE_LIMITED, 0)
    return raw, tau, flags


def _run_gated(tsp, words, in_flags, opts, q, carry=None):
    """run_program with the gate on: one state after the other on persistent registers."""
    batch = len(next(iter(words.values())))
    if q is None or len(q) != batch:
        raise ValueError("the gate needs the clamped q of every step")
    carry = Carry(tsp.robot.n) if carry is None else carry
    state, regs, snaps = carry.gate, dict(carry.regs), []
    stats = _Stats(tsp, batch)
    sat = np.zeros(batch, dtype=bool)
    pivot = np.zeros(batch, dtype=bool)
    updated = np.zeros(batch, dtype=np.int64)
    for b in range(batch):
        updated[b] = gate.decide(tsp.robot, state, q[b], int(words["damping"][b]),
                                 opts.threshold, True, opts.factors)
        regs.update({k: v[b:b + 1] for k, v in words.items()})
        events = {}
        for p in step_programs(int(updated[b]), opts.law):
            regs, s = execute(tsp.programs[p], regs, 1, events=events, on_result=stats)
            sat[b] |= bool(s[0])
        pivot[b] = bool(np.any(events.get("pivot", False)))
        snaps.append(dict(regs))
    # (a register only the split tail writes has no value after a FULL step: left out)
    carry.regs = snaps[-1]
    common = set.intersection(*(set(sn) for sn in snaps))
    regs = {k: np.concatenate([np.asarray(sn[k]) for sn in snaps]) for k in common}
    stats.sat_by = {}                      # per state, not per batch, on this path
    return (regs, *_finish_step(tsp, regs, batch, opts, in_flags, sat, pivot, carry), stats,
            updated)


def _matrix(tsp, regs, names, shape):
    """Registers (or signed aliases) -> int64 array (B, *shape)."""
    cols = []
    for x in names:
        reg, sign = tsp.resolve(x)
        cols.append(np.asarray(regs[reg], dtype=np.int64) * sign)
    return np.stack(cols, -1).reshape(len(cols[0]), *shape)


def run_taskspace(robot, df: dict, p_d, R_d, dx_d, ddx_d, kp, kv,
                  damping: float = DEFAULT_DAMPING, law="paper", kn=0.0, gravity_free=False,
                  rate_limit=None, gate_on=False, threshold=0.0) -> TaskSpaceOut:
    """The task-space chain on the outputs `df` of golden.fixed.dataflow.top.run_dataflow (or any
    dict with the same keys and formats: p, R, dx, dJdq, h, link_R, link_p, flags).
    Targets and gains are floats (converted as the host / trajectory unit would)."""
    B = df["p"].shape[0]
    pd, Rd, dxd, ddxd, in_sat = targets_fixed(p_d, R_d, dx_d, ddx_d, B)
    kpf, kvf = gains_fixed(kp, kv, B)
    df = dict(df)
    df["flags"] = (np.asarray(df.get("flags", np.zeros(B, dtype=np.int64)), dtype=np.int64)
                   | np.where(in_sat, FLAG_OVERFLOW, 0))
    return run_taskspace_fixed(robot, df, pd, Rd, dxd, ddxd, kpf, kvf,
                               damping_fixed(damping, B),
                               options_fixed(law, kn, gravity_free, rate_limit, gate_on,
                                             threshold))


def run_taskspace_fixed(robot, df: dict, pd, Rd, dxd, ddxd, kp, kv, damping,
                        opts: Options = Options(), carry: Carry = None) -> TaskSpaceOut:
    """The task-space chain on fixed-point words, exactly what the RTL's task-space unit is
    given: pd (B,3) POS, Rd (B,3,3) ROT, dxd, ddxd (B,6), kp, kv (B,6) GAIN, damping (B,)
    DAMPING ints; df as in run_taskspace (its flags are carried into the result's). carry:
    continue from that state (Carry, updated in place) rather than from reset."""
    B = df["p"].shape[0]
    tsp = build_program(robot)
    words = input_words(tsp, df, np.asarray(pd), np.asarray(Rd), np.asarray(dxd),
                        np.asarray(ddxd), np.broadcast_to(kp, (B, TASK_AXES)),
                        np.broadcast_to(kv, (B, TASK_AXES)), np.broadcast_to(damping, (B,)),
                        opts.kn)
    flags0 = np.asarray(df.get("flags", np.zeros(B, dtype=np.int64)), dtype=np.int64)
    q = df.get("q_clamped")
    regs, raw, tau, flags, st, updated = run_program(tsp, words, flags0, opts, q, carry)
    n = robot.n

    def vec(prefix, k):
        return _matrix(tsp, regs, [f"{prefix}_{j}" for j in range(k)], (k,))
    return TaskSpaceOut(
        J=_matrix(tsp, regs, tsp.outputs["J"], (6, n)),
        M=_matrix(tsp, regs, tsp.outputs["M"], (n, n)),
        A=_matrix(tsp, regs, [f"A_{min(a, c)}_{max(a, c)}" for a in range(6) for c in range(6)],
                  (6, 6)),
        Lambda=_matrix(tsp, regs, tsp.outputs["Lambda"], (6, 6)),
        hx=vec("hx", 6), e=vec("e", 6), de=vec("de", 6), u=vec("u", 6),
        F=vec("F", 6), tau_raw=raw, tau=tau, flags=flags, updated=updated, mults=tsp.mults(),
        sat_by={k: np.asarray(v, bool).reshape(B, -1).any(-1) if np.ndim(v) else
                np.full(B, bool(v)) for k, v in st.sat_by.items()},
        peak=st.peak, acc_bits=st.acc_bits, regs=regs)
