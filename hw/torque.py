"""Torque unit: the backward pass (tip to base) giving h = RNEA(q, dq, 0).

Model and equations: golden/fixed/torque.py (the same per-link programs, scheduled here as
microcode onto `lanes` multiply-accumulate lanes; see hw/engine.py for the stream contract and
timing). Input stream fields: hw.fields.FORCE_OUT; output: hw.fields.TORQUE_OUT.
"""
from golden.fixed import torque as model
from hw import fields
from hw.engine import DataflowUnit


class TorqueUnit(DataflowUnit):
    def __init__(self, robot, lanes=1, overlap=True):
        super().__init__(model.unit(robot), robot.n, fields.FORCE_OUT, fields.TORQUE_OUT, lanes=lanes,
                         overlap=overlap)
