"""Sin/cos unit: range reduction + pipelined rotation-mode CORDIC, one angle per cycle.

Bit-accurate model and error: golden/fixed/datapath/sincos.py (same stages, same constants).
Ports:
    i   In  stream {meta, q (ANGLE), dq (JOINT_VEL)}   q already clamped to the joint limits
    o   Out stream {meta, s, c (TRIG), dq}              meta and dq passed through
    busy Out  an angle is inside the pipeline
Latency STAGES = ceil(ITERATIONS / PER_STAGE) + 1 cycles (range reduction, then the CORDIC):
PER_STAGE (2) CORDIC iterations share one register stage, two chained 32-bit add/subtracts and
no multiplier, because the first link's angle waits for this unit once per step, on the
critical path (3 per stage made this the design's deepest logic). The whole pipeline advances
when its last stage is empty or taken (a stalled output holds every stage, nothing is
dropped).

IterativeSinCosUnit: the same arithmetic folded onto one stage, for a user that needs one
angle per item and not one a cycle (the trajectory unit: one theta per tick, one tick in
flight). It runs the CORDIC_STAGES register stages one after another in its own registers, so
its latency is the pipelined unit's (STAGES cycles from acceptance to o.valid) and its results
are the same bits; it takes the next angle once the last result is taken (or as it is taken).
Cost: one stage's two add/subtract pairs with variable shifts (a 32-bit barrel shifter per
operand) and an atan table indexed by the step count, in place of CORDIC_STAGES unrolled
stages and their 15 x 4 x 32 pipeline flip-flops.
"""
from amaranth.hdl import Array, Cat, Const, Module, Mux, Signal, signed
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.datapath import sincos as model
from golden.fixed.datapath.formats import WORD
from hw.datapath import fields
from hw.datapath.engine import META, payload_layout

PER_STAGE = 2
CORDIC_STAGES = -(-model.ITERATIONS // PER_STAGE)
STAGES = CORDIC_STAGES + 1


def _reduce(m, q):
    """Stage 0 (combinational, added to m): reduce q to |q| <= pi, then to |q| <= pi/2; a
    removed half-turn starts the rotation from -K instead of K (the model's reduce / sincos).
    -> (z, x): the CORDIC's start angle (Q1.30) and start x."""
    q1 = Signal(signed(WORD + 1))
    q2 = Signal(signed(WORD + 1))
    m.d.comb += [
        q1.eq(Mux(q > model.PI, q - model.TWO_PI, Mux(q < -model.PI, q + model.TWO_PI, q))),
        q2.eq(Mux(q1 > model.HALF_PI, q1 - model.PI,
                  Mux(q1 < -model.HALF_PI, q1 + model.PI, q1))),
    ]
    flip = (q1 > model.HALF_PI) | (q1 < -model.HALF_PI)
    return q2 << model.ZSHIFT, Mux(flip, -model.X0, model.X0)


def _iteration(x, y, z, shift, atan):
    """One rotation-mode CORDIC iteration: (x, y, z) turned by -+atan(2^-shift) towards
    z = 0 (shift and atan constants, or Values in the iterative unit)."""
    d = z >= 0
    return (Mux(d, x - (y >> shift), x + (y >> shift)),
            Mux(d, y + (x >> shift), y - (x >> shift)),
            Mux(d, z - atan, z + atan))


class SinCosUnit(wiring.Component):
    """CORDIC sin/cos (module docstring): one angle a cycle, fully pipelined; i {meta, q, dq},
    o {meta, s, c, dq} in order; busy while an angle is in flight."""

    def __init__(self):
        super().__init__({
            "i": In(stream.Signature(payload_layout(fields.SINCOS_IN))),
            "o": Out(stream.Signature(payload_layout(fields.POSE_IN))),
            "busy": Out(1),
        })
        # each stage's valid bit and meta (not ports; made here so that sim/formal.py's
        # k-induction can see which items the pipeline holds, in which order)
        self.stage_valid = [Signal(name=f"valid{k}") for k in range(CORDIC_STAGES + 1)]
        self.stage_meta = [Signal(META, name=f"meta{k}") for k in range(CORDIC_STAGES + 1)]

    def elaborate(self, platform):
        m = Module()
        n = CORDIC_STAGES
        valid, meta = self.stage_valid, self.stage_meta
        dq = [Signal(signed(WORD), name=f"dq{k}") for k in range(n + 1)]
        x = [Signal(signed(WORD), name=f"x{k}") for k in range(n + 1)]
        y = [Signal(signed(WORD), name=f"y{k}") for k in range(n + 1)]
        z = [Signal(signed(WORD), name=f"z{k}") for k in range(n + 1)]

        advance = ~valid[-1] | self.o.ready
        m.d.comb += [self.i.ready.eq(advance), self.o.valid.eq(valid[-1]),
                     self.o.payload.meta.eq(meta[-1]), self.o.payload.dq.eq(dq[-1]),
                     self.o.payload.s.eq(y[-1]), self.o.payload.c.eq(x[-1]),
                     self.busy.eq(sum(valid) != 0)]

        z0, x0 = _reduce(m, self.i.payload.q)
        with m.If(advance):
            m.d.sync += [valid[0].eq(self.i.valid), meta[0].eq(self.i.payload.meta),
                         dq[0].eq(self.i.payload.dq), z[0].eq(z0), x[0].eq(x0), y[0].eq(0)]
            # Stages 1..n: PER_STAGE CORDIC iterations each.
            for k in range(n):
                xs, ys, zs = x[k], y[k], z[k]
                for i in range(k * PER_STAGE, min((k + 1) * PER_STAGE, model.ITERATIONS)):
                    xs, ys, zs = _iteration(xs, ys, zs, i, model.ATAN[i])
                m.d.sync += [
                    valid[k + 1].eq(valid[k]), meta[k + 1].eq(meta[k]), dq[k + 1].eq(dq[k]),
                    x[k + 1].eq(xs), y[k + 1].eq(ys), z[k + 1].eq(zs),
                ]
        return m


class IterativeSinCosUnit(wiring.Component):
    """CORDIC sin/cos folded onto one stage (module docstring): the ports, payloads, results
    and latency (STAGES cycles from acceptance to o.valid) of SinCosUnit, one angle at a time.

    i.ready is high while the unit is empty, or as its result is taken (a result and the next
    angle in the same cycle); o holds its result until taken. `busy` while an angle is inside.
    Cycle by cycle, an angle accepted in cycle 0 (i.valid & i.ready):

        cycle 1 .. CORDIC_STAGES   the registers hold stage `step` (1: the reduced angle),
                                   each cycle runs the next PER_STAGE iterations
        cycle STAGES               o.valid: (s, c) = (y, x), held until taken; i.ready with
                                   o.ready, so back-to-back angles leave one every STAGES
                                   cycles (tests/test_hw_primitives.py measures both units)
    """

    def __init__(self):
        super().__init__({
            "i": In(stream.Signature(payload_layout(fields.SINCOS_IN))),
            "o": Out(stream.Signature(payload_layout(fields.POSE_IN))),
            "busy": Out(1),
        })
        # the control registers (not ports; sim/formal.py's k-induction reads them)
        self.running = Signal()                     # iterations left to run
        self.done = Signal()                        # o.valid: the result waits
        self.step = Signal(range(CORDIC_STAGES))    # the stage being run
        self.meta = Signal(META)                    # the item inside

    def elaborate(self, platform):
        m = Module()
        x, y, z, dq = (Signal(signed(WORD), name=n) for n in ("x", "y", "z", "dq"))
        taken = self.o.valid & self.o.ready
        m.d.comb += [self.i.ready.eq(~self.running & (~self.done | self.o.ready)),
                     self.o.valid.eq(self.done), self.o.payload.meta.eq(self.meta),
                     self.o.payload.dq.eq(dq), self.o.payload.s.eq(y),
                     self.o.payload.c.eq(x), self.busy.eq(self.running | self.done)]

        # one stage's PER_STAGE iterations, their shifts and atan constants chosen by `step`
        xs, ys, zs = x, y, z
        for j in range(PER_STAGE):
            shift = self.step * PER_STAGE + j
            atan = Array(Const(model.ATAN[k * PER_STAGE + j] if k * PER_STAGE + j
                               < model.ITERATIONS else 0, signed(WORD))
                         for k in range(CORDIC_STAGES))[self.step]
            nx, ny, nz = _iteration(xs, ys, zs, shift, atan)
            if CORDIC_STAGES * PER_STAGE > model.ITERATIONS:
                live = shift < model.ITERATIONS            # the last stage may run fewer
                nx, ny, nz = Mux(live, nx, xs), Mux(live, ny, ys), Mux(live, nz, zs)
            xs, ys, zs = nx, ny, nz

        z0, x0 = _reduce(m, self.i.payload.q)
        with m.If(self.running):
            m.d.sync += [x.eq(xs), y.eq(ys), z.eq(zs), self.step.eq(self.step + 1)]
            with m.If(self.step == CORDIC_STAGES - 1):
                m.d.sync += [self.running.eq(0), self.done.eq(1), self.step.eq(0)]
        with m.Elif(taken):
            m.d.sync += self.done.eq(0)
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [x.eq(x0), y.eq(0), z.eq(z0), dq.eq(self.i.payload.dq),
                         self.meta.eq(self.i.payload.meta), self.running.eq(1),
                         self.done.eq(0), self.step.eq(0)]
        return m



class SinCosBank(wiring.Component):
    """`units` IterativeSinCosUnits that take the angles in turn: SinCosUnit's ports, payloads,
    results and latency (STAGES cycles from acceptance to o.valid), items in order, for a user
    that needs an angle every few cycles and not every cycle (the dataflow part: one angle a
    link, each link's pose taking 4 or more cycles).

    Angle k goes to unit `put` (k mod units) and leaves from unit `get`, so results leave in
    the order the angles came. i.ready is unit `put`'s (free, or its result taken this cycle);
    o is unit `get`'s result. Back to back, `units` angles enter in consecutive cycles and the
    next one STAGES cycles after the first: up to `units` angles every STAGES cycles.
    `busy` while any unit holds an angle. Cost per unit: IterativeSinCosUnit's (its docstring),
    against SinCosUnit's CORDIC_STAGES unrolled stages; which `units` keeps every cycle of a
    robot's dataflow part: hw.datapath.lanes.choose_sincos_units."""

    def __init__(self, units):
        if units < 1:
            raise ValueError(f"SinCosBank: units must be >= 1, got {units}")
        super().__init__({
            "i": In(stream.Signature(payload_layout(fields.SINCOS_IN))),
            "o": Out(stream.Signature(payload_layout(fields.POSE_IN))),
            "busy": Out(1),
        })
        self.units = [IterativeSinCosUnit() for _ in range(units)]
        # the turn pointers (not ports; sim/formal.py's k-induction reads them)
        self.put = Signal(range(units))             # the unit the next angle goes to
        self.get = Signal(range(units))             # the unit the next result comes from

    def elaborate(self, platform):
        m = Module()
        n = len(self.units)
        for k, unit in enumerate(self.units):
            m.submodules[f"unit{k}"] = unit
            m.d.comb += [unit.i.payload.eq(self.i.payload),
                         unit.i.valid.eq(self.i.valid & (self.put == k)),
                         unit.o.ready.eq(self.o.ready & (self.get == k))]
        m.d.comb += [self.i.ready.eq(Array(u.i.ready for u in self.units)[self.put]),
                     self.o.valid.eq(Array(u.o.valid for u in self.units)[self.get]),
                     self.o.payload.eq(Array(u.o.payload for u in self.units)[self.get]),
                     self.busy.eq(Cat(u.busy for u in self.units).any())]

        def next_of(pointer):
            return Mux(pointer == n - 1, 0, pointer + 1)
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += self.put.eq(next_of(self.put))
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += self.get.eq(next_of(self.get))
        return m
