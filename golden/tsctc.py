"""Float golden model of task-space computed torque control (SPEC §2), float64, batched.

Structured like the accelerator: one link-by-link forward pass (`link_pass`) computes every
link's pose, velocity, acceleration (at ddq = 0, without gravity) and force; its results are
shared by forward kinematics, the Jacobian, dJdq, the mass matrix and the bias force h
(the paper's data reuse), and the backward pass turns forces into h. Nothing here calls
Pinocchio; the tests referee it against Pinocchio.

Conventions: spatial motion vectors are (linear; angular), as in Pinocchio. Link quantities are
in the link's own frame at its origin (what the hardware's dataflow units carry); J, dx and dJdq
are in world axes at the end-effector origin (Pinocchio's LOCAL_WORLD_ALIGNED). Inputs are
(B, n) batches or single (n,) states; outputs follow the input's batching.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from golden.robot import Robot


def skew(v):
    """(..., 3) -> (..., 3, 3) cross-product matrices."""
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1),
                     np.stack([-y, x, z], -1)], -2)


def cross(a, b):
    """Batched 3-vector cross product (np.cross's generality costs 3x here)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def axis_rotation(axis, angle):
    """Rodrigues: rotation by `angle` (B,) about the unit `axis` (3,) -> (B, 3, 3)."""
    K = skew(np.asarray(axis, dtype=float))
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def _mv(R, v):
    return np.einsum("...ij,...j->...i", R, v)


def _mtv(R, v):
    return np.einsum("...ji,...j->...i", R, v)


@dataclass
class LinkPass:
    """Per-link results of the forward pass, each (B, n, ...), plus the backward-pass torques."""
    R: np.ndarray        # link rotation in world
    p: np.ndarray        # link origin in world, m
    v: np.ndarray        # link origin linear velocity, link frame
    w: np.ndarray        # link angular velocity, link frame
    a: np.ndarray        # spatial linear acceleration at ddq = 0, no gravity, link frame
    dw: np.ndarray       # angular acceleration at ddq = 0, link frame
    f: np.ndarray        # force on the link including gravity, link frame (before backward sum)
    m: np.ndarray        # moment about the link origin, link frame (before backward sum)
    h: np.ndarray        # (B, n) joint torques RNEA(q, dq, 0) with gravity


# Inside link_pass, vectors are (3, B) and rotations (3, 3, B): components first, so every
# operation runs over contiguous batches (about 3x faster than (B, 3) in NumPy).
def _cmv(R, v):
    return np.einsum("ij...,j...->i...", R, v)


def _cmtv(R, v):
    return np.einsum("ji...,j...->i...", R, v)


def _ccross(a, b):
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def link_pass(robot: Robot, q, dq) -> LinkPass:
    """The dataflow part: pose -> velocity -> acceleration -> force, then torques tip to base."""
    B, n = q.shape
    out = {k: [] for k in ("R", "p", "v", "w", "a", "dw", "f", "m")}
    R_rel = []
    R_prev = np.repeat(np.eye(3)[:, :, None], B, axis=2)
    p_prev, v_prev, w_prev, a_prev, dw_prev = (np.zeros((3, B)) for _ in range(5))
    g_world = -robot.gravity[:, None]  # the gravity trick: the base accelerates upwards at g
    for i in range(n):
        s = robot.axis[i][:, None]
        r = robot.p_parent[i][:, None]
        turn = np.ascontiguousarray(axis_rotation(robot.axis[i], q[:, i]).transpose(1, 2, 0))
        Rr = np.einsum("ij,jkb->ikb", robot.R_parent[i], turn)           # pose unit
        R_i = np.einsum("ijb,jkb->ikb", R_prev, Rr)
        p_i = p_prev + _cmv(R_prev, r)
        sd = s * dq[:, i]                                                # velocity unit
        w_i = _cmtv(Rr, w_prev) + sd
        v_i = _cmtv(Rr, v_prev + _ccross(w_prev, r))
        dw_i = _cmtv(Rr, dw_prev) + _ccross(w_i, sd)                     # acceleration unit
        a_i = _cmtv(Rr, a_prev + _ccross(dw_prev, r)) + _ccross(v_i, sd)
        mass, c = robot.mass[i], robot.com[i][:, None]                    # force unit
        Io = robot.inertia[i] - mass * (skew(robot.com[i]) @ skew(robot.com[i]))
        ag = a_i + _cmtv(R_i, g_world)
        L = mass * (v_i + _ccross(w_i, c))
        H = Io @ w_i + mass * _ccross(c, v_i)
        f_i = mass * (ag + _ccross(dw_i, c)) + _ccross(w_i, L)
        m_i = Io @ dw_i + mass * _ccross(c, ag) + _ccross(w_i, H) + _ccross(v_i, L)
        for key, value in zip(out, (R_i, p_i, v_i, w_i, a_i, dw_i, f_i, m_i)):
            out[key].append(value)
        R_rel.append(Rr)
        R_prev, p_prev, v_prev, w_prev, a_prev, dw_prev = R_i, p_i, v_i, w_i, a_i, dw_i
    h = np.empty((B, n))                                                 # torque unit (backward)
    f_child, m_child = np.zeros((3, B)), np.zeros((3, B))
    for i in reversed(range(n)):
        fi = out["f"][i] + f_child
        mi = out["m"][i] + m_child
        h[:, i] = robot.axis[i] @ mi
        f_child = _cmv(R_rel[i], fi)
        m_child = _cmv(R_rel[i], mi) + _ccross(robot.p_parent[i][:, None], f_child)
    last = {"R": (3, 0, 1, 2)}                                            # back to (B, n, ...)
    return LinkPass(**{k: np.stack(v).transpose(last.get(k, (2, 0, 1))) for k, v in out.items()},
                    h=h)


@dataclass
class Terms:
    """The TS-CTC terms of a batch of states (SPEC §2; golden.tsctc.terms): p, R, J, dx, dJdq,
    M, h, Lambda, hx (and the helpers the control law uses), world axes."""
    p: np.ndarray
    R: np.ndarray
    J: np.ndarray
    dx: np.ndarray
    dJdq: np.ndarray
    M: np.ndarray
    h: np.ndarray
    Lambda: np.ndarray
    hx: np.ndarray
    Minv: np.ndarray


def end_effector(robot: Robot, lp: LinkPass):
    """Forward kinematics of the end-effector frame from the last link's pose."""
    Rn, pn = lp.R[:, -1], lp.p[:, -1]
    return Rn @ robot.R_ee, pn + _mv(Rn, robot.p_ee)


def pose(robot: Robot, q):
    """End-effector position ((B,) 3) and rotation ((B,) 3, 3) at joint angles q (n,) or
    (B, n): forward kinematics alone, so a singular pose is no error."""
    q = np.asarray(q, float)
    qb, dqb, single = _batched(q, np.zeros_like(q))
    R, p = end_effector(robot, link_pass(robot, qb, dqb))
    return (p[0], R[0]) if single else (p, R)


def jacobian(robot: Robot, lp: LinkPass, p_ee):
    """Geometric Jacobian (B, 6, n), world axes at the end-effector origin, from link poses."""
    z = np.einsum("bnij,nj->bni", lp.R, robot.axis)
    lin = cross(z, p_ee[:, None, :] - lp.p)
    return np.concatenate([lin, z], axis=-1).transpose(0, 2, 1)


def bias_acceleration(robot: Robot, lp: LinkPass):
    """dJdq: classical acceleration of the end-effector origin at ddq = 0, world axes."""
    Rn, r = lp.R[:, -1], robot.p_ee
    v, w, a, dw = lp.v[:, -1], lp.w[:, -1], lp.a[:, -1], lp.dw[:, -1]
    v_pt = v + cross(w, r)
    a_pt = a + cross(dw, r) + cross(w, v_pt)
    return np.concatenate([_mv(Rn, a_pt), _mv(Rn, dw)], axis=-1)


def mass_matrix(robot: Robot, lp: LinkPass):
    """M from the shared link poses by composite bodies (CRBA), world axes.

    Composite body k = links k..n. For a unit rate of joint k (axis z_k through p_k) it has
    linear momentum L_k = z_k x (s_k - m_k p_k) and angular momentum H_k = I_k(p_k) z_k about
    p_k, where m_k, s_k (first moment) and I_k are suffix sums over the links. Joint j <= k feels
    M[j, k] = z_j . (H_k + (p_k - p_j) x L_k). Computed components first, like link_pass.
    """
    R = np.ascontiguousarray(lp.R.transpose(2, 3, 0, 1))              # (3, 3, B, n)
    p = np.ascontiguousarray(lp.p.transpose(2, 0, 1))                 # (3, B, n)
    z = np.einsum("ijbn,nj->ibn", R, robot.axis)                      # joint axes, world
    c = p + np.einsum("ijbn,nj->ibn", R, robot.com)                   # link COMs, world
    mc = robot.mass[::-1].cumsum()[::-1]                              # composite masses
    eye = np.eye(3)[:, :, None, None]
    I_world = np.einsum("ijbn,njk,lkbn->ilbn", R, robot.inertia, R)
    I_origin = I_world + robot.mass * ((c * c).sum(0) * eye - c[:, None] * c[None, :])
    s = (robot.mass * c)[..., ::-1].cumsum(axis=-1)[..., ::-1]
    Io = I_origin[..., ::-1].cumsum(axis=-1)[..., ::-1]
    I_joint = (Io + (mc * (p * p).sum(0) - 2 * (s * p).sum(0)) * eye
               + s[:, None] * p[None, :] + p[:, None] * s[None, :] - mc * p[:, None] * p[None, :])
    L = _ccross(z, s - mc * p)                                         # (3, B, k)
    H = np.einsum("ijbk,jbk->ibk", I_joint, z)
    lever = p[:, :, None, :] - p[:, :, :, None]                       # [j, k]: p_k - p_j
    moment = H[:, :, None, :] + _ccross(lever, L[:, :, None, :])
    upper = np.einsum("ibj,ibjk->bjk", z, moment)                     # valid where j <= k
    upper = np.where(np.triu(np.ones((robot.n, robot.n), dtype=bool)), upper, 0.0)
    return upper + np.triu(upper, 1).transpose(0, 2, 1)


def _batched(q, dq):
    q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    single = q.ndim == 1
    if single:
        q, dq = q[None], dq[None]
    if q.shape != dq.shape or q.ndim != 2:
        raise ValueError(f"q and dq must both be (B, n) or (n,), got {q.shape} and {dq.shape}")
    return q, dq, single


def _terms_batched(robot: Robot, q, dq, damping=0.0) -> Terms:
    if q.shape[1] != robot.n:
        raise ValueError(f"{robot.name} has {robot.n} joints, states have {q.shape[1]}")
    lp = link_pass(robot, q, dq)
    R, p = end_effector(robot, lp)
    J = jacobian(robot, lp, p)
    M = mass_matrix(robot, lp)
    Minv = np.linalg.inv(M)
    JMinv = J @ Minv
    A = JMinv @ J.transpose(0, 2, 1) + damping ** 2 * np.eye(6)
    Lam = np.linalg.inv(A)
    Lam = 0.5 * (Lam + Lam.transpose(0, 2, 1))
    dJdq = bias_acceleration(robot, lp)
    hx = _mv(Lam, _mv(JMinv, lp.h) - dJdq)
    return Terms(p=p, R=R, J=J, dx=_mv(J, dq), dJdq=dJdq, M=M, h=lp.h, Lambda=Lam, hx=hx,
                 Minv=Minv)


def _unbatch(obj, single):
    if not single:
        return obj
    return type(obj)(**{k: v[0] for k, v in vars(obj).items()})


def terms(robot: Robot, q, dq, damping: float = 0.0) -> Terms:
    """All TS-CTC terms for states (B, n) or (n,): p R J dx dJdq M h Lambda hx (and Minv)."""
    q, dq, single = _batched(q, dq)
    return _unbatch(_terms_batched(robot, q, dq, damping), single)


def orientation_error(R, R_d):
    """e_o = 1/2 sum_i R[:, i] x R_d[:, i], world axes."""
    return 0.5 * cross(R.swapaxes(-1, -2), R_d.swapaxes(-1, -2)).sum(axis=-2)


def _gain(k, B):
    k = np.asarray(k, dtype=float)
    return np.broadcast_to(k, (B, 6)) if k.ndim <= 1 else k


LAWS = ("paper", "joint-bias")


def control(robot: Robot, q, dq, p_d, R_d, dx_d, ddx_d, kp, kv, damping=0.0, kn=0.0,
            law="paper"):
    """TS-CTC torque (SPEC §2), unclamped. kp, kv: scalar, (6,) or (B, 6) gains.

    law "paper" (default): F = Lambda a* + hx, tau = J^T F; "joint-bias": tau = J^T Lambda
    (a* - dJdq) + h (the same in task space; in the null space of a redundant arm it keeps the
    gravity compensation the paper's law leaves out). kn: null-space joint damping
    (I - J^T Jbar^T)(-kn dq), Jbar = M^-1 J^T Lambda, with either law."""
    if law not in LAWS:
        raise ValueError(f"law must be one of {LAWS}, got {law!r}")
    q, dq, single = _batched(q, dq)
    B = q.shape[0]
    t = _terms_batched(robot, q, dq, damping)
    p_d = np.broadcast_to(np.asarray(p_d, float), (B, 3))
    R_d = np.broadcast_to(np.asarray(R_d, float), (B, 3, 3))
    dx_d = np.broadcast_to(np.asarray(dx_d, float), (B, 6))
    ddx_d = np.broadcast_to(np.asarray(ddx_d, float), (B, 6))
    e = np.concatenate([p_d - t.p, orientation_error(t.R, R_d)], axis=-1)
    de = dx_d - t.dx
    a_star = ddx_d + _gain(kp, B) * e + _gain(kv, B) * de
    if law == "paper":
        tau = _mtv(t.J, _mv(t.Lambda, a_star) + t.hx)
    else:
        tau = _mtv(t.J, _mv(t.Lambda, a_star - t.dJdq)) + t.h
    if np.any(np.asarray(kn) != 0):
        tau0 = -np.asarray(kn, float) * dq
        JbarT = t.Lambda @ t.J @ t.Minv                              # (B, 6, n)
        tau = tau + tau0 - _mtv(t.J, _mv(JbarT, tau0))
    return tau[0] if single else tau


def clamp_torque(robot: Robot, tau):
    """What the hardware does last: clamp to the URDF effort limits; returns (tau, clamped)."""
    tau = np.asarray(tau, float)
    clamped = np.any(np.abs(tau) > robot.tau_max, axis=-1)
    return np.clip(tau, -robot.tau_max, robot.tau_max), clamped
