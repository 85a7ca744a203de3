"""Force unit: each link's net force and moment, gravity included (R^T g).

Model and equations: golden/fixed/force.py (the same per-link programs, scheduled here as
microcode onto `lanes` multiply-accumulate lanes; see hw/engine.py for the stream contract and
timing). Stream fields: hw.fields.unit_fields(robot, "force").
"""
from golden.fixed import force as model
from hw import fields
from hw.engine import DataflowUnit


class ForceUnit(DataflowUnit):
    def __init__(self, robot, lanes=3, overlap=True):
        super().__init__(model.unit(robot), robot.n, *fields.unit_fields(robot, "force"),
                         lanes=lanes, overlap=overlap)
