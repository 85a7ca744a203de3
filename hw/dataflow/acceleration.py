"""Acceleration unit: link acceleration at ddq = 0 (no gravity) from the parent's.

Model and equations: golden/fixed/dataflow/acceleration.py (the same per-link programs, scheduled
here as microcode onto `lanes` multiply-accumulate lanes; see hw/datapath/engine.py for the stream
contract and timing). Stream fields: hw.datapath.fields.unit_fields(robot, "acceleration").
"""
from golden.fixed.dataflow import acceleration as model
from hw.datapath import fields
from hw.datapath.engine import AUTO, DataflowUnit


class AccelerationUnit(DataflowUnit):
    """Acceleration unit: per link, dw, a at ddq = 0 without gravity and the momenta L, H_c
    (golden/fixed/dataflow/acceleration.py). Ports (hw/datapath/engine.py): i {meta, velocity_out},
    o {meta, acceleration_out}; one item per link, 0 .. n-1; lanes, overlap, regfile as for every
    engine unit (regfile "auto": hw.datapath.engine.choose_regfile)."""

    def __init__(self, robot, lanes=1, overlap=True, regfile=AUTO):
        super().__init__(model.unit(robot), robot.n, *fields.unit_fields(robot, "acceleration"),
                         lanes=lanes, overlap=overlap, regfile=regfile)
