"""Scratchpad: the link poses of a step, kept for the task-space gather (paper Sec. 4.2).

Two banks by step parity: step s's link i is written at address (s % 2) n + i, so the
task-space unit reads one step's poses while the pose unit writes the next step's.

Ports:
    write   In   a link's pose is taken from the pose unit this cycle and is to be kept
    link    In   its link index (the contract: 0 .. n-1 in order, once per step)
    pose    In   its words (`words` signed `width`-bit words; the design: R[9], p[3])
    done    Out  pulse, the cycle after link n-1 was written: the step's poses are readable
    addr    In   read address bank n + link
    data    Out  the words at addr, one cycle after addr (a synchronous read; a cell written
                 in the cycle it is read gives its old value)
The bank flips after each step's link n-1. Nothing here refuses input: the writer keeps the
link order (proved in sim/formal.py, `scratchpad`, for any pattern of writes and reads).
"""
from amaranth.hdl import Module, Signal, signed
from amaranth.lib import data, memory, wiring
from amaranth.lib.wiring import In, Out


class Scratchpad(wiring.Component):
    """Two banks of n link poses (module docstring: ports, timing, bank order)."""

    def __init__(self, n, words, width):
        self.n = n
        layout = data.ArrayLayout(signed(width), words)
        super().__init__({
            "write": In(1), "link": In(range(max(2, n))), "pose": In(layout),
            "done": Out(1),
            "addr": In(range(2 * n)), "data": Out(layout),
        })
        # the bank being written (not a port; made here so that sim/formal.py's k-induction
        # can tie its reference to it)
        self.bank = Signal(name="bank")

    def elaborate(self, platform):
        m = Module()
        n = self.n
        m.submodules.mem = mem = memory.Memory(shape=self.pose.shape(), depth=2 * n, init=[])
        wp, rp = mem.write_port(), mem.read_port()
        bank = self.bank
        last = self.write & (self.link == n - 1)
        m.d.comb += [wp.addr.eq(bank * n + self.link), wp.data.eq(self.pose),
                     wp.en.eq(self.write)]
        with m.If(last):
            m.d.sync += bank.eq(~bank)
        m.d.sync += self.done.eq(last)
        m.d.comb += [rp.addr.eq(self.addr), rp.en.eq(1), self.data.eq(rp.data)]
        return m
