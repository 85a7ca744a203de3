"""All unit designs side by side in one Verilog top, so each simulator compiles them once.

Ports are the units' own, prefixed with the unit name: `pose_i__payload`, `pose_o__ready`, ...
The unit testbench (sim/tb_unit.py) drives the unit named by CORKI_UNIT; the others idle.
"""
from amaranth.hdl import Module
from amaranth.lib import wiring


class UnitWrapper(wiring.Component):
    """All units side by side (module docstring): units {name: component}; ports
    `<name>_i`, `<name>_o` are the units' own i and o."""

    def __init__(self, units):
        self.units = dict(units)
        members = {}
        for name, u in self.units.items():
            members[f"{name}_i"] = u.signature.members["i"]
            members[f"{name}_o"] = u.signature.members["o"]
        super().__init__(members)

    def elaborate(self, platform):
        m = Module()
        for name, u in self.units.items():
            m.submodules[name] = u
            wiring.connect(m, wiring.flipped(getattr(self, f"{name}_i")), u.i)
            wiring.connect(m, u.o, wiring.flipped(getattr(self, f"{name}_o")))
        return m
