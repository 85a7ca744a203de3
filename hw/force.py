"""Force unit: each link's net force and moment, gravity included (R^T g).

Model and equations: golden/fixed/force.py (the same per-link programs, scheduled here as
microcode onto `lanes` multiply-accumulate lanes; see hw/engine.py for the stream contract and
timing). Input stream fields: hw.fields.ACCELERATION_OUT; output: hw.fields.FORCE_OUT.
"""
from golden.fixed import force as model
from hw import fields
from hw.engine import DataflowUnit


class ForceUnit(DataflowUnit):
    def __init__(self, robot, lanes=3, overlap=True):
        super().__init__(model.unit(robot), robot.n, fields.ACCELERATION_OUT, fields.FORCE_OUT, lanes=lanes,
                         overlap=overlap)
