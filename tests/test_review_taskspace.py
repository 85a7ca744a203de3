"""Review tests of the one-program units (engine, scheduler, reciprocal lanes) in amaranth.sim:
targeted cases the bit-exact tests on random robot states do not reach."""
import numpy as np
from amaranth.sim import Simulator

from golden.fixed.formats import FLAG_OVERFLOW, FLAG_PIVOT, QFormat
from golden.fixed.program import UnitBuilder, UnitSpec, execute
from hw.engine import DataflowUnit

SEED = 4242


def model(spec, items):
    """golden.fixed.program.execute on a one-program spec -> [(outputs, flags)] per item."""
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
