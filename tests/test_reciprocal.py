"""Reciprocal unit: RTL == bit-accurate model (amaranth.sim), and model vs exact 1/x error bound."""
import math
from fractions import Fraction

import numpy as np
import pytest
from amaranth.hdl import ClockDomain, Module
from amaranth.sim import Simulator

from golden.fixed.datapath import reciprocal as model
from golden.fixed.taskspace import control_step as ts
from hw.datapath.reciprocal import LATENCY, Reciprocal

SEED = 20261213
# (w_in, f_in, w_out, f_out): the two pivot input formats of the task-space model (with fixed
# outputs of 48 bits), a generic one, one with a left shift on the output (s < 0), a narrow one
FORMATS = [(ts.MASS_TS.width, ts.MASS_TS.frac, 48, 36), (ts.A_TS.width, ts.A_TS.frac, 48, 32),
           (40, 30, 40, 24), (36, 20, 44, 40), (24, 10, 30, 4)]


def edge_inputs(w_in):
    top = (1 << (w_in - 1)) - 1
    return [0, -1, -(1 << (w_in - 1)), 1, 2, 3, top, top - 1, 1 << (w_in - 2),
            (1 << (w_in - 2)) - 1, 1 << (w_in // 2), 5, 1000] + [1 << j for j in range(w_in - 1)]


def stimuli(w_in, count, rng):
    top = (1 << (w_in - 1)) - 1
    # log-uniform magnitudes so every normalisation shift is exercised
    bits = rng.integers(1, w_in, count)
    vals = [int(rng.integers(1 << (b - 1), 1 << b)) if b > 1 else 1 for b in bits]
    vals = [min(v, top) for v in vals]
    return edge_inputs(w_in) + vals + [-v for v in vals[:10]]


def run_rtl(fmt, xs, rng):
    dut = Reciprocal(*fmt)
    got, accepted_at, out_at = [], [], []

    async def producer(ctx):
        for x in xs:
            while rng.random() < 0.3:                 # random gaps on the input
                ctx.set(dut.i.valid, 0)
                await ctx.tick()
            ctx.set(dut.i.payload, x)
            ctx.set(dut.i.valid, 1)
            _, _, ready = await ctx.tick().sample(dut.i.ready)
            while not ready:
                _, _, ready = await ctx.tick().sample(dut.i.ready)
            accepted_at.append(ctx_cycle[0])
        ctx.set(dut.i.valid, 0)

    ctx_cycle = [0]

    async def consumer(ctx):
        while len(got) < len(xs):
            ctx.set(dut.o.ready, int(rng.random() < 0.7))   # random back-pressure
            _, _, valid, ready, payload = await ctx.tick().sample(
                dut.o.valid, dut.o.ready, dut.o.payload)
            if valid and ready:
                got.append((payload.value, payload.nonpositive, payload.saturated,
                            payload.mantissa, payload.exponent))
                out_at.append(ctx_cycle[0])
            ctx_cycle[0] += 1

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(producer)
    sim.add_testbench(consumer)
    sim.run()
    return got


@pytest.mark.parametrize("fmt", FORMATS)
def test_rtl_equals_model_under_backpressure(fmt):
    rng = np.random.default_rng(SEED)
    print(f"seed {SEED}")
    xs = stimuli(fmt[0], 250, rng)
    got = run_rtl(fmt, xs, rng)
    st = model.stages(np.array(xs, dtype=object), *fmt)
    want = [(int(v), int(f & model.NONPOSITIVE != 0), int(f & model.SATURATED != 0), int(mt),
             int(e)) for v, f, mt, e in zip(st["y"], st["flags"], st["mant"], st["exp"])]
    mism = [(x, g, w) for x, g, w in zip(xs, got, want) if g != w]
    assert len(got) == len(xs)
    assert not mism, f"{len(mism)} mismatches, first {mism[:3]}"


def test_latency_is_documented():
    dut = Reciprocal(*FORMATS[0])
    seen = []

    async def tb(ctx):
        ctx.set(dut.o.ready, 1)
        ctx.set(dut.i.payload, 12345)
        ctx.set(dut.i.valid, 1)
        await ctx.tick()                       # accepted at this edge (ready is 1 while empty)
        ctx.set(dut.i.valid, 0)
        for cycle in range(1, 3 * LATENCY):
            _, _, valid = await ctx.tick().sample(dut.o.valid)
            if valid:
                seen.append(cycle)

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(tb)
    sim.run()
    assert seen == [LATENCY]


@pytest.mark.parametrize("fmt", FORMATS)
def test_model_within_documented_error_of_exact_reciprocal(fmt):
    w_in, f_in, w_out, f_out = fmt
    rng = np.random.default_rng(SEED + 1)
    print(f"seed {SEED + 1}")
    xs = [x for x in stimuli(w_in, 4000, rng) if x > 0]
    y, flags = model.reciprocal(np.array(xs, dtype=object), *fmt)
    ymax = (1 << (w_out - 1)) - 1
    checked = 0
    for x, v, f in zip(xs, y, flags):
        exact = Fraction(1 << (f_in + f_out), x)
        if exact > ymax + Fraction(1, 2):
            assert v == ymax and f == model.SATURATED, (x, v, f)
            continue
        bound = Fraction(1, 2) + 2 * exact * Fraction(model.relative_error_bound())
        assert abs(v - exact) <= bound, (x, v, float(exact))
        checked += 1
    assert checked > 1000


def test_zero_and_negative_saturate_with_flag():
    for fmt in FORMATS:
        w_in, _, w_out, _ = fmt
        y, flags = model.reciprocal(np.array([0, -1, -(1 << (w_in - 1))], dtype=object), *fmt)
        assert all(v == (1 << (w_out - 1)) - 1 for v in y)
        assert all(f == model.NONPOSITIVE | model.SATURATED for f in flags)


def _interval_points():
    """Mantissas 1.M_FRAC at and next to both ends and the middle of every seed interval (the
    seed's line is exact at neither end: its worst errors sit there), plus seeded random ones."""
    MF, SI = model.M_FRAC, model.SEED_INDEX
    w = 1 << (MF - SI)
    rng = np.random.default_rng(SEED + 3)
    ms = []
    for i in range(1 << SI):
        a = (1 << MF) + i * w
        ms += [a, a + 1, a + 2, a + w // 2 - 1, a + w // 2, a + w - 2, a + w - 1]
        ms += [a + int(v) for v in rng.integers(0, w, 40)]
    return ms


def test_internal_widths_hold_for_every_seed_interval():
    MF = model.M_FRAC
    ms = _interval_points()
    st = model.stages(np.array(ms, dtype=object), MF + 2, MF, 40, 30)
    assert [int(v) for v in st["m"]] == ms
    assert max(abs(int(v)) for v in st["d"]) < 1 << (model.D_BITS - 1)
    assert all(-(1 << (model.YQ_BITS - 1)) <= int(v) < 1 << (model.YQ_BITS - 1) for v in st["yq"])
    assert all(-(1 << (model.DH_BITS - 1)) <= int(v) < 1 << (model.DH_BITS - 1) for v in st["dh"])
    assert all(1 << (model.Y0_FRAC - 1) <= int(v) < 1 << model.Y0_FRAC for v in st["y0"])
    assert max(int(v) for v in st["y2"]) < 1 << (model.Y2_FRAC + 1)
    seed = max(abs(Fraction(int(y0) * m, 1 << (MF + model.Y0_FRAC)) - 1)
               for y0, m in zip(st["y0"], ms))
    assert seed < Fraction(1, 1 << 18)                # |d| < 2^-18: one Newton step suffices
    rel = max(abs(Fraction(int(y2) * m, 1 << (MF + model.Y2_FRAC)) - 1)
              for y2, m in zip(st["y2"], ms))
    print(f"seed relative error 2^{math.log2(seed):.2f}, y2 2^{math.log2(rel):.2f}")
    assert rel < model.relative_error_bound()


def test_seed_table_fits_its_fields():
    words = model.seed_table()
    assert len(words) == 1 << model.SEED_INDEX
    assert all(0 <= w < 1 << model.SEED_BITS for w in words)
    for (c0, c1), w in zip(model.seed_entries(), words):
        assert w >> model.C0_BITS == c1
        assert (w & ((1 << model.C0_BITS) - 1)) == c0 & ((1 << model.C0_BITS) - 1)


@pytest.mark.parametrize("fmt", FORMATS)
def test_powers_of_two_are_exact(fmt):
    w_in, f_in, w_out, f_out = fmt
    xs = [1 << j for j in range(w_in - 1)]
    st = model.stages(np.array(xs, dtype=object), *fmt)
    ymax = (1 << (w_out - 1)) - 1
    for j, v, f, mt, e in zip(range(w_in - 1), st["y"], st["flags"], st["mant"], st["exp"]):
        assert mt == 1 << model.MANT_FRAC and e == f_in - j          # 1/x = 2^(f_in - j)
        exact = Fraction(2) ** (f_in + f_out - j)
        if exact > ymax:
            assert v == ymax and f == model.SATURATED
        elif exact >= 1:
            assert v == exact and f == 0


@pytest.mark.parametrize("fmt", FORMATS[:2])
def test_rtl_equals_model_at_every_seed_interval(fmt):
    # inputs whose mantissas sit at the ends of every seed interval, at several exponents
    w_in = fmt[0]
    MF = model.M_FRAC
    rng = np.random.default_rng(SEED + 5)
    xs = []
    for mm in _interval_points()[::3]:
        b = int(rng.integers(0, w_in - 1))           # x = mm * 2^(b - MF), truncated
        x = mm >> (MF - b) if b <= MF else mm << (b - MF)
        if 0 < x < 1 << (w_in - 1):
            xs.append(x)
    got = run_rtl(fmt, xs, rng)
    st = model.stages(np.array(xs, dtype=object), *fmt)
    want = [(int(v), int(f & model.NONPOSITIVE != 0), int(f & model.SATURATED != 0), int(mt),
             int(e)) for v, f, mt, e in zip(st["y"], st["flags"], st["mant"], st["exp"])]
    mism = [(x, g, w) for x, g, w in zip(xs, got, want) if g != w]
    assert len(got) == len(xs) and not mism, f"{len(mism)} mismatches, first {mism[:3]}"


def test_reset_mid_stream_then_clean_restart():
    fmt = FORMATS[0]
    dut = Reciprocal(*fmt)
    top = Module()
    top.domains.sync = sync = ClockDomain()          # a domain whose reset the bench drives
    top.submodules.dut = dut
    rng = np.random.default_rng(SEED + 2)
    print(f"seed {SEED + 2}")
    before = [int(v) for v in rng.integers(1, 1 << 30, 5)]
    after = [int(v) for v in rng.integers(1, 1 << 30, 8)]
    got = []

    async def tb(ctx):
        ctx.set(dut.o.ready, 0)                       # fill the pipeline, nothing leaves
        for x in before:
            ctx.set(dut.i.payload, x)
            ctx.set(dut.i.valid, 1)
            await ctx.tick()
        ctx.set(dut.i.valid, 0)
        ctx.set(sync.rst, 1)                          # reset in the middle of the work
        await ctx.tick()
        ctx.set(sync.rst, 0)
        ctx.set(dut.o.ready, 1)
        for x in after:
            ctx.set(dut.i.payload, x)
            ctx.set(dut.i.valid, 1)
            _, _, valid, payload = await ctx.tick().sample(dut.o.valid, dut.o.payload)
            if valid:
                got.append(payload.value)
        ctx.set(dut.i.valid, 0)
        for _ in range(2 * LATENCY):
            _, _, valid, payload = await ctx.tick().sample(dut.o.valid, dut.o.payload)
            if valid:
                got.append(payload.value)

    sim = Simulator(top)
    sim.add_clock(1e-8)
    sim.add_testbench(tb)
    sim.run()
    want, _ = model.reciprocal(np.array(after, dtype=object), *fmt)
    assert got == [int(v) for v in want]              # nothing from before the reset survives


@pytest.mark.parametrize("fmt", FORMATS)
def test_floating_form_within_documented_error(fmt):
    w_in, f_in, _, _ = fmt
    rng = np.random.default_rng(SEED + 4)
    print(f"seed {SEED + 4}")
    xs = [x for x in stimuli(w_in, 3000, rng) if x > 0]
    mant, exp, flags = model.reciprocal_float(np.array(xs, dtype=object), w_in, f_in)
    lo, hi = model.exp_range(w_in, f_in)
    for x, mt, e, f in zip(xs, mant, exp, flags):
        assert f == 0
        assert (1 << model.MANT_FRAC) <= mt < (2 << model.MANT_FRAC) and lo <= e <= hi
        value = Fraction(int(mt)) * Fraction(2) ** (int(e) - model.MANT_FRAC)
        assert abs(value * x / (1 << f_in) - 1) < Fraction(1, 1 << 33)
    mant, exp, flags = model.reciprocal_float(np.array([0, -5], dtype=object), w_in, f_in)
    # a pivot <= 0 is taken as one LSB: reciprocal 2^f_in, flagged
    assert list(flags) == [model.NONPOSITIVE] * 2
    assert all(Fraction(int(mt)) * Fraction(2) ** (int(e) - model.MANT_FRAC)
               == Fraction(1 << f_in) for mt, e in zip(mant, exp))
