"""The torque output stage and the step's result port (paper Sec. 4.2: the yellow blocks' end).

    OutputStage  tau clamped to the URDF effort limits, the torque-rate limit, tau without
                 gravity, FLAG_TAU_CLAMPED / FLAG_RATE_LIMITED / FLAG_NEAR_SINGULAR; one
                 register stage
    StepResult   OutputStage + the step's stamp {accepted, updated, expired, early}: the
                 ControlStep's result port (cycles = the cycle tau is valid - accepted)
Model: golden.fixed.taskspace.control_step.output_stage.
"""
from amaranth.hdl import Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.taskspace import gate as gate_model
from golden.fixed.taskspace import control_step as model
from golden.fixed.datapath.formats import (FLAG_BITS, FLAG_NEAR_SINGULAR, FLAG_RATE_LIMITED,
                                           FLAG_TAU_CLAMPED, TORQUE, WORD)
from hw.dataflow.result import STAMP_BITS
from hw.dataflow.sequencer import clamp

GROUP_BITS = gate_model.GROUP_NAMES        # bit g of `updated`: group g recomputed


def resolved(prog, output) -> list:
    """The registers behind one exposed output of the task-space program (aliases resolved)."""
    return [prog.resolve(x)[0] for x in prog.outputs[output]]


def lambda_diagonal(prog) -> list:
    """The registers of Lambda's diagonal (Lambda is TASK_AXES x TASK_AXES, row-major)."""
    lam = prog.outputs["Lambda"]
    return [prog.resolve(lam[(model.TASK_AXES + 1) * k])[0] for k in range(model.TASK_AXES)]


def output_stage_registers(prog) -> list:
    """The task-space registers the OutputStage reads: tau, gravity, Lambda's diagonal."""
    return resolved(prog, "tau") + resolved(prog, "gravity") + lambda_diagonal(prog)


def step_result_layout(tsu):
    """Result of one control step: tau (TORQUE words), flags, cycles (state accepted -> tau
    valid), updated (bit g: group g of golden.fixed.taskspace.gate.GROUP_NAMES recomputed), expired
    / early (targets from the trajectory unit: the tick was past / before its segment), and the
    exposed registers of the task-space unit (their own widths)."""
    n = tsu.program.robot.n
    regs = {f: signed(tsu.out_widths.get(f, WORD)) for f in tsu.out_fields}
    return data.StructLayout({"tau": data.ArrayLayout(signed(WORD), n),
                              "flags": unsigned(FLAG_BITS), "cycles": unsigned(STAMP_BITS),
                              "updated": unsigned(len(GROUP_BITS)),
                              "expired": 1, "early": 1, "regs": data.StructLayout(regs)})


class OutputStage(wiring.Component):
    """Torque output stage, one register stage.

    Ports: i  In  stream = the task-space unit's output payload
           o  Out stream step_result_layout (cycles, updated, expired, early: StepResult)
           gravity_free In: output tau - g(q) (exact, saturating to the word)
           rate     In  torque-rate limit per step (TORQUE word; 0 or negative: off)
    Then each tau_i is clamped to [-tau_max_i, tau_max_i]
    (golden.fixed.taskspace.control_step.tau_limit, from the URDF) with FLAG_TAU_CLAMPED, and
    limited to the previous output +- rate with FLAG_RATE_LIMITED (the previous output is 0 after
    reset: a Franka's first command must be 0); FLAG_NEAR_SINGULAR when some Lambda_kk exceeds
    LAMBDA_SINGULAR. Model: golden.fixed.taskspace.control_step.output_stage. Latency 1 cycle;
    i.ready = o.ready | ~o.valid."""

    def __init__(self, tsu):
        self.tsu = tsu
        prog = tsu.program
        self.tau_regs = resolved(prog, "tau")
        self.grav_regs = resolved(prog, "gravity")
        self.diag_regs = lambda_diagonal(prog)
        super().__init__({
            "i": In(stream.Signature(tsu.o.payload.shape())),
            "o": Out(stream.Signature(step_result_layout(tsu))),
            "gravity_free": In(1),
            "rate": In(signed(WORD)),
        })

    def elaborate(self, platform):
        m = Module()
        lim = model.tau_limit(self.tsu.program.robot)
        thr = model.lambda_singular_word()
        src = self.i.payload
        take = self.i.valid & self.i.ready
        m.d.comb += self.i.ready.eq(self.o.ready | ~self.o.valid)
        with m.If(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        prev = [Signal(signed(WORD), name=f"prev{i}") for i in range(len(lim))]
        clamped, limited = [], []
        out = self.o.payload
        with m.If(take):
            m.d.sync += self.o.valid.eq(1)
            for i, (reg, grav) in enumerate(zip(self.tau_regs, self.grav_regs)):
                diff = getattr(src, reg) - getattr(src, grav)
                nog = Mux(diff > TORQUE.max_int, TORQUE.max_int,
                          Mux(diff < TORQUE.min_int, TORQUE.min_int, diff))
                raw = Mux(self.gravity_free, nog, getattr(src, reg))
                lim_i = int(lim[i])
                within, lo, hi = clamp(raw, -lim_i, lim_i)
                stepped, down, up = clamp(within, prev[i] - self.rate, prev[i] + self.rate)
                on = self.rate > 0          # 0 or a negative word (only raw): off
                final = Mux(on, stepped, within)
                clamped.append(lo | hi)
                limited.append(on & (down | up))
                m.d.sync += [out.tau[i].eq(final), prev[i].eq(final)]
            near = [getattr(src, r) > thr for r in self.diag_regs]
            m.d.sync += out.flags.eq(src.meta.flags | Mux(_any(clamped), FLAG_TAU_CLAMPED, 0)
                                     | Mux(_any(limited), FLAG_RATE_LIMITED, 0)
                                     | Mux(_any(near), FLAG_NEAR_SINGULAR, 0))
            for f in self.tsu.out_fields:
                m.d.sync += getattr(out.regs, f).eq(getattr(src, f))
        return m


def _any(bits):
    out = bits[0]
    for b in bits[1:]:
        out = out | b
    return out


def stamp_layout():
    """A step's stamp, written when its tail item starts: the cycle it was accepted in, the
    groups its gate decision recomputes, the trajectory unit's expired / early."""
    return data.StructLayout({"accepted": unsigned(STAMP_BITS),
                              "updated": unsigned(len(GROUP_BITS)), "expired": 1, "early": 1})


class StepResult(wiring.Component):
    """The ControlStep's result port: the OutputStage's item joined with the step's stamp.

    Ports: i       In  stream = the task-space unit's output payload (the step's tail item)
           stamp   In  stream stamp_layout() (a FIFO in ControlStep: one per step, in order)
           now     In  the cycle counter (STAMP_BITS)
           result  Out stream step_result_layout {tau, flags, cycles, updated, expired,
                       early, regs}
           gravity_free, rate  In  the OutputStage's options
    result is valid when the OutputStage's item and the stamp both are, and holds until taken
    (then the stamp is taken with it); cycles = (the cycle after i was taken: tau valid) -
    stamp.accepted, so back-pressure does not count. Latency 1 cycle (the OutputStage's).
    Proof: sim/formal.py `step_result`."""

    def __init__(self, tsu):
        self.tsu = tsu
        super().__init__({
            "i": In(stream.Signature(tsu.o.payload.shape())),
            "stamp": In(stream.Signature(stamp_layout())),
            "now": In(unsigned(STAMP_BITS)),
            "result": Out(stream.Signature(step_result_layout(tsu))),
            "gravity_free": In(1),
            "rate": In(signed(WORD)),
        })
        # not ports: the proof reads them
        self.output = OutputStage(tsu)
        self.valid_at = Signal(STAMP_BITS)  # the cycle tau became valid

    def elaborate(self, platform):
        m = Module()
        m.submodules.output = ost = self.output
        wiring.connect(m, wiring.flipped(self.i), ost.i)
        m.d.comb += [ost.gravity_free.eq(self.gravity_free), ost.rate.eq(self.rate)]
        with m.If(ost.i.valid & ost.i.ready):
            m.d.sync += self.valid_at.eq(self.now + 1)
        out, stamp = self.result.payload, self.stamp.payload
        m.d.comb += [out.eq(ost.o.payload), out.cycles.eq(self.valid_at - stamp.accepted),
                     out.updated.eq(stamp.updated), out.expired.eq(stamp.expired),
                     out.early.eq(stamp.early),
                     self.result.valid.eq(ost.o.valid & self.stamp.valid),
                     ost.o.ready.eq(self.result.ready & self.stamp.valid),
                     self.stamp.ready.eq(self.result.valid & self.result.ready)]
        return m
