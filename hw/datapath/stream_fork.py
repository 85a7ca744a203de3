"""Stream fork: one input item goes to any subset of two outputs, each taking it when ready.

`need_a`, `need_b` (combinational from the payload, given by the owner) say which outputs want
the item; an item nobody needs is consumed and dropped. The input is released once every
output that needs it has taken it; an output that took it early is not offered it again (so a
stall on one branch neither duplicates nor loses items on the other).
"""
from amaranth.hdl import Module, Signal
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out


class StreamFork(wiring.Component):
    """Fork (module docstring): i to a and/or b as need_a / need_b say; layout: the payload
    shape of all three streams. Nothing lost or duplicated under back-pressure."""

    def __init__(self, layout):
        super().__init__({
            "i": In(stream.Signature(layout)),
            "a": Out(stream.Signature(layout)),
            "b": Out(stream.Signature(layout)),
            "need_a": In(1),
            "need_b": In(1),
        })
        # the waiting item went to a / to b already (not ports; made here so that the formal
        # proof's k-induction can tie its per-item counts to them)
        self.done_a, self.done_b = Signal(name="done_a"), Signal(name="done_b")

    def elaborate(self, platform):
        m = Module()
        done_a, done_b = self.done_a, self.done_b
        ok_a = ~self.need_a | done_a | self.a.ready
        ok_b = ~self.need_b | done_b | self.b.ready
        m.d.comb += [
            self.a.payload.eq(self.i.payload), self.b.payload.eq(self.i.payload),
            self.a.valid.eq(self.i.valid & self.need_a & ~done_a),
            self.b.valid.eq(self.i.valid & self.need_b & ~done_b),
            self.i.ready.eq(ok_a & ok_b),
        ]
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [done_a.eq(0), done_b.eq(0)]
        with m.Elif(self.i.valid):
            with m.If(self.a.valid & self.a.ready):
                m.d.sync += done_a.eq(1)
            with m.If(self.b.valid & self.b.ready):
                m.d.sync += done_b.eq(1)
        return m
