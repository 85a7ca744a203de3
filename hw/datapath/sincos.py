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
"""
from amaranth.hdl import Module, Mux, Signal, signed
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.datapath import sincos as model
from golden.fixed.datapath.formats import WORD
from hw.datapath import fields
from hw.datapath.engine import META, payload_layout

PER_STAGE = 2
CORDIC_STAGES = -(-model.ITERATIONS // PER_STAGE)
STAGES = CORDIC_STAGES + 1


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

        # Stage 0: reduce to |q| <= pi, then to |q| <= pi/2; a removed half-turn starts the
        # rotation from -K instead of K (the model's reduce / sincos).
        q = self.i.payload.q
        q1 = Signal(signed(WORD + 1))
        q2 = Signal(signed(WORD + 1))
        m.d.comb += [
            q1.eq(Mux(q > model.PI, q - model.TWO_PI, Mux(q < -model.PI, q + model.TWO_PI, q))),
            q2.eq(Mux(q1 > model.HALF_PI, q1 - model.PI,
                      Mux(q1 < -model.HALF_PI, q1 + model.PI, q1))),
        ]
        flip = (q1 > model.HALF_PI) | (q1 < -model.HALF_PI)
        with m.If(advance):
            m.d.sync += [valid[0].eq(self.i.valid), meta[0].eq(self.i.payload.meta),
                         dq[0].eq(self.i.payload.dq), z[0].eq(q2 << model.ZSHIFT),
                         x[0].eq(Mux(flip, -model.X0, model.X0)), y[0].eq(0)]
            # Stages 1..n: PER_STAGE CORDIC iterations each.
            for k in range(n):
                xs, ys, zs = x[k], y[k], z[k]
                for i in range(k * PER_STAGE, min((k + 1) * PER_STAGE, model.ITERATIONS)):
                    d = zs >= 0
                    xs, ys, zs = (Mux(d, xs - (ys >> i), xs + (ys >> i)),
                                  Mux(d, ys + (xs >> i), ys - (xs >> i)),
                                  Mux(d, zs - model.ATAN[i], zs + model.ATAN[i]))
                m.d.sync += [
                    valid[k + 1].eq(valid[k]), meta[k + 1].eq(meta[k]), dq[k + 1].eq(dq[k]),
                    x[k + 1].eq(xs), y[k + 1].eq(ys), z[k + 1].eq(zs),
                ]
        return m
