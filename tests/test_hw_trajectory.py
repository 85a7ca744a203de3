"""Trajectory unit RTL in amaranth.sim: every output word == the bit-accurate model
(golden.fixed.taskspace.trajectory) on seeded random segments and ticks (before the start, inside,
after the end), with random input gaps and output stalls; nothing dropped or duplicated;
the documented latency; no tick taken before the first segment."""
import numpy as np
import pytest
from amaranth.sim import Simulator

from golden.fixed.taskspace import trajectory as tr
from hw.taskspace.trajectory import TrajectoryUnit
from tests.test_trajectory_fixed import random_segment

SEED = 6161


def expected(words, ticks):
    """Model targets of the ticks of one segment -> list of dicts of ints / bools."""
    f = tr.evaluate_fixed(words, ticks)
    return [{"p_d": list(f.p_d[b]), "R_d": list(f.R_d[b]), "dx_d": list(f.dx_d[b]),
             "ddx_d": list(f.ddx_d[b]), "expired": int(f.expired[b]), "early": int(f.early[b]),
             "flags": 0} for b in range(len(ticks))]


def run(dut, plan, rng, stall=0.3, gap=0.3, limit=20000):
    """Drive [(segment words, ticks), ...] with random gaps, take targets with random stalls
    -> targets as dicts, in arrival order; checks that no extra item follows."""
    got = []

    async def bench(ctx):
        for words, ticks in plan:
            for port, payloads in ((dut.segment, [words]),
                                   (dut.tick, [{"tick": int(k)} for k in ticks])):
                for p in payloads:
                    while rng.random() < gap:
                        await ctx.tick()
                    ctx.set(port.payload, p)
                    ctx.set(port.valid, 1)
                    await ctx.tick().until(port.ready)
                    ctx.set(port.valid, 0)

    async def collect(ctx):
        want = sum(len(t) for _, t in plan)
        for _ in range(limit):
            ready = int(rng.random() >= stall)
            ctx.set(dut.targets.ready, ready)
            valid, t = ctx.get(dut.targets.valid), ctx.get(dut.targets.payload)
            await ctx.tick()                    # a transfer happens at this edge
            if valid and ready:
                got.append({k: [int(x) for x in getattr(t, k)] for k in tr.TARGET_REGS}
                           | {"expired": int(t.expired), "early": int(t.early),
                              "flags": int(t.flags)})
                if len(got) == want:
                    break
        ctx.set(dut.targets.ready, 1)
        for _ in range(2 * dut.latency):      # nothing more may come
            await ctx.tick()
            assert not ctx.get(dut.targets.valid), "an extra targets item"

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.add_testbench(collect)
    sim.run()
    return got


def make_plan(rng, segments, ticks_per):
    """Seeded segments, each with one tick before t0, ticks_per - 2 inside, one after the end."""
    plan = []
    for _ in range(segments):
        seg = random_segment(rng)
        words = tr.pack_segment(seg)
        k0, k1 = words["t0_tick"], words["t0_tick"] + words["dur"] // tr.ELAPSED_ONE
        ticks = np.sort(np.concatenate([[k0 - int(rng.integers(1, 4))],
                                        rng.integers(k0 + 1, k1, ticks_per - 2),
                                        [k1 + int(rng.integers(2, 6))]]))
        plan.append((words, ticks))
    return plan


@pytest.mark.parametrize("lanes", [(1, 0), (2, 1)])
def test_rtl_equals_model_under_gaps_and_stalls_nothing_dropped(lanes):
    print(f"seed {SEED}")
    rng = np.random.default_rng(SEED)
    plan = make_plan(rng, 4, 6)
    dut = TrajectoryUnit(lanes)
    got = run(dut, plan, rng)
    want = [x for words, ticks in plan for x in expected(words, ticks)]
    assert len(got) == len(want)
    kinds = set()
    for g, w in zip(got, want):
        for k in w:
            assert g[k] == [int(x) for x in w[k]] if isinstance(w[k], list) else g[k] == w[k], k
        kinds.add((w["early"], w["expired"]))
    assert kinds == {(1, 0), (0, 0), (0, 1)}, "the plan must cover before, inside, after"


def test_latency_is_the_documented_one_and_ticks_wait_for_a_segment():
    rng = np.random.default_rng(SEED + 1)
    words, ticks = make_plan(rng, 1, 3)[0]
    dut = TrajectoryUnit()
    lat, waited = [], []

    async def bench(ctx):
        ctx.set(dut.targets.ready, 1)
        ctx.set(dut.tick.payload, {"tick": int(ticks[0])})
        ctx.set(dut.tick.valid, 1)
        for _ in range(30):                     # no segment yet: the tick is not taken
            await ctx.tick()
            waited.append(ctx.get(dut.tick.ready))
        ctx.set(dut.tick.valid, 0)
        ctx.set(dut.segment.payload, words)
        ctx.set(dut.segment.valid, 1)
        await ctx.tick().until(dut.segment.ready)
        ctx.set(dut.segment.valid, 0)
        for k in ticks:
            ctx.set(dut.tick.payload, {"tick": int(k)})
            ctx.set(dut.tick.valid, 1)
            await ctx.tick().until(dut.tick.ready)
            ctx.set(dut.tick.valid, 0)
            cycles = 1                          # the cycle after the accepting edge
            while not ctx.get(dut.targets.valid):
                await ctx.tick()
                cycles += 1
            lat.append(cycles)
            await ctx.tick()
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    assert not any(waited)
    assert lat == [dut.latency] * 3


def test_targets_are_the_words_the_control_step_takes():
    from hw.taskspace.control_step import TARGET_WORDS
    from hw.taskspace.trajectory import TARGET_WORDS as ours
    assert ours == TARGET_WORDS


def test_trajectory_unit_converts_to_verilog_without_a_combinational_cycle():
    """amaranth.sim runs a design with a combinational loop; the Verilog back end refuses it
    (the engine's input ready follows its output ready through the sin/cos unit)."""
    from amaranth.back import rtlil
    assert "module" in rtlil.convert(TrajectoryUnit(), name="trajectory")
