"""The whole accelerator behind its host interface (hw/host/top.py CorkiAxi) in amaranth.sim:
configured over AXI4-Lite, states in and torques out as AXI4-Stream frames, bit-exact against
the fixed model; a malformed frame is dropped, counted and flagged while the next one is
right; a trajectory segment written to the registers drives the targets."""
import random

import numpy as np
import pytest
from amaranth.sim import Simulator

from golden.fixed.dataflow.top import fixed_constants
from golden.fixed.taskspace import control_step as ts
from golden.fixed.taskspace.trajectory import SEGMENT_WORDS, pack_segment
from golden.robot import load_robot
from golden.tsctc import terms
from hw.host.frames import (RESULT_MAGIC, STATE_MAGIC, groups_word, open_result,
                            result_frame_length, state_words)
from hw.host.top import CorkiAxi
from sim.host import SimBus as Bus, state_beats
from sim.step import model_step, step_words, with_trajectory

SEED = 9191
MASK = (1 << 32) - 1


def run_top(robot, frames, setup=None, expect=None, stall_out=0.3, cycles=20000):
    """CorkiAxi in amaranth.sim: `setup(ctx, bus)` (register writes), then the frames (lists
    of beats) on s_axis while m_axis is read with random stalls -> (result frames, bus)."""
    dut = CorkiAxi(fixed_constants(robot))
    rng = random.Random(SEED)
    bus = Bus(dut, rng)
    frames_out, cur = [], []
    W = result_frame_length(robot.n)
    expect = len(frames) if expect is None else expect
    state = {}

    async def host(ctx):
        await bus.reset(ctx)
        if setup:
            await setup(ctx, bus)
        for beats in frames:
            await bus.send(ctx, beats)
        for _ in range(cycles):
            if len(frames_out) >= expect:
                break
            await ctx.tick("sync")
        state["regs"] = {name: await bus.read(ctx, bus.addr(name))
                         for name in ("STATUS", "DROPPED_FRAMES", "CHECKSUM_ERRORS", "STEPS",
                                      "CYCLES_LAST")}

    async def sink(ctx):
        while True:
            ready = rng.random() >= stall_out
            ctx.set(dut.m_axis_tready, int(ready))
            _, _, v, data, last = await ctx.tick("sync").sample(
                dut.m_axis_tvalid, dut.m_axis_tdata, dut.m_axis_tlast)
            if v and ready:
                cur.append(int(data))
                if last:
                    assert len(cur) == W, f"result frame of {len(cur)} words"
                    frames_out.append(list(cur))
                    cur.clear()

    sim = Simulator(dut)
    sim.add_process(bus.clock)
    sim.add_testbench(host)
    sim.add_testbench(sink, background=True)
    sim.run()
    return frames_out, state["regs"], dut


def expected_frames(robot, words, seqs):
    _, out = model_step(robot, words)
    exp = []
    for b, seq in enumerate(seqs):
        exp.append([(RESULT_MAGIC << 16) | seq] + [int(x) & MASK for x in out.tau[b]]
                   + [int(out.flags[b])])
        exp[-1].append(groups_word(out.updated[b], out.expired[b] if out.expired is not None
                                   else 0, out.early[b] if out.early is not None else 0))
    return exp


def without_cycles(frame, n):
    """A result frame without its checksum (checked: open_result raises on a wrong one) and
    its cycles word (the model has no clock)."""
    frame = open_result(frame, n)
    return frame[:1 + n + 1] + frame[1 + n + 2:]


def random_steps(robot, count, rng, kp=400.0, kv=40.0):
    q, dq = robot.random_states(count, rng)
    t = terms(robot, q, dq)
    return step_words(robot, q, dq, t.p + 0.01, t.R, t.dx, np.zeros((count, 6)), kp, kv,
                      ts.DEFAULT_DAMPING)[0]


def test_steps_through_the_bus_are_bit_exact_and_a_bad_frame_is_dropped_and_counted():
    """Register defaults (kp 400, kv 40), then gains written over AXI4-Lite; five frames with
    a too-short one and one with a word changed (its checksum wrong) among them: three results
    equal to the model's, in order, with their seq; DROPPED_FRAMES = 2, CHECKSUM_ERRORS = 1
    (the changed word only), STATUS.FRAME_ERROR set, STEPS = 3, CYCLES_LAST the last cycles
    word."""
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED)
    words = random_steps(robot, 3, rng, kp=250.0, kv=30.0)
    print(f"seed={SEED}")

    async def setup(ctx, bus):
        for k in range(6):
            assert await bus.write(ctx, bus.addr("KP", k), int(words["kp"][k])) == 0
            assert await bus.write(ctx, bus.addr("KV", k), int(words["kv"][k])) == 0

    good = [state_beats(words, b, False, 10 + b) for b in range(3)]
    short = good[1][:5] + [(good[1][5][0], 1)]
    changed = [(w ^ (1 << 3) if j == 2 else w, last) for j, (w, last) in enumerate(good[1])]
    frames, regs, dut = run_top(robot, [good[0], short, changed, good[1], good[2]], setup,
                                expect=3)
    exp = expected_frames(robot, words, [10, 11, 12])
    assert [without_cycles(f, robot.n) for f in frames] == exp
    assert regs["DROPPED_FRAMES"] == 2 and regs["CHECKSUM_ERRORS"] == 1
    assert regs["STATUS"] >> dut.regmap["STATUS"].field("FRAME_ERROR").bit & 1
    assert regs["STEPS"] == 3
    assert regs["CYCLES_LAST"] == frames[-1][1 + robot.n + 1]


def test_a_segment_written_to_the_registers_gives_the_targets_of_each_tick():
    """TRAJECTORY mode: the segment's words written to SEGMENT (the last commits), CONTROL.
    TRAJECTORY set, frames of q, dq and a tick: results equal the model's with the targets
    of the trajectory unit (early / expired in the groups word)."""
    from tests.test_trajectory_fixed import random_segment
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED + 1)
    packed = pack_segment(random_segment(rng, duration=0.05))
    t0 = int(packed["t0_tick"])
    ticks = [t0 - 2, t0 + 20, t0 + 90]
    words = with_trajectory(random_steps(robot, 3, rng), packed, ticks)

    async def setup(ctx, bus):
        for k, w in enumerate(SEGMENT_WORDS):
            assert await bus.write(ctx, bus.addr("SEGMENT", k), int(packed[w])) == 0
        ctl = bus.regs["CONTROL"]
        value = (1 << ctl.field("RUN").bit) | (1 << ctl.field("TRAJECTORY").bit)
        assert await bus.write(ctx, bus.addr("CONTROL"), value) == 0

    frames, regs, _ = run_top(robot, [state_beats(words, b, True, b) for b in range(3)], setup)
    exp = expected_frames(robot, words, [0, 1, 2])
    assert [without_cycles(f, robot.n) for f in frames] == exp
    assert regs["DROPPED_FRAMES"] == 0


def test_the_bus_adds_only_the_frames_words_to_a_step():
    """First state beat -> last result beat = the frames' words + the step's own cycles + 1
    (no stalls): the framing adds no cycles of its own."""
    from sim.host import bus_timing
    r = bus_timing(load_robot("panda"))
    print(r)
    assert r["overhead"] <= r["frame_in_words"] + r["frame_out_words"] + 1


def test_the_committed_registers_page_is_the_generated_one():
    """docs/REGISTERS.md is what `python -m hw.export --robot panda --doc ...` writes."""
    from pathlib import Path
    from hw.host.export import registers_page
    page = Path(__file__).resolve().parent.parent / "docs" / "REGISTERS.md"
    assert page.read_text() == registers_page(load_robot("panda")), (
        "docs/REGISTERS.md is stale: python -m hw.export --robot panda --doc "
        "docs/REGISTERS.md")


def test_the_board_flow_takes_the_exported_top(tmp_path):
    """The real corki_axi Verilog has every port the ZC706 flow wires, and its tree is
    written (the board tests use a fixture top; this is the exported one)."""
    from hw.build import verilog
    from hw.host import vivado
    path = verilog("panda", None, "corki_axi")
    ports = vivado.parse_ports(path.read_text(), "corki_axi")
    vivado.check_ports(ports, "corki_axi")
    vivado.write_tree(path, "corki_axi", tmp_path / "zc706")
    tcl = (tmp_path / "zc706" / "build.tcl").read_text()
    assert "xc7z045ffg900-2" in tcl and "processing_system7" in tcl


def test_soft_reset_during_a_result_frame_lets_it_end_with_its_tlast():
    """SOFT_RESET written while the result frame is half out (m_axis stalled): the frame still
    ends whole with TLAST on its last word and equals the model's; the datapath is reset."""
    robot = load_robot("panda")
    words = random_steps(robot, 1, np.random.default_rng(SEED + 3))
    dut = CorkiAxi(fixed_constants(robot))
    bus = Bus(dut, random.Random(SEED))
    W = result_frame_length(robot.n)
    beats_out = []
    ctl = bus.regs["CONTROL"]

    async def host(ctx):
        await bus.reset(ctx)
        await bus.send(ctx, state_beats(words, 0, False, 3), stall=0.0)
        await ctx.tick("sync").until(dut.m_axis_tvalid)
        for _ in range(3):                          # take three words, then reset
            ctx.set(dut.m_axis_tready, 1)
            _, _, d, last = await ctx.tick("sync").sample(dut.m_axis_tdata, dut.m_axis_tlast)
            beats_out.append((int(d), int(last)))
        ctx.set(dut.m_axis_tready, 0)
        value = (1 << ctl.field("RUN").bit) | (1 << ctl.field("SOFT_RESET").bit)
        assert await bus.write(ctx, bus.addr("CONTROL"), value) == 0
        ctx.set(dut.m_axis_tready, 1)
        while len(beats_out) < W + 2:
            _, _, v, d, last = await ctx.tick("sync").sample(
                dut.m_axis_tvalid, dut.m_axis_tdata, dut.m_axis_tlast)
            if v:
                beats_out.append((int(d), int(last)))
            if beats_out[-1][1] or len(beats_out) >= W:
                break

    sim = Simulator(dut)
    sim.add_process(bus.clock)
    sim.add_testbench(host)
    sim.run()
    assert [last for _, last in beats_out] == [0] * (W - 1) + [1]
    exp = expected_frames(robot, words, [3])[0]
    assert without_cycles([d for d, _ in beats_out], robot.n) == exp
