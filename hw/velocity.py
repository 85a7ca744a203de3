"""Velocity unit: link twist (v, w) in the link frame from the parent's.

Model and equations: golden/fixed/velocity.py (the same per-link programs, scheduled here as
microcode onto `lanes` multiply-accumulate lanes; see hw/engine.py for the stream contract and
timing). Stream fields: hw.fields.unit_fields(robot, "velocity").
"""
from golden.fixed import velocity as model
from hw import fields
from hw.engine import DataflowUnit


class VelocityUnit(DataflowUnit):
    def __init__(self, robot, lanes=1, overlap=True):
        super().__init__(model.unit(robot), robot.n, *fields.unit_fields(robot, "velocity"),
                         lanes=lanes, overlap=overlap)
