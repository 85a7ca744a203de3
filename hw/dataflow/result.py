"""The dataflow part's result collector: a step's h words, its end-effector words and its time
stamp joined into one result (paper Sec. 4.2: the blue blocks' output).

Ports (n joints):
    h       In  stream payload_layout(["h"]): the TorqueUnit's items, links n-1 .. 0 (link 0 last)
    ee      In  stream payload_layout(END_EFFECTOR_OUT): the step's end-effector item (a FIFO)
    stamp   In  stream unsigned(32): the cycle the step was accepted in (a FIFO)
    now     In  unsigned(32): the cycle counter
    result  Out stream result_layout(n) {flags, cycles, p, R, dx, dJdq, h}
Behaviour: h items are stored by link; the result is valid in the cycle link 0's h arrives (if
the end-effector item and the stamp are there: they come first) and stays valid from the
registers until taken; then ee and stamp are taken with it. `cycles` = the cycle the result is
first valid - stamp, held while the result waits (back-pressure does not count, and the
payload is stable while stalled: sim/formal.py `result_collector`). flags = the OR of the h
items' and the end-effector item's. h is refused while a whole result waits.
"""
from amaranth.hdl import Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.datapath.formats import FLAG_BITS, WORD
from hw.datapath import fields
from hw.datapath.engine import payload_layout

STAMP_BITS = 32         # the cycle counter and the result's `cycles`


def result_layout(n):
    """The dataflow result: flags, cycles and the SPEC's terms of one step (n joints)."""
    def arr(k):
        return data.ArrayLayout(signed(WORD), k)
    return data.StructLayout({"flags": unsigned(FLAG_BITS), "cycles": unsigned(STAMP_BITS),
                              "p": arr(3), "R": arr(9), "dx": arr(6), "dJdq": arr(6),
                              "h": arr(n)})


class ResultCollector(wiring.Component):
    """Joins h (by link), the end-effector item and the time stamp into one result stream
    (module docstring: ports, timing)."""

    def __init__(self, n):
        self.n = n
        super().__init__({
            "h": In(stream.Signature(payload_layout(["h"]))),
            "ee": In(stream.Signature(payload_layout(fields.END_EFFECTOR_OUT))),
            "stamp": In(stream.Signature(unsigned(STAMP_BITS))),
            "now": In(unsigned(STAMP_BITS)),
            "result": Out(stream.Signature(result_layout(n))),
        })
        # Control state (not ports: the formal harness states its invariant over them).
        self.h_done = Signal()              # link 0's h is in: a whole result waits
        self.waiting = Signal()             # the result was offered and not taken
        self.cycles_held = Signal(STAMP_BITS)

    def elaborate(self, platform):
        m = Module()
        n, item = self.n, self.h.payload
        h = [Signal(signed(WORD), name=f"h{i}") for i in range(n)]
        h_flags = Signal(FLAG_BITS)
        take_h = self.h.valid & ~self.h_done
        m.d.comb += self.h.ready.eq(~self.h_done)
        with m.If(take_h):
            m.d.sync += h_flags.eq(h_flags | item.meta.flags)
            with m.Switch(item.meta.link):
                for i in range(n):
                    with m.Case(i):
                        m.d.sync += h[i].eq(item.h)
            with m.If(item.meta.link == 0):
                m.d.sync += self.h_done.eq(1)

        # Valid in the cycle link 0's h arrives (read from the item) and then from the registers.
        last_now = take_h & (item.meta.link == 0)
        ee, res = self.ee.payload, self.result.payload
        cycles_now = self.now - self.stamp.payload
        m.d.comb += [self.result.valid.eq(self.ee.valid & self.stamp.valid
                                          & (self.h_done | last_now)),
                     res.flags.eq(h_flags | ee.meta.flags | Mux(last_now, item.meta.flags, 0)),
                     res.cycles.eq(Mux(self.waiting, self.cycles_held, cycles_now))]
        for name, words in (("p", fields.END_EFFECTOR_OUT[:3]), ("R", fields.END_EFFECTOR_OUT[3:12]),
                            ("dx", fields.END_EFFECTOR_OUT[12:18]),
                            ("dJdq", fields.END_EFFECTOR_OUT[18:24])):
            for k, f in enumerate(words):
                m.d.comb += getattr(res, name)[k].eq(getattr(ee, f))
        for i in range(n):
            m.d.comb += res.h[i].eq(h[i] if i else Mux(last_now, item.h, h[0]))
        with m.If(self.result.valid & ~self.result.ready & ~self.waiting):
            m.d.sync += [self.waiting.eq(1), self.cycles_held.eq(cycles_now)]
        with m.If(self.result.valid & self.result.ready):
            m.d.comb += [self.ee.ready.eq(1), self.stamp.ready.eq(1)]
            m.d.sync += [self.h_done.eq(0), h_flags.eq(0), self.waiting.eq(0)]
        return m
