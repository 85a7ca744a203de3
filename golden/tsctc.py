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


def link_pass(robot: Robot, q, dq) -> LinkPass:
    """The dataflow part: pose -> velocity -> acceleration -> force, then torques tip to base."""
    B, n = q.shape
    R = np.empty((B, n, 3, 3)); p = np.empty((B, n, 3))
    v = np.empty((B, n, 3)); w = np.empty((B, n, 3))
    a = np.empty((B, n, 3)); dw = np.empty((B, n, 3))
    f = np.empty((B, n, 3)); m = np.empty((B, n, 3))
    R_rel = np.empty((B, n, 3, 3))
    R_prev, p_prev = np.broadcast_to(np.eye(3), (B, 3, 3)), np.zeros((B, 3))
    v_prev, w_prev, a_prev, dw_prev = (np.zeros((B, 3)) for _ in range(4))
    g_world = -robot.gravity  # the gravity trick: the base accelerates upwards at g
    for i in range(n):
        s = robot.axis[i]
        Rr = robot.R_parent[i] @ axis_rotation(s, q[:, i])          # pose unit
        r = robot.p_parent[i]
        R_rel[:, i] = Rr
        R[:, i] = R_prev @ Rr
        p[:, i] = p_prev + _mv(R_prev, r)
        sd = s * dq[:, i:i + 1]                                      # velocity unit
        w[:, i] = _mtv(Rr, w_prev) + sd
        v[:, i] = _mtv(Rr, v_prev + cross(w_prev, r))
        dw[:, i] = _mtv(Rr, dw_prev) + cross(w[:, i], sd)         # acceleration unit
        a[:, i] = _mtv(Rr, a_prev + cross(dw_prev, r)) + cross(v[:, i], sd)
        mass, c, Ic = robot.mass[i], robot.com[i], robot.inertia[i]   # force unit
        Io = Ic - mass * (skew(c) @ skew(c))
        ag = a[:, i] + _mtv(R[:, i], g_world)
        L = mass * (v[:, i] + cross(w[:, i], c))
        H = _mv(Io, w[:, i]) + mass * cross(c, v[:, i])
        f[:, i] = mass * (ag + cross(dw[:, i], c)) + cross(w[:, i], L)
        m[:, i] = (_mv(Io, dw[:, i]) + mass * cross(c, ag) + cross(w[:, i], H)
                   + cross(v[:, i], L))
        R_prev, p_prev = R[:, i], p[:, i]
        v_prev, w_prev, a_prev, dw_prev = v[:, i], w[:, i], a[:, i], dw[:, i]
    h = np.empty((B, n))                                             # torque unit (backward)
    f_child, m_child = np.zeros((B, 3)), np.zeros((B, 3))
    for i in reversed(range(n)):
        fi = f[:, i] + f_child
        mi = m[:, i] + m_child
        h[:, i] = mi @ robot.axis[i]
        f_child = _mv(R_rel[:, i], fi)
        m_child = _mv(R_rel[:, i], mi) + cross(robot.p_parent[i], f_child)
    return LinkPass(R=R, p=p, v=v, w=w, a=a, dw=dw, f=f, m=m, h=h)


@dataclass
class Terms:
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
    M[j, k] = z_j . (H_k + (p_k - p_j) x L_k).
    """
    z = np.einsum("bnij,nj->bni", lp.R, robot.axis)                  # joint axes, world
    c = lp.p + np.einsum("bnij,nj->bni", lp.R, robot.com)            # link COMs, world
    mc = robot.mass[::-1].cumsum()[::-1]                             # composite masses
    first = robot.mass[None, :, None] * c
    I_origin = (lp.R @ robot.inertia[None] @ lp.R.transpose(0, 1, 3, 2)
                + robot.mass[None, :, None, None] * (np.einsum("bni,bni->bn", c, c)[..., None, None]
                                                    * np.eye(3) - c[..., :, None] * c[..., None, :]))
    s = first[:, ::-1].cumsum(axis=1)[:, ::-1]
    Io = I_origin[:, ::-1].cumsum(axis=1)[:, ::-1]
    p = lp.p
    sp = np.einsum("bni,bni->bn", s, p)
    pp = np.einsum("bni,bni->bn", p, p)
    I_joint = (Io + (mc * pp - 2 * sp)[..., None, None] * np.eye(3)
               + s[..., :, None] * p[..., None, :] + p[..., :, None] * s[..., None, :]
               - mc[None, :, None, None] * p[..., :, None] * p[..., None, :])
    L = cross(z, s - mc[None, :, None] * p)                        # (B, k, 3)
    H = _mv(I_joint, z)
    lever = p[:, None, :, :] - p[:, :, None, :]                      # [j, k]: p_k - p_j
    moment = H[:, None, :, :] + cross(lever, L[:, None, :, :])
    upper = np.einsum("bji,bjki->bjk", z, moment)                    # valid where j <= k
    keep = np.triu(np.ones((robot.n, robot.n), dtype=bool))
    upper = np.where(keep, upper, 0.0)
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


def control(robot: Robot, q, dq, p_d, R_d, dx_d, ddx_d, kp, kv, damping=0.0, kn=0.0):
    """TS-CTC torque (SPEC §2), unclamped. kp, kv: scalar, (6,) or (B, 6) gains."""
    q, dq, single = _batched(q, dq)
    B = q.shape[0]
    t = _terms_batched(robot, q, dq, damping)
    p_d = np.broadcast_to(np.asarray(p_d, float), (B, 3))
    R_d = np.broadcast_to(np.asarray(R_d, float), (B, 3, 3))
    dx_d = np.broadcast_to(np.asarray(dx_d, float), (B, 6))
    ddx_d = np.broadcast_to(np.asarray(ddx_d, float), (B, 6))
    e = np.concatenate([p_d - t.p, orientation_error(t.R, R_d)], axis=-1)
    de = dx_d - t.dx
    F = _mv(t.Lambda, ddx_d + _gain(kp, B) * e + _gain(kv, B) * de) + t.hx
    tau = _mtv(t.J, F)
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
