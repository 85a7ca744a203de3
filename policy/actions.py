"""CALVIN action conventions, in one place (synthetic tasks, not CALVIN).

A 7-D relative action per 30 Hz step, the format CALVIN calls `rel_actions`:

    a[0:3]  position delta of the end effector, world axes, metres x POS_SCALE, clipped to +-1
    a[3:6]  orientation delta as extrinsic x-y-z Euler angles of R_next R_now^T (world axes),
            radians x ROT_SCALE, clipped to +-1
    a[6]    gripper: +1 open, -1 closed (CALVIN: close -1, open 1)

So one step moves at most 1/POS_SCALE = 2 cm and turns at most 1/ROT_SCALE = 0.05 rad per axis.
`points` (what Corki predicts) are cumulative sums of the 6 pose channels over the next steps:
point k is the displacement after k + 1 steps, in the same scaled units.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

RATE_HZ = 30.0
DT = 1.0 / RATE_HZ
POS_SCALE = 50.0
ROT_SCALE = 20.0
SCALE = np.array([POS_SCALE] * 3 + [ROT_SCALE] * 3)
OPEN, CLOSED = 1.0, -1.0


def euler_to_matrix(euler):
    """(..., 3) extrinsic xyz Euler angles -> (..., 3, 3)."""
    euler = np.asarray(euler, dtype=float)
    return Rotation.from_euler("xyz", euler.reshape(-1, 3)).as_matrix().reshape(euler.shape[:-1] + (3, 3))


def matrix_to_euler(R):
    """(..., 3, 3) -> (..., 3) extrinsic xyz Euler angles."""
    R = np.asarray(R, dtype=float)
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_euler("xyz").reshape(R.shape[:-2] + (3,))


def yaw_down(yaw):
    """End-effector orientation pointing down (tool z = -world z) turned by `yaw` about world z."""
    yaw = np.asarray(yaw, dtype=float)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros(yaw.shape + (3, 3))
    # Rz(yaw) @ diag(1, -1, -1)
    R[..., 0, 0], R[..., 0, 1] = c, s
    R[..., 1, 0], R[..., 1, 1] = s, -c
    R[..., 2, 2] = -1.0
    return R


def yaw_of(R):
    """Yaw of a pointing-down orientation (angle of its tool x axis in the world x-y plane)."""
    R = np.asarray(R, dtype=float)
    return np.arctan2(R[..., 1, 0], R[..., 0, 0])


def wrap(angle):
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def encode(p0, R0, p1, R1):
    """Scaled, clipped 6-D pose action that moves (p0, R0) towards (p1, R1)."""
    dp = (np.asarray(p1) - np.asarray(p0)) * POS_SCALE
    de = matrix_to_euler(np.asarray(R1) @ np.swapaxes(np.asarray(R0), -1, -2)) * ROT_SCALE
    return np.clip(np.concatenate([dp, de], axis=-1), -1.0, 1.0)


def apply(p, R, action6):
    """Execute scaled 6-D pose actions (clipped here, so bad magnitudes cannot leak through)."""
    a = np.clip(np.asarray(action6, dtype=float), -1.0, 1.0)
    return p + a[..., :3] / POS_SCALE, euler_to_matrix(a[..., 3:6] / ROT_SCALE) @ R


def points_to_actions(points):
    """(..., N, 6) cumulative points -> (..., N, 6) per-step actions (differences, start at 0)."""
    points = np.asarray(points, dtype=float)
    prev = np.concatenate([np.zeros_like(points[..., :1, :]), points[..., :-1, :]], axis=-2)
    return points - prev
