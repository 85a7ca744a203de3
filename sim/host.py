"""Runs the whole accelerator through its bus ports (sim/tb_axi.py on the Verilog top
corki_axi) and computes what it must answer: the model's result frames for state frames.

    res = run_axi("panda", words, sim="verilator", seed=1)      # words: sim.step.step_words
    res["fails"] == 0 -> every result frame equals the model's (the testbench asserts it)
"""
from __future__ import annotations

import numpy as np

from golden.fixed.taskspace import control_step as ts
from golden.robot import load_robot
from hw.build import verilog
from hw.host.frames import (groups_word, result_body, result_frame_length, result_words,
                            state_frame, state_words)
from sim.runner import run_testbench
from sim.step import factor_registers, model_step

TOP = "corki_axi"
MASK = (1 << 32) - 1


def state_frames(words, trajectory=False) -> np.ndarray:
    """Steps (sim.step.step_words) -> (B, L) state-frame words (checksum last), header seq =
    step index."""
    B, n = words["q"].shape
    return np.array([state_frame(b, _fields(words, b), n, trajectory) for b in range(B)],
                    dtype=np.uint64)


def _fields(words, b):
    """Step b of sim.step.step_words' words as {field: flat words}, the frame fields of both
    modes only (hw.host.frames.state_words names them)."""
    n = len(words["q"][b])
    names = {f for mode in (False, True) for f, _ in state_words(n, mode)}
    return {f: np.asarray(words[f][b]).reshape(-1) for f in names if f in words}


def result_frames(robot, words) -> np.ndarray:
    """The model's result frames for the steps without their checksums (B, 1 + n + 3), the
    cycles word 0 (the testbenches check a received frame's checksum, then compare the rest
    with the cycles word zeroed)."""
    _, out = model_step(robot, words)
    B = len(out.tau)
    z = np.zeros(B, dtype=bool)
    expired = z if out.expired is None else out.expired
    early = z if out.early is None else out.early
    rows = [result_body(b, out.tau[b], out.flags[b], 0,
                        groups_word(out.updated[b], expired[b], early[b])) for b in range(B)]
    return np.array(rows, dtype=np.uint64)


def config_writes(robot, regmap, words) -> list:
    """(offset, value) register writes that set the words' gains, damping and options."""
    opts = words.get("opts", ts.Options())
    reg = {r.name: r for r in regmap}
    ctl = reg["CONTROL"]
    control = ((1 << ctl.field("RUN").bit) | (int(opts.gate) << ctl.field("GATE").bit)
               | (int(bool(words.get("targets_from"))) << ctl.field("TRAJECTORY").bit)
               | (int(opts.gravity_free) << ctl.field("GRAVITY_FREE").bit)
               | (ts.LAWS.index(opts.law) << ctl.field("LAW").bit))
    out = [(reg["KP"].offset + 4 * k, int(words["kp"][k]) & MASK) for k in range(6)]
    out += [(reg["KV"].offset + 4 * k, int(words["kv"][k]) & MASK) for k in range(6)]
    out += [(reg["DAMPING"].offset, int(words["damping"]) & MASK),
            (reg["KN"].offset, opts.kn), (reg["RATE_LIMIT"].offset, opts.rate),
            (reg["THRESHOLD"].offset, opts.threshold)]
    out += [(reg["FACTORS"].offset + 4 * k, w)
            for k, w in enumerate(factor_registers(robot, opts))]
    return out + [(ctl.offset, control)]


def run_axi(robot_spec, words, sim="verilator", seed=1, tests="steps", ee_frame=None,
            pause=0.3, robot=None, floats=None) -> dict:
    """The bus testbench on `words` -> run_testbench's result dict (tests, fails, ...).
    floats: {q, dq, p_d, R_d, dx_d, ddx_d, kp, kv, damping} the words came from (the
    `driver` test sends these through hw.host.driver.Corki)."""
    from hw.host.registers import register_map
    robot = robot or load_robot(robot_spec, ee_frame)
    if words.get("targets_from"):
        raise ValueError("run_axi sends host targets; a segment goes through the registers "
                         "(tests/test_host_top.py)")
    if words.get("opts", ts.Options()).gate:
        raise ValueError("run_axi's steps test writes THRESHOLD at random: run it gate off")
    regmap = register_map(robot)
    reg = {r.name: r for r in regmap}
    addr, value = zip(*config_writes(robot, regmap, words))
    mapped = {w.offset for w in regmap.words()}
    unmapped = [a for a in (0x0FC, 0x300, 0xFFC) if a not in mapped]
    vec = dict(config_addr=np.array(addr, np.int64), config_value=np.array(value, np.int64),
               frames=state_frames(words), expect=result_frames(robot, words),
               cycles_word=np.int64(1 + len(result_words(robot.n)) - 2),
               poll_addr=np.array([reg[k].offset for k in ("STATUS", "CYCLES_MAX",
                                                          "DROPPED_FRAMES", "ID")], np.int64),
               idle_addr=np.int64(reg["THRESHOLD"].offset),
               steps_lo=np.int64(reg["STEPS"].offset),
               cycles_last=np.int64(reg["CYCLES_LAST"].offset),
               dropped=np.int64(reg["DROPPED_FRAMES"].offset),
               checksum_errors=np.int64(reg["CHECKSUM_ERRORS"].offset),
               bus_errors=np.int64(reg["BUS_ERRORS"].offset),
               status=np.int64(reg["STATUS"].offset), kp0=np.int64(reg["KP"].offset),
               unmapped=np.array(unmapped, np.int64),
               read_only=np.array([reg[k].offset for k in ("ID", "STEPS", "CYCLES_LAST")],
                                  np.int64),
               frame_error_bit=np.int64(reg["STATUS"].field("FRAME_ERROR").bit),
               bus_error_bit=np.int64(reg["STATUS"].field("BUS_ERROR").bit))
    if floats is not None:
        vec.update({f"{k}_si": np.asarray(v, float) for k, v in floats.items()},
                   robot=np.array(str(robot_spec)))
    path = verilog(robot_spec, ee_frame, TOP)
    env = {"CORKI_SEED": str(seed), "CORKI_PAUSE": str(pause)}
    return run_testbench(sim, path, TOP, "sim.tb_axi", vec, env, tests, "axi")


# ---- amaranth.sim of CorkiAxi (unit-level tests, timing) ------------------------------------

class SimBus:
    """A minimal AXI4-Lite master and AXI4-Stream source for CorkiAxi in amaranth.sim (the
    cocotb tests use cocotbext-axi on the Verilog; this is the fast unit-level model)."""

    def __init__(self, dut, rng):
        self.dut, self.rng = dut, rng
        self.regs = {r.name: r for r in dut.regmap}

    async def clock(self, ctx):
        """aclk at 100 MHz (CorkiAxi makes its domain from the port: add as a process)."""
        while True:
            ctx.set(self.dut.aclk, 0)
            await ctx.delay(5e-9)
            ctx.set(self.dut.aclk, 1)
            await ctx.delay(5e-9)

    async def reset(self, ctx):
        """aresetn low for three periods, then one clock edge."""
        ctx.set(self.dut.aresetn, 0)
        await ctx.delay(3e-8)
        ctx.set(self.dut.aresetn, 1)
        await ctx.tick("sync")

    def addr(self, name, k=0):
        return self.regs[name].offset + 4 * k

    async def write(self, ctx, addr, value):
        d = self.dut
        ctx.set(d.s_axil_awaddr, addr)
        ctx.set(d.s_axil_wdata, value & MASK)
        ctx.set(d.s_axil_wstrb, 0xF)
        ctx.set(d.s_axil_awvalid, 1)
        ctx.set(d.s_axil_wvalid, 1)
        ctx.set(d.s_axil_bready, 1)
        aw = w = False
        while not (aw and w):
            _, _, awr, wr = await ctx.tick("sync").sample(d.s_axil_awready, d.s_axil_wready)
            aw, w = aw or (awr and ctx.get(d.s_axil_awvalid)), w or (wr and ctx.get(d.s_axil_wvalid))
            ctx.set(d.s_axil_awvalid, int(not aw))
            ctx.set(d.s_axil_wvalid, int(not w))
        while True:
            _, _, bv, resp = await ctx.tick("sync").sample(d.s_axil_bvalid, d.s_axil_bresp)
            if bv:
                ctx.set(d.s_axil_bready, 0)
                return int(resp)

    async def read(self, ctx, addr):
        d = self.dut
        ctx.set(d.s_axil_araddr, addr)
        ctx.set(d.s_axil_arvalid, 1)
        ctx.set(d.s_axil_rready, 1)
        await ctx.tick("sync").until(d.s_axil_arready)
        ctx.set(d.s_axil_arvalid, 0)
        data, = await ctx.tick("sync").sample(d.s_axil_rdata).until(d.s_axil_rvalid)
        ctx.set(d.s_axil_rready, 0)
        return int(data)

    async def send(self, ctx, beats, stall=0.3):
        d = self.dut
        for data, last in beats:
            while self.rng.random() < stall:
                ctx.set(d.s_axis_tvalid, 0)
                await ctx.tick("sync")
            ctx.set(d.s_axis_tdata, data & MASK)
            ctx.set(d.s_axis_tlast, last)
            ctx.set(d.s_axis_tvalid, 1)
            await ctx.tick("sync").until(d.s_axis_tready)
        ctx.set(d.s_axis_tvalid, 0)


def state_beats(words, b, trajectory, seq):
    """Step b of `words` (sim.step.step_words) as a state frame's beats (data, last)."""
    fields = state_frame(seq, _fields(words, b), len(words["q"][b]), trajectory)
    return [(x, int(k == len(fields) - 1)) for k, x in enumerate(fields)]




def bus_timing(robot, seed=1) -> dict:
    """One step alone through CorkiAxi in amaranth.sim, no stalls: cycles from the state
    frame's first beat to the result frame's last, the step's own `cycles`, the frames'
    words, and the bus overhead (the difference)."""
    import random
    from amaranth.sim import Simulator
    from golden.fixed.dataflow.top import fixed_constants
    from golden.tsctc import terms
    from hw.host.top import CorkiAxi
    from sim.step import step_words
    rng = np.random.default_rng(seed)
    q, dq = robot.random_states(1, rng)
    t = terms(robot, q, dq)
    words = step_words(robot, q, dq, t.p + 0.01, t.R, t.dx, np.zeros((1, 6)), 400.0, 40.0,
                       ts.DEFAULT_DAMPING)[0]
    dut = CorkiAxi(fixed_constants(robot))
    bus = SimBus(dut, random.Random(seed))
    beats = state_beats(words, 0, False, 0)
    W = result_frame_length(robot.n)
    got = {}

    async def host(ctx):
        await bus.reset(ctx)
        ctx.set(dut.m_axis_tready, 1)
        cycle, first, out = 0, None, []
        k = 0
        while len(out) < W and cycle < 5000:
            if k < len(beats):
                ctx.set(dut.s_axis_tdata, beats[k][0])
                ctx.set(dut.s_axis_tlast, beats[k][1])
                ctx.set(dut.s_axis_tvalid, 1)
            else:
                ctx.set(dut.s_axis_tvalid, 0)
            _, _, tr, mv, md = await ctx.tick("sync").sample(
                dut.s_axis_tready, dut.m_axis_tvalid, dut.m_axis_tdata)
            if k < len(beats) and tr:
                first = cycle if first is None else first
                k += 1
            if mv:
                out.append(int(md))
            cycle += 1
        got.update(first=first, last=cycle - 1, frame=out)

    sim = Simulator(dut)
    sim.add_process(bus.clock)
    sim.add_testbench(host)
    sim.run()
    total = got["last"] - got["first"] + 1
    step_cycles = got["frame"][1 + robot.n + 1]
    return {"frame_in_words": len(beats), "frame_out_words": W, "total": total,
            "step_cycles": step_cycles, "overhead": total - step_cycles}


def main(argv=None) -> int:
    """python -m sim.host [ROBOT]: the cycles one step takes through the bus (frames included);
    an arm the loader cannot serve is refused in one line, exit 2."""
    import sys
    argv = sys.argv[1:] if argv is None else argv
    spec = argv[0] if argv else "panda"
    try:
        robot = load_robot(spec)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    r = bus_timing(robot)
    print(f"{spec}: state frame {r['frame_in_words']} words, result frame {r['frame_out_words']}"
          f" words; first state beat -> last result beat {r['total']} cycles, the step itself "
          f"{r['step_cycles']}: bus overhead {r['overhead']} cycles")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
