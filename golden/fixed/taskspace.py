"""Bit-accurate-intent model of the task-space chain (the accelerator's yellow blocks).

One function per future RTL unit, vectorised over states (B,), integer arithmetic only
(Python ints in object arrays: exact like the RTL's wide accumulators):

    jacobian      link R, p, p_ee            -> z (joint axes, world), J (6 x n)
    mass_matrix   link R, p, z               -> M (n x n)
    ldlt          M  (and again A)           -> L (unit lower), 1/pivots       [reciprocal unit]
    project       L, 1/pivots of M, J, h     -> A = J M^-1 J^T + damping^2 I,  g = J M^-1 h
    lambda_matrix L, 1/pivots of A           -> Lambda = A^-1 (explicit: the approximation gate
                                                reuses it), near-singular flag
    bias_force    Lambda, g, dJdq            -> hx = Lambda (g - dJdq)
    control_law   p, R, dx, targets, gains   -> e, de, u, F = Lambda u + hx
    torque        J, F                       -> tau = J^T F, clamped to the URDF limits + flag
    run_taskspace the whole chain on the dataflow model's outputs (golden.fixed.dataflow)

Arithmetic rule (the same as the dataflow part, golden/fixed/formats.py): every result is a
sum of products computed exactly (products aligned to the finest binary point among them),
rounded ONCE to the destination format (round half up: add half an LSB, arithmetic shift),
then saturated to the destination's width with a flag. Operation order inside a sum does not
matter (exact accumulation); the order *between* roundings is what the functions below fix.
Robot constants (masses, COMs, inertias, axes) are signed IMM_BITS-bit (25) immediates, as in
the dataflow part, at the finest binary point that fits (golden.fixed.program.const_frac; one
shared point per COM vector or inertia matrix), independent of the other formats.

Singular poses: the hardware always adds damping^2 I to J M^-1 J^T (register DAMPING, default
0.01), so Lambda <= 1/damping^2 stays inside LAMBDA's range; pivots are inverted by the
reciprocal unit (floating form: mantissa and exponent, no saturation; a pivot <= 0 is taken as
one LSB and flagged FLAG_PIVOT);
FLAG_NEAR_SINGULAR is raised when max_k Lambda_kk > LAMBDA_SINGULAR (the task-space inertia,
which is what amplifies errors and torques near singularities); every saturation raises
formats.FLAG_OVERFLOW; the final torque is clamped to tau_max with FLAG_TAU_CLAMPED.
The formats of the task-space quantities are the table TS_FORMATS below (docs/NUMERICS.md
renders it and measures the error of the whole chain, `make numerics`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from golden.fixed import reciprocal as recip
from golden.fixed.formats import (ANG_ACC, ANG_VEL, FLAG_OVERFLOW, JACOBIAN, LIN_ACC, LIN_VEL,
                                  POS, ROT, TORQUE, QFormat)
from golden.fixed.program import const_frac

# ---- task-space formats (signed; `width` bits, `frac` fraction bits) ------------------------


def _f(name, width, frac, unit, why):
    return QFormat(name=name, frac=frac, unit=unit, why=why, width=width)


# The "why" strings quote maxima measured over random states of the Panda and the UR10 (the
# widest ranges of the supported arms); docs/NUMERICS.md shows the peaks of its own study.
COM_OFF = _f("ts_com_offset", 32, 30, "m", "R_i com_i: link COM offset from its joint, world")
MOMENT1 = _f("ts_first_moment", 48, 41, "kg m",
             "composite first moment about p_k, m r and mc d (Panda 6, UR10 13)")
IWORLD = _f("ts_inertia", 32, 31, "kg m^2", "R_i I_i R_i^T: link inertia about its COM, world")
COMP_INERTIA = _f("ts_comp_inertia", 48, 41, "kg m^2",
                  "composite inertia about p_k, world (Panda 4.4, UR10 11.4)")
MOMENTUM = _f("ts_momentum", 48, 41, "kg m or kg m^2",
              "L_k = z_k x sigma_k, H_k = C_k z_k, H_k + (p_k - p_j) x L_k")
MASS_TS = _f("ts_mass", 35, 30, "kg m^2",
             "M and its LDL^T unscaled columns E (Panda 3.7, UR10 11.4)")
L_M = _f("ts_ldl_m", 35, 31, "", "unit lower factor of M (<= 2.9)")
Y_J = _f("ts_y", 35, 31, "m or 1", "Y = L^-1 J^T (<= 2.9)")
Y_H = _f("ts_w", 35, 26, "N m", "w = L^-1 h (Panda 70, UR10 143)")
Z_J = _f("ts_z", 48, 36, "", "Z = D^-1 Y (Panda 155, UR10 1.9e3)")
A_TS = _f("ts_lambda_inv", 48, 36, "1/kg",
          "A = J M^-1 J^T + damping^2 I and its LDL^T columns (Panda 151, UR10 1.9e3)")
L_A = _f("ts_ldl_a", 43, 33, "", "unit lower factor of A (<= 255 near singularities)")
RECIP = _f("ts_recip_mant", recip.MANT_FRAC + 2, recip.MANT_FRAC, "",
           "mantissa of 1/pivot, in [1, 2), times 2^exponent (reciprocal unit, floating form)")
LINV = _f("ts_linv", 35, 23, "", "L_A^-1 (Panda 207, UR10 1.3e3 near singularities)")
W_TS = _f("ts_dlinv", 48, 24, "kg", "D_A^-1 L_A^-1 (<= 1/damping^2 * max L_A^-1)")
LAMBDA = _f("ts_lambda", 48, 32, "kg or kg m", "Lambda = A^-1 (<= 1/damping^2)")
G_TS = _f("ts_jminvh", 35, 27, "m/s^2", "g = J M^-1 h and b = g - dJdq (Panda 64)")
ORI_ERR = _f("ts_ori_err", 32, 30, "rad", "orientation error e_o = 1/2 sum R_i x R_d,i")
GAIN = _f("ts_gain", 32, 19, "1/s^2 or 1/s", "gains kp, kv per task axis (<= 4096)")
U_TS = _f("ts_u", 35, 24, "m/s^2", "u = ddx_d + kp e + kv de (commanded acceleration)")
FORCE_TS = _f("ts_force", 48, 24, "N or N m",
              "hx and F = Lambda u + hx (<= 1/damping^2 * |u|)")
DAMPING = _f("ts_damping", 32, 30, "", "damping (register); damping^2 is added in A_TS")

TS_FORMATS = {f.name: f for f in (COM_OFF, MOMENT1, IWORLD, COMP_INERTIA, MOMENTUM, MASS_TS,
                                  L_M, RECIP, Y_J, Y_H,
                                  Z_J, A_TS, L_A, LINV, W_TS, LAMBDA, G_TS, ORI_ERR,
                                  GAIN, U_TS, FORCE_TS, DAMPING)}
# Inputs of the control law taken in the dataflow's formats: p_d POS, R_d ROT, dx_d
# LIN_VEL;ANG_VEL, ddx_d LIN_ACC;ANG_ACC (what the trajectory unit produces). tau: TORQUE.

CONST_BITS = 32                # robot constants: signed 32-bit immediates ...
CONST_FRAC_LIMIT = 62          # ... at the finest binary point that fits (capped here)
DEFAULT_DAMPING = 0.01
LAMBDA_SINGULAR = 100.0        # max_k Lambda_kk above this: FLAG_NEAR_SINGULAR (Panda: regular
                               # poses, sigma_min(J) >= 0.05, stay below 80; docs/NUMERICS.md)

FLAG_PIVOT = 1 << 4            # an LDL^T pivot <= 0 (indefinite / singular matrix)
FLAG_NEAR_SINGULAR = 1 << 5    # max_k Lambda_kk > LAMBDA_SINGULAR
FLAG_TAU_CLAMPED = 1 << 6      # some |tau_i| > tau_max_i: clamped


# ---- arithmetic helpers (what one MAC statement of the RTL does) ---------------------------

def _obj(x):
    return np.asarray(x).astype(object)


class Ops:
    """Counts multiplications per unit and operand-width pair (for the DSP table) and collects
    saturation flags per state."""

    def __init__(self, batch):
        self.batch = batch
        self.sat = np.zeros(batch, dtype=bool)
        self.mults = {}          # (unit, wa, wb) -> multiplies per state
        self.sat_by = {}         # format name -> (B,) bool: states where it saturated
        self.peak = {}           # format name -> largest |value| before saturation (int)
        self.acc_bits = {}       # unit -> widest exact accumulator seen (signed bits)
        self.unit = "?"

    def count(self, wa, wb, k):
        key = (self.unit, *sorted((wa, wb), reverse=True))
        self.mults[key] = self.mults.get(key, 0) + k

    def finish(self, acc, frac_acc, fmt: QFormat):
        """Round an exact accumulator at binary point frac_acc to fmt, saturate, flag."""
        if np.size(acc):
            wide = max(int(np.max(acc)), -int(np.min(acc)))
            self.acc_bits[self.unit] = max(self.acc_bits.get(self.unit, 0),
                                           wide.bit_length() + 1)
        s = frac_acc - fmt.frac
        if s > 0:
            acc = (acc + (1 << (s - 1))) >> s
        elif s < 0:
            acc = acc * (1 << -s)
        if np.size(acc):
            peak = max(int(np.max(acc)), -int(np.min(acc)))
            self.peak[fmt.name] = max(self.peak.get(fmt.name, 0), peak)
        hi, lo = acc > fmt.max_int, acc < fmt.min_int
        bad = np.asarray(hi | lo, dtype=bool)
        if bad.any():
            per_state = bad.reshape(self.batch, -1).any(axis=1)
            self.sat |= per_state
            self.sat_by[fmt.name] = self.sat_by.get(fmt.name, False) | per_state
            acc = np.where(hi, fmt.max_int, np.where(lo, fmt.min_int, acc)).astype(object)
        return acc

    def note(self, fmt: QFormat, values):
        """Record the peak of values produced outside finish (the reciprocal unit's output)."""
        if np.size(values):
            self.peak[fmt.name] = max(self.peak.get(fmt.name, 0), int(np.max(np.abs(values))))

    def sum(self, fmt: QFormat, terms):
        """fmt <- round(sum of terms); terms: [(value_obj_array, frac)], already products.
        Products are aligned to the finest binary point (exact), summed, rounded once."""
        S = max(max(f for _, f in terms), fmt.frac)
        acc = 0
        for v, f in terms:
            acc = acc + (v * (1 << (S - f)) if S > f else v)
        return self.finish(acc, S, fmt)


def _cross(a, b):
    """Exact cross product of object arrays (..., 3) (6 products per vector)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _const(c, frac_limit):
    """Robot constant -> (int, frac): finest binary point that fits an immediate (IMM_BITS)."""
    f = const_frac(float(c), frac_limit)
    return int(round(float(c) * 2.0 ** f)), f


def _const_array(c, frac_limit):
    """A constant array at one shared binary point (the finest that fits its largest entry)."""
    c = np.asarray(c, dtype=float)
    big = float(np.abs(c).max()) if c.size else 0.0
    f = const_frac(big, frac_limit)
    return np.vectorize(lambda v: int(round(v * 2.0 ** f)), otypes=[object])(c), f


def _axis_kind(axis):
    """(k, sign) if axis is +-e_k exactly (column select in hardware), else None."""
    nz = np.flatnonzero(np.abs(axis) > 0)
    if len(nz) == 1 and abs(abs(axis[nz[0]]) - 1.0) == 0.0:
        return int(nz[0]), int(np.sign(axis[nz[0]]))
    return None


# ---- units --------------------------------------------------------------------------------

def jacobian(ops: Ops, robot, link_R, link_p, p_ee):
    """Jacobian unit. link_R (B,n,3,3) ROT, link_p (B,n,3) POS, p_ee (B,3) POS ->
    z (B,n,3) ROT (world joint axes), J (B,6,n) JACOBIAN.

    z_i = R_i s_i (a column select when s_i = +-e_k, else 3 MACs with s_i as ROT immediates);
    J_lin,i = z_i x (p_ee - p_i) (6 products, one rounding); J_ang,i = z_i (rounded to JACOBIAN).
    """
    ops.unit = "jacobian"
    R, p, pe = _obj(link_R), _obj(link_p), _obj(p_ee)
    n = robot.n
    z = np.empty(p.shape, dtype=object)
    for i in range(n):
        kind = _axis_kind(robot.axis[i])
        if kind is not None:
            z[:, i] = R[:, i, :, kind[0]] * kind[1]
        else:
            ax = [int(round(a * 2.0 ** ROT.frac)) for a in robot.axis[i]]
            prod = sum(R[:, i, :, k] * ax[k] for k in range(3))
            z[:, i] = ops.finish(prod, 2 * ROT.frac, ROT)
            ops.count(ROT.width, ROT.width, 9)
    d = ops.finish(pe[:, None, :] - p, POS.frac, POS)           # exact subtraction, range check
    lin = ops.finish(_cross(z, d), ROT.frac + POS.frac, JACOBIAN)
    ops.count(ROT.width, POS.width, 6 * n)
    ang = ops.finish(z, ROT.frac, JACOBIAN)
    J = np.concatenate([lin, ang], axis=-1).transpose(0, 2, 1)
    return z, J


def mass_matrix(ops: Ops, robot, link_R, link_p, z):
    """Mass-matrix unit, composite rigid bodies about the joint origins (world axes).

    Composite body k = links k..n-1, taken about joint k's origin p_k (no world-origin
    moments: every lever is a short difference, so nothing large cancels). Tip to base:

        r_k     = R_k com_k                                   (COM_OFF)  COM offset
        mr_k    = m_k r_k                                     (MOMENT1)
        Iw_k    = (R_k I_k) R_k^T                             (IWORLD, two roundings)
        md_k    = mc_{k+1} d_k,  d_k = p_{k+1} - p_k         (MOMENT1)  mc: composite mass
        sigma_k = mr_k + sigma_{k+1} + md_k                   (MOMENT1)  first moment
        C_k     = Iw_k + (mr_k . r_k) I - mr_k r_k^T + C_{k+1}
                  + (md_k . d_k + 2 sigma_{k+1} . d_k) I
                  - (md_k + sigma_{k+1}) d_k^T - d_k sigma_{k+1}^T   (COMP_INERTIA, about p_k)
        L_k     = z_k x sigma_k,  H_k = C_k z_k               (MOMENTUM) momenta of a unit
                                                                          rate of joint k
        M_jk    = z_j . (H_k + (p_k - p_j) x L_k),  j <= k    (MASS_TS; H_k + (.) x L_k
                                                               rounded to MOMENTUM first)
    M is mirrored (symmetric by construction). C_k's sum is one exact accumulation.
    """
    ops.unit = "mass_matrix"
    R, p, zz = _obj(link_R), _obj(link_p), _obj(z)
    B, n = p.shape[:2]
    eye = np.eye(3, dtype=int).astype(object)
    sigma = C = None
    mc_next = 0.0                                       # mass of links k+1..n-1
    H, L = [None] * n, [None] * n
    for k in reversed(range(n)):
        com, fc = _const_array(robot.com[k], CONST_FRAC_LIMIT)
        r = ops.finish(sum(R[:, k, :, a] * com[a] for a in range(3)), ROT.frac + fc, COM_OFF)
        mass, fm = _const(robot.mass[k], CONST_FRAC_LIMIT)
        mr = ops.finish(r * mass, COM_OFF.frac + fm, MOMENT1)
        inertia, fi = _const_array(robot.inertia[k], CONST_FRAC_LIMIT)
        RI = ops.finish(np.einsum("bjk,kl->bjl", R[:, k], inertia), ROT.frac + fi, IWORLD)
        Iw = ops.finish(np.einsum("bjl,bkl->bjk", RI, R[:, k]), IWORLD.frac + ROT.frac, IWORLD)
        ops.count(ROT.width, CONST_BITS, 9 + 27)
        ops.count(COM_OFF.width, CONST_BITS, 3)
        ops.count(IWORLD.width, ROT.width, 18)          # symmetric: 6 entries x 3
        own = mr[:, :, None] * r[:, None, :]            # mr_a r_b
        own_t = np.einsum("bii->b", own)[:, None, None] * eye - own
        ops.count(MOMENT1.width, COM_OFF.width, 9)
        c_terms = [(Iw, IWORLD.frac), (own_t, MOMENT1.frac + COM_OFF.frac)]
        s_terms = [(mr, MOMENT1.frac)]
        if k < n - 1:
            d = ops.finish(p[:, k + 1] - p[:, k], POS.frac, POS)
            mcn, fmc = _const(mc_next, CONST_FRAC_LIMIT)
            md = ops.finish(d * mcn, POS.frac + fmc, MOMENT1)
            ops.count(POS.width, CONST_BITS, 3)
            a_d = md + 2 * sigma                        # exact (same format)
            dot = (a_d * d).sum(-1)                     # (md + 2 sigma) . d
            outer = (md + sigma)[:, :, None] * d[:, None, :] + d[:, :, None] * sigma[:, None, :]
            ops.count(MOMENT1.width, POS.width, 18)
            c_terms += [(C, COMP_INERTIA.frac),
                        (dot[:, None, None] * eye - outer, MOMENT1.frac + POS.frac)]
            s_terms += [(sigma, MOMENT1.frac), (md, MOMENT1.frac)]
        C = ops.sum(COMP_INERTIA, c_terms)
        sigma = ops.sum(MOMENT1, s_terms)
        mc_next += float(robot.mass[k])
        L[k] = ops.finish(_cross(zz[:, k], sigma), ROT.frac + MOMENT1.frac, MOMENTUM)
        H[k] = ops.finish(np.einsum("bij,bj->bi", C, zz[:, k]), COMP_INERTIA.frac + ROT.frac,
                          MOMENTUM)
        ops.count(ROT.width, MOMENT1.width, 6)
        ops.count(COMP_INERTIA.width, ROT.width, 9)
    M = np.zeros((B, n, n), dtype=object)
    for k in range(n):
        for j in range(k + 1):
            v = H[k]
            if j < k:
                lever = ops.finish(p[:, k] - p[:, j], POS.frac, POS)
                v = ops.sum(MOMENTUM, [(H[k], MOMENTUM.frac),
                                       (_cross(lever, L[k]), POS.frac + MOMENTUM.frac)])
                ops.count(MOMENTUM.width, POS.width, 6)
            M[:, j, k] = ops.finish((zz[:, j] * v).sum(-1), ROT.frac + MOMENTUM.frac, MASS_TS)
            M[:, k, j] = M[:, j, k]
            ops.count(MOMENTUM.width, ROT.width, 3)
    return M


def times_reciprocal(ops: Ops, a, f_a: int, mant, exp, fmt: QFormat):
    """fmt <- a * (1/x) with 1/x = mant * 2^(exp - MANT_FRAC) (the reciprocal unit's floating
    form): one multiply a * mant, then a rounding shift by the pivot's own amount
    s = MANT_FRAC + f_a - fmt.frac - exp (a barrel shifter after the multiplier), saturate."""
    acc = _obj(a) * _obj(mant)
    s = recip.MANT_FRAC + f_a - fmt.frac - _obj(exp)
    s = np.broadcast_to(s, acc.shape).astype(object)
    right = np.maximum(s, 1).astype(object)
    left = np.maximum(-s, 0).astype(object)
    shifted = np.where(s > 0, (acc + (np.ones_like(right) << (right - 1))) >> right,
                       acc * (np.ones_like(left) << left)).astype(object)
    return ops.finish(shifted, fmt.frac, fmt)


def ldlt(ops: Ops, A, fmt_a: QFormat, fmt_l: QFormat, unit="ldlt"):
    """LDL^T unit (left-looking, no square roots), A (B,n,n) symmetric in fmt_a.

    for j: E_ij = A_ij - sum_{k<j} E_ik L_jk  (i >= j, fmt_a)    unscaled column
           1/E_jj = mant_j 2^(exp_j - 33)     the reciprocal unit (floating form)
           L_ij = E_ij * (1/E_jj)             (i > j, fmt_l; times_reciprocal)
    Returns L (B,n,n) (unit diagonal implicit, zeros elsewhere), mant (B,n), exp (B,n) of the
    reciprocal pivots, pivot flags (B,) (some pivot <= 0: taken as one LSB, flagged).
    """
    ops.unit = unit
    A = _obj(A)
    B, n = A.shape[:2]
    E = np.zeros((B, n, n), dtype=object)
    L = np.zeros((B, n, n), dtype=object)
    mant = np.zeros((B, n), dtype=object)
    expo = np.zeros((B, n), dtype=object)
    pivot = np.zeros(B, dtype=bool)
    fp = fmt_a.frac + fmt_l.frac
    for j in range(n):
        for i in range(j, n):
            acc = A[:, i, j] * (1 << fmt_l.frac)
            for k in range(j):
                acc = acc - E[:, i, k] * L[:, j, k]
            E[:, i, j] = ops.finish(acc, fp, fmt_a)
        ops.count(fmt_a.width, fmt_l.width, j * (n - j))
        mj, ej, fl = recip.reciprocal_float(E[:, j, j], fmt_a.width, fmt_a.frac)
        mant[:, j], expo[:, j] = mj, ej
        ops.note(RECIP, mj)
        pivot |= fl != 0
        if j + 1 < n:
            L[:, j + 1:, j] = times_reciprocal(ops, E[:, j + 1:, j], fmt_a.frac, mj[:, None],
                                               ej[:, None], fmt_l)
        ops.count(fmt_a.width, RECIP.width, n - 1 - j)
    return L, mant, expo, pivot


def project(ops: Ops, L, mant, expo, J, h, damping_sq):
    """J M^-1 J^T unit, from M = L D L^T (1/D from the reciprocal unit, floating form):

    Y = L^-1 [J^T | h]      forward substitution (n x 6 in Y_J, n x 1 in Y_H)
    Z = D^-1 Y_J            (Z_J; row k times the reciprocal pivot mant_k 2^(exp_k - 33))
    A = Z^T Y_J + damping^2 I   (A_TS, one rounding per entry; symmetric, upper computed)
    g = Z^T w               (G_TS)  = J M^-1 h
    damping_sq: int, damping^2 in A_TS (from the DAMPING register, see damping_register).
    """
    ops.unit = "project"
    L, J, h = _obj(L), _obj(J), _obj(h)
    B, n = mant.shape
    m = J.shape[1]
    Y = np.zeros((B, n, m), dtype=object)
    w = np.zeros((B, n), dtype=object)
    for i in range(n):
        accY = J[:, :, i] * (1 << (L_M.frac + Y_J.frac - JACOBIAN.frac))
        accw = h[:, i] * (1 << (L_M.frac + Y_H.frac - TORQUE.frac))
        for k in range(i):
            accY = accY - L[:, i, k, None] * Y[:, k]
            accw = accw - L[:, i, k] * w[:, k]
        Y[:, i] = ops.finish(accY, L_M.frac + Y_J.frac, Y_J)
        w[:, i] = ops.finish(accw, L_M.frac + Y_H.frac, Y_H)
        ops.count(L_M.width, Y_J.width, m * i)
        ops.count(L_M.width, Y_H.width, i)
    Z = times_reciprocal(ops, Y, Y_J.frac, _obj(mant)[:, :, None], _obj(expo)[:, :, None], Z_J)
    ops.count(Y_J.width, RECIP.width, n * m)
    fa = Z_J.frac + Y_J.frac
    A = np.zeros((B, m, m), dtype=object)
    for a in range(m):
        for b in range(a, m):
            acc = (Z[:, :, a] * Y[:, :, b]).sum(axis=-1)
            if a == b:
                acc = acc + damping_sq * (1 << (fa - A_TS.frac))
            A[:, a, b] = ops.finish(acc, fa, A_TS)
            A[:, b, a] = A[:, a, b]
    ops.count(Z_J.width, Y_J.width, n * m * (m + 1) // 2)
    g = ops.finish((Z * w[:, :, None]).sum(axis=1), Z_J.frac + Y_H.frac, G_TS)
    ops.count(Z_J.width, Y_H.width, n * m)
    return A, g


def damping_register(damping: float) -> tuple[int, int]:
    """DAMPING register word and the damping^2 it adds to A (in A_TS), as the RTL squares it."""
    d, _ = DAMPING.to_fixed(damping)
    d = int(d)
    s = 2 * DAMPING.frac - A_TS.frac
    return d, (d * d + (1 << (s - 1))) >> s


def lambda_matrix(ops: Ops, LA, mant, expo):
    """Lambda unit: Lambda = L^-T D^-1 L^-1 from A = L D L^T.

    Linv = L^-1 by substitution, column by column: Linv_ij = -sum_{j<=k<i} L_ik Linv_kj (LINV);
    W = D^-1 Linv (W_TS); Lambda_ab = sum_k W_ka Linv_kb (LAMBDA, upper computed, mirrored).
    Returns Lambda and the near-singular flag (max_k Lambda_kk > LAMBDA_SINGULAR)."""
    ops.unit = "lambda"
    LA = _obj(LA)
    B, m = mant.shape
    one = 1 << LINV.frac
    Linv = np.zeros((B, m, m), dtype=object)
    for j in range(m):
        Linv[:, j, j] = one
        for i in range(j + 1, m):
            acc = -sum(LA[:, i, k] * Linv[:, k, j] for k in range(j, i))
            Linv[:, i, j] = ops.finish(acc, L_A.frac + LINV.frac, LINV)
            ops.count(L_A.width, LINV.width, i - j)
    W = times_reciprocal(ops, Linv, LINV.frac, _obj(mant)[:, :, None], _obj(expo)[:, :, None],
                         W_TS)
    ops.count(LINV.width, RECIP.width, m * (m + 1) // 2)
    Lam = np.zeros((B, m, m), dtype=object)
    for a in range(m):
        for b in range(a, m):
            acc = (W[:, b:, a] * Linv[:, b:, b]).sum(axis=-1)
            Lam[:, a, b] = ops.finish(acc, W_TS.frac + LINV.frac, LAMBDA)
            Lam[:, b, a] = Lam[:, a, b]
            ops.count(W_TS.width, LINV.width, m - b)
    thr = int(round(LAMBDA_SINGULAR * 2.0 ** LAMBDA.frac))
    near = np.any(np.stack([Lam[:, k, k] for k in range(m)], -1) > thr, axis=-1)
    return Lam, np.asarray(near, dtype=bool)


def _twist_at(v, f_lin, f_ang):
    """A (lin; ang) 6-vector with two binary points, aligned exactly (left shifts) to the finer
    one: -> (values, binary point)."""
    v, f = _obj(v), max(f_lin, f_ang)
    return np.concatenate([v[..., :3] * (1 << (f - f_lin)),
                           v[..., 3:] * (1 << (f - f_ang))], axis=-1), f


def bias_force(ops: Ops, Lam, g, dJdq):
    """Bias-force unit: b = g - dJdq (G_TS, one rounding), hx = Lambda b (FORCE_TS)."""
    ops.unit = "bias_force"
    Lam = _obj(Lam)
    dj, fj = _twist_at(dJdq, LIN_ACC.frac, ANG_ACC.frac)
    b = ops.sum(G_TS, [(_obj(g), G_TS.frac), (-dj, fj)])
    hx = ops.finish(np.einsum("bij,bj->bi", Lam, b), LAMBDA.frac + G_TS.frac, FORCE_TS)
    ops.count(LAMBDA.width, G_TS.width, 36)
    return hx


def control_law(ops: Ops, p, R, dx, p_d, R_d, dx_d, ddx_d, kp, kv, Lam, hx):
    """Control-law unit. p, p_d POS; R, R_d ROT; dx, dx_d LIN_VEL;ANG_VEL; ddx_d
    LIN_ACC;ANG_ACC; kp, kv (B,6) GAIN; Lam LAMBDA; hx FORCE_TS. Returns e (B,6) (POS; ORI_ERR),
    de (B,6) (LIN_VEL;ANG_VEL), u (U_TS), F = Lambda u + hx (FORCE_TS)."""
    ops.unit = "control_law"
    e_p = ops.finish(_obj(p_d) - _obj(p), POS.frac, POS)
    Rt, Rdt = _obj(R).transpose(0, 2, 1), _obj(R_d).transpose(0, 2, 1)
    e_o = ops.finish(_cross(Rt, Rdt).sum(axis=1), 2 * ROT.frac + 1, ORI_ERR)   # 1/2: one shift
    ops.count(ROT.width, ROT.width, 18)
    de = np.concatenate([ops.finish(_obj(dx_d)[:, :3] - _obj(dx)[:, :3], LIN_VEL.frac, LIN_VEL),
                         ops.finish(_obj(dx_d)[:, 3:] - _obj(dx)[:, 3:], ANG_VEL.frac,
                                    ANG_VEL)], -1)
    kp, kv, dd = _obj(kp), _obj(kv), _obj(ddx_d)
    lin = ops.sum(U_TS, [(kp[:, :3] * e_p, GAIN.frac + POS.frac),
                         (kv[:, :3] * de[:, :3], GAIN.frac + LIN_VEL.frac),
                         (dd[:, :3], LIN_ACC.frac)])
    ang = ops.sum(U_TS, [(kp[:, 3:] * e_o, GAIN.frac + ORI_ERR.frac),
                         (kv[:, 3:] * de[:, 3:], GAIN.frac + ANG_VEL.frac),
                         (dd[:, 3:], ANG_ACC.frac)])
    ops.count(GAIN.width, POS.width, 12)
    u = np.concatenate([lin, ang], -1)
    F = ops.sum(FORCE_TS, [(np.einsum("bij,bj->bi", _obj(Lam), u), LAMBDA.frac + U_TS.frac),
                           (_obj(hx), FORCE_TS.frac)])
    ops.count(LAMBDA.width, U_TS.width, 36)
    e = np.concatenate([e_p, e_o], -1)
    return e, de, u, F


def tau_limit(robot) -> np.ndarray:
    """tau_max in TORQUE ints, rounded inwards (a clamped torque never exceeds the limit)."""
    return np.floor(robot.tau_max * 2.0 ** TORQUE.frac).astype(np.int64)


def torque(ops: Ops, robot, J, F):
    """Torque unit: tau = J^T F (TORQUE), then clamp to +-tau_max (FLAG_TAU_CLAMPED).
    Returns (tau before clamp, tau clamped, clamped flag (B,))."""
    ops.unit = "torque"
    tau = ops.finish(np.einsum("bij,bi->bj", _obj(J), _obj(F)), JACOBIAN.frac + FORCE_TS.frac,
                     TORQUE)
    ops.count(JACOBIAN.width, FORCE_TS.width, 6 * robot.n)
    lim = tau_limit(robot)
    clamped = np.clip(tau.astype(np.int64), -lim, lim)
    return tau.astype(np.int64), clamped, np.any(clamped != tau.astype(np.int64), axis=-1)


# ---- the chain ----------------------------------------------------------------------------

@dataclass
class TaskSpaceOut:
    J: np.ndarray
    M: np.ndarray
    A: np.ndarray
    Lambda: np.ndarray
    g: np.ndarray
    hx: np.ndarray
    e: np.ndarray
    de: np.ndarray
    u: np.ndarray
    F: np.ndarray
    tau_raw: np.ndarray      # TORQUE ints before the clamp
    tau: np.ndarray          # TORQUE ints, clamped
    flags: np.ndarray        # FLAG_* bits (B,)
    mults: dict              # (unit, width a, width b) -> multiplies per state
    sat_by: dict             # format name -> (B,) bool, states where that format saturated
    peak: dict               # format name -> largest |integer| seen before saturation
    acc_bits: dict           # unit -> widest exact accumulator seen (signed bits)

    def si(self) -> dict:
        """Float views of the main outputs in SI units."""
        return {"J": _to_float(self.J, JACOBIAN),
                "M": _to_float(self.M, MASS_TS), "Lambda": _to_float(self.Lambda, LAMBDA),
                "hx": _to_float(self.hx, FORCE_TS), "F": _to_float(self.F, FORCE_TS),
                "tau_raw": TORQUE.to_float(self.tau_raw), "tau": TORQUE.to_float(self.tau)}


def _to_float(X, fmt: QFormat):
    """Object/int arrays (possibly wider than 53 bits) -> float, exactly rounded."""
    X = np.asarray(X)
    if X.dtype != object:
        return X.astype(float) * fmt.lsb
    return np.vectorize(lambda v: float(v) * fmt.lsb, otypes=[float])(X)


def gains_fixed(kp, kv, batch):
    """Gains (scalar, (6,) or (B,6)) -> GAIN ints (B,6); raises on out-of-range gains."""
    out = []
    for k in (kp, kv):
        k = np.broadcast_to(np.asarray(k, dtype=float), (batch, 6))
        ki, sat = GAIN.to_fixed(k)
        if np.any(sat) or np.any(k < 0):
            raise ValueError(f"gains must be in [0, {GAIN.max_value:.4g}]")
        out.append(ki)
    return out


def targets_fixed(p_d, R_d, dx_d, ddx_d, batch):
    """Float targets -> fixed inputs of the control law (what the trajectory unit delivers)."""
    p_d = np.broadcast_to(np.asarray(p_d, float), (batch, 3))
    R_d = np.broadcast_to(np.asarray(R_d, float), (batch, 3, 3))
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


def run_taskspace(robot, df: dict, p_d, R_d, dx_d, ddx_d, kp, kv,
                  damping: float = DEFAULT_DAMPING) -> TaskSpaceOut:
    """The task-space chain on the outputs `df` of golden.fixed.dataflow.run_dataflow (or any
    dict with the same keys and formats: p, R, dx, dJdq, h, link_R, link_p, flags).
    Targets and gains are floats (converted as the host / trajectory unit would)."""
    B = df["p"].shape[0]
    ops = Ops(B)
    pd, Rd, dxd, ddxd, in_sat = targets_fixed(p_d, R_d, dx_d, ddx_d, B)
    kpf, kvf = gains_fixed(kp, kv, B)
    _, d2 = damping_register(damping)
    z, J = jacobian(ops, robot, df["link_R"], df["link_p"], df["p"])
    M = mass_matrix(ops, robot, df["link_R"], df["link_p"], z)
    L, mm, em, piv_m = ldlt(ops, M, MASS_TS, L_M, unit="ldlt_m")
    A, g = project(ops, L, mm, em, J, df["h"], d2)
    LA, ma, ea, piv_a = ldlt(ops, A, A_TS, L_A, unit="ldlt_a")
    Lam, near = lambda_matrix(ops, LA, ma, ea)
    hx = bias_force(ops, Lam, g, df["dJdq"])
    e, de, u, F = control_law(ops, df["p"], df["R"], df["dx"], pd, Rd, dxd, ddxd, kpf, kvf,
                              Lam, hx)
    tau_raw, tau, clamped = torque(ops, robot, J, F)
    flags = np.asarray(df.get("flags", np.zeros(B, dtype=np.int64)), dtype=np.int64).copy()
    flags |= np.where(ops.sat | in_sat, FLAG_OVERFLOW, 0)
    flags |= np.where(piv_m | piv_a, FLAG_PIVOT, 0)
    flags |= np.where(near, FLAG_NEAR_SINGULAR, 0)
    flags |= np.where(clamped, FLAG_TAU_CLAMPED, 0)
    return TaskSpaceOut(J=J, M=M, A=A, Lambda=Lam, g=g, hx=hx, e=e, de=de, u=u, F=F,
                        tau_raw=tau_raw, tau=tau, flags=flags, mults=ops.mults,
                        sat_by=ops.sat_by, peak=ops.peak, acc_bits=ops.acc_bits)
