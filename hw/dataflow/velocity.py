"""Velocity unit: link twist (v, w) in the link frame from the parent's.

Model and equations: golden/fixed/dataflow/velocity.py (the same per-link programs, scheduled here
as microcode onto `lanes` multiply-accumulate lanes; see hw/datapath/engine.py for the stream
contract and timing). Stream fields: hw.datapath.fields.unit_fields(robot, "velocity").
"""
from golden.fixed.dataflow import velocity as model
from hw.datapath import fields
from hw.datapath.engine import AUTO, DataflowUnit


class VelocityUnit(DataflowUnit):
    """Velocity unit: per link, w = R_rel^T w_prev + axis dq, v = R_rel^T (v_prev + w_prev x r)
    (golden/fixed/dataflow/velocity.py). Ports (hw/datapath/engine.py): i {meta, pose_out}, o {meta,
    velocity_out}; one item per link, 0 .. n-1; lanes, overlap, regfile as for every
    engine unit (regfile "auto": hw.datapath.engine.choose_regfile)."""

    def __init__(self, robot, lanes=1, overlap=True, regfile=AUTO):
        super().__init__(model.unit(robot), robot.n, *fields.unit_fields(robot, "velocity"),
                         lanes=lanes, overlap=overlap, regfile=regfile)
