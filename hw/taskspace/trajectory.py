"""Trajectory unit (paper Sec. 4): packed segment + control ticks -> targets of the step.

Bit-accurate model: golden/fixed/taskspace/trajectory.py (time stage, three statement programs, the
CORDIC); the engine below runs those very programs (hw.datapath.engine.DataflowUnit), so a mismatch
is a hardware bug. DSP48E1: the engine's lanes only (default one full 32 x 32 lane: 4); the
time stage and the CORDIC have no multiplier. The CORDIC is the iterative one (one angle at a
time, the pipelined unit's latency and bits: hw/datapath/sincos.py): one theta per tick, one
tick in flight, so a pipeline of 15 stages would stand idle but for one angle.

    segment ─► time registers (t0_tick, t0_frac, dur) ─┐
            └► engine item 0 (program 0: C, D, A) ─────┤ (its output item is dropped)
    tick ──► time stage (e, live, early, expired) ─► engine item 1 (program 1) ─► theta
                                             IterativeSinCosUnit ◄───────────┘
             engine item 2 (program 2: R_d) ◄── s, c ──┘ ─► targets

One tick is in flight at a time (from its acceptance until its targets are taken): the
engine's registers hold it between items 1 and 2, so nothing else may enter meanwhile.
"""
from amaranth.hdl import Module, Mux, Signal, signed
from amaranth.lib import data, fifo, stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.taskspace import trajectory as model
from golden.fixed.datapath.formats import FLAG_BITS, TRAJ_ELAPSED, WORD
from hw import registry
from hw.datapath.engine import DataflowUnit
from hw.datapath.schedule import LAT_SLOTS
from hw.datapath.sincos import STAGES as SINCOS_STAGES, IterativeSinCosUnit

DEFAULT_LANES = registry.UNITS["trajectory"].lanes    # (1, 0): 4 DSP48E1 (hw/datapath/mac.py)
TARGET_WORDS = {k: len(v) for k, v in model.TARGET_REGS.items()}   # p_d 3, R_d 9, dx_d 6, ddx_d 6


def segment_layout():
    """One packed segment: a signed 32-bit word per golden.fixed.taskspace.trajectory.SEGMENT_WORDS
    entry (t0_tick, t0_frac, dur, rate_hi, rate_lo, inv_t, inv_t2, p0_i, R0_r_c, pos_i_k,
    axis_i, angle_k), as golden.fixed.taskspace.trajectory.pack_segment returns them."""
    return data.StructLayout({w: signed(WORD) for w in model.SEGMENT_WORDS})


def tick_layout():
    """One control tick: its index (TRAJ_TICK; t = tick * control period)."""
    return data.StructLayout({"tick": signed(WORD)})


def targets_layout():
    """Targets of one tick: p_d[3] POS, R_d[9] ROT (row-major), dx_d[6] LIN_VEL;ANG_VEL,
    ddx_d[6] LIN_ACC;ANG_ACC (hw.taskspace.control_step.step_layout's words), expired, early (1 bit
    each), flags (FLAG_OVERFLOW if a statement saturated: never for a packed segment)."""
    return data.StructLayout({**{k: data.ArrayLayout(signed(WORD), n)
                                 for k, n in TARGET_WORDS.items()},
                              "expired": 1, "early": 1, "flags": FLAG_BITS})


class TrajectoryUnit(wiring.Component):
    """Segment coefficients in, p_d, R_d, dx_d, ddx_d at each control tick out.

    Ports:
        segment  In  stream segment_layout(): a packed segment (pack_segment). Taken when no
                     tick is in flight, before a tick offered in the same cycle; it applies to
                     every tick accepted after it.
        tick     In  stream tick_layout(): a control tick index. Not taken (ready low) before
                     the first segment, nor while another tick is in flight.
        targets  Out stream targets_layout(): one item per tick, in order.
        busy     Out a tick or a segment is being processed.
    Formats: golden.fixed.datapath.formats.TRAJ_FORMATS inside, the outputs in the task-space unit's
    input formats. Latency (tick accepted -> targets valid): `latency` cycles =
    lengths[1] + lengths[2] + 2 (LAT_SLOTS + 1) + SinCos STAGES + 1 (116 with the default lane:
    62 + 27 + 10 + 16 + 1, the sin/cos FIFO); a segment occupies the engine lengths[0] + LAT_SLOTS + 1 cycles (59).
    Refuses nothing at run time: what a packed segment cannot hold is refused by
    pack_segment (ValueError) on the host; a tick before t0 holds the start pose with zero
    dx_d, ddx_d and sets `early`; after t0 + T the final pose, zeros and `expired`."""

    def __init__(self, lanes=DEFAULT_LANES):
        self.program = model.build_program()
        spec = self.program.unit_spec()
        self.engine = DataflowUnit(spec, len(spec.programs), list(spec.inputs),
                                   self.program.outputs, lanes=lanes, overlap=False,
                                   allocate=True, regfile="ram")
        super().__init__({
            "segment": In(stream.Signature(segment_layout())),
            "tick": In(stream.Signature(tick_layout())),
            "targets": Out(stream.Signature(targets_layout())),
            "busy": Out(1),
        })
        # Made here, not in elaborate: the formal harness states its invariant over them.
        self.sincos = IterativeSinCosUnit()
        # The sin/cos result waits in a one-entry FIFO: the engine's input ready follows its
        # output ready, which (item 1) is the sin/cos unit's input ready, which follows its
        # output ready; the FIFO's registered w_rdy breaks that loop.
        self.trig = fifo.SyncFIFO(width=self.sincos.o.payload.shape().size, depth=1)
        self.inflight = Signal()            # a tick accepted whose targets are not yet taken

    @property
    def latency(self) -> int:
        """Cycles from a tick's acceptance to its targets being valid (no stall)."""
        n = self.engine.sched.lengths
        return n[1] + n[2] + 2 * (LAT_SLOTS + 1) + SINCOS_STAGES + 1   # + 1: the FIFO

    def elaborate(self, platform):
        m = Module()
        m.submodules.engine = eng = self.engine
        m.submodules.sincos = sc = self.sincos
        inflight, expired, early = self.inflight, Signal(), Signal()
        e, live, is_early, is_expired, loaded = self._time_stage(m)

        m.submodules.trig = trig = self.trig
        sco = sc.o.payload.shape()(trig.r_data)
        m.d.comb += [trig.w_data.eq(sc.o.payload), trig.w_en.eq(sc.o.valid),
                     sc.o.ready.eq(trig.w_rdy)]

        # Engine input: the sin/cos result (item 2) of the tick in flight, else a segment
        # (item 0), else a tick (item 1).
        ep, seg, tick = eng.i.payload, self.segment, self.tick
        for w in model.ENGINE_SEGMENT_WORDS:
            m.d.comb += getattr(ep, w).eq(getattr(seg.payload, w))
        m.d.comb += [ep.e.eq(e), ep.live.eq(live), ep.s.eq(sco.s), ep.c.eq(sco.c)]
        with m.If(trig.r_rdy):
            m.d.comb += [ep.meta.eq(sco.meta), ep.meta.link.eq(2),
                         eng.i.valid.eq(1), trig.r_en.eq(eng.i.ready)]
        with m.Elif(seg.valid & ~inflight):
            m.d.comb += [ep.meta.link.eq(0), eng.i.valid.eq(1), seg.ready.eq(eng.i.ready)]
        with m.Elif(tick.valid & loaded & ~inflight):
            m.d.comb += [ep.meta.link.eq(1), eng.i.valid.eq(1), tick.ready.eq(eng.i.ready)]
        with m.If(tick.valid & tick.ready):
            m.d.sync += [inflight.eq(1), expired.eq(is_expired), early.eq(is_early)]

        # Engine output: item 0 dropped, item 1 (theta) -> sin/cos, item 2 -> targets.
        op, link = eng.o.payload, eng.o.payload.meta.link
        m.d.comb += [sc.i.payload.meta.eq(op.meta), sc.i.payload.q.eq(getattr(op, model.THETA)),
                     sc.i.payload.dq.eq(0)]
        out = self.targets.payload
        for k, regs in model.TARGET_REGS.items():
            for j, r in enumerate(regs):
                m.d.comb += getattr(out, k)[j].eq(getattr(op, r))
        m.d.comb += [out.expired.eq(expired), out.early.eq(early), out.flags.eq(op.meta.flags)]
        with m.Switch(link):
            with m.Case(0):
                m.d.comb += eng.o.ready.eq(1)
            with m.Case(1):
                m.d.comb += [sc.i.valid.eq(eng.o.valid), eng.o.ready.eq(sc.i.ready)]
            with m.Default():
                m.d.comb += [self.targets.valid.eq(eng.o.valid),
                             eng.o.ready.eq(self.targets.ready)]
        with m.If(self.targets.valid & self.targets.ready):
            m.d.sync += inflight.eq(0)
        m.d.comb += self.busy.eq(inflight | eng.busy | sc.busy | trig.r_rdy)
        return m

    def _time_stage(self, m):
        """Time registers (loaded with a segment) and the time stage on the offered tick
        (golden.fixed.taskspace.trajectory.time_stage) -> (e, live, early, expired, loaded)."""
        t0_tick, t0_frac, dur = (Signal(signed(WORD), name=n) for n in model.TIME_WORDS)
        loaded = Signal()
        seg = self.segment
        with m.If(seg.valid & seg.ready):
            m.d.sync += [t0_tick.eq(seg.payload.t0_tick), t0_frac.eq(seg.payload.t0_frac),
                         dur.eq(seg.payload.dur), loaded.eq(1)]
        full = Signal(signed(WORD + 2 + TRAJ_ELAPSED.frac))
        m.d.comb += full.eq(((self.tick.payload.tick - t0_tick) << TRAJ_ELAPSED.frac) - t0_frac)
        is_early, is_expired = Signal(), Signal()
        e, live = Signal(signed(WORD)), Signal(signed(WORD))
        m.d.comb += [is_early.eq(full < 0), is_expired.eq(full > dur),
                     e.eq(Mux(is_early, 0, Mux(is_expired, dur, full[:WORD]))),
                     live.eq(Mux(is_early | is_expired, 0, model.LIVE))]
        return e, live, is_early, is_expired, loaded
