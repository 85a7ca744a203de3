"""amaranth.sim: the primitives bit-exact against the model's arithmetic.

MacLane (rounding multiply-accumulate) against golden.fixed.datapath.program.execute; the CORDIC
sin/cos unit against golden.fixed.datapath.sincos under output stalls; the line buffer reverses link
order; the stream fork neither loses nor duplicates items when one branch stalls."""
import numpy as np
import pytest
from amaranth.sim import Simulator

from golden.fixed.datapath import sincos as sincos_model
from golden.fixed.datapath.formats import ANGLE, IMM_BITS, IMM_MAX, ROT, WORD_MAX, WORD_MIN
from golden.fixed.datapath.program import Program, Stmt, Term, execute
from hw.datapath import fields
from hw.datapath.engine import payload_layout
from hw.dataflow.line_buffer import LineBuffer
from hw.datapath.mac import LATENCY, MacLane
from hw.datapath.sincos import STAGES, IterativeSinCosUnit, SinCosBank, SinCosUnit
from hw.datapath.filter_queue import FilterQueue
from hw.datapath.stream_fork import StreamFork

SEED = 4405


def _sim(dut, *benches, cycles=5000):
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    for b in benches:
        sim.add_testbench(b)
    sim.run_until(1e-8 * cycles)



def _stalled_sink(o, got, rng, p_ready, until=None, each=None):
    """A testbench taking o's items (payload.h) into `got`, ready with probability p_ready each
    cycle, until until() holds (or for ever); each(ctx), if given, runs first every cycle."""
    async def take(ctx):
        while until is None or not until():
            if each is not None:
                each(ctx)
            ready = rng.random() < p_ready
            ctx.set(o.ready, ready)
            valid, h = ctx.get(o.valid), ctx.get(o.payload.h)
            await ctx.tick()
            if ready and valid:
                got.append(h)
    return take


@pytest.mark.parametrize("const_only", [False, True])
def test_mac_lane_matches_model_rounding_and_saturation(const_only):
    """Full lane: b any word; constant lane: b an immediate (IMM_BITS) - same results."""
    rng = np.random.default_rng(SEED)
    print(f"seed {SEED}")
    b_lo, b_hi = (-(1 << (IMM_BITS - 1)), IMM_MAX) if const_only else (WORD_MIN, WORD_MAX)
    runs = []
    for _ in range(300):
        k = int(rng.integers(1, 6))
        terms = []
        for _ in range(k):
            a = int(rng.integers(WORD_MIN, WORD_MAX + 1))
            b = int(rng.integers(b_lo, b_hi + 1)) if rng.random() < 0.8 else \
                int(rng.choice([b_lo, b_hi, -1, 0, 1]))
            terms.append((a, b, bool(rng.random() < 0.3), int(rng.integers(0, 8))))
        shift = int(rng.choice([0, 1, 2, 17, 30, 45, 62]))
        runs.append((terms, shift))
    # The model: one statement per run, operands as registers.
    expected = []
    for terms, shift in runs:
        regs, ts = {}, []
        for j, (a, b, neg, shl) in enumerate(terms):
            regs[f"a{j}"], regs[f"b{j}"] = np.array([a]), np.array([b])
            ts.append(Term("vv", f"a{j}", f"b{j}", 0, shl, neg))
        regs, sat = execute(Program([Stmt("z", ROT, tuple(ts), shift)], {}), regs, 1)
        expected.append((int(regs["z"][0]), bool(sat[0])))
    dut = MacLane(acc_width=80, tag_bits=8, const_only=const_only)
    got, last_at, result_at = [], [], []
    clock = [0]

    async def count(ctx):
        while True:
            await ctx.tick()
            clock[0] += 1

    async def drive(ctx):
        for r, (terms, shift) in enumerate(runs):
            for j, (a, b, neg, shl) in enumerate(terms):
                op = dut.op.payload
                for name, v in (("a", a), ("b", b), ("neg", int(neg)), ("shl", shl),
                                ("first", int(j == 0)), ("last", int(j == len(terms) - 1)),
                                ("shift", shift), ("dst", r % 256)):
                    ctx.set(getattr(op, name), v)
                ctx.set(dut.op.valid, 1)
                if j == len(terms) - 1:
                    last_at.append(clock[0])
                await ctx.tick()
            if rng.random() < 0.3:
                ctx.set(dut.op.valid, 0)
                await ctx.tick()
        ctx.set(dut.op.valid, 0)

    async def collect(ctx):
        while len(got) < len(runs):
            await ctx.tick()
            if ctx.get(dut.result.valid):
                result_at.append(clock[0])
                got.append((ctx.get(dut.result.payload.value),
                            bool(ctx.get(dut.result.payload.saturated))))

    _sim(dut, count, drive, collect, cycles=4000)
    assert got == expected
    # result.valid rises LATENCY cycles after the cycle the last op was presented
    assert [r - t for r, t in zip(result_at, last_at)] == [LATENCY] * len(runs)


@pytest.mark.parametrize("wa,wb", [(48, 48), (48, 25), (32, 25), (32, 32), (35, 48)])
def test_tiled_product_is_exact_and_takes_the_cost_models_dsp_count(wa, wb):
    """hw.datapath.mac.tiled_product == a * b on random and extreme signed operands, and its
    multipliers are dsp_cost(wa, wb) pieces that each fit a 25 x 18 DSP48E1 port pair."""
    from amaranth.hdl import Module, Signal, signed
    from golden.fixed.datapath.formats import DSP_A_BITS, DSP_B_BITS, dsp_cost
    from hw.datapath.mac import limbs, tiled_product
    rng = np.random.default_rng(SEED + wa + wb)
    print(f"seed {SEED + wa + wb}")
    a, b = Signal(signed(wa)), Signal(signed(wb))
    prod = Signal(signed(wa + wb))
    m = Module()
    m.d.comb += prod.eq(tiled_product(a, b))
    ext = lambda w: [-(1 << (w - 1)), (1 << (w - 1)) - 1, -1, 0, 1]
    pairs = [(x, y) for x in ext(wa) for y in ext(wb)]
    pairs += [(int(rng.integers(-(1 << (wa - 1)), 1 << (wa - 1))),
               int(rng.integers(-(1 << (wb - 1)), 1 << (wb - 1)))) for _ in range(300)]
    got = []

    async def bench(ctx):
        for x, y in pairs:
            ctx.set(a, x)
            ctx.set(b, y)
            got.append(ctx.get(prod))
    sim = Simulator(m)
    sim.add_testbench(bench)
    sim.run()
    assert got == [x * y for x, y in pairs]
    pieces = {(len(la), len(lb)) for big, small in ((a, b), (b, a))
              for _, la in limbs(big, DSP_A_BITS) for _, lb in limbs(small, DSP_B_BITS)}
    counts = [len(limbs(x, DSP_A_BITS)) * len(limbs(y, DSP_B_BITS)) for x, y in ((a, b), (b, a))]
    assert min(counts) == dsp_cost(wa, wb)
    assert all(pa <= DSP_A_BITS and pb <= DSP_B_BITS for pa, pb in pieces)


def _bank3():
    return SinCosBank(3)


SINCOS_UNITS = [SinCosUnit, IterativeSinCosUnit, _bank3]


@pytest.mark.parametrize("unit", SINCOS_UNITS)
def test_sincos_unit_matches_model_under_output_stalls(unit):
    """Every sin/cos unit: every result == the model's, in order, none lost or duplicated,
    with random output stalls (the iterative one takes its angles one at a time, a bank of
    three up to three at a time)."""
    rng = np.random.default_rng(SEED + 1)
    angles = np.concatenate([rng.uniform(-2 * np.pi, 2 * np.pi, 300),
                             [0, np.pi, -np.pi, np.pi / 2, -np.pi / 2, 2 * np.pi, -2 * np.pi]])
    qf, _ = ANGLE.to_fixed(angles)
    s, c = sincos_model.sincos(qf)
    dut = unit()
    got = []

    async def drive(ctx):
        for k, q in enumerate(qf):
            ctx.set(dut.i.payload.q, int(q))
            ctx.set(dut.i.payload.dq, k)
            ctx.set(dut.i.payload.meta.link, k % 7)
            ctx.set(dut.i.valid, 1)
            await ctx.tick().until(dut.i.ready)
        ctx.set(dut.i.valid, 0)

    async def take(ctx):
        while len(got) < len(qf):
            ready = rng.random() < 0.6
            ctx.set(dut.o.ready, ready)
            valid, s_, c_, dq = (ctx.get(dut.o.valid), ctx.get(dut.o.payload.s),
                                 ctx.get(dut.o.payload.c), ctx.get(dut.o.payload.dq))
            await ctx.tick()
            if ready and valid:
                got.append((s_, c_, dq))

    _sim(dut, drive, take, cycles=2000 if unit is SinCosUnit else 12000)
    assert [g[2] for g in got] == list(range(len(qf))), "lost, duplicated or reordered"
    assert [g[0] for g in got] == list(s) and [g[1] for g in got] == list(c)


@pytest.mark.parametrize("unit", SINCOS_UNITS)
def test_every_sincos_unit_answers_stages_cycles_after_acceptance(unit):
    """The iterative unit and the bank keep the pipelined one's latency (the trajectory unit's
    and the dataflow part's latencies count STAGES): o.valid STAGES cycles after the
    accepting one, for back-to-back angles too (the iterative one takes the next as its
    result is taken, so one every STAGES cycles; a bank of three takes three in consecutive
    cycles, then the next three STAGES cycles after the first)."""
    dut = unit()
    seen = {"accepted": [], "out": []}

    async def bench(ctx):
        ctx.set(dut.o.ready, 1)
        ctx.set(dut.i.valid, 1)
        for cycle in range(120):
            accepted = ctx.get(dut.i.ready)
            if ctx.get(dut.o.valid):
                seen["out"].append(cycle)
            await ctx.tick()
            if accepted:
                seen["accepted"].append(cycle)

    _sim(dut, bench, cycles=130)
    out = seen["out"]
    lat = [o - a for a, o in zip(seen["accepted"], out)]
    print(unit.__name__, "accepted", seen["accepted"][:4], "out", out[:4])
    assert lat and set(lat) == {STAGES}, lat
    if unit is _bank3:
        assert all(out[k + 3] - out[k] == STAGES and out[k + 1] - out[k] <= 1
                   for k in range(0, len(out) - 3, 3)), out[:7]
    else:
        spacing = 1 if unit is SinCosUnit else STAGES
        assert all(b - a == spacing for a, b in zip(out, out[1:])), out[:6]


@pytest.mark.parametrize("n", [6, 7])
def test_line_buffer_reverses_link_order_for_two_steps(n):
    dut = LineBuffer(n, fields.TORQUE_OUT)
    items = [(step, link) for step in range(3) for link in range(n)]
    got = []

    async def drive(ctx):
        for step, link in items:
            ctx.set(dut.i.payload.meta.link, link)
            ctx.set(dut.i.payload.h, 100 * step + link)
            ctx.set(dut.i.valid, 1)
            await ctx.tick().until(dut.i.ready)
        ctx.set(dut.i.valid, 0)

    take = _stalled_sink(dut.o, got, np.random.default_rng(SEED), 0.5,
                         until=lambda: len(got) >= len(items))
    _sim(dut, drive, take, cycles=1500)
    assert got == [100 * s + l for s in range(3) for l in reversed(range(n))]


def test_stream_fork_delivers_each_item_once_per_needing_branch():
    """Each branch's own payload, in order: items needed by a branch appear on it exactly once
    (a stall on the other branch neither loses nor duplicates them)."""
    dut = StreamFork(payload_layout(fields.TORQUE_OUT))
    rng = np.random.default_rng(SEED + 2)
    N = 200
    need = [(bool(rng.random() < 0.7), bool(rng.random() < 0.5)) for _ in range(N)]
    got_a, got_b = [], []

    async def drive(ctx):
        for k in range(N):
            ctx.set(dut.i.payload.h, k)
            ctx.set(dut.need_a, need[k][0])
            ctx.set(dut.need_b, need[k][1])
            ctx.set(dut.i.valid, 1)
            await ctx.tick().until(dut.i.ready)
        ctx.set(dut.i.valid, 0)

    async def take(ctx):
        for _ in range(1500):
            ra, rb = rng.random() < 0.5, rng.random() < 0.3
            ctx.set(dut.a.ready, ra)
            ctx.set(dut.b.ready, rb)
            va, vb = ctx.get(dut.a.valid), ctx.get(dut.b.valid)
            ha, hb = ctx.get(dut.a.payload.h), ctx.get(dut.b.payload.h)   # each branch's own
            await ctx.tick()
            if ra and va:
                got_a.append(ha)
            if rb and vb:
                got_b.append(hb)

    _sim(dut, drive, take, cycles=1600)
    assert got_a == [k for k in range(N) if need[k][0]]
    assert got_b == [k for k in range(N) if need[k][1]]


def test_filter_queue_passes_the_wanted_items_in_order_and_drops_the_rest():
    """FilterQueue with keep = a bit of the head's meta.mask (as the dataflow top wires
    FIFO1 and FIFO2), random stalls on both sides: the consumer gets exactly the items with
    the bit, in the order they came, and the producer is never held up by dropped items
    beyond the queue's depth."""
    print(f"seed {SEED + 3}")
    rng = np.random.default_rng(SEED + 3)
    layout = payload_layout(fields.TORQUE_OUT)
    dut = FilterQueue(layout, depth=2)
    N = 200
    wanted = [bool(rng.random() < 0.6) for _ in range(N)]
    got = []

    async def drive(ctx):
        for k in range(N):
            while rng.random() < 0.3:                       # input gaps
                ctx.set(dut.i.valid, 0)
                await ctx.tick()
            ctx.set(dut.i.payload.h, k)
            ctx.set(dut.i.payload.meta.mask, fields.MASK_VELOCITY if wanted[k] else 0)
            ctx.set(dut.i.valid, 1)
            await ctx.tick().until(dut.i.ready)
        ctx.set(dut.i.valid, 0)

    def keep(ctx):                  # the owner's function of the head item
        ctx.set(dut.keep, (ctx.get(dut.o.payload.meta.mask) & fields.MASK_VELOCITY) != 0)
    take = _stalled_sink(dut.o, got, rng, 0.4, each=keep)
    _sim(dut, drive, take, cycles=1600)
    assert got == [k for k in range(N) if wanted[k]]
