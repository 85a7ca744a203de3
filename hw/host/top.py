"""CorkiAxi: the whole accelerator behind the host interface (the Verilog top `corki_axi`).

    s_axil_* (AXI4-Lite slave) ─► AxiLiteRegisters ─► configuration, counters, status, segment
    s_axis_* (state frames)    ─► FrameIn ─► ControlStep ─► FrameOut ─► m_axis_* (result frames)
                                     └─ seq ─► FIFO ──────────┘

Ports (flat, the names external checks and hw/host/vivado.py use):
    aclk, aresetn            the clock and its active-low synchronous reset (the PS's
                             FCLK_CLK0 and proc_sys_reset); every register is in this domain
    s_axil_<name>            AXI4-Lite slave, hw.host.axi_lite.AxiLiteSignature names (32-bit
                             data, 12-bit address): the register map hw/host/registers.py
    s_axis_tdata/tvalid/tready/tlast   AXI4-Stream slave, 32 bits: state frames
    m_axis_tdata/tvalid/tready/tlast   AXI4-Stream master, 32 bits: result frames
                             (frame format: hw/host/frames.py, docs/REGISTERS.md)
Behaviour: CONTROL's fields drive ControlStep's option ports (RUN gates the state stream,
TRAJECTORY selects the frame length and, through each frame's own mode, the targets' source);
a write of the last SEGMENT word hands the segment to the trajectory unit (held until it takes
it); SOFT_RESET resets ControlStep (its trajectory unit forgets the segment: write the last
SEGMENT word again), the frame input, the seq queue and the segment hold, but not the
registers, the counters below or a result frame already begun (it ends with its TLAST); what
it discards counts in LOST_STEPS (every step started whose result frame was not begun, and the
frame the frame input holds; the rest of a frame cut by it is then dropped as malformed);
WATCHDOG (a bound in cycles, 0: off) gives the same internal reset when work is held that long
without progress (`_watchdog`), counted in WATCHDOG_TRIPS and flagged in STATUS.WATCHDOG;
CLEAR_COUNTERS zeroes STEPS, CYCLES_LAST, CYCLES_MAX, DROPPED_FRAMES, CHECKSUM_ERRORS,
BUS_ERRORS, WATCHDOG_TRIPS and LOST_STEPS (UPDATES / SKIPS are the gate's own and clear with
SOFT_RESET).
STATUS collects every result's flags, FRAME_ERROR (a dropped frame) and WATCHDOG. Latency added to a
step by the framing: the state frame's words (one a cycle, its checksum last) before it, the
result frame's (1 + n + 3 + 1, hw.host.frames.result_frame_length) after it.
"""
from __future__ import annotations

from amaranth.hdl import ClockDomain, Module, Mux, ResetInserter, Signal
from amaranth.lib import fifo, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.datapath.formats import FLAG_BITS, WORD
from hw.host.axi_lite import AxiLiteRegisters, AxiLiteSignature
from hw.host.frames import SEQ_BITS, FrameIn, FrameOut
from hw.host.registers import register_map
from hw.taskspace.control_step import ControlStep, step_layout

SEQ_DEPTH = 8           # frames' seq in flight (ControlStep holds fewer steps than this)


def _axil_members():
    """The s_axil_* members seen from the slave (a master-side Out is an In here)."""
    return {f"s_axil_{name}": (In(m.shape) if m.flow == Out else Out(m.shape))
            for name, m in AxiLiteSignature().members.items()}


class CorkiAxi(wiring.Component):
    """The accelerator with its host interface (module docstring: ports, behaviour)."""

    def __init__(self, consts):
        self.consts = consts
        self.n = consts.n
        self.regmap = register_map(consts.robot)
        super().__init__({
            "aclk": In(1), "aresetn": In(1), **_axil_members(),
            "s_axis_tdata": In(WORD), "s_axis_tvalid": In(1), "s_axis_tready": Out(1),
            "s_axis_tlast": In(1),
            "m_axis_tdata": Out(WORD), "m_axis_tvalid": Out(1), "m_axis_tready": In(1),
            "m_axis_tlast": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        m.domains.sync = cd = ClockDomain("sync")
        m.d.comb += [cd.clk.eq(self.aclk), cd.rst.eq(~self.aresetn)]
        m.submodules.regs = regs = AxiLiteRegisters(self.regmap)
        self._bus(m, regs)
        # the internal reset: SOFT_RESET or a watchdog trip (the same recovery)
        soft = Signal()
        trip = self._trip = Signal()
        m.d.comb += soft.eq(regs.soft_reset | trip)
        step = ControlStep(self.consts, taps=False)    # the frames carry no J, M, Lambda
        fin = FrameIn(self.n, step_layout(self.n))
        fout = FrameOut(self.n)
        seqq = fifo.SyncFIFO(width=SEQ_BITS, depth=SEQ_DEPTH)
        # SOFT_RESET resets the step, the frame input and the seq queue; not FrameOut: a
        # result frame it has begun always ends with its TLAST (the AXI4-Stream rule)
        for name, unit in (("step", step), ("frame_in", fin), ("seq", seqq)):
            m.submodules[name] = ResetInserter(soft)(unit)
        m.submodules.frame_out = fout
        self._streams(m, fin, step, fout, seqq, regs)
        self._configure(m, step, regs, soft)
        self._counters(m, fin, step, fout, seqq, regs)
        self._watchdog(m, fin, step, seqq, regs, soft, trip)
        return m

    def _bus(self, m, regs):
        """s_axil_* <-> the register slave's axil port."""
        for name, member in AxiLiteSignature().members.items():
            port, inner = getattr(self, f"s_axil_{name}"), getattr(regs.axil, name)
            m.d.comb += (inner.eq(port) if member.flow == Out else port.eq(inner))

    def _streams(self, m, fin, step, fout, seqq, regs):
        """s_axis -> FrameIn -> ControlStep -> FrameOut -> m_axis; each frame's seq waits in
        a FIFO for its result (ControlStep keeps order)."""
        m.d.comb += [fin.i.payload.data.eq(self.s_axis_tdata),
                     fin.i.payload.last.eq(self.s_axis_tlast),
                     fin.i.valid.eq(self.s_axis_tvalid), self.s_axis_tready.eq(fin.i.ready),
                     fin.run.eq(regs.control.run), fin.trajectory.eq(regs.control.trajectory)]
        m.d.comb += [step.steps.payload.eq(fin.steps.payload),
                     step.targets_from.eq(fin.mode),      # the frame's own mode
                     step.steps.valid.eq(fin.steps.valid & seqq.w_rdy),
                     fin.steps.ready.eq(step.steps.ready & seqq.w_rdy),
                     seqq.w_data.eq(fin.seq),
                     seqq.w_en.eq(fin.steps.valid & step.steps.ready & seqq.w_rdy)]
        res, out = step.result.payload, fout.result.payload
        m.d.comb += [out.tau.eq(res.tau), out.flags.eq(res.flags), out.cycles.eq(res.cycles),
                     out.updated.eq(res.updated), out.expired.eq(res.expired),
                     out.early.eq(res.early),
                     fout.result.valid.eq(step.result.valid),
                     step.result.ready.eq(fout.result.ready),
                     fout.seq.payload.eq(seqq.r_data), fout.seq.valid.eq(seqq.r_rdy),
                     seqq.r_en.eq(fout.seq.ready)]
        m.d.comb += [self.m_axis_tdata.eq(fout.o.payload.data),
                     self.m_axis_tlast.eq(fout.o.payload.last),
                     self.m_axis_tvalid.eq(fout.o.valid), fout.o.ready.eq(self.m_axis_tready)]

    def _configure(self, m, step, regs, soft):
        """Registers -> ControlStep's option ports; the committed segment is held until the
        trajectory unit takes it."""
        ctl = regs.control
        m.d.comb += [step.kp.eq(regs.kp), step.kv.eq(regs.kv), step.damping.eq(regs.damping),
                     step.law.eq(ctl.law), step.kn.eq(regs.kn),
                     step.gravity_free.eq(ctl.gravity_free), step.rate_limit.eq(regs.rate_limit),
                     step.gate.eq(ctl.gate), step.threshold.eq(regs.threshold),
                     step.factors.eq(regs.factors)]
        held = Signal.like(step.segment.payload)
        waiting = Signal()
        m.d.comb += [step.segment.payload.eq(held), step.segment.valid.eq(waiting)]
        with m.If(step.segment.valid & step.segment.ready):
            m.d.sync += waiting.eq(0)
        with m.If(regs.segment_commit):
            m.d.sync += [held.eq(regs.segment), waiting.eq(1)]
        with m.If(soft):
            m.d.sync += waiting.eq(0)

    def _counters(self, m, fin, step, fout, seqq, regs):
        """STEPS, CYCLES_LAST / MAX, DROPPED_FRAMES, CHECKSUM_ERRORS (cleared by
        CLEAR_COUNTERS), the gate's UPDATES / SKIPS, STATUS's sticky flags and BUSY."""
        taken = step.result.valid & step.result.ready
        cycles = step.result.payload.cycles
        steps = Signal.like(regs.steps)
        last, most, dropped = (Signal.like(regs.cycles_last), Signal.like(regs.cycles_max),
                               Signal.like(regs.dropped_frames))
        bad_sums = Signal.like(regs.checksum_errors)
        with m.If(regs.clear_counters):
            m.d.sync += [steps.eq(0), last.eq(0), most.eq(0), dropped.eq(0), bad_sums.eq(0)]
        with m.Else():
            with m.If(taken):
                m.d.sync += [steps.eq(steps + 1), last.eq(cycles),
                             most.eq(Mux(cycles > most, cycles, most))]
            with m.If(fin.dropped & (dropped != (1 << len(dropped)) - 1)):
                m.d.sync += dropped.eq(dropped + 1)
            with m.If(fin.bad_checksum & (bad_sums != (1 << len(bad_sums)) - 1)):
                m.d.sync += bad_sums.eq(bad_sums + 1)
        frame_error = self.regmap["STATUS"].field("FRAME_ERROR").bit
        watchdog_bit = self.regmap["STATUS"].field("WATCHDOG").bit
        m.d.comb += [regs.steps.eq(steps), regs.cycles_last.eq(last),
                     regs.cycles_max.eq(most), regs.dropped_frames.eq(dropped),
                     regs.checksum_errors.eq(bad_sums),
                     regs.updates.eq(step.updates), regs.skips.eq(step.skips),
                     regs.flags_set.eq(Mux(taken, step.result.payload.flags, 0)
                                       | (fin.dropped << frame_error)
                                       | (self._trip << watchdog_bit)),
                     regs.busy.eq(step.busy | fin.steps.valid | fout.o.valid | seqq.r_rdy)]

    def _watchdog(self, m, fin, step, seqq, regs, soft, trip):
        """WATCHDOG: `age` counts the cycles the accelerator holds work (a frame begun in the
        frame input, a step in ControlStep, a seq waiting for its result) without progress (a
        state word taken, a step started, a result taken by the frame output, a frame
        dropped); a cycle in which the result stream waits for the host (m_axis_tvalid and
        not tready) does not count. age >= WATCHDOG (not 0) trips: a one-cycle internal
        reset, the same as SOFT_RESET's. Every internal reset counts what it discards in
        LOST_STEPS: the seqs queued whose result frame was not begun (minus one taken by the
        frame output in that very cycle) and the frame the frame input holds (unless it is
        dropped in that cycle: DROPPED_FRAMES has it). WATCHDOG_TRIPS counts trips, STATUS
        .WATCHDOG is set. Both counters saturate and clear with CLEAR_COUNTERS."""
        bound = regs.watchdog
        age = Signal(32)
        pending = fin.busy | step.busy | seqq.r_rdy
        progress = ((fin.i.valid & fin.i.ready) | (step.steps.valid & step.steps.ready)
                    | (step.result.valid & step.result.ready) | fin.dropped)
        waiting_host = self.m_axis_tvalid & ~self.m_axis_tready
        with m.If(~pending | progress | soft):
            m.d.sync += age.eq(0)
        with m.Elif(~waiting_host & (age != (1 << len(age)) - 1)):
            m.d.sync += age.eq(age + 1)
        m.d.comb += trip.eq((bound != 0) & (age >= bound))
        trips, lost = Signal.like(regs.watchdog_trips), Signal.like(regs.lost_steps)
        top = (1 << len(lost)) - 1
        held = fin.busy & ~fin.dropped
        lost_now = Signal(range(SEQ_DEPTH + 2))
        m.d.comb += lost_now.eq(seqq.r_level - seqq.r_en + held)
        with m.If(regs.clear_counters):
            m.d.sync += [trips.eq(0), lost.eq(0)]
        with m.Else():
            with m.If(trip & (trips != top)):
                m.d.sync += trips.eq(trips + 1)
            with m.If(soft):
                m.d.sync += lost.eq(Mux(lost + lost_now > top, top, lost + lost_now))
        m.d.comb += [regs.watchdog_trips.eq(trips), regs.lost_steps.eq(lost)]
