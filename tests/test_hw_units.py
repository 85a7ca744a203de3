"""amaranth.sim: each dataflow unit's RTL == the bit-accurate model, with stalls on both sides."""
import numpy as np
import pytest
from amaranth.hdl import Module, Signal
from amaranth.sim import Simulator

from golden.fixed.dataflow.top import fixed_constants, quantize_states, run_dataflow
from golden.robot import load_robot
from hw import registry
from sim.vectors import unit_items

SEED = 4401
UNITS = [(n, registry.UNITS[n].rtl_class()) for n in registry.names("dataflow")]


@pytest.fixture(scope="module")
def panda_model():
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED)
    print(f"seed {SEED}")
    q, dq = robot.random_states(6, rng)
    qf, dqf, _ = quantize_states(q, dq)
    return robot, run_dataflow(fixed_constants(robot), qf, dqf)


def drive_item(ctx, dut, link, fields, mask=None):
    """Present one link's item on the unit's input stream (valid high until the caller's ready)."""
    ctx.set(dut.i.payload.meta.link, link)
    if mask is not None:
        ctx.set(dut.i.payload.meta.mask, mask)
    for f, v in fields.items():
        ctx.set(getattr(dut.i.payload, f), v)
    ctx.set(dut.i.valid, 1)


def run_unit(dut, items, rng, stall_in=0.3, stall_out=0.3):
    got = []

    async def source(ctx):
        for link, fields in items:
            while rng.random() < stall_in:
                await ctx.tick()
            drive_item(ctx, dut, link, fields, mask=0b11111)
            await ctx.tick().until(dut.i.ready)
            ctx.set(dut.i.valid, 0)

    async def sink(ctx):
        while len(got) < len(items):
            ready = rng.random() >= stall_out
            ctx.set(dut.o.ready, ready)
            await ctx.tick()
            if ready and ctx.get(dut.o.valid):
                pass
        ctx.set(dut.o.ready, 0)

    async def monitor(ctx):
        async for _clk, _rst, valid, ready, payload in ctx.tick().sample(
                dut.o.valid, dut.o.ready, dut.o.payload):
            if valid and ready:
                got.append((payload.meta.link,
                            {f: getattr(payload, f) for f in dut.out_fields}))

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(source)
    sim.add_testbench(sink)
    sim.add_process(monitor)
    sim.run_until(1e-8 * 200 * (len(items) + 5))
    return got


@pytest.mark.parametrize("name,cls", UNITS)
@pytest.mark.parametrize("lanes", [1, 3, 8, "default"])
def test_unit_rtl_matches_fixed_model_bit_exact(panda_model, name, cls, lanes):
    """1, 3 or 8 full lanes (8: one-slot programs, e.g. the velocity unit's link 0), or the
    default (full, constant) lanes; random stalls on both sides."""
    from hw.datapath.lanes import dataflow_lanes
    robot, out = panda_model
    lanes = dataflow_lanes(robot)[name] if lanes == "default" else lanes
    dut = cls(robot, lanes=lanes)
    if name == "velocity" and lanes == 8:
        assert dut.overlap and 1 in dut.sched.lengths
    ins, exp = unit_items(out, name, dut.in_fields, dut.out_fields)
    rng = np.random.default_rng(SEED + sum(np.atleast_1d(lanes)))
    got = run_unit(dut, ins, rng)
    assert len(got) == len(exp)
    for k, ((gl, gf), (el, ef)) in enumerate(zip(got, exp)):
        assert gl == el, f"item {k}: link {gl} != {el}"
        bad = {f: (gf[f], ef[f]) for f in ef if gf[f] != ef[f]}
        assert not bad, f"{name} item {k} (link {el}) mismatches (rtl, model): {bad}"


def test_saturation_inside_a_unit_sets_the_overflow_flag_like_the_model(panda_model):
    """Extreme words (every input at the format's maximum) saturate intermediates of the force
    unit: the RTL's outputs still equal the model's, and exactly the links whose statements
    saturate in the model carry FLAG_OVERFLOW."""
    from golden.fixed.datapath.formats import FLAG_OVERFLOW, WORD_MAX
    from golden.fixed.datapath.program import execute
    robot, _ = panda_model
    dut = registry.UNITS["force"].rtl_class()(robot, lanes=2)
    spec = dut.spec
    ins = [{f: np.array([WORD_MAX]) for f in spec.inputs}] * robot.n
    outs, _ = spec.run(ins, 1)
    want_flag = [bool(execute(p, dict(x), 1)[1][0]) for p, x in zip(spec.programs, ins)]
    assert any(want_flag)
    items = [(i, {f: WORD_MAX for f in dut.in_fields}) for i in range(robot.n)]
    got, flags = [], []

    async def src(ctx):
        for link, words in items:
            drive_item(ctx, dut, link, words)
            await ctx.tick().until(dut.i.ready)
        ctx.set(dut.i.valid, 0)

    async def sink(ctx):
        ctx.set(dut.o.ready, 1)
        while len(got) < len(items):
            p, _ = await ctx.tick().sample(dut.o.payload, dut.o.valid).until(dut.o.valid)
            got.append({f: getattr(p, f) for f in spec.outputs})
            flags.append(p.meta.flags)

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(src)
    sim.add_testbench(sink)
    sim.run_until(1e-8 * 100 * (len(items) + 5))
    assert got == [{f: int(o[f][0]) for f in spec.outputs} for o in outs]
    assert [bool(f & FLAG_OVERFLOW) for f in flags] == want_flag


@pytest.mark.parametrize("name,cls", UNITS)
def test_back_to_back_items_are_accepted_cycles_per_link_apart_and_stay_bit_exact(
        panda_model, name, cls):
    """Default lanes, no stalls: the unit takes a new item every cycles_per_link cycles (the
    overlapped write-back where the unit uses it), and the outputs still equal the model's."""
    from hw.datapath.lanes import dataflow_lanes
    robot, out = panda_model
    dut = cls(robot, lanes=dataflow_lanes(robot)[name])
    ins, exp = unit_items(out, name, dut.in_fields, dut.out_fields)
    accepted, got = [], []

    async def source(ctx):
        for link, fields in ins:
            drive_item(ctx, dut, link, fields)
            await ctx.tick().until(dut.i.ready)
            accepted.append(ctx.get(cycle))
        ctx.set(dut.i.valid, 0)

    async def sink(ctx):
        ctx.set(dut.o.ready, 1)
        while len(got) < len(ins):
            p, _ = await ctx.tick().sample(dut.o.payload, dut.o.valid).until(dut.o.valid)
            got.append((p.meta.link, {f: getattr(p, f) for f in dut.out_fields}))

    cycle = Signal(32)
    m = Module()
    m.submodules.dut = dut
    m.d.sync += cycle.eq(cycle + 1)
    sim = Simulator(m)
    sim.add_clock(1e-8)
    sim.add_testbench(source)
    sim.add_testbench(sink)
    sim.run_until(1e-8 * 100 * (len(ins) + 5))
    assert len(got) == len(exp)
    assert [(l, {f: g[f] for f in e}) for (l, g), (_, e) in zip(got, exp)] == exp
    prog = {link: k for k, link in enumerate(dut.spec.link_order)}
    want = [dut.cycles_per_link[prog[link]] for link, _ in ins[:-1]]
    apart = [int(d) for d in np.diff(accepted)]
    print(f"{name}: items accepted {apart} cycles apart")
    assert apart == want
    if name in ("pose", "force", "torque"):
        assert dut.overlap


@pytest.mark.parametrize("name", registry.names("dataflow"))
@pytest.mark.parametrize("lanes", [3, "default"])
@pytest.mark.parametrize("regfile", ["ram", "ram_by_link"])
def test_unit_with_ram_register_file_matches_fixed_model_bit_exact(panda_model, name, lanes,
                                                                   regfile):
    """The LUT-RAM register file (hw/datapath/regfile.py: a bank per lane, the carried-state
    banks and the overlap's bypass included) gives the model's results bit for bit, under
    stalls on both sides, on every dataflow unit: with one writer lane per register ("ram"),
    and "ram_by_link" (the flip-flop file's schedule, a register in each of its writer lanes'
    banks, each read from the bank of the write it meets)."""
    from hw.datapath import fields
    from hw.datapath.engine import DataflowUnit
    from hw.datapath.lanes import dataflow_lanes
    import importlib
    robot, out = panda_model
    lanes = dataflow_lanes(robot)[name] if lanes == "default" else lanes
    spec = importlib.import_module(registry.UNITS[name].model).unit(robot)
    dut = DataflowUnit(spec, robot.n, *fields.unit_fields(robot, name), lanes=lanes,
                       regfile=regfile)
    if regfile == "ram_by_link":    # the flip-flop file's schedule: several writers?
        several = any(len(w) > 1 for w in dut.sched.writers.values())
        print(f"{name}: registers with several writer lanes: {several}")
    ins, exp = unit_items(out, name, dut.in_fields, dut.out_fields)
    got = run_unit(dut, ins, np.random.default_rng(SEED + 7))
    assert [(gl, gf) for gl, gf in got] == [(el, {f: ef[f] for f in ef}) for el, ef in exp]
