"""Approximation gate (paper Sec. 4.3): which matrix groups a control step recomputes.

Bit-accurate model and the rule: golden/fixed/taskspace/gate.py (scores S_g = sum_i F[g][i] d_i of
the clamped joint movement since group g's last update, compared exactly with the threshold).

Ports:
    q          In  stream ArrayLayout(signed(WORD), n): a step's clamped joint angles (ANGLE)
    decision   Out stream unsigned(len(GROUP_NAMES)): bit g set = group g is recomputed (M and
               Lambda together take J with them: TOGETHER)
    enable     In  the gate on (off: every group is recomputed, the counters still count)
    threshold  In  golden.fixed.taskspace.gate.THRESHOLD word
    damping    In  the step's damping word (a change forces a Lambda update)
    factors    In  factors_layout(n): the impact-factor words (reset value: the URDF's,
                   golden.fixed.taskspace.gate.factor_words), read at each product
    updates, skips Out  per group, steps since reset that recomputed / reused it (32 bits)
Pipeline: one shared multiplier (F[g][i] x d_i: 17 x 24 bits, one DSP48E1), the terms in the
order g = 0.., i = 0..n-1, product registered, then accumulated: the decision is valid
decision_latency(n) = 3 n + 4 cycles after the cycle q is accepted in (the task-space unit needs it ~70
cycles later, when the link poses are ready) and is held until taken; q is accepted only while
no step is in the gate (one state, one decision). Proof: sim/formal.py `gate`.
Reset clears every group's "updated since reset", so the first step recomputes all.
"""
from amaranth.hdl import Array, Const, Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.taskspace import gate as model
from golden.fixed.datapath.formats import ANGLE, WORD

COUNTER_BITS = 32


def decision_latency(n) -> int:
    """Cycles from the cycle q is accepted in to the first with decision valid (the convention
    of `cycles` in a step's result): one product per term (G n of them), the last product's
    accumulation, the end of the run, the comparison, the decision register."""
    return len(model.GROUP_NAMES) * n + 4


def factors_layout(n):
    """The impact-factor words F[g][i] at index g n + i (golden.fixed.taskspace.gate.
    factor_words' binary points: a register holds a word, not a number)."""
    return data.ArrayLayout(unsigned(model.FACTOR_BITS), len(model.GROUP_NAMES) * n)


class GateUnit(wiring.Component):
    """The approximation gate of one robot (module docstring: ports, latency)."""

    def __init__(self, robot):
        self.robot = robot
        self.n = robot.n
        self.factor_words, self.fracs = model.factor_words(robot)
        groups = len(model.GROUP_NAMES)
        super().__init__({
            "q": In(stream.Signature(data.ArrayLayout(signed(WORD), self.n))),
            "decision": Out(stream.Signature(unsigned(groups))),
            "enable": In(1),
            "threshold": In(unsigned(model.THRESHOLD.width)),
            "damping": In(signed(WORD)),
            "factors": In(factors_layout(self.n),
                          init=[w for row in self.factor_words for w in row]),
            "updates": Out(data.ArrayLayout(unsigned(COUNTER_BITS), groups)),
            "skips": Out(data.ArrayLayout(unsigned(COUNTER_BITS), groups)),
        })
        # Control state (not ports: the formal harness states its invariant over them).
        self.running = Signal()                 # products being issued and accumulated
        self.deciding = Signal()                # the comparison this cycle
        self.term = Signal(range(groups * self.n + 1))   # next term (G n: none left)
        self.prod_valid = Signal()              # a product waits to be accumulated

    def elaborate(self, platform):
        m = Module()
        n, G = self.n, len(model.GROUP_NAMES)
        q = Signal.like(self.q.payload)
        q_ref = [Signal.like(self.q.payload, name=f"q_ref{g}") for g in range(G)]
        seen = Signal(G)                        # group updated since reset
        damping_ref = Signal(signed(WORD))
        acc = [Signal(model.FACTOR_BITS + model.DIFF_BITS + n.bit_length(), name=f"score{g}")
               for g in range(G)]
        term, prod_valid = self.term, self.prod_valid
        prod = Signal(model.FACTOR_BITS + model.DIFF_BITS)
        prod_group = Signal(range(G))
        running, deciding = self.running, self.deciding

        m.d.comb += self.q.ready.eq(~running & ~deciding & ~self.decision.valid)
        with m.If(self.q.valid & self.q.ready):
            m.d.sync += [q.eq(self.q.payload), running.eq(1), term.eq(0)]
            m.d.sync += [a.eq(0) for a in acc]

        # issue: one product a cycle, F[g][i] * min(|q_i - q_ref[g][i]| >> DIFF_SHIFT, DIFF_MAX)
        g_of = Array(Const(k // n, range(G)) for k in range(G * n))
        factor = Array(self.factors[k] for k in range(G * n))
        q_at = Array(q[k % n] for k in range(G * n))
        ref_at = Array(q_ref[k // n][k % n] for k in range(G * n))
        diff = Signal(signed(WORD + 1))
        mag = Signal(WORD + 1)
        m.d.comb += [diff.eq(q_at[term] - ref_at[term]),
                     mag.eq(Mux(diff < 0, -diff, diff) >> model.DIFF_SHIFT)]
        d = Mux(mag > model.DIFF_MAX, model.DIFF_MAX, mag)
        m.d.sync += prod_valid.eq(0)
        with m.If(running):
            with m.If(term < G * n):
                m.d.sync += [prod.eq(factor[term] * d[:model.DIFF_BITS]), prod_valid.eq(1),
                             prod_group.eq(g_of[term]), term.eq(term + 1)]
            with m.Elif(~prod_valid):
                m.d.sync += [running.eq(0), deciding.eq(1)]
        with m.If(prod_valid):
            with m.Switch(prod_group):
                for g in range(G):
                    with m.Case(g):
                        m.d.sync += acc[g].eq(acc[g] + prod)

        # decide: exact comparison, then update the references and the counters
        with m.If(deciding):
            wanted = []
            for g in range(G):
                over = ((acc[g] << model.THRESHOLD.frac)
                        > (self.threshold << (self.fracs[g] + ANGLE.frac - model.DIFF_SHIFT)))
                upd = ~self.enable | ~seen[g] | over
                if g == model.LAMBDA:
                    upd = upd | (self.damping != damping_ref)
                wanted.append(upd)
            together = Signal()                 # M and Lambda: then every group (TOGETHER)
            m.d.comb += together.eq(sum(wanted[g] for g in model.TOGETHER) == len(model.TOGETHER))
            bits = [w | together for w in wanted]
            for g, upd in enumerate(bits):
                with m.If(upd):
                    m.d.sync += [q_ref[g].eq(q), self.updates[g].eq(self.updates[g] + 1)]
                    if g == model.LAMBDA:
                        m.d.sync += damping_ref.eq(self.damping)
                with m.Else():
                    m.d.sync += self.skips[g].eq(self.skips[g] + 1)
            word = Signal(G)
            m.d.comb += word.eq(Const(0, G) | sum(b << g for g, b in enumerate(bits)))
            m.d.sync += [self.decision.payload.eq(word), self.decision.valid.eq(1),
                         seen.eq(seen | word), deciding.eq(0)]
        with m.If(self.decision.valid & self.decision.ready):
            m.d.sync += self.decision.valid.eq(0)
        return m
