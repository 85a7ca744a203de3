"""Review tests of the one-program units (engine, scheduler, reciprocal lanes) in amaranth.sim:
targeted cases the bit-exact tests on random robot states do not reach."""
import numpy as np
import pytest
from amaranth.sim import Simulator

from golden.fixed.datapath.formats import FLAG_OVERFLOW, FLAG_PIVOT, QFormat
from golden.fixed.datapath.program import UnitBuilder, UnitSpec, execute
from hw.datapath.engine import DataflowUnit

SEED = 4242


def model(spec, items):
    """golden.fixed.datapath.program.execute on a one-program spec -> [(outputs, flags)] per item."""
    prog, B = spec.programs[0], len(items)
    regs = {x: np.array([it[x] for it in items], dtype=object) for x in spec.inputs}
    ev = {}
    regs, sat = execute(prog, regs, B, events=ev)
    piv = np.asarray(ev.get("pivot", False), dtype=bool) | np.zeros(B, dtype=bool)
    return [({o: int(regs[o][b]) for o in spec.outputs},
             items[b].get("_flags", 0) | (FLAG_OVERFLOW if sat[b] else 0)
             | (FLAG_PIVOT if piv[b] else 0)) for b in range(B)]


def run_rtl(spec, items, lanes, allocate, rng=None, p_valid=1.0, p_ready=1.0):
    """Items through a DataflowUnit (random valid / ready) -> [(outputs, flags)] in order."""
    ins, outs = list(spec.inputs), list(spec.outputs)
    dut = DataflowUnit(spec, 1, ins, outs, lanes=lanes, overlap=False, allocate=allocate)
    rng = rng or np.random.default_rng(SEED)
    limit = len(items) * (dut.sched.lengths[0] + 10) * 20 + 200
    got = []

    async def bench(ctx):
        k = 0
        for _ in range(limit):
            v = k < len(items) and rng.random() < p_valid
            ctx.set(dut.i.valid, int(v))
            if k < len(items):
                for x in ins:
                    ctx.set(getattr(dut.i.payload, x), int(items[k][x]))
                ctx.set(dut.i.payload.meta.flags, items[k].get("_flags", 0))
            r = rng.random() < p_ready
            ctx.set(dut.o.ready, int(r))
            if v and ctx.get(dut.i.ready):
                k += 1
            if r and ctx.get(dut.o.valid):
                pl = dut.o.payload
                got.append(({o: ctx.get(getattr(pl, o)) for o in outs}, ctx.get(pl.meta.flags)))
            await ctx.tick()
            if len(got) == len(items):
                break
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    return got, dut


def one_program_spec(builder, inputs, outputs):
    prog = builder.program(outputs)
    return UnitSpec(name="review", inputs=dict(inputs),
                    outputs={o: builder.fmt[o] for o in outputs}, carry={}, carry_fmt={},
                    programs=[prog], link_order=[0])


def test_reciprocal_finishing_eleven_slots_before_the_end_lands_before_capture():
    # A reciprocal nobody reads (an output, or a pivot only checked for its flag) issued in
    # slot 0 of an 11-slot program: the scheduler's "land after the drain" check lets
    # f + RECIP_READ_SLOTS == length + READ_SLOTS through, but that result is written in the
    # capture cycle (f + 15 == length + 4): the captured register is the previous item's
    # value and the pivot flag goes to the NEXT item.
    I = QFormat("in", frac=20)
    ins = {"x": I, **{f"a{k}": I for k in range(11)}}
    b = UnitBuilder(ins)
    b.recip("r", "x")
    b.stmt("y", QFormat("y", frac=20, width=40), [(f"a{k}", f"a{k}") for k in range(11)])
    spec = one_program_spec(b, ins, ["y", "r"])
    items = [dict(x=x, **{f"a{k}": k + 1 for k in range(11)}) for x in (-3, 1000, 5, 0, 77)]
    want = model(spec, items)
    got, dut = run_rtl(spec, items, 1, True)
    assert [g[1] for g in got] == [w[1] for w in want], "pivot flags of the wrong item"
    assert got == want


def test_reciprocal_product_rounding_shift_beyond_the_shift_field_is_refused_or_exact():
    # y = a * (1/x): the lane rounds by shift - exp, written into the SHIFT_BITS (7-bit) shift
    # field; the scheduler only checks shift itself (81 here) against the field, not
    # shift - exp_min (81 + 47 = 128 for a 48-bit pivot at binary point 0), so the lane
    # truncates the effective shift to 0 and saturates where the model rounds to ~0.
    I = QFormat("in", frac=28)
    big = QFormat("big", frac=0, width=48)
    y = QFormat("y", frac=-20, width=32)
    ins = {"x": QFormat("xin", frac=0), "a": I}
    b = UnitBuilder(ins)
    b.stmt("big", big, [("x", float(1 << 16))])
    b.recip("r", "big")
    b.stmt("y", y, [("a", "r")])
    spec = one_program_spec(b, ins, ["y"])
    items = [dict(x=(1 << 31) - 1, a=(1 << 31) - 1), dict(x=1 << 30, a=-(1 << 31)),
             dict(x=12345, a=1 << 28)]
    want = model(spec, items)
    try:
        got, _ = run_rtl(spec, items, 1, False)
    except ValueError:
        return                                  # refused: fine
    assert got == want


def test_rounding_shift_as_wide_as_the_accumulator_keeps_its_half():
    # x * x at binary point 62 rounded to a format at point -3: shift 65. The accumulator is
    # sized from the products only (_acc_width: 2*32 - 2 + 1 + 2 = 65 bits), so the rounding
    # half 2^64 does not fit it (it wraps to -2^64) and every result is -1 instead of 0.
    x = QFormat("x", frac=31)
    y = QFormat("y", frac=-3)
    b = UnitBuilder({"x": x})
    b.stmt("y", y, [("x", "x")])
    spec = one_program_spec(b, {"x": x}, ["y"])
    items = [dict(x=v) for v in (0, 1, -(1 << 31), (1 << 31) - 1, 123456789)]
    want = model(spec, items)
    got, dut = run_rtl(spec, items, 1, False)
    assert got == want


def test_control_step_under_back_pressure_keeps_every_step_and_its_own_flags():
    # Steps queued back to back, result.ready held low for random stretches: every step comes
    # out once, in order, bit-exact, with its own flags (saturating steps between clean ones:
    # FLAG_OVERFLOW / FLAG_TAU_CLAMPED must not leak into the neighbours).
    from golden.fixed.taskspace import control_step as ts
    from golden.fixed.dataflow.top import fixed_constants
    from golden.fixed.datapath.formats import FLAG_TAU_CLAMPED
    from golden.robot import load_robot
    from golden.tsctc import terms
    from hw.taskspace.control_step import ControlStep
    from sim.step import model_step, sim_configure, sim_offer, step_words
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED + 10)
    B = 6
    q, dq = robot.random_states(B, rng)
    t = terms(robot, q, dq)
    p_d, ddx_d = t.p + 0.01, rng.normal(size=(B, 6))
    p_d[1] += 0.6                               # saturate: u past its format
    ddx_d[1] = 1000.0
    p_d[3] += 0.6                               # clamp tau
    words = step_words(robot, q, dq, p_d, t.R, t.dx * 0.5, ddx_d, 400.0, 40.0,
                       ts.DEFAULT_DAMPING)[0]
    _, out = model_step(robot, words)
    assert out.flags[1] & FLAG_OVERFLOW and not out.flags[2] & FLAG_OVERFLOW
    assert out.flags[3] & FLAG_TAU_CLAMPED and not out.flags[4] & FLAG_TAU_CLAMPED
    dut = ControlStep(fixed_constants(robot))
    got = []

    async def bench(ctx):
        sim_configure(ctx, dut, words)          # (result.ready is driven below)
        k, ready, hold = 0, 0, 0
        for _ in range(40000):
            if hold == 0:
                ready, hold = int(rng.random() < 0.4), int(rng.integers(1, 400))
            hold -= 1
            ctx.set(dut.result.ready, ready)
            v = k < B and rng.random() < 0.8
            if k < B:
                sim_offer(ctx, dut, words, k)
            ctx.set(dut.steps.valid, int(v))
            if v and ctx.get(dut.steps.ready):
                k += 1
            if ready and ctx.get(dut.result.valid):
                r = dut.result.payload
                got.append(([int(x) for x in ctx.get(r.tau)], ctx.get(r.flags)))
            await ctx.tick()
            if len(got) == B:
                break
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    assert [g[1] for g in got] == [int(f) for f in out.flags]
    assert [g[0] for g in got] == [[int(x) for x in out.tau[b]] for b in range(B)]


def test_control_step_after_a_reset_mid_step_gathers_the_right_bank():
    # Step 0 is abandoned by a reset in the middle of its dataflow pass (after some of its
    # poses reached the scratchpad) and again in the middle of its gather / task-space pass;
    # the steps after each reset are bit-exact (poses from the bank the dataflow wrote).
    from golden.fixed.taskspace import control_step as ts
    from golden.fixed.dataflow.top import fixed_constants
    from golden.robot import load_robot
    from golden.tsctc import terms
    from amaranth.hdl import ResetInserter, Signal
    from hw.taskspace.control_step import ControlStep
    from sim.step import model_step, sim_configure, sim_offer, step_words
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED + 11)
    B = 5
    q, dq = robot.random_states(B, rng)
    t = terms(robot, q, dq)
    words = step_words(robot, q, dq, t.p + 0.01, t.R, t.dx * 0.5, rng.normal(size=(B, 6)),
                       400.0, 40.0, ts.DEFAULT_DAMPING)[0]
    _, out = model_step(robot, words)
    dut = ControlStep(fixed_constants(robot))
    rst = Signal()
    top = ResetInserter(rst)(dut)
    got = []
    # (step, reset after this fraction of a step's latency or None): in the dataflow part,
    # in program 0, in the tail; the first step measures the latency
    plan = [(1, None), (0, 0.3), (1, None), (2, 0.8), (3, None), (4, 0.95), (0, None),
            (4, None)]
    latency = []

    async def bench(ctx):
        sim_configure(ctx, dut, words)
        for b, reset_after in plan:
            sim_offer(ctx, dut, words, b)
            ctx.set(dut.steps.valid, 1)
            await ctx.tick().until(dut.steps.ready)
            ctx.set(dut.steps.valid, 0)
            for c in range(4000):
                if reset_after is not None and c == int(reset_after * latency[0]):
                    ctx.set(rst, 1)
                    await ctx.tick()
                    ctx.set(rst, 0)
                    break
                if ctx.get(dut.result.valid):
                    got.append((b, [int(x) for x in ctx.get(dut.result.payload.tau)],
                                ctx.get(dut.result.payload.flags)))
                    latency.append(ctx.get(dut.result.payload.cycles))
                    await ctx.tick()
                    break
                await ctx.tick()
    sim = Simulator(top)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    assert [g[0] for g in got] == [b for b, r in plan if r is None]
    for b, tau, flags in got:
        assert tau == [int(x) for x in out.tau[b]] and flags == int(out.flags[b]), b


def random_program(rng):
    """A seeded random one-program unit: 32-bit inputs at random binary points; statements in
    formats of 32..48 bits (some at negative binary points), vv / vc / c terms of both signs,
    reciprocals of any register (operands often <= 0), register or constant times reciprocal;
    about half of the results are outputs (so some reciprocals are outputs)."""
    ins = {f"i{k}": QFormat(f"in{k}", frac=int(rng.integers(0, 31))) for k in range(4)}
    b = UnitBuilder(ins)
    plain, recs, names = list(ins), [], []
    for s in range(10):
        w = int(rng.integers(32, 49))
        fmt = QFormat(f"f{s}", frac=int(rng.integers(-6, w - 2)), width=w)
        dst, kind = f"s{s}", rng.random()
        if kind < 0.15:
            b.recip(dst, str(rng.choice(plain)))
            recs.append(dst)
        elif kind < 0.35 and recs:
            r = str(rng.choice(recs))
            a = (str(rng.choice(plain)) if rng.random() < 0.7
                 else float(rng.normal() * 2.0 ** rng.integers(-8, 8)))
            b.stmt(dst, fmt, [(a, r)] if rng.random() < 0.5 else [(r, a)])
            plain.append(dst)
        else:
            prods = []
            for _ in range(int(rng.integers(1, 5))):
                t, x = rng.random(), str(rng.choice(plain))
                if t < 0.5:
                    y = str(rng.choice(plain))
                elif t < 0.85:
                    y = float(rng.normal() * 2.0 ** rng.integers(-12, 12))
                else:
                    x, y = float(rng.normal() * 4), float(rng.normal())
                prods.append((x, y, int(rng.choice([1, -1]))))
            b.stmt(dst, fmt, prods, halve=int(rng.integers(0, 2)))
            plain.append(dst)
        names.append(dst)
    outs = [x for x in names if rng.random() < 0.5] or [names[-1]]
    return one_program_spec(b, ins, outs)


def random_items(rng, spec, n):
    items = []
    for _ in range(n):
        it = {}
        for x in spec.inputs:
            c = rng.random()
            if c < 0.1:
                v = -(1 << 31)
            elif c < 0.15:
                v = (1 << 31) - 1
            elif c < 0.25:
                v = int(rng.integers(-3, 4))
            elif c < 0.6:
                v = int(rng.integers(-(1 << 31), 1 << 31))
            else:
                bits = int(rng.integers(1, 31))
                v = int(rng.integers(-(1 << bits), 1 << bits))
            it[x] = v
        it["_flags"] = int(rng.integers(0, 2))
        items.append(it)
    return items


@pytest.mark.parametrize("lanes,allocate", [(1, False), (1, True), ((2, 1), True), ((4, 2), False)])
def test_random_programs_are_bit_exact_with_their_flags_under_back_pressure(lanes, allocate):
    # 25 seeded random programs per configuration, 6 items each, random valid / ready (seed
    # 142 has an output reciprocal landing in the capture cycle before the schedule fix).
    from hw.datapath.schedule import schedule
    full, total = (lanes, lanes) if isinstance(lanes, int) else (lanes[0], sum(lanes))
    for seed in range(140, 165):
        rng = np.random.default_rng(seed)
        while True:
            spec = random_program(rng)
            try:
                schedule(spec, total, full=full, allocate=allocate)
                break
            except ValueError:
                continue                        # a shift out of the lane's fields: refused
        items = random_items(rng, spec, 6)
        got, _ = run_rtl(spec, items, lanes, allocate, rng, p_valid=0.7, p_ready=0.6)
        assert got == model(spec, items), f"seed {seed}"


def test_saturation_of_the_next_item_in_the_capture_cycle_stays_with_the_next_item():
    # Overlapped items 6 slots apart on 2 lanes: the next item's saturating 1-term statement
    # (lane 1, slot 0) is written back in the very cycle the current item is captured (and
    # `saturated` cleared): its FLAG_OVERFLOW must go to the next item only.
    I = QFormat("in", frac=0)
    b = UnitBuilder({"x": I, "a": I})
    b.stmt("s", QFormat("s", frac=0), [("x", "x")])       # saturates for |x| > 46340
    b.stmt("y", QFormat("y", frac=0, width=40),
           [("a", "a"), ("a", 3.0), ("a", "a", -1), ("a", 5.0), ("a", 1.0), ("a", 2.0)])
    spec = one_program_spec(b, {"x": I, "a": I}, ["s", "y"])
    items = [dict(x=(1 << 20) if k % 2 else 3, a=k) for k in range(8)]
    want = model(spec, items)
    ins, outs = list(spec.inputs), list(spec.outputs)
    dut = DataflowUnit(spec, 1, ins, outs, lanes=2, overlap=True)
    assert dut.overlap and dut.sched.lengths == [6] and dut.sched.slots[0][1][0].dst == \
        dut.sched.registers.index("s")
    got = []

    async def bench(ctx):
        ctx.set(dut.o.ready, 1)
        k = 0
        for _ in range(200):
            ctx.set(dut.i.valid, int(k < len(items)))
            if k < len(items):
                for x in ins:
                    ctx.set(getattr(dut.i.payload, x), items[k][x])
            if k < len(items) and ctx.get(dut.i.ready):
                k += 1
            if ctx.get(dut.o.valid):
                got.append(({o: ctx.get(getattr(dut.o.payload, o)) for o in outs},
                            ctx.get(dut.o.payload.meta.flags)))
            await ctx.tick()
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    assert got == want
