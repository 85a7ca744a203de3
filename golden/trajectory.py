"""Trajectory segments: what the policy emits and the accelerator's trajectory unit evaluates.

One segment (docs/TRAJECTORY.md has the why):

    t0        s      start time
    duration  s      T > 0; normalised time tau = (t - t0) / T runs over [0, 1]
    p0        m      (3,)   start position, world
    R0               (3,3)  start orientation, world
    pos       m      (3,4)  p_d(tau)  = p0 + sum_k pos[:, k] tau^k          (x, y, z cubics)
    axis             (3,)   unit rotation axis, world
    angle     rad    (4,)   theta(tau) = sum_k angle[k] tau^k              (one angle cubic)
                            R_d(tau) = Rot(axis, theta(tau)) @ R0

Because the axis is fixed within a segment, w_d = axis * dtheta/dt and dw_d = axis * d2theta/dt2
are the exact angular velocity and acceleration of R_d (world axes): no approximation. A
trajectory unit needs four cubic evaluations (Horner), one sin/cos and a 3x3 product per tick.

After the segment ends the set-point holds the final pose with zero velocity and acceleration
and reports `expired`; a time before t0 is an error.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from golden.tsctc import axis_rotation

DEGREE = 3
# The flat float layout of one segment (one place for it): field, shape, in this order.
LAYOUT = (("t0", ()), ("duration", ()), ("p0", (3,)), ("R0", (3, 3)), ("pos", (3, DEGREE + 1)),
          ("axis", (3,)), ("angle", (DEGREE + 1,)))
WIDTH = sum(int(np.prod(s)) for _, s in LAYOUT)


@dataclass(frozen=True)
class Setpoint:
    """Targets at K control ticks, evaluated from segments (docs/TRAJECTORY.md)."""
    p: np.ndarray       # (K, 3) m
    R: np.ndarray       # (K, 3, 3)
    dx: np.ndarray      # (K, 6) (v; w) m/s, rad/s, world
    ddx: np.ndarray     # (K, 6) (dv; dw) m/s^2, rad/s^2, world
    expired: np.ndarray  # (K,) bool: t past the segment's end, final pose held


@dataclass(frozen=True)
class Segment:
    """One trajectory segment in the docs/TRAJECTORY.md format: start time and duration,
    start pose, normalised-time cubic coefficients of position and of one angle about a fixed
    axis."""
    t0: float
    duration: float
    p0: np.ndarray
    R0: np.ndarray
    pos: np.ndarray
    axis: np.ndarray
    angle: np.ndarray

    def __post_init__(self):
        for name, shape in LAYOUT:
            # an own C-ordered copy: BLAS rounds a product by its operands' memory layout, so a
            # segment built by fit_segment (transposed arrays) and the same one read back from a
            # file would otherwise evaluate a last bit apart
            value = np.array(getattr(self, name), dtype=float, order="C")
            if value.shape != shape:
                raise ValueError(f"segment field {name} must have shape {shape}, got {value.shape}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"segment field {name} is not finite: {value}")
            object.__setattr__(self, name, float(value) if shape == () else value)
        if self.duration <= 0:
            raise ValueError(f"segment duration must be > 0 s, got {self.duration}")
        if abs(np.linalg.norm(self.axis) - 1.0) > 1e-9:
            raise ValueError(f"segment axis must be a unit vector, |axis| = {np.linalg.norm(self.axis)}")
        if np.max(np.abs(self.R0.T @ self.R0 - np.eye(3))) > 1e-9 or np.linalg.det(self.R0) < 0:
            raise ValueError("segment R0 is not a rotation matrix")

    @property
    def t_end(self) -> float:
        return self.t0 + self.duration

    def to_array(self) -> np.ndarray:
        return np.concatenate([np.ravel(getattr(self, name)) for name, _ in LAYOUT])

    @classmethod
    def from_array(cls, flat) -> "Segment":
        flat = np.asarray(flat, dtype=float)
        if flat.shape != (WIDTH,):
            raise ValueError(f"a segment is {WIDTH} floats, got shape {flat.shape}")
        fields, at = {}, 0
        for name, shape in LAYOUT:
            size = int(np.prod(shape))
            fields[name] = flat[at:at + size].reshape(shape)
            at += size
        return cls(**fields)

    def evaluate(self, t) -> Setpoint:
        """Set-point at times t (scalar or (K,)), in seconds."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if np.any(t < self.t0 - 1e-12):
            raise ValueError(f"time {t.min()} s is before the segment start {self.t0} s")
        expired = t > self.t_end
        tau = np.clip((t - self.t0) / self.duration, 0.0, 1.0)
        T = self.duration
        powers = tau[:, None] ** np.arange(DEGREE + 1)                       # 1, tau, tau^2, tau^3
        k = np.arange(DEGREE + 1)
        d1 = np.concatenate([np.zeros((len(t), 1)), powers[:, :-1] * k[1:]], axis=1) / T
        d2 = np.concatenate([np.zeros((len(t), 2)), powers[:, :-2] * (k[2:] * (k[2:] - 1))],
                            axis=1) / T ** 2
        d1[expired] = 0.0
        d2[expired] = 0.0
        theta = powers @ self.angle
        p = self.p0 + powers @ self.pos.T
        R = axis_rotation(self.axis, theta) @ self.R0
        dx = np.concatenate([d1 @ self.pos.T, np.outer(d1 @ self.angle, self.axis)], axis=1)
        ddx = np.concatenate([d2 @ self.pos.T, np.outer(d2 @ self.angle, self.axis)], axis=1)
        return Setpoint(p=p, R=R, dx=dx, ddx=ddx, expired=expired)


def rotation_log(R):
    """Rotation vectors (..., 3) of rotations (..., 3, 3); angles in [0, pi)."""
    R = np.asarray(R, dtype=float)
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    vee = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                    R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    sin = np.sin(angle)
    scale = np.where(sin > 1e-9, angle / np.where(sin > 1e-9, 2 * sin, 1.0), 0.5)
    if np.any(angle > np.pi - 1e-6):
        raise ValueError("rotation_log: rotation of (nearly) pi has no unique log")
    return vee * scale[..., None]


def fit_segment(t0, duration, p0, R0, times, positions, rotations) -> Segment:
    """Least-squares cubic segment through waypoints (times in s after t0, world poses).

    The start pose anchors tau = 0. The axis is the principal direction of the waypoints'
    rotation vectors relative to R0; the angle cubic fits their projection on it. For waypoints
    that rotate about one axis (what the policy's short segments do, nearly) the fit is exact.
    With fewer than three waypoints the polynomials stop at the degree they determine (one
    waypoint: a straight line at constant speed), not at a minimum-norm cubic.
    """
    times = np.asarray(times, dtype=float)
    positions = np.asarray(positions, dtype=float)
    if positions.shape != (len(times), 3) or np.shape(rotations) != (len(times), 3, 3):
        raise ValueError("fit_segment: times (K,), positions (K, 3), rotations (K, 3, 3)")
    if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(rotations))):
        raise ValueError("fit_segment: waypoints are not finite")
    R0 = np.asarray(R0, dtype=float)
    tau = np.concatenate([[0.0], times / duration])
    V = tau[:, None] ** np.arange(DEGREE + 1)
    V[:, min(DEGREE, len(times)) + 1:] = 0.0     # lstsq's minimum norm sets those terms to 0
    dp = np.concatenate([np.zeros((1, 3)), positions - p0])
    pos = np.linalg.lstsq(V, dp, rcond=None)[0].T
    phi = rotation_log(np.asarray(rotations) @ R0.T)
    if np.max(np.linalg.norm(phi, axis=-1)) < 1e-12:
        axis, theta = np.array([0.0, 0.0, 1.0]), np.zeros(len(times))
    else:
        axis = np.linalg.svd(phi, full_matrices=False)[2][0]
        if phi[np.argmax(np.linalg.norm(phi, axis=-1))] @ axis < 0:
            axis = -axis
        theta = phi @ axis
    angle = np.linalg.lstsq(V, np.concatenate([[0.0], theta]), rcond=None)[0]
    return Segment(t0=t0, duration=duration, p0=p0, R0=R0, pos=pos, axis=axis, angle=angle)


def save_segments(path, segments) -> None:
    np.savez(path, segments=np.stack([s.to_array() for s in segments]),
             layout=np.array([name for name, _ in LAYOUT]))


def load_segments(path) -> list[Segment]:
    """The segments save_segments wrote to `path`; ValueError for anything else."""
    import zipfile
    if not zipfile.is_zipfile(path):        # np.load would guess a pickle and say so
        raise ValueError("not an .npz of segments (save_segments)")
    with np.load(path) as data:
        if tuple(data["layout"]) != tuple(name for name, _ in LAYOUT):
            raise ValueError(f"{path}: segment layout {tuple(data['layout'])} is not this version's")
        return [Segment.from_array(row) for row in data["segments"]]
