"""End-effector unit: p, R, twist dx and dJdq of the end-effector frame (last link only).

Model and equations: golden/fixed/dataflow/end_effector.py (the same per-link programs, scheduled
here as microcode onto `lanes` multiply-accumulate lanes; see hw/datapath/engine.py for the stream
contract and timing). Stream fields: hw.datapath.fields.unit_fields(robot, "end_effector").
"""
from golden.fixed.dataflow import end_effector as model
from hw.datapath import fields
from hw.datapath.engine import AUTO, DataflowUnit


class EndEffectorUnit(DataflowUnit):
    """End-effector unit: on the last link, P, R_ee, dx and dJdq of the end-effector frame
    (golden/fixed/dataflow/end_effector.py). Ports (hw/datapath/engine.py): i {meta,
    acceleration_out} (the last link only), o {meta, end_effector_out}; one item per step;
    lanes, overlap, regfile as for every engine unit (regfile "auto":
    hw.datapath.engine.choose_regfile)."""

    def __init__(self, robot, lanes=2, overlap=True, regfile=AUTO):
        super().__init__(model.unit(robot), robot.n, *fields.unit_fields(robot, "end_effector"),
                         lanes=lanes, overlap=overlap, regfile=regfile)
