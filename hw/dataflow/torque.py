"""Torque unit: the backward pass (tip to base) giving h = RNEA(q, dq, 0).

Model and equations: golden/fixed/dataflow/torque.py (the same per-link programs, scheduled here as
microcode onto `lanes` multiply-accumulate lanes; see hw/datapath/engine.py for the stream contract
and timing). Stream fields: hw.datapath.fields.unit_fields(robot, "torque").
"""
from golden.fixed.dataflow import torque as model
from hw.datapath import fields
from hw.datapath.engine import AUTO, DataflowUnit


class TorqueUnit(DataflowUnit):
    """Torque unit: the backward pass, h_i = axis . n_i and the parent's force and moment
    (golden/fixed/dataflow/torque.py). Ports (hw/datapath/engine.py): i {meta, force_out} links n-1
    .. 0 (from the line buffer), o {meta, h}; carried state: the child's accumulated force and
    moment; lanes, overlap, regfile as for every engine unit (regfile "auto":
    hw.datapath.engine.choose_regfile)."""

    def __init__(self, robot, lanes=1, overlap=True, regfile=AUTO):
        super().__init__(model.unit(robot), robot.n, *fields.unit_fields(robot, "torque"),
                         lanes=lanes, overlap=overlap, regfile=regfile)
