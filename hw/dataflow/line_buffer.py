"""Line buffer between the force and the torque unit: reverses link order per step.

The forward pass produces links 0 .. n-1, the backward pass consumes n-1 .. 0. Two banks of n
entries (lib.memory; 2n deep, so synthesis maps it to distributed RAM): the force unit fills
one bank while the torque unit drains the other, so the next step's forward pass never waits
for this step's backward pass.
Ports:
    i    In  stream {meta, fields}   links 0 .. n-1 of a step, in order
    o    Out stream {meta, fields}   the same items, links n-1 .. 0
    busy Out  a bank holds a step or is being read
A bank is written only when empty and read only when full: no read/write conflict (the last
link, read first, is passed straight through as it is written when the read side waits for
that bank). Reading costs 3 cycles per link (address, read, present), which the torque unit's
run time hides.
"""
from amaranth.hdl import Module, Signal
from amaranth.lib import memory, stream, wiring
from amaranth.lib.wiring import In, Out

from hw.datapath.engine import payload_layout


class LineBuffer(wiring.Component):
    """Reverses each step's links (module docstring: ports, banks, 3 cycles a link).
    n_links: links per step; fields: the payload words (hw.datapath.fields force_out)."""

    def __init__(self, n_links, fields):
        self.n = n_links
        self.layout = payload_layout(fields)
        super().__init__({
            "i": In(stream.Signature(self.layout)),
            "o": Out(stream.Signature(self.layout)),
            "busy": Out(1),
        })
        # the control state (not ports; made here so that sim/formal.py's k-induction can tie
        # its reference model to it): a bank holds a whole step (bit per bank), the banks being
        # written and read, the link being read, and the read side's phase
        self.full = Signal(2, name="full")
        self.wbank, self.rbank = Signal(name="wbank"), Signal(name="rbank")
        self.k = Signal(range(max(2, n_links)), name="k")
        self.addressing, self.reading, self.presenting = (
            Signal(name=x) for x in ("addressing", "reading", "presenting"))

    def elaborate(self, platform):
        m = Module()
        n = self.n
        width = self.layout.size
        m.submodules.mem = mem = memory.Memory(shape=width, depth=2 * n, init=[])
        wp, rp = mem.write_port(), mem.read_port()
        full, wbank, rbank = self.full, self.wbank, self.rbank
        link = self.i.payload.meta.link

        # Write side.
        m.d.comb += [self.i.ready.eq(~full.bit_select(wbank, 1)),
                     wp.addr.eq(wbank * n + link), wp.data.eq(self.i.payload.as_value()),
                     wp.en.eq(self.i.valid & self.i.ready)]
        set_full = Signal(2)
        clr_full = Signal(2)
        with m.If(self.i.valid & self.i.ready & (link == n - 1)):
            m.d.comb += set_full.bit_select(wbank, 1).eq(1)
            m.d.sync += wbank.eq(~wbank)

        # Read side.
        k = self.k
        out_valid = Signal()
        out_data = Signal(width)
        m.d.comb += [rp.addr.eq(rbank * n + k), rp.en.eq(1),
                     self.o.valid.eq(out_valid), self.o.payload.as_value().eq(out_data)]
        # The last link of a step is the first one out: when the read side is waiting for
        # this very bank, it goes straight to the output (no memory round trip).
        last_in = self.i.valid & self.i.ready & (link == n - 1)
        with m.FSM() as fsm:
            with m.State("IDLE"):
                with m.If(full.bit_select(rbank, 1)):
                    m.d.sync += k.eq(n - 1)
                    m.next = "ADDRESS"
                with m.Elif(last_in & (rbank == wbank)):
                    m.d.sync += [k.eq(n - 1), out_data.eq(self.i.payload.as_value()),
                                 out_valid.eq(1)]
                    m.next = "PRESENT"
            with m.State("ADDRESS"):
                m.next = "READ"
            with m.State("READ"):
                m.d.sync += [out_data.eq(rp.data), out_valid.eq(1)]
                m.next = "PRESENT"
            with m.State("PRESENT"):
                with m.If(self.o.ready):
                    m.d.sync += out_valid.eq(0)
                    with m.If(k == 0):
                        m.d.comb += clr_full.bit_select(rbank, 1).eq(1)
                        m.d.sync += rbank.eq(~rbank)
                        m.next = "IDLE"
                    with m.Else():
                        m.d.sync += k.eq(k - 1)
                        m.next = "ADDRESS"
        m.d.comb += [self.addressing.eq(fsm.ongoing("ADDRESS")),
                     self.reading.eq(fsm.ongoing("READ")),
                     self.presenting.eq(fsm.ongoing("PRESENT"))]
        m.d.sync += full.eq((full | set_full) & ~clr_full)
        m.d.comb += self.busy.eq(full.any() | out_valid)
        return m
