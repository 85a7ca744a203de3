"""Pinocchio's answer for the TS-CTC terms, state by state: the referee of golden.tsctc.

Only tests and benchmarks use this; the golden models never do.
"""
from __future__ import annotations

import numpy as np

from golden.robot import Robot, frame_id


class PinocchioReferee:
    """Holds one Pinocchio model/data pair of the robot's reduced chain."""

    def __init__(self, robot: Robot):
        import pinocchio as pin
        self.pin = pin
        self.robot = robot
        self.model = robot.pinocchio_model()
        self.data = self.model.createData()
        self.frame = frame_id(self.model, robot.ee_frame)   # the BODY frame where ambiguous

    def state(self, q, dq) -> dict:
        """All terms of one state, as SPEC §2 defines them through Pinocchio's functions."""
        pin, model, data, fid = self.pin, self.model, self.data, self.frame
        pin.forwardKinematics(model, data, q, dq, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        X = data.oMf[fid]
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        dJdq = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T          # crba fills the upper triangle only
        h = pin.nonLinearEffects(model, data, q, dq)
        return dict(p=X.translation.copy(), R=X.rotation.copy(), J=J.copy(), dx=J @ dq,
                    dJdq=dJdq.copy(), M=M, h=h.copy())

    def terms(self, q, dq, damping: float = 0.0) -> dict:
        """Batched (B, n) states -> dict of stacked arrays, Lambda and hx from Pinocchio's J, M, h."""
        rows = [self.state(qi, dqi) for qi, dqi in zip(np.atleast_2d(q), np.atleast_2d(dq))]
        out = {k: np.stack([r[k] for r in rows]) for k in rows[0]}
        Minv = np.linalg.inv(out["M"])
        JMinv = out["J"] @ Minv
        A = JMinv @ out["J"].transpose(0, 2, 1) + damping ** 2 * np.eye(6)
        out["Lambda_inv"] = A
        out["Lambda"] = np.linalg.inv(A)
        out["hx"] = np.einsum("bij,bj->bi", out["Lambda"],
                              np.einsum("bij,bj->bi", JMinv, out["h"]) - out["dJdq"])
        return out
