"""Pose unit: link transforms from sin/cos of q and the URDF's fixed transforms.

Model and equations: golden/fixed/dataflow/pose.py (the same per-link programs, scheduled here as
microcode onto `lanes` multiply-accumulate lanes; see hw/datapath/engine.py for the stream contract
and timing). Stream fields: hw.datapath.fields.unit_fields(robot, "pose").
"""
from golden.fixed.dataflow import pose as model
from hw.datapath import fields
from hw.datapath.engine import AUTO, DataflowUnit


class PoseUnit(DataflowUnit):
    """Pose unit: per link, R = R_prev R_rel and p = p_prev + R_prev r (golden/fixed/dataflow/pose.py).
    Ports (hw/datapath/engine.py): i {meta, hw.datapath.fields pose_in}, o {meta, pose_out}; one
    item per link, links 0 .. n-1; `lanes` (full, constant) MAC lanes; overlap: accept the next link
    while this one drains (where it shortens the pass); regfile: "auto"
    (hw.datapath.engine.choose_regfile), "ff", "ram" or "ram_by_link"."""

    def __init__(self, robot, lanes=2, overlap=True, regfile=AUTO):
        super().__init__(model.unit(robot), robot.n, *fields.unit_fields(robot, "pose"),
                         lanes=lanes, overlap=overlap, regfile=regfile)
