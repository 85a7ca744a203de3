"""Force unit: each link's net force and moment, gravity included (R^T g).

Model and equations: golden/fixed/dataflow/force.py (the same per-link programs, scheduled here as
microcode onto `lanes` multiply-accumulate lanes; see hw/datapath/engine.py for the stream contract
and timing). Stream fields: hw.datapath.fields.unit_fields(robot, "force").
"""
from golden.fixed.dataflow import force as model
from hw.datapath import fields
from hw.datapath.engine import AUTO, DataflowUnit


class ForceUnit(DataflowUnit):
    """Force unit: per link, Newton-Euler force and moment with gravity (golden/fixed/dataflow/force.py).
    Ports (hw/datapath/engine.py): i {meta, acceleration_out}, o {meta, force_out}; one item per
    link, 0 .. n-1 (the pacer of the forward pass: 12 cycles a link for the Panda on 4 lanes);
    lanes, overlap, regfile as for every engine unit (regfile "auto":
    hw.datapath.engine.choose_regfile)."""

    def __init__(self, robot, lanes=3, overlap=True, regfile=AUTO):
        super().__init__(model.unit(robot), robot.n, *fields.unit_fields(robot, "force"),
                         lanes=lanes, overlap=overlap, regfile=regfile)
