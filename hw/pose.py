"""Pose unit: link transforms from sin/cos of q and the URDF's fixed transforms.

Model and equations: golden/fixed/pose.py (the same per-link programs, scheduled here as
microcode onto `lanes` multiply-accumulate lanes; see hw/engine.py for the stream contract and
timing). Stream fields: hw.fields.unit_fields(robot, "pose").
"""
from golden.fixed import pose as model
from hw import fields
from hw.engine import DataflowUnit


class PoseUnit(DataflowUnit):
    def __init__(self, robot, lanes=2, overlap=True):
        super().__init__(model.unit(robot), robot.n, *fields.unit_fields(robot, "pose"),
                         lanes=lanes, overlap=overlap)
