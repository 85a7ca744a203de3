"""Sequencer / input stage: accepts one state (q, dq) per step and issues its links.

Ports:
    states   In  stream {q[n] (ANGLE), dq[n] (JOINT_VEL)}        one control step
    links    Out stream {meta, q, dq} -> sin/cos unit             link 0 .. n-1, per pass
    accepted Out  pulse: a state was accepted (time stamp for the cycle counter)
    can_accept In the time-stamp queue has room
    idle     In  the whole datapath is empty (used only when pipelined=False)
Pipelined, link 0 is offered in the cycle the state is accepted, straight from the input (if
the sin/cos unit does not take it then, it goes the next cycle from the registers). Bad input
is clamped, never wrapped: q to [q_min, q_max], dq to +-dq_max (limits generated from
golden.robot, rounded to nearest like the states), setting FLAG_Q_CLAMPED / FLAG_DQ_CLAMPED in
the link's flags.
`passes` lists the meta.mask of each pass over the links (one pass with data reuse; one per
consumer without). With pipelined=False a link is issued only when the datapath is idle: one
link in one unit at a time (the paper's baseline without pipelining).
"""
from amaranth.hdl import Array, Const, Module, Mux, Signal, signed
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.datapath.formats import FLAG_DQ_CLAMPED, FLAG_Q_CLAMPED, WORD
from hw.datapath import fields
from hw.datapath.engine import payload_layout


def clamp(value, lo, hi):
    """value clamped to [lo, hi] -> (clamped, below, above): the input stage's limit check,
    shared with the task-space side's copy of dq (hw/taskspace/control_step.py)."""
    low, high = value < lo, value > hi
    return Mux(low, lo, Mux(high, hi, value)), low, high


def states_layout(n):
    return data.StructLayout({"q": data.ArrayLayout(signed(WORD), n),
                              "dq": data.ArrayLayout(signed(WORD), n)})


class Sequencer(wiring.Component):
    """Input stage (module docstring): accepts a state, clamps q and dq with flags, issues
    links 0 .. n-1 once per pass in `passes` (meta.mask); pipelined=False waits for `idle`
    before each link (the ablation's baseline)."""

    def __init__(self, consts, passes=fields.PASSES_REUSE, pipelined=True):
        self.consts = consts
        self.n = consts.n
        self.passes = tuple(passes)
        self.pipelined = pipelined
        super().__init__({
            "states": In(stream.Signature(states_layout(self.n))),
            "links": Out(stream.Signature(payload_layout(fields.SINCOS_IN))),
            "accepted": Out(1),
            "can_accept": In(1),
            "idle": In(1),
        })
        # the control registers (not ports; made here so that sim/formal.py's k-induction
        # can tie its reference model to them): a state is held, its next link and pass
        self.have = Signal(name="have")
        self.link = Signal(range(max(2, self.n)), name="link")
        self.pass_index = Signal(range(max(2, len(self.passes))), name="pas")

    def elaborate(self, platform):
        m = Module()
        n, K = self.n, self.consts
        q = Signal(states_layout(n).members["q"])
        dq = Signal(states_layout(n).members["dq"])
        have, link, pas = self.have, self.link, self.pass_index
        npass = len(self.passes)
        masks = Array(Const(x, 5) for x in self.passes)

        m.d.comb += self.states.ready.eq(~have & self.can_accept)
        m.d.comb += self.accepted.eq(self.states.valid & self.states.ready)
        with m.If(self.states.valid & self.states.ready):
            m.d.sync += [q.eq(self.states.payload.q), dq.eq(self.states.payload.dq),
                         have.eq(1), link.eq(0), pas.eq(0)]

        qmin = Array(Const(int(x), signed(WORD)) for x in K.q_min)
        qmax = Array(Const(int(x), signed(WORD)) for x in K.q_max)
        dqmax = Array(Const(int(x), signed(WORD)) for x in K.dq_max)
        # Pipelined: link 0 leaves in the cycle its state is accepted, straight from the input
        # (`link` is 0 whenever no state is held).
        forward = (self.states.valid & self.states.ready) if self.pipelined else Const(0)
        qi = Mux(forward, self.states.payload.q[0], Array(q)[link])
        dqi = Mux(forward, self.states.payload.dq[0], Array(dq)[link])
        vmax = dqmax[link]
        q_c, q_low, q_high = clamp(qi, qmin[link], qmax[link])
        dq_c, v_low, v_high = clamp(dqi, -vmax, vmax)
        out = self.links.payload
        m.d.comb += [
            out.q.eq(q_c),
            out.dq.eq(dq_c),
            out.meta.link.eq(link), out.meta.mask.eq(Mux(forward, masks[0], masks[pas])),
            out.meta.flags.eq(Mux(q_low | q_high, FLAG_Q_CLAMPED, 0)
                              | Mux(v_low | v_high, FLAG_DQ_CLAMPED, 0)),
            self.links.valid.eq((have & (self.idle if not self.pipelined else 1)) | forward),
        ]
        with m.If(self.links.valid & self.links.ready):
            with m.If(link == n - 1):
                m.d.sync += [link.eq(0), pas.eq(pas + 1)]
                with m.If(pas == npass - 1):
                    m.d.sync += have.eq(0)
            with m.Else():
                m.d.sync += link.eq(link + 1)
        return m
