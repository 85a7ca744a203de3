"""The watchdog of the host interface (hw/host/top.py CorkiAxi, WATCHDOG / WATCHDOG_TRIPS /
LOST_STEPS / STATUS.WATCHDOG) in amaranth.sim: a step that hangs trips it, the accelerator
recovers by itself (no reset from the host) and the next steps are bit-exact again."""
import random

import numpy as np
from amaranth.sim import Simulator

from golden.fixed.dataflow.top import fixed_constants
from golden.robot import load_robot
from hw.host.registers import WATCHDOG_RESET
from hw.host.top import CorkiAxi
from sim.host import SimBus as Bus, state_beats
from tests.test_host_top import expected_frames, random_steps, without_cycles

SEED = 1111
BOUND = 600


def run(robot, hang, words, seqs, bound=BOUND):
    """WATCHDOG = bound, then `hang(ctx, bus)` makes a step hang; wait for the trip, then
    the frames of `words` -> (result frames, registers read after the hang, at the end)."""
    dut = CorkiAxi(fixed_constants(robot))
    bus = Bus(dut, random.Random(SEED))
    W = 1 + 7 + 3
    got, regs = [], {}
    names = ("STATUS", "WATCHDOG_TRIPS", "LOST_STEPS", "DROPPED_FRAMES", "STEPS", "WATCHDOG")

    async def host(ctx):
        await bus.reset(ctx)
        regs["reset"] = await bus.read(ctx, bus.addr("WATCHDOG"))
        assert await bus.write(ctx, bus.addr("WATCHDOG"), bound) == 0
        await hang(ctx, bus)
        for _ in range(bound + 200):
            await ctx.tick("sync")
        regs["hang"] = {k: await bus.read(ctx, bus.addr(k)) for k in names}
        ctx.set(dut.m_axis_tready, 1)
        for b, seq in enumerate(seqs):
            await bus.send(ctx, state_beats(words, b, False, seq), stall=0.2)
        cur = []
        for _ in range(3000):
            _, _, v, d, last = await ctx.tick("sync").sample(
                dut.m_axis_tvalid, dut.m_axis_tdata, dut.m_axis_tlast)
            if v:
                cur.append(int(d))
                if last:
                    got.append(cur)
                    cur = []
                    if len(got) == len(seqs):
                        break
        regs["end"] = {k: await bus.read(ctx, bus.addr(k)) for k in names}

    sim = Simulator(dut)
    sim.add_process(bus.clock)
    sim.add_testbench(host)
    sim.run()
    return got, regs, dut


def check(robot, got, regs, dut, words, seqs, lost):
    wd = 1 << dut.regmap["STATUS"].field("WATCHDOG").bit
    assert regs["reset"] == WATCHDOG_RESET
    h = regs["hang"]
    assert h["STATUS"] & wd, f"STATUS {h['STATUS']:#x}: no WATCHDOG bit"
    assert (h["WATCHDOG_TRIPS"], h["LOST_STEPS"], h["STEPS"]) == (1, lost, 0), h
    assert [without_cycles(f, robot.n) for f in got] == expected_frames(robot, words, seqs)
    e = regs["end"]
    assert (e["WATCHDOG_TRIPS"], e["LOST_STEPS"], e["STEPS"], e["DROPPED_FRAMES"]) == \
        (1, lost, len(seqs), 0), e


def test_a_frame_cut_short_without_tlast_trips_the_watchdog_and_the_next_steps_are_right():
    """The host stops after 12 words of a state frame (no TLAST): the step never starts, the
    watchdog trips after WATCHDOG cycles, the frame counts in LOST_STEPS, STATUS.WATCHDOG is
    set; the next two frames (a fresh header each) give the model's results from reset."""
    robot = load_robot("panda")
    words = random_steps(robot, 3, np.random.default_rng(SEED))
    print(f"seed={SEED}")

    async def hang(ctx, bus):
        await bus.send(ctx, state_beats(words, 2, False, 99)[:12], stall=0.0)
    got, regs, dut = run(robot, hang, words, [5, 6])
    check(robot, got, regs, dut, words, [5, 6], lost=1)


def test_a_step_stuck_in_admission_trips_the_watchdog_and_the_segment_side_recovers():
    """TRAJECTORY mode with no segment loaded: a whole frame waits for the trajectory unit
    forever (a hang inside the accelerator). The watchdog trips, the frame counts in
    LOST_STEPS; back in host-target mode the next frames are bit-exact."""
    robot = load_robot("panda")
    words = random_steps(robot, 2, np.random.default_rng(SEED + 1))
    ctl = None

    async def hang(ctx, bus):
        c = bus.regs["CONTROL"]
        run_traj = (1 << c.field("RUN").bit) | (1 << c.field("TRAJECTORY").bit)
        assert await bus.write(ctx, bus.addr("CONTROL"), run_traj) == 0
        await bus.send(ctx, state_beats(words, 0, True, 42), stall=0.0)
        for _ in range(BOUND + 200):
            await ctx.tick("sync")
        assert await bus.write(ctx, bus.addr("CONTROL"), 1 << c.field("RUN").bit) == 0
    got, regs, dut = run(robot, hang, words, [7, 8])
    check(robot, got, regs, dut, words, [7, 8], lost=1)
